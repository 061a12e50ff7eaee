"""What a plan's goal asks, measured at the end of an independent replay (:func:`hdc_pin.verify.replay_plan`).

Beside the end-effector point every goal has (``end_effector_error_to_goal``):

- a joint goal, and a manoeuvre's end configuration: ``joint_error_to_goal``, the
  largest ``|phi_j(end) - phi_goal,j|`` [rad] (:func:`hdc_pin.model.joint_error`);
- a manoeuvre (``goal.kind = "base"``): the replayed base's final orientation
  ``R`` (``base_rotation_final = log3 R``, ``base_rpy_final``) and
  ``base_rotation_error = |log3(R_cmd^T R)|`` [rad];
- a pose goal (``goal.kind = "pose"``): the end-effector frame's final world
  orientation ``R_ee`` (the replayed base's times the frame's in the base frame)
  and ``orientation_error_to_goal = |log3(R_goal^T R_ee)|`` [rad].

Each also needs its figure within the goal's tolerance for ``goal_reached``.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .model import joint_error, rotation_angle
from .planfile.format import Plan


def goal_measures(plan: Plan, phi_end: np.ndarray, base_rotation_end: np.ndarray | None, ee_rotation_end: np.ndarray | None) -> tuple[dict, bool]:
    """The report entries of the plan's goal kind and whether they are within its tolerances.

    Args:
        plan: The plan.
        phi_end: (n,) the joints at the last sample [rad].
        base_rotation_end: (3, 3) the replayed base orientation at the last sample (None: the replay is not finite there).
        ee_rotation_end: (3, 3) the end-effector frame's world orientation at the last sample (None: not finite).
    """
    out: dict = {}
    within = True
    if plan.goal_joints is not None:
        error = joint_error(phi_end, plan.goal_joints)
        out.update(joint_error_to_goal=error, joint_tolerance=plan.joint_tolerance)
        within = within and error <= plan.joint_tolerance
    if plan.base_rpy is not None:
        if base_rotation_end is None:
            out.update(base_rotation_final=None, base_rpy_final=None, base_rotation_error=math.nan)
        else:
            out.update(base_rotation_final=pin.log3(base_rotation_end).tolist(), base_rpy_final=pin.rpy.matrixToRpy(base_rotation_end).tolist(),
                       base_rotation_error=rotation_angle(plan.base_rotation, base_rotation_end))
        out["base_tolerance"] = plan.base_tolerance
        within = within and out["base_rotation_error"] <= plan.base_tolerance
    if plan.goal_orientation_xyzw is not None:
        if ee_rotation_end is None:
            out["orientation_error_to_goal"] = math.nan
        else:
            R_goal = pin.Quaternion(np.asarray(plan.goal_orientation_xyzw, dtype=float)).matrix()
            out["orientation_error_to_goal"] = rotation_angle(R_goal, ee_rotation_end)
        out["orientation_tolerance"] = plan.orientation_tolerance
        within = within and out["orientation_error_to_goal"] <= plan.orientation_tolerance
    return out, within
