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

from .compose import mesh_files
from .exceptions import OutputError
from .files import check_output_file, write_atomically
from .planfile import Plan, build_plan, parse_plan, write_plan
from .rollout import Trajectory, resolve_backend
from .verify import replay_plan

if TYPE_CHECKING:
    from .problem import Problem

#: Suffix of the composed URDF written next to a plan (``plan.json`` -> ``plan.robot.urdf``).
COMPOSED_URDF_SUFFIX = ".robot.urdf"


def plan_document(
    problem: Problem, out: str | Path, primitives: Sequence[int], durations: Sequence[float], urdf_path: Path
) -> tuple[dict, Trajectory]:
    """The plan document of ``(P, T)`` for a plan file at ``out`` pointing at ``urdf_path`` (its ``result`` still empty).

    With ``planner.time_scaling = "limits"`` the samples are timed under the
    problem's joint rate limits (:func:`hdc_pin.retime.retime_segments`): the
    segments' ``duration`` is then their time [s], ``tau`` their path-parameter span.
    """
    segments = problem.to_segments(primitives, durations)
    problem.check_sequence([s.primitive for s in segments], [s.duration for s in segments])
    timed = {}
    if problem.rate_limits is not None:
        from .retime import retime_segments, timed_plan_fields

        retimed = retime_segments(problem.integrator, segments, *problem.rate_limits)
        trajectory = retimed.trajectory
        segments, timed = timed_plan_fields(segments, retimed, *problem.rate_limits)
    else:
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
        rollout={**problem.task.rollout.to_dict(), "backend": resolve_backend(problem.task.rollout.backend)},
        result={},
        **timed,
    )
    if problem.rate_limits is not None:
        doc["timing"] = retimed.stats
    return doc, trajectory


def result_figures(trajectory: Trajectory, goal: np.ndarray, tolerance: float, report: dict) -> dict:
    """The measured entries of a plan's ``result`` block: status, end-effector error [m],
    joint-limit violation and margin [rad] of the samples, the replay's attitude deviation [rad]."""
    error = float(np.linalg.norm(trajectory.end_effector[-1] - goal))
    return {
        "status": "reached" if error <= tolerance and trajectory.violation == 0.0 else "not_reached",
        "position_error": error,
        "joint_limit_violation": trajectory.violation,
        "joint_limit_margin": trajectory.margin,
        "attitude_deviation_max": report["attitude_deviation_max"],
        "end_effector": trajectory.end_effector[-1].tolist(),
    }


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
        from .compose import example_robot_urdf

        inputs.append(("robot.arm's URDF", example_robot_urdf(spec.arm)))
    if spec.srdf_path is not None:
        inputs.append(("the SRDF", spec.srdf_path))
    folder = problem.urdf_path.parent if problem.urdf_path is not None else None
    inputs += [("a mesh of the URDF", path) for path in mesh_files(problem.arm.urdf_text, folder)]
    return inputs


def plan_file_inputs(plan: Plan) -> list[tuple[str, Path]]:
    """``(what, path)`` of the files a command that reads ``plan`` reads: the plan, its URDF, the meshes."""
    inputs = [("the plan file", plan.path), ("the plan's URDF", plan.urdf_path)]
    try:
        text = plan.urdf_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return inputs
    return inputs + [("a mesh of the plan's URDF", path) for path in mesh_files(text, plan.urdf_path.parent)]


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


def add_result_block(problem: Problem, doc: dict, out: str | Path, trajectory: Trajectory, result: dict | None = None) -> dict:
    """Replay the plan document ``doc`` (its URDF must exist) and fill its ``result`` block.

    The block gets the status (goal within tolerance, no joint-limit
    violation, from the dense samples), the end-effector error [m], the
    joint-limit violation and margin [rad], the replayed attitude deviation
    [rad] and the end effector [m], then the entries of ``result``.

    Returns:
        The replay report (:func:`hdc_pin.verify.replay_plan`).
    """
    report = replay_plan(parse_plan(doc, out)).report
    doc["result"] = {**result_figures(trajectory, problem.goal, problem.tolerance, report), **(result or {})}
    return report


def write_problem_plan(
    problem: Problem, out: str | Path, primitives: Sequence[int], durations: Sequence[float], result: dict | None = None
) -> tuple[dict, dict]:
    """Roll out ``(P, T)`` densely, replay it independently and write the plan file.

    The ``result`` block gets the status (goal within tolerance or not),
    the end-effector error [m], the joint-limit violation and margin [rad]
    of the dense samples and the attitude deviation measured by
    :func:`hdc_pin.verify.replay_plan` [rad], then the entries of ``result``.
    The outputs are checked first (:func:`check_plan_outputs`); if anything
    fails after the composed URDF was written, that file is put back as it was.

    Returns:
        The document written and the replay report.

    Raises:
        OutputError: The plan or its URDF cannot be written (nothing is left behind).
    """
    out = Path(out)
    urdf = check_plan_outputs(problem, out)
    doc, trajectory = plan_document(problem, out, primitives, durations, urdf)
    composed = urdf != problem.urdf_path
    previous = urdf.read_bytes() if composed and urdf.is_file() else None
    try:
        if composed:
            try:
                write_atomically(urdf, problem.arm.urdf_text)
            except OSError as e:
                raise OutputError(urdf, f"cannot write the composed URDF ({e.strerror or e})") from e
        report = add_result_block(problem, doc, out, trajectory, result)
        try:
            write_plan(out, doc)
        except OSError as e:
            raise OutputError(out, f"cannot write the plan file ({e.strerror or e})") from e
    except BaseException:
        if composed:  # leave the URDF as it was before
            with contextlib.suppress(OSError):
                if previous is None:
                    urdf.unlink()
                else:
                    write_atomically(urdf, previous)
        raise
    return doc, report
