"""What :func:`hdc_pin.planner.plan` returns (:class:`PlanResult`) and why a plan missed its goal (:func:`explain`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .model import reach_bound
from .problem import Problem
from .search import Counts
from .search.steer import NO_WAYPOINT


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Outcome of :func:`plan`.

    Attributes:
        reached: The goal was reached within tolerance, within the limits.
        status: ``"reached"`` or ``"not_reached"``.
        stop: Why the search stopped: MADS's status (``"target_reached"``,
            ``"max_evaluations"``, ``"min_frame_size"``, ...) or ``"unreachable"`` when the
            goal is farther from the fixed CoM than :func:`~hdc_pin.model.reach_bound`.
        error: End-effector distance to the goal of the best plan [m].
        violation: Joint-limit violation of the best plan [rad].
        margin: Smallest distance to a joint limit along the best plan [rad].
        primitives: The best ``P``.
        durations: The best ``T`` [s].
        evaluations: Rollouts plus curve scans.
        wall_time: Seconds.
        seed: The seed used.
        history: ``(evaluations, best error)`` whenever the best feasible error improved.
        counts: Flat counts for the plan file (:meth:`Counts.as_dict` and MADS's ``mads_*``).
        ledger: The typed evaluation counts.
        mode: ``"slots"`` or ``"long"``: the planner that made the plan.
        arc: Joint arc of the plan: the sum of its durations (unit rate mode: rad).
        segment_count: Moving segments of the plan.
        colliding_pair: The pair of bodies the plan comes too close with, if it does.
        blocked: Long mode: what rejected the steering's candidates in its last
            iterations (``{"limit wrist_3_joint": 12, "collision a-b": 3, "no_improvement": 40}``).
        steer_iterations: Long mode: steering iterations.
        compression: Long mode: ``segments_before``, ``arc_before``, ``segments_after``, ``arc_after``.
        slot_error: Auto mode: the slot search's best error before steering on [m].
        fidelity_gap: ``search_rollout = "fast"``: distance between the end effector of the
            returned plan at the fast fidelity and at the task's own [m] (None otherwise).
        continuous_arc: Joint arc of the trajectory optimiser's continuous path to this goal [rad],
            where the optimal stage ran and the optimiser converged (else None).
        stages: Wall time of each stage that ran [s]: ``slots``, ``optimiser``, ``realisation``,
            ``polish``, ``steering``.
        optimal_reason: Why the optimal stage missed, where it ran and missed (and the continuous stage).
        continuous: ``planner.kind = "continuous"``: the closed path's samples
            (:class:`hdc_pin.optimal.realise.JointPath`) the plan file holds, or None (the plan is ``(P, T)``).
        closure: ``planner.kind = "continuous"``: how closely the path was closed (gap, end-effector error).
        joint_error: Of a joint goal: largest joint error at the end of the plan [rad] (None otherwise).
        rotation_error: Of a manoeuvre: angle between the final and commanded base orientations [rad].
    """

    reached: bool
    status: str
    stop: str
    error: float
    violation: float
    margin: float
    primitives: tuple[int, ...]
    durations: tuple[float, ...]
    evaluations: int
    wall_time: float
    seed: int
    history: tuple[tuple[int, float], ...]
    counts: dict
    ledger: Counts
    mode: str = "slots"
    arc: float = 0.0
    segment_count: int = 0
    colliding_pair: tuple[str, str] | None = None
    blocked: dict = field(default_factory=dict)
    steer_iterations: int = 0
    compression: dict | None = None
    slot_error: float | None = None
    fidelity_gap: float | None = None
    continuous_arc: float | None = None
    stages: dict = field(default_factory=dict)
    optimal_reason: str | None = None
    continuous: object | None = None
    closure: dict = field(default_factory=dict)
    joint_error: float | None = None
    rotation_error: float | None = None

    def result_block(self, reason: str | None = None, **extra) -> dict:
        """The planner's entries of a plan file's ``result`` block (docs/formats.md, "result").

        Args:
            reason: Why the goal was missed (:func:`explain`), if it was.
            extra: Further entries (``source = "reach"``).
        """
        return {
            "evaluations": self.evaluations,
            "wall_time": self.wall_time,
            "seed": self.seed,
            "stop": self.stop,
            "planner_error": self.error if math.isfinite(self.error) else None,  # inf: the plan meets a singular primitive
            "counts": self.counts,
            "mode": self.mode,
            "arc": self.arc,
            "segment_count": self.segment_count,
            **({"compression": self.compression} if self.compression else {}),
            **({"fidelity_gap": self.fidelity_gap} if self.fidelity_gap is not None else {}),
            **({"blocked": self.blocked} if self.blocked else {}),
            **({"continuous_arc": self.continuous_arc} if self.continuous_arc is not None else {}),
            **({"stages": self.stages} if self.stages else {}),
            **({"optimal_reason": self.optimal_reason} if self.optimal_reason else {}),
            **({"closure": self.closure} if self.closure else {}),
            **({"planner_joint_error": self.joint_error} if self.joint_error is not None and math.isfinite(self.joint_error) else {}),
            **({"planner_rotation_error": self.rotation_error} if self.rotation_error is not None else {}),
            **({"reason": reason} if reason else {}),
            **extra,
        }


def explain(result: PlanResult, problem: Problem) -> str:
    """Why a plan did not reach its goal, with the evidence (one line); empty if it did."""
    if result.reached:
        return ""
    if result.stop == "unreachable":
        distance = float(np.linalg.norm(problem.goal - problem.rollout.com_world))
        return (
            f"the goal is {distance:.3f} m from the system's fixed centre of mass, farther than the arm can reach "
            f"({reach_bound(problem.arm):.3f} m)"
        )
    if result.stop == "pose_unreachable":
        return result.optimal_reason
    if result.mode in ("optimal", "continuous", "manoeuvre"):
        return f"{result.mode} stage: {result.optimal_reason or 'the realised path misses the goal'}"
    why = _explain_search(result, problem)
    if result.joint_error is not None:
        if "pose_joint_tolerance" in result.closure:  # a pose goal, planned as the joints of a configuration at it
            why += f"; largest joint error to the pose's configuration {result.joint_error:.3g} rad (tolerance {result.closure['pose_joint_tolerance']:.3g} rad)"
        else:
            why += f"; largest joint error {result.joint_error:.3g} rad (goal.joint_tolerance {problem.task.goal.joint_tolerance:g} rad)"
    return f"{why}; optimal stage: {result.optimal_reason}" if result.optimal_reason else why


def _explain_search(result: PlanResult, problem: Problem) -> str:
    """Why the slot search or the steering missed."""
    if result.colliding_pair is not None:
        return f"the best path comes closer than the collision margin between {result.colliding_pair[0]} and {result.colliding_pair[1]}"
    reasons = {
        "max_evaluations": f"the budget of {result.evaluations} evaluations was spent",
        "max_time": f"the time limit (planner.max_time) was reached after {result.wall_time:.1f} s",
        "max_length": f"the plan reached the longest a plan file holds ({result.arc:.0f} rad of joint arc)",
    }
    why = reasons.get(result.stop, "no move improved the plan any more")
    if NO_WAYPOINT in result.blocked:
        why += (
            "; no configuration within the joint limits and clear of collisions puts the end effector at the goal "
            "(inverse kinematics from the last configuration and random ones): the goal is likely outside the workspace"
        )
    blocked = [(k, v) for k, v in result.blocked.items() if k not in ("no_improvement", NO_WAYPOINT)]
    if blocked:
        shown = ", ".join(f"{k.replace('limit ', 'joint limit of ')} ({v})" for k, v in blocked[:3])
        why += f"; moves towards the goal were blocked by: {shown}"
    elif result.mode == "slots" and result.stop not in ("max_evaluations", "max_time"):
        why += "; try planner.mode = \"long\" or \"auto\""
    if not math.isfinite(result.error):  # evaluate() gives inf exactly when a primitive turns singular
        return f"{why}; the best path, rolled out from the start, meets a singular configuration of one of its primitives"
    return f"{why}; best error {result.error:.3g} m"
