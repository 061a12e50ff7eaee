"""hdc-pin: reactionless path planning for arms on free-floating satellites.

Holonomic distribution control (Dimitrov and Yoshida) on Pinocchio: the arm
joints are split into primitives of ``m_b + 1`` joints, each with a single
reactionless direction, and a path is a sequence of primitives with
durations ``(P, T)``.
"""

from .exceptions import (
    FrameNotFound,
    HdcPinError,
    JointNotFound,
    ModelError,
    OptionError,
    OutputError,
    PlanFileError,
    ScenarioError,
    SingularPrimitive,
    ViewerError,
)

__version__ = "0.1.0"

from .model import FloatingArm, load_floating_arm  # noqa: E402
from .options import CollisionOptions, PlannerOptions, RolloutOptions, SearchSpace  # noqa: E402
from .planfile import Plan, load_plan  # noqa: E402
from .planner import PlanResult, plan, plan_task  # noqa: E402
from .primitives import Primitive, enumerate_primitives  # noqa: E402
from .problem import Evaluation, Problem  # noqa: E402
from .robot import Bus, RobotSpec, load_robot  # noqa: E402
from .rollout import PathIntegrator, Segment, Trajectory, available_backends, make_rollout  # noqa: E402
from .scenario import load_task  # noqa: E402
from .task import Goal, PlanningTask  # noqa: E402
from .verify import replay_plan  # noqa: E402

__all__ = [
    "Bus",
    "CollisionOptions",
    "Evaluation",
    "FloatingArm",
    "FrameNotFound",
    "Goal",
    "HdcPinError",
    "JointNotFound",
    "ModelError",
    "OptionError",
    "OutputError",
    "PathIntegrator",
    "Plan",
    "PlanFileError",
    "PlanResult",
    "PlannerOptions",
    "PlanningTask",
    "Primitive",
    "Problem",
    "RobotSpec",
    "RolloutOptions",
    "ScenarioError",
    "SearchSpace",
    "Segment",
    "SingularPrimitive",
    "Trajectory",
    "ViewerError",
    "__version__",
    "available_backends",
    "enumerate_primitives",
    "load_floating_arm",
    "load_plan",
    "load_robot",
    "load_task",
    "make_rollout",
    "plan",
    "plan_task",
    "replay_plan",
]
