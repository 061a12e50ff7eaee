"""Pose goals (``[goal] rpy`` / ``quaternion_xyzw`` beside the point): planned as the joint goal of a configuration at that pose.

With the CoM fixed and the attitude held, the end-effector frame's pose in
the world frame is a function of the joints alone: its position
``p(phi) = c_0 + (p_ee - c)(phi)`` (Jacobian ``J* = J_ee - J_com``) and its
orientation ``R(phi)``, the frame's in the base frame (angular Jacobian
``J_w``, world axes). A configuration ``phi*`` at the goal pose solves

    [p_goal - p(phi); L log3(R_goal R(phi)^T)] = 0,      L = POSE_LENGTH [m]

found by damped least squares on the stacked ``[J*; L J_w]``, each step
clipped into the limits' margin, from the start and from random
configurations (seeded), keeping the collision-free solutions, nearest to the
start first. With ``m_b`` attitude axes held the reactionless rates span
``n - m_b`` directions, so a pose (6 conditions) is reached through bracket
motion: the plan is then the joint goal ``phi*`` (docs/method.md,
"Joint-configuration goals"), with a joint tolerance small enough that the
pose holds its tolerances at the end:

    delta = min(tolerance / sum_j |J*_j|, orientation_tolerance / sum_j |J_w,j|)   [rad]

(first order at ``phi*``; ``planner.target_fraction`` of it is what the
planner stops at). ``verify`` measures the pose itself.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from ..model import rotation_angle
from ..problem import Problem
from .ik import IK_DAMPING, IK_STEP_LIMIT, ik_bounds

#: The length that weighs orientation against position in the IK [m per rad].
POSE_LENGTH = 0.5
#: IK starts (the start, then random configurations).
POSE_IK_STARTS = 16
#: Steps per start.
POSE_IK_ITERATIONS = 300


def pose_jacobian(problem: Problem, phi: np.ndarray, data: pin.Data | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(p, R, J)`` at ``phi``: the end effector's world position ``c_0 + p_ee - c`` [m] and orientation, and
    ``[J*; J_w]`` (6, n), from one pass of Pinocchio (on ``data``, the arm's, or a new one)."""
    arm = problem.arm
    data = arm.create_data() if data is None else data
    q = arm.configuration(phi)
    pin.computeJointJacobians(arm.model, data, q)
    pin.updateFramePlacements(arm.model, data)
    cols = list(arm.v_index)
    J = pin.getFrameJacobian(arm.model, data, arm.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)[:, cols]
    J[:3] -= pin.jacobianCenterOfMass(arm.model, data, q, False)[:, cols]
    placement = data.oMf[arm.ee_frame_id]
    p = problem.rollout.com_world + placement.translation - data.com[0]  # the CoM fixed, the base at identity
    return p, placement.rotation.copy(), J


def pose_error(problem: Problem, phi: np.ndarray) -> tuple[float, float]:
    """End-effector distance [m] and orientation angle [rad] to the pose goal at ``phi``."""
    p, R, _ = pose_jacobian(problem, phi)
    return float(np.linalg.norm(problem.goal - p)), rotation_angle(problem.goal_rotation, R)


def solve_pose_ik(problem: Problem, rng: np.random.Generator, starts: int = POSE_IK_STARTS,
                  iterations: int = POSE_IK_ITERATIONS) -> list[np.ndarray]:
    """Collision-free configurations at the goal pose within the limits' margin, nearest to the start first."""
    arm, margin = problem.arm, problem.task.planner.limit_margin
    lower, upper = ik_bounds(arm, problem.start, margin)
    tolerance = 0.01 * problem.tolerance, 0.01 * problem.task.goal.orientation_tolerance
    found: list[np.ndarray] = []
    data = arm.create_data()
    for k in range(starts):
        phi = np.clip(problem.start, lower, upper) if k == 0 else rng.uniform(lower, upper)
        for _ in range(iterations):
            p, R, J = pose_jacobian(problem, phi, data)
            turn = pin.log3(problem.goal_rotation @ R.T)
            if np.linalg.norm(problem.goal - p) <= tolerance[0] and np.linalg.norm(turn) <= tolerance[1]:
                if not problem.collides(phi) and not any(np.allclose(phi, other, atol=1e-3) for other in found):
                    found.append(phi.copy())
                break
            e = np.concatenate([problem.goal - p, POSE_LENGTH * turn])
            J[3:] *= POSE_LENGTH
            step = J.T @ np.linalg.solve(J @ J.T + IK_DAMPING**2 * np.eye(6), e)
            step *= min(1.0, IK_STEP_LIMIT / max(float(np.abs(step).max()), 1e-300))
            phi = np.clip(phi + step, lower, upper)
    found.sort(key=lambda s: float(np.linalg.norm(s - problem.start)))
    return found


def pose_joint_tolerance(problem: Problem, phi: np.ndarray) -> float:
    """The joint tolerance at ``phi`` that keeps the pose within its tolerances (module docstring) [rad]."""
    _, _, J = pose_jacobian(problem, phi)
    linear = float(np.linalg.norm(J[:3], axis=0).sum())
    angular = float(np.linalg.norm(J[3:], axis=0).sum())
    return min(problem.tolerance / max(linear, 1e-12), problem.task.goal.orientation_tolerance / max(angular, 1e-12))


def pose_joint_problem(problem: Problem, seed: int) -> tuple[Problem | None, str, dict]:
    """The joint-goal problem of the pose goal (the nearest IK configuration, its joint tolerance), or
    ``(None, why, {})``; the dict records ``pose_configuration`` [rad] and ``ik_solutions``."""
    found = solve_pose_ik(problem, np.random.default_rng(seed))
    if not found:
        return None, (f"no configuration within the joint limits (less planner.limit_margin) and clear of collisions puts the "
                      f"end effector at the goal pose (inverse kinematics from the start and {POSE_IK_STARTS - 1} random "
                      f"configurations): the pose is likely outside the workspace"), {}
    phi = found[0]
    joints = problem.with_joint_goal(phi.tolist(), key="goal (its pose's configuration)")
    goal = dataclasses.replace(joints.task.goal, joint_tolerance=pose_joint_tolerance(problem, phi))
    joints.task = joints.task.replace(goal=goal)
    return joints, "", {"pose_configuration": phi.tolist(), "ik_solutions": len(found), "pose_joint_tolerance": goal.joint_tolerance}
