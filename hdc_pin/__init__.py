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
from .version import __version__

#: Public name -> the module that defines it. Imported on first use (PEP 562), so that
#: ``import hdc_pin`` and ``hdc-pin --help`` do not load Pinocchio, scipy or yourdfpy.
_LAZY = {
    "FloatingArm": "model",
    "load_floating_arm": "model",
    "CollisionOptions": "options",
    "PlannerOptions": "options",
    "RolloutOptions": "options",
    "SearchSpace": "options",
    "Plan": "planfile.format",
    "load_plan": "planfile.format",
    "write_plan": "planfile.write",
    "PlanResult": "planner",
    "plan": "planner",
    "plan_task": "planner",
    "Primitive": "primitives",
    "enumerate_primitives": "primitives",
    "Evaluation": "problem",
    "Problem": "problem",
    "ReachTable": "reachability.map",
    "reach": "reachability.map",
    "load_map": "reachability.map",
    "Bus": "robot",
    "RobotSpec": "robot",
    "load_robot": "robot",
    "PathIntegrator": "rollout",
    "Segment": "rollout",
    "Trajectory": "rollout",
    "available_backends": "rollout",
    "make_rollout": "rollout",
    "load_task": "scenario",
    "Goal": "task",
    "PlanningTask": "task",
    "replay_plan": "verify",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'hdc_pin' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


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
    "ReachTable",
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
    "load_map",
    "load_plan",
    "load_robot",
    "load_task",
    "make_rollout",
    "plan",
    "plan_task",
    "reach",
    "replay_plan",
    "write_plan",
]
