"""Direction sweep of the reactionless trajectory optimiser (hdc_pin.optimal).

For each goal (10 directions from the start end effector, at 0.12 and 0.20 m)
print: success, the collocation arc [rad], the attitude the optimiser's own
(collocation) path would cause [rad], the exactly reactionless realisation
(multiple-shooting Newton: its arc, end-effector error [m], attitude
deviation measured independently [rad]), the L1 primitive-arc ratio on the
realised path (on the optimiser's path when the realisation did not close),
and the times [s].

    PYTHONPATH=. python scripts/optimal_sweep.py [--scenario S] [--intervals N] [--objective energy|arc]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hdc_pin.optimal.collocation import ReactionlessOptimizer
from hdc_pin.optimal.decompose import primitive_arc
from hdc_pin.optimal.realise import Realiser, attitude_deviation, path_pieces
from hdc_pin.problem import Problem

DIRECTIONS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (1, 1, 1), (-1, -1, 1), (1, -1, 0), (-1, 1, 0))


def _checker(problem: Problem):
    """The problem's collision checker (``collision_checker`` on the restructured main, ``collision`` before)."""
    return problem.collision_checker if hasattr(problem, "collision_checker") else problem.collision


def _ee_start(problem: Problem) -> np.ndarray:
    """The start end effector in the world (``rollout`` on the restructured main, ``integrator`` before)."""
    backend = problem.rollout if hasattr(problem, "rollout") and hasattr(problem.rollout, "ee_start_world") else problem.integrator
    return np.asarray(backend.ee_start_world, dtype=float)


def min_clearance(problem: Problem, joints: np.ndarray, samples: int = 60, below: float = 0.05) -> float:
    """Smallest distance [m] of the checked collision pairs (the real CollisionChecker) over ``samples``
    configurations along ``joints``; ``below`` if every pair is farther than that (inf: no checker)."""
    checker = _checker(problem)
    if checker is None:
        return float("inf")
    q, best = problem.arm.q_reference.copy(), below
    for i in np.linspace(0, len(joints) - 1, samples).round().astype(int):
        clearance = checker.clearance(problem.arm.configuration(joints[i], out=q), below=below)
        if clearance is not None:
            best = min(best, clearance.distance)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="scenarios/ur5_satellite.toml")
    parser.add_argument("--intervals", type=int, default=64)
    parser.add_argument("--degree", type=int, default=1)
    parser.add_argument("--objective", default="energy")
    parser.add_argument("--hessian", default="exact")
    parser.add_argument("--distances", default="0.12,0.20")
    parser.add_argument("--realise-iterations", type=int, default=30)
    parser.add_argument("--realise-steps", type=int, default=32)
    parser.add_argument("--no-realise", action="store_true")
    args = parser.parse_args()
    problem = Problem.from_scenario(args.scenario)
    arm = problem.arm
    optimizer = ReactionlessOptimizer(arm, intervals=args.intervals, degree=args.degree, objective=args.objective, hessian=args.hessian)
    realiser = None if args.no_realise else Realiser(arm, optimizer.chain, steps=args.realise_steps, jacobian_steps=8)
    print(f"# {args.scenario}: n={arm.n} axes={arm.controlled_axes} N={args.intervals} d={args.degree} "
          f"objective={args.objective} hessian={args.hessian} build {optimizer.build_time:.1f} s")
    print("# dir            dist  ok   arc_col  att_col   arc_real  ee_err   att_real  gap      L1ratio  t_solve t_real  clear  guess")
    ee0 = _ee_start(problem)
    for distance in map(float, args.distances.split(",")):
        for direction in DIRECTIONS:
            u = np.asarray(direction, dtype=float)
            u /= np.linalg.norm(u)
            goal = ee0 + distance * u
            path = optimizer.solve(problem.start, goal)
            drift = attitude_deviation(arm, path_pieces(path, 16)).max_deviation
            line = f"{direction!s:15s} {distance:.2f}  {'yes' if path.success else 'NO ':3s}  {path.arc:7.3f}  {drift:.1e}"
            if args.no_realise:
                t_, j_, r_ = path.sample(16)
                prim, plain = primitive_arc(arm, t_, j_, r_, every=2)
                clear = min_clearance(problem, j_)
                print(f"{line}   {'-':>8s}  {'-':7s}  {'-':8s}  {'-':7s}  {prim / plain:7.3f}  {path.solve_time:6.2f}  {'-':6s}  {clear:.3f}  {path.guess}", flush=True)
                continue
            t0 = time.perf_counter()
            real = realiser(path, goal, max_iterations=args.realise_iterations)
            t_real = time.perf_counter() - t0
            check = attitude_deviation(arm, real.pieces)
            closed = real.max_gap <= 1e-8 and real.ee_error <= 1e-4
            times, joints, rates = (real.times, real.joints, real.rates) if closed else path.sample(16)
            prim, plain = primitive_arc(arm, times, joints, rates, every=max(1, len(times) // 300))
            print(f"{line}   {real.arc:8.3f}  {real.ee_error:.1e}  {check.max_deviation:.1e}  {real.max_gap:.1e}  "
                  f"{prim / plain:7.3f}{' ' if closed else '*'} {path.solve_time:6.2f}  {t_real:6.1f}  {min_clearance(problem, joints):.3f}  {path.guess}",
                  flush=True)
    print("# att_col: attitude of the optimiser's own path (reactionless only at collocation points); "
          "att_real: of the realised path (independent 6-row integration); * ratio on the optimiser's path (realisation not closed); "
          "clear: smallest collision-pair distance [m] over 60 samples (0.050 = all farther), not constrained")


if __name__ == "__main__":
    main()
