"""Attitude manoeuvres (``[goal] base_rpy``): the base turned by arm motion alone, the arm back at its start.

The reverse of the paper's problem: here the base *must* turn, by the commanded
rotation ``R_cmd``, and the arm ends at its start (or at ``goal.joints``).
Zero momentum makes the base attitude the holonomy of the joint loop
(:mod:`hdc_pin.optimal.manoeuvre`), so the plan is a continuous joint path
(``kind = "continuous"``, every joint moving at once), not a sequence of
primitives: a primitive holds the attitude by construction and cannot turn it.

1. **Guesses**: the connection's curvature at the start, measured from small
   circles in every joint pair, and circles in the planes where it turns the
   base most about the commanded axis (also the isoperimetric estimate of the
   arc, :attr:`ManoeuvreOutcome.isoperimetric_arc`).
2. **Optimise** each guess (least energy, rotation rows exact, joint limits with
   ``planner.limit_margin`` held at :data:`~hdc_pin.optimal.manoeuvre.LIMIT_POINTS` points).
3. **Sample** the shortest converged loop at ``planner.sample_spacing``:
   ``t = s * arc`` (a mean speed of 1 rad/s, the unit rate mode's), the base
   orientation at every sample from the optimiser's own RK4 (8 substeps per
   sample interval), which the plan file records and verify replays against.
4. **Check** it: rotation within ``planner.target_fraction * goal.base_tolerance``,
   joint-limit margin, and no pair closer than the collision margin (real
   geometry, every sample). For the pairs the free loops bring too close, the
   NLP is built with their clearance rows (:mod:`hdc_pin.optimal.clearance`)
   and solved from circles run :data:`CLEARANCE_REPEATS` times (smaller, so
   they start clearer); a loop that dips below the limits' margin between the
   NLP's limit points is solved again with the bounds moved in.
5. **Split**: a closed manoeuvre (the arm back at its start) that no loop
   makes is tried as 2, 4, then 8 runs of one loop for ``R_cmd^(1/k)``
   (:data:`SPLITS`): a loop from and to the same joints turns the base by the
   same holonomy ``H`` each run, so ``k`` runs turn it by ``H^k``.

When every try misses, the plan is the stay at the start, and the reason
lists each try's evidence (the optimiser's status, the limit or the pair).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..model import joint_error, rotation_angle
from .context import SearchContext
from .optimal import _arm_key, cached, chain_for, colliding_pairs

#: A closed manoeuvre no single loop makes is split into this many runs of one loop (1: not split):
#: each run turns the base by the same ``R_cmd^(1/k)``, as it starts and ends at the same joints.
#: Smaller loops keep clearer of the bus: the Panda's 30 deg about x and y have no clear loop in
#: 1, 2 or 4 runs, and are 8 runs of a 3.75 deg loop (about x, the loop its 15 deg plan runs 4 times).
SPLITS = (1, 2, 4, 8)
#: The clearance-held rounds start from circles run this many times.
CLEARANCE_REPEATS = (2, 3)
#: Points of ``s`` the joint step between samples is measured on.
STEP_PROBES = 4096
#: Each loop's finely integrated rotation is solved to this share of the stage's rotation target.
ACCURACY_SHARE = 0.2
#: The NLP holds the limits this much inside ``planner.limit_margin`` [rad]: between its points a large
#: loop swings up to 8e-3 rad further (a Panda 30 deg loop, 128 points).
LIMIT_SLACK = 0.01
#: A loop that dips below ``planner.limit_margin`` between the NLP's limit points is solved again
#: with the bounds moved in by its dip and this much more [rad].
LIMIT_PAD = 1e-3


@dataclass
class ManoeuvreOutcome:
    """What the manoeuvre stage found (the fields :class:`hdc_pin.search.continuous.ContinuousOutcome` has, and the base's).

    Attributes:
        path: The loop's samples (:class:`hdc_pin.optimal.realise.JointPath`, with the base
            quaternions at them), or None.
        reached: Rotation, end joints, limits and clearance all hold.
        arc: Joint arc of the loop [rad].
        continuous_arc: The same (the optimiser's path is the plan) [rad], or None.
        isoperimetric_arc: The circle estimate ``2 sqrt(pi theta / sigma_1)`` [rad].
        rotation_error: Angle between the loop's final and the commanded base orientation [rad].
        stages: Wall time [s]: ``optimiser`` (guesses and IPOPT), ``realisation`` (sampling and checks).
        reason: Why it missed (empty when reached).
        closure: ``rotation_error``, ``isoperimetric_arc``, ``guess``, ``ipopt_status`` of the kept loop.
        error: End-effector distance to ``problem.goal`` at the end [m].
        margin: Smallest distance to a joint limit along the loop [rad].
        joint_error: Largest joint error at the end against the end configuration [rad].
    """

    path: object | None = None
    reached: bool = False
    arc: float = 0.0
    continuous_arc: float | None = None
    isoperimetric_arc: float | None = None
    rotation_error: float = float("inf")
    stages: dict = field(default_factory=dict)
    reason: str = ""
    closure: dict = field(default_factory=dict)
    error: float = float("inf")
    margin: float = float("nan")
    joint_error: float | None = None


def loop_optimizer_for(ctx: SearchContext, pairs: frozenset[int] = frozenset()):
    """The manoeuvre NLP of the problem's arm, with the clearance rows of the checked ``pairs`` (built once per process)."""
    import casadi as ca

    from ..optimal.clearance import clearance_constraints
    from ..optimal.manoeuvre import LoopOptimizer

    problem, margin = ctx.problem, ctx.options.limit_margin
    axes = tuple(r - 3 for r in problem.arm.controlled_rows)
    collision_margin = problem.task.collision.collision_margin
    key = ("manoeuvre", _arm_key(problem), margin, collision_margin if pairs else None, tuple(sorted(pairs)))

    def build():
        chain, clearance = chain_for(problem), None
        if pairs:
            rows = clearance_constraints(chain, problem.collision_checker, collision_margin)
            held = [int(i) for i in np.flatnonzero(np.isin(rows.pairs, sorted(pairs)))]
            clearance = ca.Function("clearance_held", [chain.phi], [rows(chain.phi)[held]])
        return LoopOptimizer(problem.arm, axes, margin, clearance=clearance, chain=chain)

    return cached(key, build)


def plan_manoeuvre(ctx: SearchContext, deadline: float | None = None) -> ManoeuvreOutcome:
    """Find and check the loop of a manoeuvre (module docstring)."""
    problem = ctx.problem
    R_cmd = problem.base_rotation
    phi0, phi1 = problem.start, problem.goal_joints
    outcome = ManoeuvreOutcome()
    _stay(ctx, outcome)
    if outcome.rotation_error <= _rotation_target(ctx) and outcome.joint_error <= ctx.joint_target:
        outcome.reached = True  # already there: a stay
        return outcome
    optimizer = loop_optimizer_for(ctx)
    rotation = pin.log3(R_cmd)
    theta = float(np.linalg.norm(rotation))
    F = optimizer.curvature(phi0) if theta > 0 else None  # at the start: every run of every split starts there
    if theta > 0:
        first = optimizer.circle_guesses(F, rotation, 1)
        outcome.isoperimetric_arc = 2.0 * math.sqrt(math.pi * theta / first[0][2]) if first else None
    why: list[str] = []
    closed = joint_error(phi0, phi1) == 0.0
    for repeat in SPLITS if closed and theta > 0 else (1,):
        if _attempt(ctx, outcome, rotation / repeat, repeat, F, deadline, why):
            outcome.reached, outcome.reason = True, ""
            return outcome
        if deadline is not None and time.perf_counter() > deadline:
            why.append("the time limit was reached in the manoeuvre stage")
            break
    _stay(ctx, outcome)  # a loop that misses is not the plan: the arm stays
    outcome.reason = "; then ".join(why)
    return outcome


def _stay(ctx: SearchContext, outcome: ManoeuvreOutcome) -> None:
    """Set ``outcome`` to the plan that stays at the start (no path)."""
    problem = ctx.problem
    outcome.path, outcome.arc = None, 0.0
    outcome.error, outcome.margin = _end_error(ctx, problem.start, np.eye(3)), float(np.min(problem.arm.limit_margin(problem.start[None])))
    outcome.joint_error = joint_error(problem.start, problem.goal_joints)
    outcome.rotation_error = rotation_angle(problem.base_rotation, np.eye(3))


def _attempt(ctx: SearchContext, outcome: ManoeuvreOutcome, rotation: np.ndarray, repeat: int, F: np.ndarray | None,
             deadline: float | None, why: list[str]) -> bool:
    """Solve and check one loop turning the base by ``rotation`` (a rotation vector [rad]), the plan being it run
    ``repeat`` times (``F``: the curvature at the start, :meth:`LoopOptimizer.curvature`; None for no turn); True
    when it reaches (``outcome`` then holds it), else the reasons are added to ``why``."""
    problem, options = ctx.problem, ctx.options
    arm, phi0, phi1 = problem.arm, problem.start, problem.goal_joints
    stages = outcome.stages
    t0 = time.perf_counter()
    optimizer = loop_optimizer_for(ctx)
    theta = float(np.linalg.norm(rotation))
    q_part = pin.Quaternion(pin.exp3(rotation)).coeffs()
    margin = options.limit_margin
    lower = np.where(np.isfinite(arm.lower), arm.lower + margin + LIMIT_SLACK, -1e19)
    upper = np.where(np.isfinite(arm.upper), arm.upper - margin - LIMIT_SLACK, 1e19)
    line = [("line", np.zeros((2 * optimizer.K, arm.n)))] if joint_error(phi0, phi1) > 0 else []
    run = f" ({repeat} runs of a loop of {math.degrees(theta):.3g} deg)" if repeat > 1 else ""
    accuracy = ACCURACY_SHARE * _rotation_target(ctx) / repeat  # of one run's integration [rad]: k runs add k errors

    def circles(times: int, count: int) -> list[tuple[str, np.ndarray]]:
        return [(name, x) for name, x, _ in optimizer.circle_guesses(F, rotation, count, times)] if theta > 0 else []

    close: set[int] = set()
    # free loops first (the shortest, when clear); then, for the pairs they bring too close, the
    # clearance held from circles run 2 and 3 times (smaller, so they start clearer)
    rounds = [(False, circles(1, 2) + line)] + [(True, circles(k, 1)) for k in CLEARANCE_REPEATS]
    for clearance, guesses in rounds:
        if clearance and not (close and problem.avoids_collisions):
            break
        held = frozenset(close) if clearance else frozenset()
        nlp = loop_optimizer_for(ctx, held) if held else optimizer
        solved = []
        for name, guess in guesses:
            if deadline is not None and time.perf_counter() > deadline:
                break
            solved.append(nlp.solve(phi0, phi1, q_part, guess, lower, upper, name + (", clearance held" if held else ""), accuracy=accuracy))
            ctx.heartbeat()
        stages["optimiser"] = stages.get("optimiser", 0.0) + time.perf_counter() - t0
        converged = sorted((s for s in solved if s.success), key=lambda s: s.energy)
        if not converged and solved:
            status = ", ".join(f"{s.guess}: {s.status} (rotation off by {s.residual:.3g} rad)" for s in solved)
            why.append(f"the manoeuvre optimiser did not converge{run} ({status})")
        for solution in converged:
            miss, pairs_close = _take(ctx, outcome, optimizer, solution, repeat)
            if miss is not None and outcome.margin < margin and not pairs_close:  # it grazed a limit between the held points
                pad = margin - outcome.margin + LIMIT_PAD
                t1 = time.perf_counter()
                again = nlp.solve(phi0, phi1, q_part, solution.x, lower + pad, upper - pad, f"{solution.guess}, limits padded", accuracy=accuracy)
                stages["optimiser"] += time.perf_counter() - t1
                if again.success:
                    miss, pairs_close = _take(ctx, outcome, optimizer, again, repeat)
            if miss is None:
                return True
            why.append(miss + run)
            close |= pairs_close
        t0 = time.perf_counter()
    return False


def _rotation_target(ctx: SearchContext) -> float:
    """The rotation error the stage accepts [rad]: ``planner.target_fraction * goal.base_tolerance``."""
    return ctx.options.target_fraction * ctx.problem.task.goal.base_tolerance


def _end_error(ctx: SearchContext, phi: np.ndarray, R: np.ndarray) -> float:
    """End-effector distance to ``problem.goal`` with the joints at ``phi`` and the base turned by ``R`` [m]."""
    c0 = ctx.problem.rollout.com_world
    ee = c0 + R @ (ctx.problem.rollout.ee_and_base_in_world(phi)[0] - c0)
    return float(np.linalg.norm(ee - ctx.problem.goal))


def _take(ctx: SearchContext, outcome: ManoeuvreOutcome, optimizer, solution, repeat: int = 1) -> tuple[str | None, set]:
    """Sample ``solution`` run ``repeat`` times into ``outcome`` (module docstring, steps 3-4): why it misses
    (None if not) and the pairs too close. Run ``r`` of a closed loop turns the base on from where run
    ``r - 1`` left it: ``R(t) = H^r R_loop(s)``, ``H`` the loop's holonomy."""
    from ..optimal.realise import JointPath

    t0 = time.perf_counter()
    problem, arm = ctx.problem, ctx.problem.arm
    phi0, delta = problem.start, problem.goal_joints - problem.start
    x = solution.x
    probes, _ = optimizer.path(x, phi0, delta, np.linspace(0.0, 1.0, STEP_PROBES + 1))
    steps = np.diff(probes, axis=0)
    arc = float(np.linalg.norm(steps, axis=1).sum())
    count = max(64, math.ceil(np.abs(steps).max() * STEP_PROBES / problem.task.rollout.sample_spacing))
    s = np.linspace(0.0, 1.0, count + 1)
    joints, slopes = optimizer.path(x, phi0, delta, s)
    loop = optimizer.orientations(x, phi0, delta, s)
    holonomy = pin.Quaternion(loop[-1])
    runs, turned = [loop], pin.Quaternion.Identity()
    for _ in range(repeat - 1):
        turned = turned * holonomy
        runs.append(np.array([(turned * pin.Quaternion(q)).coeffs() for q in loop[1:]]))
    orientations = np.concatenate(runs)
    time_all = np.concatenate([s * arc] + [(r + s[1:]) * arc for r in range(1, repeat)])
    joints_all = np.concatenate([joints] + [joints[1:]] * (repeat - 1))
    rates_all = np.concatenate([slopes] + [slopes[1:]] * (repeat - 1)) / arc
    R_end = pin.Quaternion(orientations[-1]).matrix()
    outcome.path = JointPath(time=time_all, joints=joints_all, rates=rates_all, orientations=orientations)
    outcome.arc = outcome.continuous_arc = repeat * arc
    outcome.rotation_error = rotation_angle(problem.base_rotation, R_end)
    outcome.error, outcome.joint_error = _end_error(ctx, joints[-1], R_end), joint_error(joints[-1], problem.goal_joints)
    outcome.margin = float(np.min(arm.limit_margin(joints)))
    outcome.closure = {"rotation_error": outcome.rotation_error, "guess": solution.guess, "ipopt_status": solution.status,
                       "energy": solution.energy, "runs": repeat,
                       **({"isoperimetric_arc": outcome.isoperimetric_arc} if outcome.isoperimetric_arc else {})}
    close = colliding_pairs(problem, joints) if problem.avoids_collisions else set()
    outcome.stages["realisation"] = outcome.stages.get("realisation", 0.0) + (time.perf_counter() - t0)
    if outcome.rotation_error > _rotation_target(ctx):
        return f"the loop turns the base to {outcome.rotation_error:.3g} rad of the commanded orientation", close
    if outcome.margin < ctx.options.limit_margin - 1e-9:
        j = int(np.argmin(arm.limit_margin(joints).min(axis=0)))
        return f"the loop ({solution.guess}) comes within {max(outcome.margin, 0.0):.4f} rad of a limit of {arm.joint_names[j]}", close
    if close:
        a, b = problem.collision_checker.pair_names[min(close)]
        return f"the loop ({solution.guess}, {arc:.3g} rad) comes closer than the collision margin between {a} and {b}", close
    return None, close
