"""Which robot a task plans for, as plain data, and building its model.

:class:`RobotSpec` names the robot without loading anything: a URDF file, a
URDF text, or an example-robot-data arm, optionally mounted on a box-shaped
satellite bus (:class:`Bus`), plus the end-effector frame, the held attitude
axes, the planned joints and limit overrides. It pickles (paths, names and
numbers only), so a task can cross a process boundary; the heavy objects
(the Pinocchio model and data, the collision geometry) are built on the side
that uses them by :func:`load_robot`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .compose import compose_satellite_xml, example_robot_srdf, example_robot_urdf
from .exceptions import ModelError, ScenarioError
from .model import FloatingArm, load_floating_arm
from .options import check_max_acceleration, check_number, check_vector


@dataclass(frozen=True)
class Bus:
    """A box-shaped satellite bus to mount an arm on (the scenario's ``[robot.base]``).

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

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "mass", check_number("robot.base.mass", self.mass, positive=True))
        size = tuple(check_vector("robot.base.size", self.size, 3))
        if any(v <= 0 for v in size):
            raise ScenarioError("robot.base.size", f"must be three sizes > 0, got {list(size)}")
        set_(self, "size", size)
        if self.inertia is not None:
            inertia = tuple(check_vector("robot.base.inertia", self.inertia, 3))
            if any(v <= 0 for v in inertia):
                raise ScenarioError("robot.base.inertia", f"must be three moments > 0, got {list(inertia)}")
            set_(self, "inertia", inertia)
        set_(self, "mount_xyz", tuple(check_vector("robot.base.mount_xyz", self.mount_xyz, 3)))
        set_(self, "mount_rpy", tuple(check_vector("robot.base.mount_rpy", self.mount_rpy, 3)))


@dataclass(frozen=True)
class RobotSpec:
    """The robot of a task: give exactly one of ``urdf``, ``urdf_text`` or ``arm``.

    Attributes:
        end_effector: End-effector frame name (a link or a fixed joint).
        urdf: A URDF file: the whole robot (its root link is the satellite
            base), or the arm alone when ``base`` is given.
        urdf_text: The same as URDF XML text (mesh paths absolute, or
            ``package://`` found through example-robot-data).
        arm: An example-robot-data robot name (``"ur5"``); needs ``base``.
        base: The bus to mount the arm on, or None if the URDF has its base.
        controlled_axes: Base attitude axes held fixed, a subset of ``"xyz"``.
        joints: Planned joints (None: every movable joint); the others are locked.
        joint_limits: Per-joint (lower, upper) [rad] override, or one pair for all.
        srdf: An SRDF whose ``disable_collisions`` pairs are not checked (None:
            example-robot-data's own for ``arm``, else none).
        max_acceleration: Joint acceleration limit [rad/s^2]: one for every planned
            joint, one per planned joint, or None (the default of
            :data:`hdc_pin.timing.limits.DEFAULT_MAX_ACCELERATION`).
    """

    end_effector: str
    urdf: Path | None = None
    urdf_text: str | None = None
    arm: str | None = None
    base: Bus | None = None
    controlled_axes: str = "xyz"
    joints: tuple[str, ...] | None = None
    joint_limits: tuple[tuple[float, float], ...] | None = None
    srdf: Path | None = None
    max_acceleration: float | tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        given = [name for name in ("urdf", "urdf_text", "arm") if getattr(self, name) is not None]
        if len(given) != 1:
            raise ScenarioError("robot", "give exactly one of robot.urdf (a file) or robot.arm (an example-robot-data name)")
        if self.arm is not None and self.base is None:
            raise ScenarioError("robot.base", "robot.arm needs a [robot.base] table (mass, size) to mount it on")
        if not isinstance(self.end_effector, str) or not self.end_effector:
            raise ScenarioError("robot.end_effector", f"must be a non-empty string, got {self.end_effector!r}")
        if self.urdf is not None:
            object.__setattr__(self, "urdf", Path(self.urdf).resolve())
        if self.srdf is not None:
            object.__setattr__(self, "srdf", Path(self.srdf).resolve())
        if self.joints is not None:
            object.__setattr__(self, "joints", tuple(self.joints))
        if self.joint_limits is not None:
            pairs = tuple((float(lo), float(hi)) for lo, hi in self.joint_limits)
            for i, (lo, hi) in enumerate(pairs):
                if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
                    raise ScenarioError("robot.joint_limits_deg", f"pair {i} must be finite numbers with lower < upper: {lo}, {hi}")
            object.__setattr__(self, "joint_limits", pairs)
        if self.max_acceleration is not None:
            object.__setattr__(self, "max_acceleration", check_max_acceleration("robot.max_acceleration", self.max_acceleration))

    @property
    def srdf_path(self) -> Path | None:
        """The SRDF whose pairs are not checked: ``srdf``, else example-robot-data's for ``arm``."""
        if self.srdf is not None:
            return self.srdf
        return example_robot_srdf(self.arm) if self.arm is not None else None


def robot_urdf_text(spec: RobotSpec) -> tuple[str, Path | None, str]:
    """The URDF of a robot: ``(XML text, the file it is, or None if composed or given as text, a name for messages)``.

    A robot with a ``base`` is composed in memory (the arm mounted on the bus,
    mesh paths made absolute); nothing is written.

    Raises:
        ModelError: A missing or unreadable URDF file.
        ScenarioError: An unknown example-robot-data name.
    """
    if spec.urdf_text is not None:
        source = "robot.urdf_text"
        arm_file = None
    else:
        arm_file = spec.urdf if spec.urdf is not None else example_robot_urdf(spec.arm)
        source = str(arm_file)
        if not arm_file.is_file():
            raise ModelError(source, "URDF file not found")
    if spec.base is None:
        if arm_file is None:
            return spec.urdf_text, None, source
        try:
            return arm_file.read_text(encoding="utf-8-sig"), arm_file, source
        except (OSError, UnicodeDecodeError) as e:
            raise ModelError(source, f"cannot read the URDF ({e})") from None
    base = spec.base
    text = compose_satellite_xml(
        arm_file if arm_file is not None else spec.urdf_text,
        mass=base.mass,
        size=base.size,
        mount_xyz=base.mount_xyz,
        mount_rpy=base.mount_rpy,
        inertia=base.inertia,
    )
    return text, None, f"{source} on [robot.base]"


def load_robot(spec: RobotSpec) -> FloatingArm:
    """The floating arm of a robot spec (see :func:`hdc_pin.model.load_floating_arm`)."""
    text, path, source = robot_urdf_text(spec)
    return load_floating_arm(
        path,
        spec.end_effector,
        spec.controlled_axes,
        joints=spec.joints,
        joint_limits=spec.joint_limits,
        urdf_text=text,
        source=source,
    )
