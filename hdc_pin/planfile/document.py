"""The one place a plan document is assembled: an arm's segments rolled out (or timed), then measured.

Both writers of plan files use it: a problem's plan (:mod:`hdc_pin.planfile.write`)
and a plan timed again under limits (:mod:`hdc_pin.planfile.retimed`).

    segments (P, T) --rollout--> dense samples --build_plan--> document
    document --verify.replay_plan--> result block (status, errors, attitude deviation)

With rate limits ``(v_max [rad/s], a_max [rad/s^2])`` the samples are timed
under them (:func:`hdc_pin.timing.retime.retime_segments`): each segment's
``duration`` is then its time [s] and ``tau`` its path-parameter span.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..model import FloatingArm, joint_error
from ..rollout import RolloutBackend, Segment, Trajectory
from ..timing.retime import retime_segments, timed_plan_fields
from ..verify import replay_plan
from .format import build_plan, parse_plan


def arm_plan_document(
    arm: FloatingArm,
    rollout: RolloutBackend,
    segments: Sequence[Segment],
    *,
    out: str | Path,
    urdf_path: Path,
    disabled_collision_pairs: Sequence[tuple[str, str]],
    goal: np.ndarray,
    tolerance: float,
    rollout_record: dict[str, Any],
    rate_limits: tuple[np.ndarray, np.ndarray] | None = None,
    trajectory: Trajectory | None = None,
) -> tuple[dict, Trajectory]:
    """The plan document of ``segments`` rolled out by ``rollout`` from its start (``result`` still empty).

    Args:
        arm: The floating arm (robot block: end effector, joints, axes, locked joints, limits).
        rollout: The rollout backend from the plan's start.
        segments: The signed segments; with ``rate_limits`` their durations are path-parameter spans.
        out: Where the plan file will live (its ``robot.urdf`` is relative to it).
        urdf_path: The URDF the plan points at.
        disabled_collision_pairs: Link pairs never checked (recorded).
        goal: (3,) goal position, world frame [m].
        tolerance: Goal tolerance [m].
        rollout_record: The ``rollout`` block (the options the samples were made with).
        rate_limits: ``(velocity (n,), acceleration (n,))`` limits to time the samples under, or None.
        trajectory: The samples of a continuous plan (``segments`` then empty, ``kind =
            "continuous"``; no ``rate_limits``), or None: ``segments`` rolled out.

    Returns:
        The document and its dense trajectory.
    """
    timed: dict[str, Any] = {}
    stats = None
    continuous = trajectory is not None
    if not continuous and rate_limits is not None:
        retimed = retime_segments(rollout, segments, *rate_limits)
        trajectory, stats = retimed.trajectory, retimed.stats
        segments, timed = timed_plan_fields(segments, retimed, *rate_limits)
    elif not continuous:
        trajectory = rollout.trajectory(list(segments))
    doc = build_plan(
        plan_path=Path(out),
        urdf_path=urdf_path,
        end_effector=arm.end_effector,
        joints=arm.joint_names,
        controlled_axes=arm.controlled_axes,
        locked_joints=arm.locked_joints,
        joint_limits=np.column_stack([arm.lower, arm.upper]),
        disabled_collision_pairs=disabled_collision_pairs,
        start=rollout.start,
        goal=goal,
        tolerance=tolerance,
        segments=segments,
        primitive_joints={p.number: p.names for p in rollout.primitives},
        trajectory=trajectory,
        rollout=rollout_record,
        result={},
        kind="continuous" if continuous else "primitives",
        **timed,
    )
    if stats is not None:
        doc["timing"] = dict(stats)
    return doc, trajectory


def measured_result(
    trajectory: Trajectory,
    goal: np.ndarray,
    tolerance: float,
    report: dict,
    goal_joints: np.ndarray | None = None,
    joint_tolerance: float | None = None,
) -> dict:
    """The measured entries of a plan's ``result`` block: status, end-effector error [m],
    joint-limit violation and margin [rad] of the samples, the replay's attitude deviation [rad];
    for a joint goal (``goal_joints``, ``joint_tolerance``) also ``joint_error``, the largest
    joint error at the end [rad], which the status then needs within ``joint_tolerance`` too; for a
    manoeuvre (the report has ``base_rotation_error``) also ``rotation_error`` [rad], needed within
    the report's ``base_tolerance``."""
    error = float(np.linalg.norm(trajectory.end_effector[-1] - goal))
    reached = error <= tolerance and trajectory.violation == 0.0
    joints = {}
    if goal_joints is not None:
        joints["joint_error"] = joint_error(trajectory.joints[-1], goal_joints)
        reached = reached and joints["joint_error"] <= joint_tolerance
    if "orientation_error_to_goal" in report:  # a pose goal: the end-effector frame's final orientation
        joints["orientation_error"] = angle = report["orientation_error_to_goal"]
        reached = reached and angle is not None and angle <= report["orientation_tolerance"]
    if "base_rotation_error" in report:  # a manoeuvre: the replay's final base orientation against the commanded one
        joints["rotation_error"] = rotation = report["base_rotation_error"]
        reached = reached and rotation is not None and rotation <= report["base_tolerance"]
    return {
        "status": "reached" if reached else "not_reached",
        **joints,
        "position_error": error,
        "joint_limit_violation": trajectory.violation,
        "joint_limit_margin": trajectory.margin,
        "attitude_deviation_max": report["attitude_deviation_max"],
        "end_effector": trajectory.end_effector[-1].tolist(),
    }


def fill_result(
    doc: dict,
    out: str | Path,
    trajectory: Trajectory,
    entries: dict | None = None,
    kept: dict | None = None,
) -> dict:
    """Replay the document independently (its URDF must exist) and fill its ``result`` block.

    The block is ``kept`` (entries of an earlier result), then the measured
    entries (:func:`measured_result`, with the goal and tolerance of ``doc``),
    then ``entries``.

    Returns:
        The replay report (:func:`hdc_pin.verify.replay_plan`).
    """
    plan = parse_plan(doc, out)
    report = replay_plan(plan).report
    doc["result"] = {**(kept or {}), **measured_result(trajectory, plan.goal, plan.tolerance, report, plan.goal_joints, plan.joint_tolerance), **(entries or {})}
    return report
