"""A plan timed again under joint rate limits, written as a new plan file (``hdc-pin retime``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..exceptions import PlanFileError
from ..files import check_output_file
from ..options import MAX_TRAJECTORY_SAMPLES
from ..rollout import make_rollout
from ..timing.limits import DEFAULT_MAX_ACCELERATION, acceleration_limits, require_velocity_limits
from ..timing.retime import samples_bound
from ..verify import strict_plan
from .document import arm_plan_document, fill_result
from .format import Plan, add_joint_goal, load_plan, write_plan_document
from .read import (
    declared_acceleration_limits,
    plan_file_inputs,
    plan_segment_taus,
    recorded_acceleration_limits,
    rollout_options_of_plan,
)


def acceleration_limits_of(plan: Plan, max_acceleration: float | Sequence[float] | None) -> tuple[float | tuple[float, ...] | None, str]:
    """The acceleration limits a retime of ``plan`` uses, and where they come from (in words).

    In order: ``--max-acceleration``, the plan's ``robot.acceleration_limits`` (it
    was timed under them), its ``robot.max_acceleration`` (its scenario's), the default.
    """
    if max_acceleration is not None:
        return max_acceleration, "--max-acceleration"
    for reader, source in ((recorded_acceleration_limits, "robot.acceleration_limits"), (declared_acceleration_limits, "robot.max_acceleration")):
        recorded = reader(plan)
        if recorded is not None:
            return tuple(recorded.tolist()), f"the plan's {source}"
    return None, f"the default {DEFAULT_MAX_ACCELERATION:g} rad/s^2 (the plan records none)"


def check_retimable(plan: Plan, segments, rollout) -> None:
    """Refuse a plan ``hdc-pin retime`` cannot follow faithfully.

    (A plan whose segment records disagree with its samples is refused before,
    by :func:`hdc_pin.verify.strict_plan`: retime follows the records.)

    Raises:
        PlanFileError: Every segment
            lasts 0 (the plan would last 0 s), or its retiming
            would exceed :data:`~hdc_pin.options.MAX_TRAJECTORY_SAMPLES` samples.
    """
    if not any(seg.duration > 0 for seg in segments):
        raise PlanFileError(plan.path, "has nothing to time (every segment's tau is 0): a retimed plan would last 0 s, and export refuses that")
    if samples_bound(rollout, segments) > MAX_TRAJECTORY_SAMPLES:
        total = sum(seg.duration for seg in segments)
        raise PlanFileError(
            plan.path,
            f"its segments (tau sum {total:g}) would make more than {MAX_TRAJECTORY_SAMPLES} trajectory samples at "
            f"rollout.sample_spacing = {rollout.options.sample_spacing:g} rad",
        )


def retime_plan(
    plan: Plan | str | Path, out: str | Path, max_acceleration: float | Sequence[float] | None = None, compact: bool = False
) -> tuple[dict, dict]:
    """Write the plan at ``out`` timed under the joint rate limits (``hdc-pin retime``).

    The geometry is the input plan's (its segments' curves from its start,
    rolled out again with its own ``rollout`` options); velocity limits are
    the plan URDF's, acceleration limits ``max_acceleration`` [rad/s^2] (one,
    or one per planned joint), else the plan's ``robot.acceleration_limits``,
    else its ``robot.max_acceleration`` (its scenario's), else
    :data:`~hdc_pin.timing.limits.DEFAULT_MAX_ACCELERATION` (:func:`acceleration_limits_of`;
    ``timing.acceleration_limits_source`` says which). A plan :func:`check_retimable` refuses is not retimed. The ``result``
    block keeps the input's entries, its measured figures re-measured on the
    new samples (with the independent replay). With ``compact`` the file is written
    in the compact encoding (version 2).

    Returns:
        The document written and the replay report.

    Raises:
        PlanFileError, ModelError, ScenarioError, OutputError: Bad input (nothing written).
    """
    plan = plan if isinstance(plan, Plan) else load_plan(plan)
    if plan.kind == "continuous":
        raise PlanFileError(plan.path, "is a continuous plan (planner.kind = \"continuous\"): retime times primitive segments only")
    out = check_output_file(out, plan_file_inputs(plan))
    options = rollout_options_of_plan(plan).replace(time_scaling="limits")
    plan, arm = strict_plan(plan, ": retime follows the records, so it refuses the plan")
    v_lim = require_velocity_limits(arm, str(plan.urdf_path))
    max_acceleration, source = acceleration_limits_of(plan, max_acceleration)
    key = "--max-acceleration" if source == "--max-acceleration" else f"{plan.path}: {source.removeprefix('the plan')}"
    a_lim = acceleration_limits(max_acceleration, arm.joint_names, key)
    rollout = make_rollout(arm, plan.start, options)
    segments = plan_segment_taus(plan)
    check_retimable(plan, segments, rollout)
    doc, trajectory = arm_plan_document(
        arm,
        rollout,
        segments,
        out=out,
        urdf_path=plan.urdf_path,
        disabled_collision_pairs=plan.disabled_collision_pairs,
        goal=plan.goal,
        tolerance=plan.tolerance,
        rollout_record=options.to_dict(),
        rate_limits=(v_lim, a_lim),
    )
    add_joint_goal(doc, plan.goal_joints, plan.joint_tolerance)
    doc["timing"]["source"] = str(plan.path)
    doc["timing"]["acceleration_limits_source"] = source
    declared = declared_acceleration_limits(plan)
    if declared is not None:
        doc["robot"]["max_acceleration"] = declared.tolist()
    report = fill_result(doc, out, trajectory, kept=plan.result if isinstance(plan.result, dict) else {})
    write_plan_document(out, doc, compact=compact)
    return doc, report
