"""The planning task: robot, start, goal, search space and options, as plain frozen data.

A :class:`PlanningTask` is everything a plan depends on and nothing heavy: it
pickles, so it can be sent to worker processes, where
``Problem(task)`` builds the model, the rollout and the collision checker
again. It comes from a scenario file (:func:`hdc_pin.scenario.load_task`) or
is made directly in Python::

    task = PlanningTask(
        robot=RobotSpec(urdf="my_arm.urdf", end_effector="tool", base=Bus(mass=300.0, size=(1, 1, 1))),
        start=(0.3, 0.6, -1.2, 0.4, 0.9, 0.0),
        goal=Goal(offset=(0.10, 0.0, 0.0)),
        planner=PlannerOptions(max_evaluations=5000),
    )
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from .exceptions import ScenarioError
from .options import CollisionOptions, PlannerOptions, RolloutOptions, SearchSpace, check_number, check_vector
from .robot import RobotSpec


def check_rpy(key: str, rpy: Sequence[float]) -> list[float]:
    """Roll, pitch, yaw [rad]: three finite numbers, each within a turn of 0 (``|angle| <= 2 pi``: beyond it a
    value is a typo or 1e300, whose orientation would be the rounding's)."""
    angles = check_vector(key, list(rpy), 3)
    far = [i for i, v in enumerate(angles) if abs(v) > 2 * math.pi]
    if far:
        raise ScenarioError(key, f"{('roll', 'pitch', 'yaw')[far[0]]} is {angles[far[0]]:.6g} rad, more than a turn (2 pi): "
                                 "give the orientation within a turn")
    return angles


def rpy_quaternion(rpy: Sequence[float], key: str = "goal.rpy") -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of roll-pitch-yaw ``rpy`` [rad] as in URDF: ``R = Rz(yaw) Ry(pitch) Rx(roll)``
    (Pinocchio's ``rpyToMatrix``; imported here only, so that loading a task stays light)."""
    import pinocchio as pin

    rotation = pin.rpy.rpyToMatrix(*check_rpy(key, rpy))
    return tuple(float(v) for v in pin.Quaternion(rotation).coeffs())


@dataclass(frozen=True)
class Goal:
    """Where the arm is to go: give exactly one of ``position``, ``offset`` and ``joints``.

    Attributes:
        position: End-effector goal in the world frame (the base frame at the start) [m].
        offset: End-effector goal relative to the end effector at the start [m].
        joints: Joint-configuration goal: the planned joints at the end [rad], in the order of
            the plan's joints (the end effector's goal is then where these joints put it).
        tolerance: Largest end-effector distance to the goal that counts as reached [m].
        joint_tolerance: Of a joint goal: largest error of any joint at the end that counts as reached [rad].
        base_rpy: An attitude manoeuvre (the "falling cat"): the base's final orientation relative
            to its start, roll-pitch-yaw as in URDF (``R = Rz(yaw) Ry(pitch) Rx(roll)``) [rad],
            reached by arm motion alone; ``joints`` is then the arm's end configuration
            (None: back at the start), not a goal of its own.
        base_tolerance: Of a manoeuvre: largest angle between the base's final and commanded
            orientations that counts as reached [rad].
        orientation_xyzw: A pose goal: with ``position`` or ``offset``, the end-effector frame's
            orientation in the world frame (the base frame at the start) as a unit quaternion
            (x, y, z, w); :func:`rpy_quaternion` converts roll-pitch-yaw.
        orientation_tolerance: Of a pose goal: largest angle between the end-effector frame's
            final and goal orientations that counts as reached [rad].
    """

    position: tuple[float, float, float] | None = None
    offset: tuple[float, float, float] | None = None
    tolerance: float = 0.001
    joints: tuple[float, ...] | None = None
    joint_tolerance: float = 0.001
    base_rpy: tuple[float, float, float] | None = None
    base_tolerance: float = 1e-4
    orientation_xyzw: tuple[float, float, float, float] | None = None
    orientation_tolerance: float = 1e-3

    def __post_init__(self) -> None:
        if self.base_rpy is not None:
            if self.position is not None or self.offset is not None:
                raise ScenarioError("goal.base_rpy", "a manoeuvre with an end-effector goal is not supported: give base_rpy alone "
                                                     "or with goal.joints (the arm's end configuration)")
            object.__setattr__(self, "base_rpy", tuple(check_rpy("goal.base_rpy", self.base_rpy)))
        elif sum(v is not None for v in (self.position, self.offset, self.joints)) != 1:
            raise ScenarioError("goal", "give exactly one of position, offset, joints or base_rpy")
        for name in ("position", "offset"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(check_vector(f"goal.{name}", value, 3)))
        if self.joints is not None:
            object.__setattr__(self, "joints", tuple(check_vector("goal.joints", self.joints)))
        object.__setattr__(self, "tolerance", check_number("goal.tolerance", self.tolerance, positive=True))
        object.__setattr__(self, "joint_tolerance", check_number("goal.joint_tolerance", self.joint_tolerance, positive=True))
        object.__setattr__(self, "base_tolerance", check_number("goal.base_tolerance", self.base_tolerance, positive=True))
        object.__setattr__(self, "orientation_tolerance", check_number("goal.orientation_tolerance", self.orientation_tolerance, positive=True))
        if self.orientation_xyzw is not None:
            if self.position is None and self.offset is None:
                raise ScenarioError("goal.orientation", "a pose goal needs an end-effector point too: give goal.position or goal.offset")
            q = tuple(check_vector("goal.quaternion_xyzw", self.orientation_xyzw, 4))
            norm = math.sqrt(sum(v * v for v in q))
            if abs(norm - 1.0) > 1e-6:
                raise ScenarioError("goal.quaternion_xyzw", f"is not a unit quaternion (norm {norm:.9g})")
            object.__setattr__(self, "orientation_xyzw", tuple(v / norm for v in q))

    @property
    def kind(self) -> str:
        """``"pose"`` for an end-effector pose, ``"base"`` for a manoeuvre, ``"joints"`` for a joint-configuration goal, else ``"position"`` (an end-effector point)."""
        if self.orientation_xyzw is not None:
            return "pose"
        return "base" if self.base_rpy is not None else "joints" if self.joints is not None else "position"


@dataclass(frozen=True)
class PlanningTask:
    """A reactionless planning task.

    Attributes:
        robot: The robot (:class:`~hdc_pin.robot.RobotSpec`).
        goal: The goal.
        start: Start joint values [rad], in the order of the planned joints (None: all zero).
        space: The search variables ``(P, T)``.
        rollout: How sequences are integrated.
        collision: The collision constraint.
        planner: The planner's run and search ideas.
        source: The scenario file the task was read from, if any (for messages).
        start_key: The scenario key the start came from, for messages.
        goal_key: The key a joint goal came from (``goal.joints`` or ``--target-joints``), for messages.
    """

    robot: RobotSpec
    goal: Goal
    start: tuple[float, ...] | None = None
    space: SearchSpace = field(default_factory=SearchSpace)
    rollout: RolloutOptions = field(default_factory=RolloutOptions)
    collision: CollisionOptions = field(default_factory=CollisionOptions)
    planner: PlannerOptions = field(default_factory=PlannerOptions)
    source: Path | None = None
    start_key: str = "start.joints"
    goal_key: str = "goal.joints"

    def __post_init__(self) -> None:
        if self.start is not None:
            values = tuple(float(v) for v in self.start)
            bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
            if bad:
                raise ScenarioError(f"{self.start_key}[{bad[0]}]", f"must be finite, got {values[bad[0]]!r}")
            object.__setattr__(self, "start", values)

    def with_joint_goal(self, joints: Sequence[float], key: str = "--target-joints") -> PlanningTask:
        """The same task with a joint-configuration goal (rad, the planned joints' order); the tolerances are kept."""
        goal = Goal(joints=tuple(check_vector(key, list(joints))), tolerance=self.goal.tolerance, joint_tolerance=self.goal.joint_tolerance)
        return replace(self, goal=goal, goal_key=key)

    def with_base_goal(self, rpy: Sequence[float], joints: Sequence[float] | None = None, key: str = "--base-rpy") -> PlanningTask:
        """The same task as a manoeuvre to the base orientation ``rpy`` [rad] (:attr:`Goal.base_rpy`),
        the arm ending at ``joints`` (None: at its start); the tolerances are kept."""
        end = None if joints is None else tuple(check_vector("--target-joints", list(joints)))
        goal = Goal(base_rpy=tuple(check_rpy(key, rpy)), joints=end, joint_tolerance=self.goal.joint_tolerance,
                    base_tolerance=self.goal.base_tolerance)
        return replace(self, goal=goal, goal_key="--target-joints" if joints is not None else self.goal_key)

    def with_goal(self, position: Sequence[float], key: str = "--target", orientation_xyzw: Sequence[float] | None = None) -> PlanningTask:
        """The same task with the goal at ``position`` (world frame [m]), and with ``orientation_xyzw``
        a pose goal (:attr:`Goal.orientation_xyzw`); the tolerances are kept."""
        goal = Goal(position=tuple(check_vector(key, list(position), 3)), tolerance=self.goal.tolerance,
                    orientation_xyzw=None if orientation_xyzw is None else tuple(orientation_xyzw),
                    orientation_tolerance=self.goal.orientation_tolerance)
        return replace(self, goal=goal)

    def replace(self, **changes) -> PlanningTask:
        """A copy with some fields replaced (``task.replace(planner=task.planner.replace(seed=3))``)."""
        return replace(self, **changes)
