"""The planner's optimal stage: a near-shortest reactionless path, realised with primitives.

1. **Optimise** (:class:`hdc_pin.optimal.hermite.HermiteOptimizer`, CasADi and
   IPOPT): the joint path of least energy whose rates are reactionless at
   every collocation point, end effector at the goal, joints within the
   limits. Built once per arm and settings in a process (:data:`CACHE_SIZE`).
2. **Realise** (:func:`hdc_pin.search.replan.follow_replanning` over
   :func:`hdc_pin.search.track.track_path`): the path followed by single
   primitives, each step a symmetric composition of the least-arc split of
   the path's increment, in :data:`STRETCHES` stretches, the optimiser
   solving again from where the primitives got before each stretch.
3. **Polish** (:func:`hdc_pin.search.track.polish_sequence`): the durations
   moved to the goal (the last ones first; damped steps in all of them where
   Gauss-Newton stalls, and without those where they bring the path too
   close to a collision), then the arc shortened there.

The plan is then checked as any other, at the task's own rollout, from the
start: goal within the target, joint-limit margin, collisions
(:meth:`SearchContext.answer`). When the realisation misses the goal (the
optimiser's path, reactionless only at its collocation points, is not
exactly one a primitive sequence can follow), the optimiser runs again with
twice the intervals, up to ``planner.optimal_refinements`` times.

With ``planner.optimal_clearance`` (the default) the optimiser carries the
clearance rows of a sphere cover of the arm against the bus's boxes and
itself (:mod:`hdc_pin.optimal.clearance`, the checker's pairs, by the
collision margin plus :data:`CLEARANCE_SAFETY`), but holds only the rows of
the pairs that need them: the first solve holds none; the optimised path is
checked on the real geometry (:data:`CLEARANCE_SAMPLES` per interval); the
pairs it brings too close are activated and the optimiser runs again from
its last path, up to :data:`CLEARANCE_ROUNDS` times. When such a re-solve
fails, IPOPT could not leave the collisions (a UR5 goal 5 cm away, whose
least-energy path swept the arm through 13 pairs, ended
``Infeasible_Problem_Detected`` after 320 iterations, 8.4 s): it is solved
again *elastically* (:meth:`HermiteOptimizer.solve`, ``elastic``), the held
rows allowed to fall short by a slack that the objective charges for, so the
colliding path is a feasible start and IPOPT pushes the slack to 0 (that
goal: 63 iterations, 1.8 s). When the slack stays above 0 (a link would have
to go round an obstacle), the elastic solve starts again from the straight
line to an IK solution. The elastic solve is the fallback, not the first
try: the hard re-solve, where it converges, gave the paths the stage was
measured on (UR5 random target 1: elastic first, the receding realisation
ended 8.1 cm from the goal instead of 2.5 cm). Holding every pair at
once made IPOPT stop at its iteration limit (measured on the UR5, +x 12 cm:
500 iterations, 44 s); one or two pairs converge. Either way the realised
path is checked on the real geometry, and refused with the pair if it comes
too close.
"""

from __future__ import annotations

import time
from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import null_space

from ..model import joint_error
from ..options import PlannerOptions
from ..problem import Problem
from ..rollout import Segment
from .context import SearchContext, past, point_key
from .replan import follow_replanning
from .track import polish_sequence

#: Cubic samples per optimiser interval given to the tracking as knots.
KNOTS_PER_INTERVAL = 2
#: Stretches of the receding realisation (:mod:`hdc_pin.search.replan`): re-solves = stretches - 1.
STRETCHES = 4
#: The tracking gives up past this many times the optimised path's arc (plus 1 rad).
MAX_ARC_RATIO = 3.0
#: Clearance the optimiser keeps beyond the collision margin [m]: the realised path strays from it.
CLEARANCE_SAFETY = 0.01
#: Steps of the polish that shorten the arc at the goal (each costs a Jacobian).
ARC_ITERATIONS = 3
#: Re-solves with more collision pairs held, and the checked samples per optimiser interval.
CLEARANCE_ROUNDS, CLEARANCE_SAMPLES = 3, 8
#: Weights of ``|phi_N - goal_joints|^2`` [1/rad^2, energy units] in a joint goal's first solves, each
#: from the last, the first at rest (feasible) with the last knot free; then the knot is fixed there.
JOINT_PENALTIES = (1e4, 1e6)
#: Weights [1/m^2, energy units] of a point goal's penalised solves (:func:`solve_point`), each from the
#: last: where the straight line to an IK solution does not converge, from rest pulled to the goal.
POINT_PENALTIES = (1e4, 1e6)
#: RK4 steps per interval of the realiser's residual flow and of its Jacobian's. Building the
#: flows dominates (Panda: 8.1 s for (32, 8), 2.8 s for (8, 2)); longer intervals chain the flow
#: (:mod:`.continuous`, ``RK4_STEP``) instead of building a finer one.
REALISER_STEPS = (8, 2)


@dataclass
class OptimalOutcome:
    """What the optimal stage found.

    Attributes:
        segments: The realised, polished sequence (empty if the optimiser failed).
        reached: Its rollout from the start reaches the target, feasible and collision-free.
        continuous_arc: Joint arc of the optimiser's continuous path [rad] (None: no path).
        stages: Wall time of each stage [s]: ``optimiser``, ``realisation``, ``polish``.
        reason: Why it missed (empty when reached).
        intervals: The optimiser's intervals of the last attempt.
        closest: When none reached: the feasible (limits, collisions) realised sequence that ended
            nearest the goal, at ``closest_error`` [m] (a joint goal: its largest joint error [rad];
            empty: none was feasible).
    """

    segments: list[Segment] = field(default_factory=list)
    reached: bool = False
    continuous_arc: float | None = None
    stages: dict = field(default_factory=dict)
    reason: str = ""
    intervals: int = 0
    closest: list[Segment] = field(default_factory=list)
    closest_error: float = float("inf")


#: Optimisers built in this process, by arm and settings (building one takes seconds; the
#: problems of a map, a benchmark or a test session share them). At most this many are kept.
CACHE_SIZE = 8
_OPTIMIZERS: dict[tuple, object] = {}


def _arm_key(problem: Problem) -> tuple:
    """What the optimiser of an arm depends on: the model (URDF text), the planned and locked joints, the limits."""
    arm = problem.arm
    return (
        hash(arm.urdf_text),
        arm.end_effector,
        arm.joint_names,
        arm.controlled_axes,
        tuple(sorted(arm.locked_joints.items())),
        tuple(arm.lower.tolist()),
        tuple(arm.upper.tolist()),
    )


def cached(key: tuple, build):
    """The object cached under ``key`` in this process, ``build()`` the first time (oldest evicted first)."""
    if key not in _OPTIMIZERS:
        value = build()
        while len(_OPTIMIZERS) >= 2 * CACHE_SIZE:
            _OPTIMIZERS.pop(next(iter(_OPTIMIZERS)))
        _OPTIMIZERS[key] = value
    return _OPTIMIZERS[key]


def chain_for(problem: Problem):
    """The symbolic chain of the problem's arm (:func:`hdc_pin.optimal.symbolic.symbolic_arm`, built once per process)."""
    from ..optimal.symbolic import symbolic_arm  # CasADi: imported when a stage needs it

    return cached(("chain", _arm_key(problem)), lambda: symbolic_arm(problem.arm))


def optimizer_for(problem: Problem, options: PlannerOptions, intervals: int):
    """The Hermite-Simpson optimiser of the problem's arm for these options and intervals (built once per process).

    It carries the clearance rows of every checked pair when collisions are constraints, and the
    first solve of :func:`solve_clear` holds none of them. The rows of pairs not held still cost (on
    Kinova random target 2, 16 intervals: 0.17 s per IPOPT iteration and no convergence in 20 s,
    against 0.075 s and 68 iterations on an NLP built without rows), but a first solve without them
    was measured and not kept: IPOPT ends on other paths there, and the stage reached 14 of 20
    random-configuration targets against 16 (docs/method.md, "Collisions, lazily").
    """
    clear = problem.avoids_collisions and options.optimal_clearance
    margin = problem.task.collision.collision_margin
    key = (_arm_key(problem), intervals, clear, options.limit_margin, margin if clear else None)

    def build():
        from ..optimal.clearance import clearance_constraints  # CasADi: imported when the stage runs
        from ..optimal.hermite import HermiteOptimizer

        chain = chain_for(problem)
        clearance = clearance_constraints(chain, problem.collision_checker, margin + CLEARANCE_SAFETY) if clear else None
        return HermiteOptimizer(problem.arm, intervals=intervals, limit_margin=4 * options.limit_margin, chain=chain, clearance=clearance)

    return cached(key, build)


def realiser_for(problem: Problem):
    """The closing Gauss-Newton of the problem's arm (:class:`hdc_pin.optimal.realise.Realiser`, built once per process)."""
    from ..optimal.realise import Realiser

    return cached(("realiser", _arm_key(problem)), lambda: Realiser(problem.arm, chain_for(problem), steps=REALISER_STEPS[0], jacobian_steps=REALISER_STEPS[1]))


def colliding_pairs(problem: Problem, joints: np.ndarray) -> set[int]:
    """The checked pairs (indices) closer than the collision margin at any of ``joints`` (K, n)."""
    checker, margin = problem.collision_checker, problem.task.collision.collision_margin
    found: set[int] = set()
    for phi in joints:
        found.update(checker.colliding_pairs(problem.arm.configuration(phi), margin))
    return found


def solve_point(optimizer, start: np.ndarray, goal: np.ndarray, held: Collection[int] | None = (), deadline: float | None = None):
    """The optimiser's path from the joints ``start`` to the point ``goal`` (in the optimiser's frame,
    :meth:`HermiteOptimizer.com`) with the clearance of ``held`` held (None: every pair's), from the
    straight line to an IK solution; where that does not converge, from rest, pulled to the goal by a
    penalty of growing weight (:data:`POINT_PENALTIES`, each solve from the last), then fixed there.
    Every solve stops at ``deadline`` (``time.perf_counter()``), and none starts past it.

    From rest every row but the goal's holds, so IPOPT starts feasible and follows the least-energy
    path as the penalty grows; from the line it starts off the reactionless rows and can end in their
    local infeasibility. Measured on 32 random-configuration targets of 8 arms (16 intervals, no
    clearance): the line converged on 23, the penalty on 26, one or the other on 27; of the 22 both
    solved, the line's path was shorter on 5 (UR5: 1.36 against 2.45 rad), the penalty's on 3 (UR10:
    9.15 against 9.63), the same on 14; so the line goes first."""
    path = optimizer.solve(start, goal, active_pairs=held, deadline=deadline)
    if path.success or past(deadline):
        return path
    pulled = None
    for weight in (*POINT_PENALTIES, 0.0):  # the last: the goal fixed
        if past(deadline):
            return path
        pulled = optimizer.solve(start, goal, guess=pulled, active_pairs=held, penalty=weight, deadline=deadline)
    return pulled if pulled.success else path


def pulled_to_joints(optimizer, start: np.ndarray, goal: np.ndarray, joints: np.ndarray, held: Collection[int], deadline: float | None):
    """The last converged of a joint goal's penalised solves (:data:`JOINT_PENALTIES`, the first from
    rest, each from the last), the guess its fixed solve starts from; None if the first fails.

    Measured against one weight (1e4) then the fixed knot, random joint goals (+-0.5 rad): UR5 target
    1 at 16 intervals, one weight ended infeasible (14.0 s) where the chain failed sooner (6.1 s); at
    32 both converged (25.40 / 25.49 rad, 10.2 / 11.0 s). UR5 target 0 and Panda target 0, 16 and
    32 intervals: both converged, arcs within 5 % either way (e.g. 19.06 / 18.31, 15.42 / 14.72 rad).
    UR10 target 0: one weight ended infeasible; the chain stalled 0.17-0.19 rad short."""
    pulled = None
    for weight in JOINT_PENALTIES:
        if past(deadline):
            break
        trial = optimizer.solve(start, goal, guess=pulled, active_pairs=held, goal_joints=joints, penalty=weight, deadline=deadline)
        if trial.status != "Solve_Succeeded":
            break
        pulled = trial
    return pulled


def solve_clear(
    problem: Problem, optimizer, start: np.ndarray | None = None, guess=None, held: Collection[int] = (),
    deadline: float | None = None,
) -> tuple[object, set[int], set[int]]:
    """The optimiser's path to the goal, re-solved with the clearance of the pairs it brings too close
    held (module docstring), from the problem's start or from the joints ``start`` (the goal then
    taken in the base frame there, :meth:`HermiteOptimizer.com`), from ``guess`` (None: the straight
    line to an IK solution, :func:`solve_point`), with the pairs ``held`` held from the first solve.
    Returns the last path, the pairs held and the pairs still too close along it. Every solve stops
    at ``deadline`` (``time.perf_counter()``), and no elastic re-solve starts past it."""
    phi0 = problem.start if start is None else np.asarray(start, dtype=float)
    goal = problem.goal if start is None else problem.goal + optimizer.com(phi0) - optimizer.com(problem.start)
    held, joints = set(held), problem.goal_joints  # a joint goal is the same from any start
    if joints is not None and guess is None:  # from rest (feasible), pulled to the goal by penalties first
        guess = pulled_to_joints(optimizer, phi0, goal, joints, held, deadline)
    if joints is None and guess is None:
        path = solve_point(optimizer, phi0, goal, held, deadline=deadline)
    else:
        path = optimizer.solve(phi0, goal, guess=guess, active_pairs=held, goal_joints=joints, deadline=deadline)
    if not optimizer.has_clearance:
        return path, held, set()
    for _ in range(CLEARANCE_ROUNDS):
        if not path.success:
            break
        close = colliding_pairs(problem, path.dense(CLEARANCE_SAMPLES))
        if not close or close <= held:
            return path, held, close
        held |= close
        colliding = path
        path = optimizer.solve(phi0, goal, guess=colliding, active_pairs=held, goal_joints=joints, deadline=deadline)
        # IPOPT could not leave the collisions: elastic, from the colliding path, then from the straight line
        # (a joint goal: from rest pulled to the goal again, the pairs held; rest is clear where the start is)
        for start_from in (colliding, None):
            if path.success or past(deadline):
                break
            if start_from is None and joints is not None:
                pulled = pulled_to_joints(optimizer, phi0, goal, joints, held, deadline)
                if pulled is None:
                    break
                path = optimizer.solve(phi0, goal, guess=pulled, active_pairs=held, goal_joints=joints, deadline=deadline)
                continue
            path = optimizer.solve(phi0, goal, guess=start_from, active_pairs=held, goal_joints=joints, elastic=True, deadline=deadline)
    return path, held, colliding_pairs(problem, path.dense(CLEARANCE_SAMPLES)) if path.success else set()


#: A miss's evidence names the end effector's least reactionless direction where its singular value is
#: below ``NEAR_SINGULAR`` times the largest and more than ``BRACKET_SHARE`` of the error lies along it.
NEAR_SINGULAR, BRACKET_SHARE = 1e-2, 0.5


def bracket_evidence(problem: Problem, optimizer, path) -> str:
    """Where the optimiser's last knot ``phi_N`` is short of the goal along the direction the reactionless
    rates move the end effector least: ``; ...`` saying so with that singular value, else ``""``.

    At ``phi_N`` the reactionless rates are ``N u`` (``N`` a basis of the null space of ``H_held``) and
    move the end effector by ``J N u``. With ``J N = U S V^T``, the error ``e`` (from the last knot to
    the goal, [m]) has the share ``|u_min . e| / |e|`` along ``u_min``, whose singular value ``s_min``
    [m/rad] is the least: where it is near 0 and most of the error lies along it, no first-order
    reactionless motion closes the error, only bracket motion (loops) does (UR10 random targets 1 and 2
    at 16 intervals: ``s_min`` 3.4e-5 and 1.1e-5 against 0.18 and 0.15 m/rad, shares 84 % and 78 %)."""
    if problem.goal_joints is not None:
        return ""  # a joint goal's last knot is the goal itself
    chain, phi = optimizer.chain, path.joints[-1]
    error = problem.goal - optimizer.com(problem.start) - chain.r_value(phi)
    if not np.linalg.norm(error) > 0 or np.linalg.norm(error) < 0.5 * path.violation:
        return ""  # at the goal, or the miss is mostly another row's (the reactionless ones, a chord)
    U, S, _ = np.linalg.svd(chain.jacobian(phi) @ null_space(chain.coupling(phi)), full_matrices=False)
    share = abs(float(U[:, -1] @ error)) / float(np.linalg.norm(error))
    if share <= BRACKET_SHARE or not S[-1] < NEAR_SINGULAR * S[0]:
        return ""
    return (
        f"; {share:.0%} of the error left lies along the end effector's least reactionless direction at the last knot "
        f"(singular value {S[-1]:.2g} m/rad against {S[0]:.2g}): only bracket motion closes it there"
    )


def timed_solve(
    problem: Problem, options: PlannerOptions, intervals: int, stages: dict, guess=None, deadline: float | None = None
) -> tuple[object, object, set[int], set[int]]:
    """:func:`solve_clear` from the start at ``intervals`` (from ``guess``, a path, if given), its wall
    time added to ``stages["optimiser"]``: the optimiser, the path, the pairs held and those still too close."""
    t0 = time.perf_counter()
    optimizer = optimizer_for(problem, options, intervals)
    path, held, still_close = solve_clear(problem, optimizer, guess=guess, deadline=deadline)
    stages["optimiser"] = stages.get("optimiser", 0.0) + (time.perf_counter() - t0)
    return optimizer, path, held, still_close


def goal_error(ctx: SearchContext, e) -> tuple[float, bool]:
    """The evaluation's distance to the goal and whether it is there: the end effector's [m] within
    ``ctx.target``; of a joint goal, the largest joint error [rad] within ``ctx.joint_target``, the end
    effector within the goal's tolerance as well (what the plan's result checks)."""
    if ctx.problem.goal_joints is None:
        return float(e.error), bool(e.error <= ctx.target)
    error = joint_error(e.joints, ctx.problem.goal_joints)
    return error, bool(error <= ctx.joint_target and e.error <= ctx.problem.tolerance)


def plan_optimal(ctx: SearchContext, deadline: float | None = None) -> OptimalOutcome:
    """Optimise, realise and polish a path to the goal, a point or joints (see the module docstring)."""
    problem, options = ctx.problem, ctx.options
    target = ctx.target if problem.goal_joints is None else ctx.joint_target
    unit = "m from the goal" if problem.goal_joints is None else "rad (largest joint error) from the goal joints"
    outcome = OptimalOutcome()
    stages = outcome.stages
    intervals = options.optimal_intervals
    for _ in range(options.optimal_refinements + 1):
        if past(deadline):
            outcome.reason = outcome.reason or "the time limit was reached in the optimal stage"
            break
        outcome.intervals = intervals
        optimizer, path, held, still_close = timed_solve(problem, options, intervals, stages, deadline=deadline)
        ctx.heartbeat()
        t1 = time.perf_counter()
        if not path.success:
            outcome.reason = f"the trajectory optimiser did not converge at {intervals} intervals ({path.failure()}{bracket_evidence(problem, optimizer, path)})"
            intervals *= 2
            continue
        outcome.continuous_arc = path.arc
        def resolve(phi: np.ndarray, guess: np.ndarray) -> np.ndarray | None:
            if past(deadline):
                return None
            renewed = solve_clear(problem, optimizer, start=phi, guess=guess, held=held, deadline=deadline)[0]
            ctx.heartbeat()
            return renewed.dense(KNOTS_PER_INTERVAL) if renewed.success else None

        knots = path.dense(KNOTS_PER_INTERVAL)
        tracked = follow_replanning(problem, knots, resolve, stretches=STRETCHES, max_arc=MAX_ARC_RATIO * path.arc + 1.0)
        t2 = time.perf_counter()
        stages["realisation"] = stages.get("realisation", 0.0) + (t2 - t1)
        if tracked.gave_up:
            outcome.reason = (
                f"the primitives cannot follow the optimised path of {intervals} intervals (more than {MAX_ARC_RATIO:g} x "
                f"its arc of {path.arc:.3g} rad)"
            )
            intervals *= 2
            continue
        # damped steps where Gauss-Newton stalls; they check no collision, so a path they bring too close is
        # polished again without them (what the stage was measured on before)
        for damped in (True, False):
            polished = polish_sequence(
                problem, tracked.segments, target=target, limit_margin=options.limit_margin, arc_iterations=ARC_ITERATIONS,
                damped=damped, deadline=deadline,
            )
            ctx.ledger.note("optimal_rollouts", polished.rollouts)
            ctx.heartbeat()
            segments = [s for s in polished.segments if s.duration > 0]
            e = ctx.answer(point_key([s.primitive for s in segments], [s.duration for s in segments]))
            if e.first_collision is None or not polished.damped_steps:
                break
        t3 = time.perf_counter()
        stages["polish"] = stages.get("polish", 0.0) + (t3 - t2)
        outcome.segments = segments
        error, there = goal_error(ctx, e)
        if ctx.feasible(e) and there:
            outcome.reached, outcome.reason = True, ""
            break
        if e.first_collision is not None:
            pair = e.first_collision[1].pair
            outcome.reason = f"the optimised path comes closer than the collision margin between {pair[0]} and {pair[1]}"
            if still_close:
                outcome.reason += f" ({len(still_close)} pairs too close along the optimiser's last path)"
        elif e.singular is not None:
            outcome.reason = f"the realised path meets a singular configuration of primitive {abs(e.singular)}"
        elif e.margin < options.limit_margin:
            j = int(np.argmin(problem.arm.limit_margin(e.joints)))
            outcome.reason = f"the realised path comes within {max(e.margin, 0.0):.4f} rad of a limit of {problem.arm.joint_names[j]}"
        else:
            if ctx.feasible(e) and error < outcome.closest_error:  # feasible, only short: the steering may go on from it
                outcome.closest, outcome.closest_error = segments, error
            outcome.reason = (
                f"the realisation ends {error:.3g} {unit} (it strayed {tracked.deviation:.3g} rad from the "
                f"optimised path of {intervals} intervals)"
            )
            intervals *= 2
            continue
        break  # a collision, a singular primitive or a limit: a finer path would not help
    return outcome
