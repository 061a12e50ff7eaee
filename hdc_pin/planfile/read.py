"""What commands read back from a plan file beyond its fields: its arm, rollout options, spans, limits, inputs.

Every reader takes a :class:`~hdc_pin.planfile.format.Plan` (loaded and checked
by :func:`~hdc_pin.planfile.format.load_plan`) and raises
:class:`~hdc_pin.exceptions.PlanFileError` naming the plan on a block that
the strict loader leaves to its users (``rollout``, ``segments[].tau``,
``robot.acceleration_limits``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..compose import mesh_files
from ..exceptions import OptionError, PlanFileError
from ..model import FloatingArm, load_floating_arm
from ..options import RolloutOptions
from ..rollout import BACKENDS, Segment, available_backends
from .format import Plan, load_plan


def as_plan(plan: Plan | str | os.PathLike[str]) -> Plan:
    """A loaded plan: ``plan`` itself, or the plan file it names (:func:`~hdc_pin.planfile.format.load_plan`),
    its URDF checked to be still there.

    Raises:
        PlanFileError: As :func:`~hdc_pin.planfile.format.load_plan`, or the URDF is gone.
    """
    if not isinstance(plan, Plan):
        plan = load_plan(plan)
    if not plan.urdf_path.is_file():
        raise PlanFileError(plan.path, f"robot.urdf {str(plan.urdf_path)!r} not found")
    return plan


def arm_of_plan(plan: Plan) -> FloatingArm:
    """The floating arm a plan was made on (from its URDF, joints and limits)."""
    limits = None if plan.joint_limits is None else [tuple(row) for row in plan.joint_limits]
    return load_floating_arm(
        plan.urdf_path,
        plan.end_effector,
        plan.controlled_axes,
        joints=plan.joints,
        joint_limits=limits,
        locked_values=plan.locked_joints,
        limits_key="robot.joint_limits",
    )


def rollout_options_of_plan(plan: Plan) -> RolloutOptions:
    """The :class:`RolloutOptions` a plan was made with (its ``rollout`` block; defaults if absent).

    Raises:
        PlanFileError: A malformed ``rollout`` block.
    """
    block = plan.data.get("rollout", {})
    if not isinstance(block, dict):
        raise PlanFileError(plan.path, "rollout must be an object")
    try:
        options = RolloutOptions.from_table(block)
    except OptionError as e:
        raise PlanFileError(plan.path, f"rollout block: {e}") from None
    if options.backend not in ("auto", *BACKENDS):
        raise PlanFileError(plan.path, f"rollout.backend {options.backend!r} is not one of {('auto', *BACKENDS)}")
    if options.backend not in available_backends():  # compiled, not built here: rk4 gives the same numbers
        options = options.replace(backend="rk4")
    return options


def segment_spans(plan: Plan) -> list[tuple[float, float, int]]:
    """(start time, end time, signed primitive) of every segment of non-zero duration [s]."""
    spans, t = [], float(plan.time[0])
    for seg in plan.segments:
        if seg.duration > 0:
            spans.append((t, t + seg.duration, seg.primitive))
        t += seg.duration
    return spans


def plan_segment_taus(plan: Plan) -> list[Segment]:
    """A plan's segments with their path-parameter spans as durations (``segments[].tau``, else ``duration``).

    Raises:
        PlanFileError: A ``tau`` that is not a finite number >= 0.
    """
    out = []
    for k, (seg, row) in enumerate(zip(plan.segments, plan.data["segments"])):
        tau = row.get("tau", seg.duration)
        if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not (math.isfinite(tau) and tau >= 0):
            raise PlanFileError(plan.path, f"segments[{k}].tau must be a finite number >= 0, got {tau!r}")
        out.append(Segment(seg.primitive, float(tau)))
    return out


def recorded_acceleration_limits(plan: Plan) -> np.ndarray | None:
    """A plan's ``robot.acceleration_limits`` (n,) [rad/s^2], or None when it records none.

    Raises:
        PlanFileError: Not a list of one finite number > 0 per planned joint.
    """
    return _per_joint_limits(plan, "acceleration_limits")


def declared_acceleration_limits(plan: Plan) -> np.ndarray | None:
    """A plan's ``robot.max_acceleration`` (n,) [rad/s^2]: its scenario's limits, recorded
    whether or not the samples are timed under them; None when the plan has none.

    Raises:
        PlanFileError: Not a list of one finite number > 0 per planned joint.
    """
    return _per_joint_limits(plan, "max_acceleration")


def require_timed(plan: Plan) -> None:
    """Refuse a plan that is not timed under joint limits (what ``export`` and the controller check need).

    A timed plan (``hdc-pin retime``, or ``planner.time_scaling = "limits"``) records
    ``trajectory.joint_accelerations`` [rad/s^2] and ``robot.acceleration_limits``, and its
    times [s] increase strictly.

    Raises:
        PlanFileError: Naming what is missing.
    """
    untimed = "it is not timed under joint limits; run 'hdc-pin retime' on it first"
    if plan.joint_accelerations is None:
        raise PlanFileError(plan.path, f"has no trajectory.joint_accelerations: {untimed}")
    if recorded_acceleration_limits(plan) is None:
        raise PlanFileError(plan.path, f"has no robot.acceleration_limits: {untimed}")
    if plan.time.size > 1 and np.any(np.diff(plan.time) <= 0):
        raise PlanFileError(plan.path, "trajectory.time does not increase strictly: a timed trajectory cannot be exported")


def _per_joint_limits(plan: Plan, key: str) -> np.ndarray | None:
    """``robot.<key>``: one finite number > 0 per planned joint [rad/s^2], or None when absent."""
    raw = plan.data["robot"].get(key)
    if raw is None:
        return None
    n = len(plan.joints)
    if not (isinstance(raw, list) and len(raw) == n and all(_is_positive_number(v) for v in raw)):
        raise PlanFileError(plan.path, f"robot.{key} must hold {n} finite numbers > 0 [rad/s^2]")
    return np.array(raw, dtype=float)


def _is_positive_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0


def plan_file_inputs(plan: Plan) -> list[tuple[str, Path]]:
    """``(what, path)`` of the files a command that reads ``plan`` reads: the plan, its URDF, the meshes."""
    inputs = [("the plan file", plan.path), ("the plan's URDF", plan.urdf_path)]
    try:
        text = plan.urdf_path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError):
        return inputs
    return inputs + [("a mesh of the plan's URDF", path) for path in mesh_files(text, plan.urdf_path.parent)]
