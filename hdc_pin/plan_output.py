"""Plan files of a problem: dense rollout, independent replay, result block, atomic write.

A plan points at the exact URDF it was made on. A robot composed in memory
(an arm on ``[robot.base]``) has no file of its own, so its URDF is written
next to the plan and travels with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .files import write_atomically
from .planfile import build_plan, parse_plan, write_plan
from .rollout import Trajectory
from .verify import replay_plan

if TYPE_CHECKING:
    from .problem import Problem


def plan_document(
    problem: Problem, out: str | Path, primitives: Sequence[int], durations: Sequence[float], urdf_path: Path
) -> tuple[dict, Trajectory]:
    """The plan document of ``(P, T)`` for a plan file at ``out`` pointing at ``urdf_path`` (its ``result`` still empty)."""
    segments = problem.to_segments(primitives, durations)
    trajectory = problem.integrator.trajectory(segments)
    arm = problem.arm
    doc = build_plan(
        plan_path=Path(out),
        urdf_path=urdf_path,
        end_effector=arm.end_effector,
        joints=arm.joint_names,
        controlled_axes=arm.controlled_axes,
        locked_joints=arm.locked_joints,
        joint_limits=np.column_stack([arm.lower, arm.upper]),
        disabled_collision_pairs=problem.disabled_collision_pairs,
        start=problem.start,
        goal=problem.goal,
        tolerance=problem.tolerance,
        segments=segments,
        primitive_joints={p.number: p.names for p in problem.primitives},
        trajectory=trajectory,
        rollout=problem.task.rollout.to_dict(),
        result={},
    )
    return doc, trajectory


def plan_urdf_path(problem: Problem, out: str | Path) -> Path:
    """The URDF a plan at ``out`` points at: the model's own file, or one written next to the plan."""
    return problem.urdf_path if problem.urdf_path is not None else Path(out).with_suffix(".urdf")


def write_problem_plan(
    problem: Problem, out: str | Path, primitives: Sequence[int], durations: Sequence[float], result: dict | None = None
) -> tuple[dict, dict]:
    """Roll out ``(P, T)`` densely, replay it independently and write the plan file.

    The ``result`` block gets the status (goal within tolerance or not),
    the end-effector error [m], the joint-limit violation and margin [rad]
    of the dense samples and the attitude deviation measured by
    :func:`hdc_pin.verify.replay_plan` [rad], then the entries of ``result``.

    Returns:
        The document written and the replay report.
    """
    out = Path(out)
    urdf = plan_urdf_path(problem, out)
    doc, trajectory = plan_document(problem, out, primitives, durations, urdf)
    if urdf != problem.urdf_path:
        write_atomically(urdf, problem.arm.urdf_text)
    report = replay_plan(parse_plan(doc, out)).report
    error = float(np.linalg.norm(trajectory.end_effector[-1] - problem.goal))
    doc["result"] = {
        "status": "reached" if error <= problem.tolerance and trajectory.violation == 0.0 else "not_reached",
        "position_error": error,
        "joint_limit_violation": trajectory.violation,
        "joint_limit_margin": trajectory.margin,
        "attitude_deviation_max": report["attitude_deviation_max"],
        "end_effector": trajectory.end_effector[-1].tolist(),
        **(result or {}),
    }
    write_plan(out, doc)
    return doc, report
