"""``planner.kind = "continuous"``: the optimised path itself, all joints moving together.

This goes beyond the paper, whose paths are sequences of primitives (each
moving ``m_b + 1`` joints, reactionless by construction). A continuous plan
moves every joint at once along the reaction null space:

1. **Optimise** as the optimal stage does (:func:`.optimal.solve_clear`: the
   Hermite-Simpson path of least energy, reactionless at its knots and
   interval middles, clearance held for the pairs it brings too close).
2. **Close** it (:class:`hdc_pin.optimal.realise.Realiser`): on interval ``k``
   the joints follow the projected flow ``qdot = P(phi) v_k``,
   ``P = I - H^T (H H^T)^-1 H`` with ``H = H_held(phi)``, so ``H_held qdot = 0``
   at every RK4 stage; a Gauss-Newton moves the knots and the ambient rates
   ``v_k`` until the pieces join and the end effector sits on the goal; the
   pieces are then integrated at the rollout's sample spacing, and each one's
   last sample moved onto the next knot. The attitude is then held to the
   integrator's accuracy, not by construction as with primitives: the stage
   measures it as verify does and keeps the path only below
   :data:`ATTITUDE_TOL` (``hdc-pin verify`` measures it again, 1e-14 to
   1e-12 rad on the scenarios).
3. **Check** the samples: goal within the tolerance, joint-limit margin
   (``planner.limit_margin``), and no pair closer than the collision margin on
   the real geometry (every sample).

A joint-configuration goal (``[goal] joints``) fixes the optimiser's last
knot there instead of the end-effector rows, and the closing ends the last
piece's flow on it; the plan then counts as reached when its last sample is
within ``planner.target_fraction * goal.joint_tolerance`` of every goal joint
(:attr:`SearchContext.joint_target`).

The path's duration is its joint arc at 1 rad/s (the unit rate mode's
speed): ``t = s arc``, ``qdot = (d phi / ds) / arc``. The rate jumps between
pieces (each has its own ``v_k``), so a piece boundary is stored twice, like a
primitive switch. When the optimiser does not converge or the closed path
misses, the optimiser runs again with twice the intervals, up to
``planner.optimal_refinements`` times.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..model import joint_error
from .context import SearchContext
from .optimal import colliding_pairs, realiser_for, timed_solve

#: Largest attitude deviation of the joined pieces, measured here as verify does (cubic
#: Hermite samples, all six momentum rows) [rad]. The joins' leftover gaps (the residual flow's
#: RK4 error: 5e-5 rad on a 6 rad UR5 path at 16 intervals) show in it, so it decides.
ATTITUDE_TOL = 1e-7
#: Largest joint motion of one RK4 step of the closing's flow [rad] (``Realiser(max_step=...)``).
RK4_STEP = 0.005
#: A joint goal's optimised path is closed on cubic samples at most this far apart [rad]
#: (``Realiser(max_chord=...)``): its loops bend too much within one optimiser interval.
JOINT_GOAL_CHORD = 0.2


@dataclass
class ContinuousOutcome:
    """What the continuous stage found.

    Attributes:
        path: The closed path's samples (:class:`hdc_pin.optimal.realise.JointPath`), or None
            (the optimiser never converged, or the start is already at the goal).
        reached: The path reaches the goal within the limits' margin, collision-free.
        continuous_arc: Joint arc of the optimiser's path [rad] (None: no path).
        arc: Joint arc of the closed path [rad] (0 without one).
        stages: Wall time of each stage [s]: ``optimiser``, ``realisation``.
        reason: Why it missed (empty when reached).
        intervals: The optimiser's intervals of the last attempt.
        closure: ``max_gap`` [rad], ``end_effector_error`` [m], ``reactionless_residual``
            [kg m^2/s] and ``iterations`` of the last closing.
        error: End-effector distance to the goal at the end of ``path`` (or of the start) [m].
        margin: Smallest distance to a joint limit along ``path`` (or at the start) [rad].
        joint_error: Of a joint goal: largest joint error at the end of ``path`` (or of the start) [rad].
    """

    path: object | None = None
    reached: bool = False
    continuous_arc: float | None = None
    arc: float = 0.0
    stages: dict = field(default_factory=dict)
    reason: str = ""
    intervals: int = 0
    closure: dict = field(default_factory=dict)
    error: float = float("inf")
    margin: float = float("nan")
    joint_error: float | None = None


def plan_continuous(ctx: SearchContext, deadline: float | None = None) -> ContinuousOutcome:
    """Optimise and close a continuous reactionless path to the goal (see the module docstring)."""
    from ..optimal.realise import attitude_deviation, joint_path_of  # CasADi: imported when the stage runs

    problem, options = ctx.problem, ctx.options
    arm, goal_joints = problem.arm, problem.goal_joints
    ee_start = problem.rollout.ee_and_base_in_world(problem.start)[0]
    outcome = ContinuousOutcome(error=float(np.linalg.norm(ee_start - problem.goal)), margin=float(np.min(arm.limit_margin(problem.start[None]))))
    if goal_joints is not None:
        outcome.joint_error = joint_error(problem.start, goal_joints)
    if (outcome.error <= problem.tolerance) if goal_joints is None else (outcome.joint_error <= problem.task.goal.joint_tolerance):
        outcome.reached = True
        return outcome
    stages = outcome.stages
    intervals = options.optimal_intervals
    why: list[str] = []  # one reason per attempt that missed
    converged = None  # the last converged optimiser path
    for _ in range(options.optimal_refinements + 1):
        if deadline is not None and time.perf_counter() > deadline:
            why.append("the time limit was reached in the continuous stage")
            break
        outcome.intervals = intervals
        # a joint goal's path is long (bracket motion): a finer solve starts from the coarser converged one
        _, path, _, still_close = timed_solve(
            problem, options, intervals, stages, guess=converged if goal_joints is not None else None, deadline=deadline
        )
        ctx.heartbeat()
        t1 = time.perf_counter()
        if not path.success:
            why.append(f"the trajectory optimiser did not converge at {intervals} intervals ({path.failure()})")
            intervals *= 2
            continue
        converged = path
        outcome.continuous_arc = path.arc
        closed = realiser_for(problem)(
            path, problem.goal, spacing=problem.task.rollout.sample_spacing, max_step=RK4_STEP, goal_joints=goal_joints,
            max_chord=None if goal_joints is None else JOINT_GOAL_CHORD,
        )
        stages["realisation"] = stages.get("realisation", 0.0) + (time.perf_counter() - t1)
        outcome.closure = {
            "max_gap": closed.max_gap,
            "end_effector_error": closed.ee_error,
            "reactionless_residual": closed.reactionless_residual,
            "iterations": closed.iterations,
        }
        pieces = closed.joined_pieces(closed.arc)
        attitude = attitude_deviation(arm, pieces).max_deviation
        outcome.closure["attitude_deviation"] = attitude
        outcome.path, outcome.arc = joint_path_of(pieces), closed.arc
        joints = outcome.path.joints
        outcome.error, outcome.margin = closed.ee_error, float(np.min(arm.limit_margin(joints)))
        missed = closed.ee_error > ctx.target
        if goal_joints is not None:
            outcome.joint_error = joint_error(joints[-1], goal_joints)
            outcome.closure["joint_error"] = outcome.joint_error
            missed = outcome.joint_error > ctx.joint_target
        if not attitude <= ATTITUDE_TOL or missed:
            ends = f"end effector {closed.ee_error:.3g} m from the goal"
            if goal_joints is not None:
                ends = f"joints {outcome.joint_error:.3g} rad from the goal"
            why.append(
                f"the optimised path of {intervals} intervals could not be closed into a reactionless one "
                f"(gap {closed.max_gap:.3g} rad, attitude {attitude:.3g} rad, {ends})"
            )
            intervals *= 2
            continue
        if outcome.margin < options.limit_margin:
            j = int(np.argmin(arm.limit_margin(joints).min(axis=0)))
            why.append(f"the closed path of {intervals} intervals comes within {max(outcome.margin, 0.0):.4f} rad of a limit of {arm.joint_names[j]}")
            intervals *= 2  # the closing moved the knots there; a finer path needs less closing
            continue
        close = colliding_pairs(problem, joints) if problem.avoids_collisions else set()
        if close:
            names = problem.collision_checker.pair_names
            a, b = names[min(close)]
            pairs = f" ({len(still_close)} pairs too close along the optimiser's last path)" if still_close else ""
            why.append(f"the closed path comes closer than the collision margin between {a} and {b}{pairs}")
            break
        outcome.reached, why = True, []
        break
    outcome.reason = "; then ".join(why)
    return outcome
