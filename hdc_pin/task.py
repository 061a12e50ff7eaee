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


@dataclass(frozen=True)
class Goal:
    """Where the end effector is to go: give exactly one of ``position`` and ``offset``.

    Attributes:
        position: Goal in the world frame (the base frame at the start) [m].
        offset: Goal relative to the end effector at the start [m].
        tolerance: Largest end-effector distance to the goal that counts as reached [m].
    """

    position: tuple[float, float, float] | None = None
    offset: tuple[float, float, float] | None = None
    tolerance: float = 0.001

    def __post_init__(self) -> None:
        if (self.position is None) == (self.offset is None):
            raise ScenarioError("goal", "give exactly one of position or offset")
        for name in ("position", "offset"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, tuple(check_vector(f"goal.{name}", value, 3)))
        object.__setattr__(self, "tolerance", check_number("goal.tolerance", self.tolerance, positive=True))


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

    def __post_init__(self) -> None:
        if self.start is not None:
            values = tuple(float(v) for v in self.start)
            bad = [i for i, v in enumerate(values) if not math.isfinite(v)]
            if bad:
                raise ScenarioError(f"{self.start_key}[{bad[0]}]", f"must be finite, got {values[bad[0]]!r}")
            object.__setattr__(self, "start", values)

    def with_goal(self, position: Sequence[float], key: str = "--target") -> PlanningTask:
        """The same task with the goal at ``position`` (world frame [m]); the tolerance is kept."""
        goal = Goal(position=tuple(check_vector(key, list(position), 3)), tolerance=self.goal.tolerance)
        return replace(self, goal=goal)

    def replace(self, **changes) -> PlanningTask:
        """A copy with some fields replaced (``task.replace(planner=task.planner.replace(seed=3))``)."""
        return replace(self, **changes)
