"""Plan files of a problem: dense rollout, independent replay, result block, atomic write.

A plan points at the exact URDF it was made on. A robot composed in memory
(an arm on ``[robot.base]``) has no file of its own, so its URDF is written
next to the plan and travels with it, as ``<plan stem>.robot.urdf``
(``out/plan.json`` -> ``out/plan.robot.urdf``). Nothing the plan is made
from may be overwritten: before any work, :func:`check_plan_outputs` refuses
a plan path or a composed-URDF path that names an input (the scenario, the
arm's URDF, the SRDF, a mesh) or a folder, or that cannot be written.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..compose import example_robot_urdf, mesh_files
from ..files import check_output_file, write_atomically, write_output
from ..problem import Problem
from ..rollout import Trajectory, resolve_backend
from ..rollout.base import trajectory_from_samples
from .document import arm_plan_document, fill_result
from .format import add_base_goal, add_joint_goal, add_pose_goal, write_plan_document

if TYPE_CHECKING:
    from ..optimal.realise import JointPath

#: Suffix of the composed URDF written next to a plan (``plan.json`` -> ``plan.robot.urdf``).
COMPOSED_URDF_SUFFIX = ".robot.urdf"


def plan_document(
    problem: Problem,
    out: str | Path,
    primitives: Sequence[int],
    durations: Sequence[float],
    urdf_path: Path | None = None,
    continuous: JointPath | None = None,
) -> tuple[dict, Trajectory]:
    """The plan document of ``(P, T)`` for a plan file at ``out`` (its ``result`` still empty).

    With ``continuous`` (``planner.kind = "continuous"``) the plan is that joint path instead
    (``kind = "continuous"``, no segments; ``primitives`` and ``durations`` are not used).

    The plan points at ``urdf_path`` (default :func:`plan_urdf_path`). With
    ``planner.time_scaling = "limits"`` the samples are timed under the
    problem's joint rate limits (:func:`hdc_pin.timing.retime.retime_segments`):
    the segments' ``duration`` is then their time [s], ``tau`` their path-parameter span.
    A scenario that gives ``[robot] max_acceleration`` has it recorded as
    ``robot.max_acceleration`` (one value per planned joint [rad/s^2]), timed or not.
    """
    trajectory = None
    if continuous is None:
        segments = problem.to_segments(primitives, durations)
        problem.check_sequence([s.primitive for s in segments], [s.duration for s in segments])
    else:
        segments = []
        zeros = np.zeros(len(continuous.time), dtype=int)
        trajectory = trajectory_from_samples(
            problem.rollout, continuous.time, continuous.joints, continuous.rates, zeros, orientations=continuous.orientations
        )
    rollout_options = problem.task.rollout
    doc, trajectory = arm_plan_document(
        problem.arm,
        problem.rollout,
        segments,
        out=out,
        urdf_path=urdf_path or plan_urdf_path(problem, out),
        disabled_collision_pairs=problem.disabled_collision_pairs,
        goal=problem.goal,
        tolerance=problem.tolerance,
        rollout_record={**rollout_options.to_dict(), "backend": resolve_backend(rollout_options.backend)},
        rate_limits=problem.rate_limits if continuous is None else None,
        trajectory=trajectory,
    )
    add_joint_goal(doc, problem.goal_joints, problem.task.goal.joint_tolerance)  # its position: where these joints put the end effector
    if problem.base_rotation is not None:  # a manoeuvre: the joints are its end configuration
        add_base_goal(doc, problem.task.goal.base_rpy, problem.task.goal.base_tolerance)
    if problem.goal_rotation is not None:
        add_pose_goal(doc, problem.task.goal.orientation_xyzw, problem.task.goal.orientation_tolerance)
    declared = getattr(problem, "declared_acceleration_limits", None)
    if declared is not None:  # the scenario's limits travel with the plan, for a later retime
        doc["robot"]["max_acceleration"] = [float(v) for v in declared]
    return doc, trajectory


def composed_urdf_path(out: str | Path) -> Path:
    """Where the composed URDF of a plan at ``out`` is written: ``<stem>.robot.urdf`` next to it."""
    out = Path(out)
    return out.with_name(out.stem + COMPOSED_URDF_SUFFIX)


def plan_urdf_path(problem: Problem, out: str | Path) -> Path:
    """The URDF a plan at ``out`` points at: the model's own file, or the composed one written next to the plan."""
    return problem.urdf_path if problem.urdf_path is not None else composed_urdf_path(out)


def problem_inputs(problem: Problem) -> list[tuple[str, Path]]:
    """``(what, path)`` of every file a problem was made from: scenario, URDF, arm URDF, SRDF, meshes."""
    task, spec = problem.task, problem.task.robot
    inputs: list[tuple[str, Path]] = []
    if task.source is not None:
        inputs.append(("the scenario", Path(task.source)))
    if problem.urdf_path is not None:
        inputs.append(("the URDF", problem.urdf_path))
    if spec.urdf is not None:
        inputs.append(("robot.urdf", spec.urdf))
    if spec.arm is not None:
        inputs.append(("robot.arm's URDF", example_robot_urdf(spec.arm)))
    if spec.srdf_path is not None:
        inputs.append(("the SRDF", spec.srdf_path))
    folder = problem.urdf_path.parent if problem.urdf_path is not None else None
    inputs += [("a mesh of the URDF", path) for path in mesh_files(problem.arm.urdf_text, folder)]
    return inputs


def check_plan_outputs(problem: Problem, out: str | Path) -> Path:
    """Check, before any work, that the plan ``out`` (and its composed URDF) can be written over no input.

    Returns:
        The URDF the plan will point at.

    Raises:
        OutputError: ``out`` or the composed URDF is a folder, an input file,
            in a place that cannot be written, or the two are one file.
    """
    out = Path(out)
    inputs = problem_inputs(problem)
    urdf = plan_urdf_path(problem, out)
    if urdf != problem.urdf_path:
        check_output_file(urdf, inputs + [("the plan file", out)])
        inputs.append(("the composed URDF written with the plan", urdf))
    check_output_file(out, inputs)
    return urdf


def write_plan(
    problem: Problem,
    out: str | Path,
    primitives: Sequence[int],
    durations: Sequence[float],
    result: dict | None = None,
    *,
    compact: bool = False,
    continuous: JointPath | None = None,
) -> tuple[dict, dict]:
    """Roll out ``(P, T)`` densely (or take the ``continuous`` path, :func:`plan_document`),
    replay it independently and write the plan file ``out``.

    The ``result`` block gets the status (goal within tolerance, no joint-limit
    violation, from the dense samples), the end-effector error [m], the
    joint-limit violation and margin [rad] of the samples and the attitude
    deviation measured by :func:`hdc_pin.verify.replay_plan` [rad], then the
    entries of ``result`` (e.g. :meth:`hdc_pin.planner.PlanResult.result_block`).
    The outputs are checked first (:func:`check_plan_outputs`); if anything
    fails after the composed URDF was written, that file is put back as it was.
    With ``compact`` the file is written in the compact encoding (version 2,
    :mod:`hdc_pin.planfile.compact`); the document returned is the plain one.

    Returns:
        The document written and the replay report.

    Raises:
        OutputError: The plan or its URDF cannot be written (nothing is left behind).
    """
    out = Path(out)
    urdf = check_plan_outputs(problem, out)
    doc, trajectory = plan_document(problem, out, primitives, durations, urdf, continuous)
    composed = urdf != problem.urdf_path
    previous = urdf.read_bytes() if composed and urdf.is_file() else None
    try:
        if composed:
            write_output(urdf, problem.arm.urdf_text, "the composed URDF")
        report = fill_result(doc, out, trajectory, result)
        write_plan_document(out, doc, compact=compact)
    except BaseException:
        if composed:  # leave the URDF as it was before
            with contextlib.suppress(OSError):
                if previous is None:
                    urdf.unlink()
                else:
                    write_atomically(urdf, previous)
        raise
    return doc, report
