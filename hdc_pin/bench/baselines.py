"""Baselines the planner is compared with in ``hdc-pin bench planner``.

- :func:`run_nomad`: NOMAD 4 (PyNomad, optional ``bench`` extra) on the same
  blackbox :meth:`~hdc_pin.problem.Problem.evaluate`, primitives encoded as
  integers ``-z..z`` (NOMAD takes no categorical variables).
- :func:`run_rns_control`: Nenchev's reaction null-space resolved-rate
  control, the continuous peer a user would otherwise pick:

      qdot = N (J* N)^+ v + (I - (J* N)^+ J*) N z,     N = I - H^+ H

  with ``H`` the held rows of ``H_bm``, ``J* = J_ee - J_com`` (the
  end-effector Jacobian with the CoM fixed and the attitude held), ``v`` a
  proportional velocity command straight at the goal (capped at 1 rad/s of
  joint speed) and ``z`` a joint-limit avoidance gradient, integrated with
  RK4. It fails when a joint reaches its limit or the command stalls.
- :func:`run_random_search`: uniform random ``(P, T)`` at the same budget.

Every runner returns a :class:`RunOutcome`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..planner import plan
from ..problem import Problem


@dataclass(frozen=True)
class RunOutcome:
    """One run of one method on one problem.

    Attributes:
        method: Method name.
        reached: Goal within tolerance and joint limits respected.
        evaluations: Blackbox evaluations (RNS: controller steps) until the goal
            was reached, or in all when it was not.
        wall_time: Seconds until the goal was reached, or in all.
        error: Final (best feasible) end-effector error [m].
        fidelity_gap: hdc-pin: the plan's fast-vs-fine end-effector distance [m]
            (:attr:`~hdc_pin.planner.PlanResult.fidelity_gap`); None for the others.
    """

    method: str
    reached: bool
    evaluations: int
    wall_time: float
    error: float
    fidelity_gap: float | None = None


def run_hdc(problem: Problem, seed: int, budget: int) -> RunOutcome:
    """This package's planner."""
    result = plan(problem, seed=seed, max_evaluations=budget)
    return RunOutcome("hdc-pin", result.reached, result.evaluations, result.wall_time, result.error, result.fidelity_gap)


class _Tracker:
    """Counts evaluations and remembers when the goal was first reached."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.limit_margin = problem.task.planner.limit_margin
        self.evaluations = 0
        self.best = math.inf
        self.reached_at: tuple[int, float] | None = None
        self.start = time.perf_counter()

    def evaluate(self, primitives, durations):
        e = self.problem.evaluate(primitives, durations)
        self.evaluations += 1
        feasible = e.singular is None and e.margin >= self.limit_margin
        if feasible:
            self.best = min(self.best, e.error)
            if self.reached_at is None and e.error <= self.problem.tolerance:
                self.reached_at = (self.evaluations, time.perf_counter() - self.start)
        return e, feasible

    def outcome(self, method: str) -> RunOutcome:
        if self.reached_at is not None:
            return RunOutcome(method, True, self.reached_at[0], self.reached_at[1], self.best)
        return RunOutcome(method, False, self.evaluations, time.perf_counter() - self.start, self.best)


def nomad_available() -> bool:
    """Whether PyNomad (``pip install pynomadbbo``) can be imported."""
    try:
        import PyNomad  # noqa: F401
    except ImportError:
        return False
    return True


def run_nomad(problem: Problem, seed: int, budget: int) -> RunOutcome:
    """NOMAD 4 with integer-encoded primitives on the same blackbox.

    Variables ``[P (h integers in -z..z, or 0..z), T (h reals in [0, max_duration])]``;
    outputs ``OBJ`` = error [m] and ``PB`` = the planner's joint-limit
    constraint. NOMAD 4 has no objective target, so it runs its whole budget;
    the evaluations to tolerance are counted at the first evaluation that is
    feasible and within tolerance (the same rule as for every method). Its
    best point is ``x_best_feas`` (``x_single_best`` can be infeasible); the
    tracker's best feasible error is the same figure.
    """
    import PyNomad

    h = problem.slots
    codes = problem.allowed_primitives
    lo_code, hi_code = min(codes), max(codes)
    tracker = _Tracker(problem)

    def blackbox(point) -> int:
        x = [point.get_coord(i) for i in range(2 * h)]
        primitives = [int(round(v)) for v in x[:h]]
        if any(p not in codes for p in primitives):  # a gap in the integer range
            point.setBBO(b"1e20 1e20")
            return 1
        e, _ = tracker.evaluate(primitives, x[h:])
        g_limit = problem.task.planner.limit_margin - e.margin if e.singular is None else 1e20
        f = e.error if math.isfinite(e.error) else 1e20
        point.setBBO(f"{f:.17g} {g_limit:.17g}".encode())
        return 1

    x0 = [float(p) for p in problem.initial_primitives] + [float(t) for t in problem.initial_durations]
    lower = [float(lo_code)] * h + [0.0] * h
    upper = [float(hi_code)] * h + [problem.max_duration] * h
    params = [
        f"DIMENSION {2 * h}",
        "BB_INPUT_TYPE (" + " ".join(["I"] * h + ["R"] * h) + ")",
        "BB_OUTPUT_TYPE OBJ PB",
        f"MAX_BB_EVAL {budget}",
        f"SEED {seed}",
        "DISPLAY_DEGREE 0",
    ]
    PyNomad.optimize(blackbox, x0, lower, upper, params)
    return tracker.outcome("nomad")


def run_random_search(problem: Problem, seed: int, budget: int) -> RunOutcome:
    """Uniform random sequences: a random number of active slots, codes and durations."""
    rng = np.random.default_rng(seed)
    h = problem.slots
    moving = [c for c in problem.allowed_primitives if c != 0]
    tracker = _Tracker(problem)
    for _ in range(budget):
        k = int(rng.integers(1, h + 1))
        primitives = [int(c) for c in rng.choice(moving, size=k)] + [0] * (h - k)
        durations = rng.uniform(0.0, problem.max_duration, size=h)
        tracker.evaluate(primitives, durations)
        if tracker.reached_at is not None:
            break
    return tracker.outcome("random")


def run_rns_control(
    problem: Problem,
    seed: int = 0,
    budget: int | None = None,
    *,
    dt: float = 0.02,
    gain: float = 1.0,
    limit_gain: float = 0.5,
) -> RunOutcome:
    """Reaction null-space resolved-rate control straight at the goal.

    Each controller step (``dt`` [s] of RK4) counts as one evaluation. ``seed``
    is unused (the controller is deterministic); it keeps the runner signature.
    """
    del seed
    budget = problem.task.planner.max_evaluations if budget is None else budget
    arm = problem.arm
    model, data = arm.model, arm.create_data()
    rows = [r - 3 for r in arm.controlled_rows]
    cols = list(arm.v_index)
    rollout = problem.rollout
    lower, upper = arm.lower, arm.upper
    bounded = np.isfinite(lower) & np.isfinite(upper)  # continuous joints have neither
    middle = np.zeros(arm.n)
    middle[bounded] = 0.5 * (lower[bounded] + upper[bounded])
    span = np.full(arm.n, np.inf)
    span[bounded] = upper[bounded] - lower[bounded]
    start = time.perf_counter()

    def rate(phi: np.ndarray) -> np.ndarray:
        q = arm.configuration(phi)
        A_g = pin.computeCentroidalMap(model, data, q)
        H = A_g[3 + np.array(rows)][:, cols]
        N = np.eye(arm.n) - np.linalg.pinv(H) @ H
        J = rollout.ee_jacobian(phi)
        ee, _ = rollout.ee_and_base_in_world(phi)
        JN = J @ N
        JN_pinv = np.linalg.pinv(JN, rcond=1e-6)
        qdot = N @ (JN_pinv @ (gain * (problem.goal - ee)))
        # joint-limit avoidance in the remaining null space: gradient of sum ((phi - mid)/span)^2
        z = -limit_gain * np.where(np.isfinite(span), 2 * (phi - middle) / span**2, 0.0)
        qdot += (np.eye(arm.n) - JN_pinv @ J) @ (N @ z)
        speed = np.linalg.norm(qdot)
        return qdot if speed <= 1.0 else qdot / speed

    phi = problem.start.copy()
    steps = 0
    error = math.inf
    stall = 0
    while steps < budget:
        ee, _ = rollout.ee_and_base_in_world(phi)
        error = float(np.linalg.norm(ee - problem.goal))
        if error <= problem.tolerance:
            return RunOutcome("rns-control", True, steps, time.perf_counter() - start, error)
        k1 = rate(phi)
        k2 = rate(phi + 0.5 * dt * k1)
        k3 = rate(phi + 0.5 * dt * k2)
        k4 = rate(phi + dt * k3)
        step = dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        phi = phi + step
        steps += 1
        if np.any(phi < lower) or np.any(phi > upper):
            break  # a joint limit was hit
        stall = stall + 1 if np.abs(step).max() < 1e-7 else 0
        if stall > 50:
            break  # the command vanished: an algorithmic singularity or a local minimum
    return RunOutcome("rns-control", False, steps, time.perf_counter() - start, error)
