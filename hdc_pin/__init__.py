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
    PlanFileError,
    ScenarioError,
    SingularPrimitive,
)

__version__ = "0.1.0"

from .model import FloatingArm, load_floating_arm  # noqa: E402
from .planfile import Plan, load_plan  # noqa: E402
from .planner import PlannerOptions, PlanResult, plan  # noqa: E402
from .primitives import Primitive, enumerate_primitives  # noqa: E402
from .problem import Evaluation, Problem  # noqa: E402
from .rollout import PathIntegrator, RolloutOptions, Segment, Trajectory  # noqa: E402
from .verify import replay_plan  # noqa: E402

__all__ = [
    "Evaluation",
    "FloatingArm",
    "FrameNotFound",
    "HdcPinError",
    "JointNotFound",
    "ModelError",
    "PathIntegrator",
    "Plan",
    "PlanFileError",
    "PlanResult",
    "PlannerOptions",
    "Primitive",
    "Problem",
    "RolloutOptions",
    "ScenarioError",
    "Segment",
    "SingularPrimitive",
    "Trajectory",
    "__version__",
    "enumerate_primitives",
    "load_floating_arm",
    "load_plan",
    "plan",
    "replay_plan",
]
