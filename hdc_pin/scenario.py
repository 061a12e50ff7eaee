"""Scenario files (TOML) -> :class:`~hdc_pin.task.PlanningTask`.

The format is documented in docs/formats.md. Tables: ``[robot]`` (with
``[robot.base]``), ``[start]``, ``[goal]`` and ``[planner]``, whose keys are
the fields of the option objects of :mod:`hdc_pin.options` under the same
names. Every value is checked: an unknown key, a missing required key, a
wrong type, a NaN or infinite number raises
:class:`~hdc_pin.exceptions.ScenarioError` naming the key. Checks that need
the model (joint names, limits, frames) happen when the problem is built
(:mod:`hdc_pin.problem`). Paths are relative to the scenario file.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from .exceptions import ScenarioError
from .options import (
    CollisionOptions,
    PlannerOptions,
    RolloutOptions,
    SearchSpace,
    check_number,
    check_vector,
    planner_table_keys,
)
from .robot import Bus, RobotSpec
from .task import Goal, PlanningTask, rpy_quaternion

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

_KEYS = {
    "robot": {"urdf", "arm", "base", "end_effector", "controlled_axes", "joints", "joint_limits_deg", "srdf", "max_acceleration"},
    "start": {"joints_deg", "joints"},
    "goal": {"position", "offset", "tolerance", "joints", "joint_tolerance", "base_rpy", "base_tolerance", "rpy", "quaternion_xyzw",
             "orientation_tolerance"},
    "planner": planner_table_keys(),
}
_BASE_KEYS = {"mass", "size", "inertia", "mount_xyz", "mount_rpy"}


def _check_string(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ScenarioError(key, f"must be a non-empty string, got {value!r}")
    return value


def _table(doc: dict, name: str, required: bool, known: set[str] | None = None, prefix: str = "") -> dict:
    key = prefix + name
    value = doc.get(name)
    if value is None:
        if required:
            raise ScenarioError(key, "missing table")
        return {}
    if not isinstance(value, dict):
        raise ScenarioError(key, "must be a table")
    known = _KEYS[name] if known is None else known
    unknown = sorted(set(value) - known)
    if unknown:
        raise ScenarioError(f"{key}.{unknown[0]}", f"unknown key (known: {', '.join(sorted(known))})")
    return value


def load_task(path: str | Path) -> PlanningTask:
    """Read and check a scenario file.

    Raises:
        ScenarioError: Unreadable file, not UTF-8, bad TOML (nested too deeply
            included), bad key or value.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError as e:
        raise ScenarioError(str(path), "scenario file not found") from e
    except IsADirectoryError as e:
        raise ScenarioError(str(path), "is a directory, not a scenario file") from e
    except OSError as e:
        raise ScenarioError(str(path), f"cannot read scenario file ({e.strerror})") from e
    except UnicodeDecodeError as e:
        raise ScenarioError(str(path), f"not a UTF-8 text file ({e.reason} at byte {e.start})") from e
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(str(path), f"malformed TOML ({e})") from e
    except RecursionError:
        raise ScenarioError(str(path), "malformed TOML (nested too deeply)") from None
    unknown = sorted(set(doc) - set(_KEYS))
    if unknown:
        raise ScenarioError(unknown[0], f"unknown table or key (known: {', '.join(sorted(_KEYS))})")
    return _parse(path.resolve(), doc)


def _parse_robot(folder: Path, robot: dict) -> RobotSpec:
    if ("urdf" in robot) == ("arm" in robot):
        raise ScenarioError("robot", "give exactly one of robot.urdf (a file) or robot.arm (an example-robot-data name)")
    if "end_effector" not in robot:
        raise ScenarioError("robot.end_effector", "missing key")
    base = None
    if "base" in robot:
        table = _table(robot, "base", required=True, known=_BASE_KEYS, prefix="robot.")
        for key in ("mass", "size"):
            if key not in table:
                raise ScenarioError(f"robot.base.{key}", "missing key")
        base = Bus(**table)
    axes = robot.get("controlled_axes", "xyz")
    if not isinstance(axes, str):
        raise ScenarioError("robot.controlled_axes", f"must be a string such as 'z' or 'xyz', got {axes!r}")
    joints = None
    if "joints" in robot:
        value = robot["joints"]
        if not isinstance(value, list) or not value:
            raise ScenarioError("robot.joints", "must be a non-empty list of joint names")
        joints = tuple(_check_string(f"robot.joints[{i}]", v) for i, v in enumerate(value))
    limits = None
    if "joint_limits_deg" in robot:
        value = robot["joint_limits_deg"]
        if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
            pairs = [check_vector(f"robot.joint_limits_deg[{i}]", v, 2) for i, v in enumerate(value)]
        else:
            pairs = [check_vector("robot.joint_limits_deg", value, 2)]
        for i, (lo, hi) in enumerate(pairs):
            if lo >= hi:
                raise ScenarioError("robot.joint_limits_deg", f"lower >= upper in pair {i}: {lo}, {hi}")
        limits = tuple((math.radians(lo), math.radians(hi)) for lo, hi in pairs)
    return RobotSpec(
        end_effector=_check_string("robot.end_effector", robot["end_effector"]),
        urdf=folder / _check_string("robot.urdf", robot["urdf"]) if "urdf" in robot else None,
        arm=_check_string("robot.arm", robot["arm"]) if "arm" in robot else None,
        base=base,
        controlled_axes=axes,
        joints=joints,
        joint_limits=limits,
        srdf=folder / _check_string("robot.srdf", robot["srdf"]) if "srdf" in robot else None,
        max_acceleration=robot.get("max_acceleration"),
    )


def _parse(path: Path, doc: dict) -> PlanningTask:
    robot = _table(doc, "robot", required=True)
    start = _table(doc, "start", required=False)
    goal = _table(doc, "goal", required=True)
    planner = _table(doc, "planner", required=False)

    start_joints = None
    if "joints_deg" in start and "joints" in start:
        raise ScenarioError("start", "give joints_deg or joints, not both")
    if "joints_deg" in start:
        start_joints = tuple(math.radians(v) for v in check_vector("start.joints_deg", start["joints_deg"]))
    elif "joints" in start:
        start_joints = tuple(check_vector("start.joints", start["joints"]))

    if "base_rpy" not in goal and sum(k in goal for k in ("position", "offset", "joints")) != 1:
        raise ScenarioError("goal", "give exactly one of position, offset, joints or base_rpy")
    if "joint_tolerance" in goal and "joints" not in goal and "base_rpy" not in goal:
        raise ScenarioError("goal.joint_tolerance", "is the tolerance of a joints goal: give goal.joints")
    if "base_tolerance" in goal and "base_rpy" not in goal:
        raise ScenarioError("goal.base_tolerance", "is the tolerance of a manoeuvre: give goal.base_rpy")
    if "rpy" in goal and "quaternion_xyzw" in goal:
        raise ScenarioError("goal.rpy", "give rpy or quaternion_xyzw, not both")
    if "orientation_tolerance" in goal and not ("rpy" in goal or "quaternion_xyzw" in goal):
        raise ScenarioError("goal.orientation_tolerance", "is the tolerance of a pose goal: give goal.rpy or goal.quaternion_xyzw")
    orientation = rpy_quaternion(goal["rpy"]) if "rpy" in goal else goal.get("quaternion_xyzw")
    return PlanningTask(
        robot=_parse_robot(path.parent, robot),
        goal=Goal(
            position=goal.get("position"),
            offset=goal.get("offset"),
            joints=goal.get("joints"),
            tolerance=goal.get("tolerance", Goal.__dataclass_fields__["tolerance"].default),
            joint_tolerance=goal.get("joint_tolerance", Goal.__dataclass_fields__["joint_tolerance"].default),
            base_rpy=goal.get("base_rpy"),
            base_tolerance=goal.get("base_tolerance", Goal.__dataclass_fields__["base_tolerance"].default),
            orientation_xyzw=orientation,
            orientation_tolerance=goal.get("orientation_tolerance", Goal.__dataclass_fields__["orientation_tolerance"].default),
        ),
        start=start_joints,
        space=SearchSpace.from_table(planner),
        rollout=RolloutOptions.from_table(planner),
        collision=CollisionOptions.from_table(planner),
        planner=PlannerOptions.from_table(planner),
        source=path,
        start_key="start.joints_deg" if "joints_deg" in start else "start.joints",
    )


__all__ = ["check_number", "check_vector", "load_task"]
