"""Compose a satellite: an arm URDF mounted on a box-shaped base.

The composed URDF has the base link ``satellite`` as its root (its frame at
the base CoM, so the world frame of a plan has its origin at the base CoM)
and the arm's root link attached to it by a fixed joint at the mount pose.
Mesh paths of the arm are made absolute (``package://`` resolved against
example-robot-data's folder) so the file works from wherever it is written.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

from .exceptions import ModelError, ScenarioError
from .planfile import write_atomically


def example_robot_names() -> list[str]:
    """Names of the robots example-robot-data can load."""
    from example_robot_data.robots_loader import ROBOTS

    return sorted(ROBOTS)


def example_robot_urdf(name: str) -> Path:
    """Path of an example-robot-data URDF by robot name (e.g. ``"ur5"``).

    Raises:
        ScenarioError: Unknown name (the message lists the known ones).
    """
    from example_robot_data.robots_loader import ROBOTS
    from example_robot_data.utils import getModelPath

    if name not in ROBOTS:
        raise ScenarioError("robot.arm", f"unknown example-robot-data arm {name!r}; known: {', '.join(sorted(ROBOTS))}")
    loader = ROBOTS[name]
    sub = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    return Path(getModelPath(sub)) / sub


def example_robot_srdf(name: str) -> Path | None:
    """Path of an example-robot-data robot's SRDF, or None if it has none."""
    from example_robot_data.robots_loader import ROBOTS
    from example_robot_data.utils import getModelPath

    loader = ROBOTS[name]
    if not loader.srdf_filename:
        return None
    sub = os.path.join(loader.path, loader.srdf_subpath, loader.srdf_filename)
    path = Path(getModelPath(sub)) / sub
    return path if path.is_file() else None


def _box_inertia(mass: float, size: Sequence[float]) -> tuple[float, float, float]:
    x, y, z = size
    return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)


def _resolve_mesh(filename: str, urdf_dir: Path, package_roots: Sequence[Path]) -> str:
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        for root in package_roots:
            candidate = root / rest
            if candidate.exists():
                return str(candidate.resolve())
        return filename
    if filename.startswith("file://"):
        return filename[len("file://") :]
    path = Path(filename)
    return str(path if path.is_absolute() else (urdf_dir / path).resolve())


def mount_arm_on_box(
    arm_urdf: str | Path,
    out_path: str | Path,
    *,
    mass: float,
    size: Sequence[float],
    mount_xyz: Sequence[float] = (0.0, 0.0, 0.0),
    mount_rpy: Sequence[float] = (0.0, 0.0, 0.0),
    inertia: Sequence[float] | None = None,
) -> Path:
    """Write a URDF of ``arm_urdf`` mounted on a box base and return its path.

    Args:
        arm_urdf: The arm (its root link is attached to the base).
        out_path: Where to write the composed URDF.
        mass: Base mass [kg] (> 0).
        size: Box size (x, y, z) [m] (> 0).
        mount_xyz: Arm root position in the base frame (base CoM) [m].
        mount_rpy: Arm root orientation, roll-pitch-yaw [rad].
        inertia: Optional (ixx, iyy, izz) [kg m^2]; default the solid box's.

    Raises:
        ScenarioError: Non-positive mass or size.
        ModelError: Unreadable arm URDF.
    """
    if not mass > 0:
        raise ScenarioError("robot.base.mass", f"must be > 0, got {mass!r}")
    if len(size) != 3 or not all(s > 0 for s in size):
        raise ScenarioError("robot.base.size", f"must be three sizes > 0, got {list(size)!r}")
    arm_urdf = Path(arm_urdf).resolve()
    try:
        tree = ET.parse(arm_urdf)
    except (OSError, ET.ParseError) as e:
        raise ModelError(str(arm_urdf), f"cannot read arm URDF ({e})") from e
    robot = tree.getroot()
    links = [link.get("name") for link in robot.findall("link")]
    children = {j.find("child").get("link") for j in robot.findall("joint") if j.find("child") is not None}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise ModelError(str(arm_urdf), f"expected one root link, found {roots}")
    package_roots = [p.parent for p in arm_urdf.parents][:6]
    for mesh in robot.iter("mesh"):
        mesh.set("filename", _resolve_mesh(mesh.get("filename", ""), arm_urdf.parent, package_roots))

    ixx, iyy, izz = inertia if inertia is not None else _box_inertia(mass, size)
    dims = " ".join(f"{s:g}" for s in size)
    base = ET.fromstring(
        f"""<link name="satellite">
  <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{mass:g}"/>
    <inertia ixx="{ixx:g}" ixy="0" ixz="0" iyy="{iyy:g}" iyz="0" izz="{izz:g}"/></inertial>
  <visual><geometry><box size="{dims}"/></geometry>
    <material name="satellite_grey"><color rgba="0.78 0.78 0.8 1"/></material></visual>
  <collision><geometry><box size="{dims}"/></geometry></collision>
</link>"""
    )
    xyz = " ".join(f"{v:.12g}" for v in mount_xyz)
    rpy = " ".join(f"{v:.12g}" for v in mount_rpy)
    joint = ET.fromstring(
        f"""<joint name="satellite_mount" type="fixed">
  <parent link="satellite"/><child link="{roots[0]}"/><origin xyz="{xyz}" rpy="{rpy}"/>
</joint>"""
    )
    robot.insert(0, joint)
    robot.insert(0, base)
    out_path = Path(out_path)
    write_atomically(out_path, ET.tostring(robot, encoding="unicode", xml_declaration=True) + "\n")
    return out_path.resolve()
