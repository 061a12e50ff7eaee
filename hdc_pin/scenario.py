"""Scenario files (TOML): robot, start, goal and planner settings.

The format is fixed in ``CONTRACTS.md``. Every value is checked here: an
unknown key, a missing required key, a wrong type, a NaN or infinite number
raises :class:`~hdc_pin.exceptions.ScenarioError` naming the key. Checks that
need the model (joint names, limits, frames) happen when the problem is
built (:mod:`hdc_pin.problem`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .exceptions import ScenarioError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

_KEYS = {
    "robot": {"urdf", "arm", "base", "end_effector", "controlled_axes", "joints", "joint_limits_deg", "srdf"},
    "start": {"joints_deg", "joints"},
    "goal": {"position", "offset", "tolerance"},
    "planner": {
        "segments",
        "seed",
        "max_evaluations",
        "rate_mode",
        "xi",
        "primitives",
        "directions",
        "max_duration",
        "initial_primitives",
        "initial_durations",
        "step",
        "step_tolerance",
        "time_scaling",
        "avoid_collisions",
        "collision_margin",
    },
}
DIRECTIONS = ("both", "positive")


@dataclass(frozen=True)
class PlannerSettings:
    """The ``[planner]`` table.

    Attributes:
        segments: h, the number of primitive slots.
        seed: Seed of the planner's random generator.
        max_evaluations: Budget of blackbox evaluations.
        rate_mode: ``"unit"`` (duration = joint arc [rad]) or ``"paper"`` (eq. 11).
        xi: The paper's constant ``xi`` (m_b + 1,) for ``paper`` mode [rad/s].
        primitives: Primitive numbers the planner may use (None: all).
        directions: ``"both"`` (``+-i``) or ``"positive"`` (``+i`` only, as in the paper).
        max_duration: Upper bound of each duration [s] (None: one turn at full speed).
        initial_primitives: Initial guess P (h,), None: all 0 (stay).
        initial_durations: Initial guess T (h,) [s].
        step: Largest RK4 step [rad of joint motion].
        step_tolerance: Local error bound of one RK4 step [rad].
        time_scaling: ``"constant"`` or ``"smooth"`` (rest to rest per segment).
        avoid_collisions: Refuse paths on which a checked pair of collision
            bodies comes closer than ``collision_margin`` (models with collision geometry).
        collision_margin: Smallest allowed distance between checked bodies [m].
    """

    segments: int = 10
    seed: int = 0
    max_evaluations: int = 20000
    rate_mode: str = "unit"
    xi: tuple[float, ...] | None = None
    primitives: tuple[int, ...] | None = None
    directions: str = "both"
    max_duration: float | None = None
    initial_primitives: tuple[int, ...] | None = None
    initial_durations: tuple[float, ...] | None = None
    step: float = 0.1
    step_tolerance: float = 1e-9
    time_scaling: str = "constant"
    avoid_collisions: bool = True
    collision_margin: float = 0.005


@dataclass(frozen=True)
class BaseSettings:
    """The ``[robot.base]`` table: a box-shaped satellite bus.

    Attributes:
        mass: [kg] (> 0).
        size: Box (x, y, z) [m] (> 0).
        inertia: Optional (ixx, iyy, izz) about the bus CoM [kg m^2]; default the solid box's.
        mount_xyz: Arm root position in the bus frame (bus CoM) [m].
        mount_rpy: Arm root orientation, roll-pitch-yaw [rad].
    """

    mass: float
    size: tuple[float, float, float]
    inertia: tuple[float, float, float] | None = None
    mount_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mount_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


_BASE_KEYS = {"mass", "size", "inertia", "mount_xyz", "mount_rpy"}


def _parse_base(table: Any) -> BaseSettings:
    if not isinstance(table, dict):
        raise ScenarioError("robot.base", "must be a table")
    unknown = sorted(set(table) - _BASE_KEYS)
    if unknown:
        raise ScenarioError(f"robot.base.{unknown[0]}", f"unknown key (known: {', '.join(sorted(_BASE_KEYS))})")
    for key in ("mass", "size"):
        if key not in table:
            raise ScenarioError(f"robot.base.{key}", "missing key")
    mass = check_number("robot.base.mass", table["mass"], positive=True)
    size = check_vector("robot.base.size", table["size"], 3)
    if any(v <= 0 for v in size):
        raise ScenarioError("robot.base.size", f"must be three sizes > 0, got {size}")
    inertia = None
    if "inertia" in table:
        inertia = check_vector("robot.base.inertia", table["inertia"], 3)
        if any(v <= 0 for v in inertia):
            raise ScenarioError("robot.base.inertia", f"must be three moments > 0, got {inertia}")
    return BaseSettings(
        mass=mass,
        size=tuple(size),
        inertia=None if inertia is None else tuple(inertia),
        mount_xyz=tuple(check_vector("robot.base.mount_xyz", table.get("mount_xyz", [0, 0, 0]), 3)),
        mount_rpy=tuple(check_vector("robot.base.mount_rpy", table.get("mount_rpy", [0, 0, 0]), 3)),
    )


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file; paths resolved relative to the file.

    Attributes:
        path: The scenario file.
        urdf_path: The robot URDF (base + arm, or the arm alone with ``base``), or None.
        arm: An example-robot-data robot name instead of ``urdf_path``.
        base: The satellite bus to mount the arm on, or None if the URDF has its base.
        srdf_path: An SRDF whose ``disable_collisions`` pairs are not checked
            (None: example-robot-data's own for ``arm``, else none).
        end_effector: End-effector frame name.
        controlled_axes: Base attitude axes held fixed.
        joints: Planned joints (None: every movable joint).
        joint_limits: Per-joint (lower, upper) [rad] override, or one pair for all.
        start: Start joint values [rad] (None: all zero).
        goal_position: Goal in the world frame [m], or None when given as offset.
        goal_offset: Goal relative to the start end effector [m], or None.
        tolerance: Goal tolerance [m].
        planner: The planner settings.
        start_key: The key the start came from (``start.joints`` or ``start.joints_deg``), for messages.
    """

    path: Path
    urdf_path: Path | None
    arm: str | None
    base: BaseSettings | None
    end_effector: str
    controlled_axes: str
    joints: tuple[str, ...] | None
    joint_limits: tuple[tuple[float, float], ...] | None
    start: tuple[float, ...] | None
    goal_position: tuple[float, float, float] | None
    goal_offset: tuple[float, float, float] | None
    tolerance: float
    planner: PlannerSettings
    start_key: str = "start.joints"
    srdf_path: Path | None = None

    def with_target(self, target: tuple[float, float, float]) -> Scenario:
        """The same scenario with ``goal.position`` replaced (and any offset dropped)."""
        return replace(self, goal_position=tuple(check_vector("--target", target, 3)), goal_offset=None)


# -- value checks --------------------------------------------------------------


def check_number(key: str, value: Any, *, positive: bool = False, nonnegative: bool = False) -> float:
    """A finite real number (bool refused), optionally > 0 or >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(key, f"must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ScenarioError(key, f"must be finite, got {value!r}")
    if positive and x <= 0:
        raise ScenarioError(key, f"must be > 0, got {value!r}")
    if nonnegative and x < 0:
        raise ScenarioError(key, f"must be >= 0, got {value!r}")
    return x


def check_integer(key: str, value: Any, *, minimum: int | None = None) -> int:
    """An integer (bool refused), optionally >= minimum."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(key, f"must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise ScenarioError(key, f"must be >= {minimum}, got {value!r}")
    return value


def check_vector(key: str, value: Any, length: int | None = None) -> list[float]:
    """A list of finite numbers, optionally of a given length."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(key, f"must be a list of numbers, got {value!r}")
    if length is not None and len(value) != length:
        raise ScenarioError(key, f"must have {length} entries, got {len(value)}")
    return [check_number(f"{key}[{i}]", v) for i, v in enumerate(value)]


def _check_string(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ScenarioError(key, f"must be a non-empty string, got {value!r}")
    return value


def _table(doc: dict, name: str, required: bool) -> dict:
    value = doc.get(name)
    if value is None:
        if required:
            raise ScenarioError(name, "missing table")
        return {}
    if not isinstance(value, dict):
        raise ScenarioError(name, "must be a table")
    unknown = sorted(set(value) - _KEYS[name])
    if unknown:
        raise ScenarioError(f"{name}.{unknown[0]}", f"unknown key (known: {', '.join(sorted(_KEYS[name]))})")
    return value


# -- parsing -------------------------------------------------------------------


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file.

    Raises:
        ScenarioError: Unreadable file, bad TOML, bad key or value.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError as e:
        raise ScenarioError(str(path), "scenario file not found") from e
    except OSError as e:
        raise ScenarioError(str(path), f"cannot read scenario file ({e.strerror})") from e
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(str(path), f"malformed TOML ({e})") from e
    unknown = sorted(set(doc) - set(_KEYS))
    if unknown:
        raise ScenarioError(unknown[0], f"unknown table or key (known: {', '.join(sorted(_KEYS))})")
    return _parse(path, doc)


def _parse(path: Path, doc: dict) -> Scenario:
    robot = _table(doc, "robot", required=True)
    start = _table(doc, "start", required=False)
    goal = _table(doc, "goal", required=True)
    planner = _table(doc, "planner", required=False)

    if ("urdf" in robot) == ("arm" in robot):
        raise ScenarioError("robot", "give exactly one of robot.urdf (a file) or robot.arm (an example-robot-data name)")
    arm_name = _check_string("robot.arm", robot["arm"]) if "arm" in robot else None
    urdf_path = None if arm_name else (path.parent / _check_string("robot.urdf", robot["urdf"])).resolve()
    srdf_path = (path.parent / _check_string("robot.srdf", robot["srdf"])).resolve() if "srdf" in robot else None
    base = _parse_base(robot["base"]) if "base" in robot else None
    if arm_name is not None and base is None:
        raise ScenarioError("robot.base", "robot.arm needs a [robot.base] table (mass, size) to mount it on")
    if "end_effector" not in robot:
        raise ScenarioError("robot.end_effector", "missing key")
    end_effector = _check_string("robot.end_effector", robot["end_effector"])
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

    start_joints = None
    if "joints_deg" in start and "joints" in start:
        raise ScenarioError("start", "give joints_deg or joints, not both")
    if "joints_deg" in start:
        start_joints = tuple(math.radians(v) for v in check_vector("start.joints_deg", start["joints_deg"]))
    elif "joints" in start:
        start_joints = tuple(check_vector("start.joints", start["joints"]))

    if ("position" in goal) == ("offset" in goal):
        raise ScenarioError("goal", "give exactly one of position or offset")
    position = tuple(check_vector("goal.position", goal["position"], 3)) if "position" in goal else None
    offset = tuple(check_vector("goal.offset", goal["offset"], 3)) if "offset" in goal else None
    tolerance = check_number("goal.tolerance", goal.get("tolerance", 0.001), positive=True)

    return Scenario(
        path=path.resolve(),
        urdf_path=urdf_path,
        arm=arm_name,
        base=base,
        end_effector=end_effector,
        controlled_axes=axes,
        joints=joints,
        joint_limits=limits,
        start=start_joints,
        start_key="start.joints_deg" if "joints_deg" in start else "start.joints",
        srdf_path=srdf_path,
        goal_position=position,
        goal_offset=offset,
        tolerance=tolerance,
        planner=_parse_planner(planner),
    )


def _parse_planner(table: dict) -> PlannerSettings:
    p = PlannerSettings()
    values: dict[str, Any] = {}
    if "segments" in table:
        values["segments"] = check_integer("planner.segments", table["segments"], minimum=1)
    if "seed" in table:
        values["seed"] = check_integer("planner.seed", table["seed"], minimum=0)
    if "max_evaluations" in table:
        values["max_evaluations"] = check_integer("planner.max_evaluations", table["max_evaluations"], minimum=1)
    if "rate_mode" in table:
        values["rate_mode"] = _check_string("planner.rate_mode", table["rate_mode"])
    if "xi" in table:
        values["xi"] = tuple(check_vector("planner.xi", table["xi"]))
    if "primitives" in table:
        value = table["primitives"]
        if not isinstance(value, list) or not value:
            raise ScenarioError("planner.primitives", "must be a non-empty list of primitive numbers")
        values["primitives"] = tuple(check_integer(f"planner.primitives[{i}]", v, minimum=1) for i, v in enumerate(value))
    if "directions" in table:
        if table["directions"] not in DIRECTIONS:
            raise ScenarioError("planner.directions", f"must be one of {DIRECTIONS}, got {table['directions']!r}")
        values["directions"] = table["directions"]
    if "max_duration" in table:
        values["max_duration"] = check_number("planner.max_duration", table["max_duration"], positive=True)
    if "initial_primitives" in table:
        value = table["initial_primitives"]
        if not isinstance(value, list):
            raise ScenarioError("planner.initial_primitives", "must be a list of signed primitive numbers")
        values["initial_primitives"] = tuple(check_integer(f"planner.initial_primitives[{i}]", v) for i, v in enumerate(value))
    if "initial_durations" in table:
        values["initial_durations"] = tuple(
            check_number(f"planner.initial_durations[{i}]", v, nonnegative=True)
            for i, v in enumerate(check_vector("planner.initial_durations", table["initial_durations"]))
        )
    if "step" in table:
        values["step"] = check_number("planner.step", table["step"], positive=True)
    if "step_tolerance" in table:
        values["step_tolerance"] = check_number("planner.step_tolerance", table["step_tolerance"], positive=True)
    if "time_scaling" in table:
        values["time_scaling"] = _check_string("planner.time_scaling", table["time_scaling"])
    if "avoid_collisions" in table:
        if not isinstance(table["avoid_collisions"], bool):
            raise ScenarioError("planner.avoid_collisions", f"must be true or false, got {table['avoid_collisions']!r}")
        values["avoid_collisions"] = table["avoid_collisions"]
    if "collision_margin" in table:
        values["collision_margin"] = check_number("planner.collision_margin", table["collision_margin"], nonnegative=True)
    return replace(p, **values)
