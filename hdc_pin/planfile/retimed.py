"""A plan timed again under joint rate limits, written as a new plan file (``hdc-pin retime``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..files import check_output_file
from ..rollout import make_rollout
from ..timing.limits import acceleration_limits, require_velocity_limits
from .document import arm_plan_document, fill_result
from .format import Plan, load_plan, write_plan_document
from .read import arm_of_plan, plan_file_inputs, plan_segment_taus, recorded_acceleration_limits, rollout_options_of_plan


def retime_plan(plan: Plan | str | Path, out: str | Path, max_acceleration: float | Sequence[float] | None = None) -> tuple[dict, dict]:
    """Write the plan at ``out`` timed under the joint rate limits (``hdc-pin retime``).

    The geometry is the input plan's (its segments' curves from its start,
    rolled out again with its own ``rollout`` options); velocity limits are
    the plan URDF's, acceleration limits ``max_acceleration`` [rad/s^2] (one,
    or one per planned joint), else the plan's ``robot.acceleration_limits``,
    else :data:`~hdc_pin.timing.limits.DEFAULT_MAX_ACCELERATION`. The ``result``
    block keeps the input's entries, its measured figures re-measured on the
    new samples (with the independent replay).

    Returns:
        The document written and the replay report.

    Raises:
        PlanFileError, ModelError, ScenarioError, OutputError: Bad input (nothing written).
    """
    plan = plan if isinstance(plan, Plan) else load_plan(plan)
    out = check_output_file(out, plan_file_inputs(plan))
    options = rollout_options_of_plan(plan).replace(time_scaling="limits")
    arm = arm_of_plan(plan)
    v_lim = require_velocity_limits(arm, str(plan.urdf_path))
    if max_acceleration is None:
        recorded = recorded_acceleration_limits(plan)
        max_acceleration = None if recorded is None else tuple(recorded.tolist())
    a_lim = acceleration_limits(max_acceleration, arm.joint_names, "--max-acceleration")
    doc, trajectory = arm_plan_document(
        arm,
        make_rollout(arm, plan.start, options),
        plan_segment_taus(plan),
        out=out,
        urdf_path=plan.urdf_path,
        disabled_collision_pairs=plan.disabled_collision_pairs,
        goal=plan.goal,
        tolerance=plan.tolerance,
        rollout_record=options.to_dict(),
        rate_limits=(v_lim, a_lim),
    )
    doc["timing"]["source"] = str(plan.path)
    report = fill_result(doc, out, trajectory, kept=plan.result if isinstance(plan.result, dict) else {})
    write_plan_document(out, doc)
    return doc, report
