"""URDF text: an arm mounted on a box-shaped satellite bus, and checks of a URDF.

:func:`compose_satellite_xml` returns the URDF of an arm mounted on a bus:
the base link ``satellite`` is the root (its frame at the bus CoM, so the
world frame of a plan has its origin at the bus CoM) and the arm's root link
is attached to it by the fixed joint ``satellite_mount`` at the mount pose.
Mesh paths of the arm are made absolute (``package://`` resolved against the
arm's parent folders, which finds example-robot-data's meshes), so the text
works from wherever it is written. The composition edits the arm's XML tree
(two elements inserted, mesh file names rewritten) and keeps everything
else of the file as it is, every number and every element Pinocchio or
another tool may read (``<mimic>``, ``<transmission>``, ``<gazebo>``).
yourdfpy's writer does not: it writes the roll-pitch-yaw of each pose back
from a rotation matrix (a yaw of ``-pi`` comes back as ``+pi``) and leaves
out ``<mimic>``, ``<calibration>`` and ``<safety_controller>``.

:func:`check_urdf` reads a URDF with yourdfpy and refuses what Pinocchio
accepts silently or reports poorly (non-finite or negative masses,
non-finite inertias, degenerate joint axes, a link with two parents, closed
loops, several roots); it returns the facts a model loader needs (mimic
relations, total mass).
"""

from __future__ import annotations

import io
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from .exceptions import ModelError, ScenarioError

if TYPE_CHECKING:
    import yourdfpy
from .files import write_atomically

#: Name of the base link and of the joint that mounts the arm on it.
BASE_LINK = "satellite"
MOUNT_JOINT = "satellite_mount"
#: Joint types whose axis Pinocchio uses.
_AXIS_JOINTS = ("revolute", "continuous", "prismatic", "planar")

def _urdf_subpath(loader) -> str:
    return os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)


def example_robot_aliases() -> dict[str, str]:
    """Names example-robot-data gives another robot's URDF: ``{alias: the robot whose URDF it is}``.

    Its ``ROBOTS`` table maps some names to a file of another robot (``"ur3"``
    to the UR5's ``ur5_robot.urdf``; ``"talos_legs"`` to ``talos_reduced.urdf``,
    which its loader then reduces, a step hdc-pin does not take: it reads the
    URDF only). Of the names that share one URDF file, the file belongs to
    the longest one its name starts with; the others are aliases. Names that
    share a file none of them names are left alone.
    """
    from example_robot_data.robots_loader import ROBOTS

    by_file: dict[str, list[str]] = {}
    for name, loader in ROBOTS.items():
        by_file.setdefault(_urdf_subpath(loader), []).append(name)
    aliases = {}
    for sub, names in by_file.items():
        stem = Path(sub).stem.lower()
        owners = [n for n in names if stem.startswith(n.lower())]
        if len(names) > 1 and owners:
            owner = max(owners, key=len)
            aliases.update({n: owner for n in names if n != owner})
    return aliases


def example_robot_names() -> list[str]:
    """Names of the robots example-robot-data can load, aliases of another robot's URDF left out."""
    from example_robot_data.robots_loader import ROBOTS

    aliases = example_robot_aliases()
    return sorted(name for name in ROBOTS if name not in aliases)


def example_robot_urdf(name: str) -> Path:
    """Path of an example-robot-data URDF by robot name (e.g. ``"ur5"``).

    Raises:
        ScenarioError: Unknown name (the message lists the known ones), or an
            alias of another robot's URDF (:func:`example_robot_aliases`; the
            message names the file and the robot it belongs to).
    """
    from example_robot_data.robots_loader import ROBOTS
    from example_robot_data.utils import getModelPath

    if name not in ROBOTS:
        raise ScenarioError("robot.arm", f"unknown example-robot-data arm {name!r}; known: {', '.join(example_robot_names())}")
    sub = _urdf_subpath(ROBOTS[name])
    owner = example_robot_aliases().get(name)
    if owner is not None:
        similar = [n for n in example_robot_names() if name in n and n != owner]
        hint = f"; example-robot-data names with {name!r} in them: {', '.join(similar)}" if similar else ""
        raise ScenarioError(
            "robot.arm",
            f"{name!r} is not a robot of its own in example-robot-data: it loads {sub}, the URDF of {owner!r}; "
            f"write arm = {owner!r} for that robot, or urdf = \"...\" for a file of your own{hint}",
        )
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


# -- composing ---------------------------------------------------------------------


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


def _is_text(urdf: str | os.PathLike) -> bool:
    return isinstance(urdf, str) and urdf.lstrip("\ufeff \t\r\n").startswith("<")  # a UTF-8 BOM may lead


def _read_xml(urdf: str | os.PathLike, source: str, what: str, label: str = "") -> ET.Element:
    """The ``<robot>`` element of URDF text or a file, parsed strictly (``label`` prefixes an XML error)."""
    try:
        root = ET.fromstring(urdf) if _is_text(urdf) else ET.parse(urdf).getroot()
    except OSError as e:
        raise ModelError(source, f"{what} ({e})") from e
    except ET.ParseError as e:
        raise ModelError(source, f"{what} ({label}{e})") from e
    if root.tag != "robot":
        raise ModelError(source, f"{what}: root element is <{root.tag}>, expected <robot>")
    return root


def relocatable_urdf_text(urdf_text: str, folder: Path) -> str:
    """URDF text that names the same mesh files from any folder: relative (and ``file://``) mesh
    paths made absolute against ``folder``, the URDF's own folder; ``package://`` names kept.

    The text is returned unchanged when it names no relative mesh (or is not XML).
    """
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError:
        return urdf_text
    meshes = [m for m in root.iter("mesh") if m.get("filename") and "://" not in m.get("filename", "").removeprefix("file://")]
    meshes = [m for m in meshes if m.get("filename").startswith("file://") or not Path(m.get("filename")).is_absolute()]
    if not meshes:
        return urdf_text
    for mesh in meshes:
        mesh.set("filename", _resolve_mesh(mesh.get("filename"), Path(folder).resolve(), ()))
    return ET.tostring(root, encoding="unicode") + "\n"


def mesh_files(urdf_text: str, folder: Path | None) -> list[Path]:
    """The mesh files a URDF names (relative ones against ``folder``; ``package://`` names left out)."""
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError:
        return []
    meshes = []
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("file://"):
            name = name[len("file://") :]
        if not name or "://" in name:
            continue
        path = Path(name)
        if not path.is_absolute():
            if folder is None:
                continue
            path = folder / path
        meshes.append(path)
    return meshes


def compose_satellite_xml(
    arm_urdf: str | os.PathLike,
    *,
    mass: float,
    size: Sequence[float],
    mount_xyz: Sequence[float] = (0.0, 0.0, 0.0),
    mount_rpy: Sequence[float] = (0.0, 0.0, 0.0),
    inertia: Sequence[float] | None = None,
    source: str | None = None,
) -> str:
    """URDF XML text of ``arm_urdf`` mounted on a box bus (see the module docstring).

    The bus's mass, size and inertia are written with 6 significant digits
    and the mount pose with 12; the arm's numbers are kept as its file has them.

    Args:
        arm_urdf: The arm's URDF file, or its XML text (a ``str`` starting
            with ``<``; relative mesh paths are then taken from the current
            folder and ``package://`` names kept). Its root link is attached to the bus.
        mass: Bus mass [kg] (> 0).
        size: Box size (x, y, z) [m] (> 0).
        mount_xyz: Arm root position in the bus frame (bus CoM) [m].
        mount_rpy: Arm root orientation, roll-pitch-yaw [rad].
        inertia: Optional (ixx, iyy, izz) [kg m^2]; default the solid box's.
        source: Name of the arm in error messages (default: its path, or ``"URDF text"``).

    Raises:
        ScenarioError: Non-positive mass or size.
        ModelError: Unreadable or malformed arm URDF, not exactly one root
            link, or an arm that already has a link ``satellite`` or a joint ``satellite_mount``.
    """
    if not mass > 0:
        raise ScenarioError("robot.base.mass", f"must be > 0, got {mass!r}")
    if len(size) != 3 or not all(s > 0 for s in size):
        raise ScenarioError("robot.base.size", f"must be three sizes > 0, got {list(size)!r}")
    if _is_text(arm_urdf):
        source = source or "URDF text"
        urdf_dir, package_roots = Path.cwd(), []
    else:
        arm_urdf = Path(arm_urdf).resolve()
        source = source or str(arm_urdf)
        urdf_dir, package_roots = arm_urdf.parent, [p.parent for p in arm_urdf.parents][:6]
    robot = _read_xml(arm_urdf, source, "cannot read arm URDF")
    links = [link.get("name") for link in robot.findall("link")]
    joints = [joint.get("name") for joint in robot.findall("joint")]
    if BASE_LINK in links or MOUNT_JOINT in joints:
        raise ModelError(source, f"the arm already has a link {BASE_LINK!r} or a joint {MOUNT_JOINT!r}")
    children = {j.find("child").get("link") for j in robot.findall("joint") if j.find("child") is not None}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise ModelError(source, f"expected one root link, found {roots}")
    for mesh in robot.iter("mesh"):
        mesh.set("filename", _resolve_mesh(mesh.get("filename", ""), urdf_dir, package_roots))

    ixx, iyy, izz = inertia if inertia is not None else _box_inertia(mass, size)
    dims = " ".join(f"{s:g}" for s in size)
    base = ET.fromstring(
        f"""<link name="{BASE_LINK}">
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
        f"""<joint name="{MOUNT_JOINT}" type="fixed">
  <parent link="{BASE_LINK}"/><child link="{roots[0]}"/><origin xyz="{xyz}" rpy="{rpy}"/>
</joint>"""
    )
    robot.insert(0, joint)
    robot.insert(0, base)
    return ET.tostring(robot, encoding="unicode", xml_declaration=True) + "\n"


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
    """Write the URDF of ``arm_urdf`` mounted on a box bus (:func:`compose_satellite_xml`) and return its path.

    Raises:
        ScenarioError: Non-positive mass or size.
        ModelError: Unreadable arm URDF.
    """
    text = compose_satellite_xml(arm_urdf, mass=mass, size=size, mount_xyz=mount_xyz, mount_rpy=mount_rpy, inertia=inertia)
    out_path = Path(out_path)
    write_atomically(out_path, text)
    return out_path.resolve()


# -- checking ----------------------------------------------------------------------


@dataclass(frozen=True)
class UrdfSummary:
    """What :func:`check_urdf` found: the facts a model loader needs.

    Attributes:
        root_link: Name of the one root link.
        total_mass: Sum of the link masses [kg].
        mimic: ``{mimic joint: joint it follows}`` (read-only).
        movable_joints: Names of the joints that are not fixed (mimic joints
            included), in file order.
    """

    root_link: str
    total_mass: float
    mimic: Mapping[str, str] = field(hash=False)
    movable_joints: tuple[str, ...]


def check_urdf(urdf: str | bytes | os.PathLike | yourdfpy.URDF | yourdfpy.Robot, source: str) -> UrdfSummary:
    """Check a URDF for what Pinocchio accepts silently or reports poorly.

    Rejects (each reason names the link or joint):

    * a link mass that is NaN, infinite or negative;
    * an inertia entry (ixx, ixy, ixz, iyy, iyz, izz) that is NaN or infinite;
    * an axis of a revolute, continuous, prismatic or planar joint that is
      zero or not finite (fixed and floating joints do not use theirs);
    * two links or two joints of one name, a joint naming a link that does
      not exist, a mimic joint following a joint that does not exist;
    * a link that is the child of two joints, a closed kinematic loop, and
      more than one root link (a URDF is a tree).

    Args:
        urdf: URDF XML text (``bytes``, or a ``str`` starting with ``<``), a
            URDF file (any other ``str`` or a path), or a yourdfpy model
            (``URDF`` or its ``Robot``).
        source: What the URDF is called in the errors (e.g. its file name).

    Returns:
        The root link, total mass, mimic relations and movable joints.

    Raises:
        ModelError: ``ModelError(source, reason)`` with a one-line reason.
    """
    robot = _robot_of(urdf, source)
    for link in robot.links:
        inertial = link.inertial
        if inertial is None:
            continue
        if inertial.mass is not None and not (math.isfinite(inertial.mass) and inertial.mass >= 0):
            raise ModelError(source, f"link {link.name!r} has mass {float(inertial.mass)!r} kg (must be finite and >= 0)")
        if inertial.inertia is not None:
            matrix = np.asarray(inertial.inertia, dtype=float)
            for name, (i, j) in zip(("ixx", "ixy", "ixz", "iyy", "iyz", "izz"), ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
                if not math.isfinite(matrix[i, j]):
                    raise ModelError(source, f"link {link.name!r} has inertia {name}={float(matrix[i, j])!r} (must be finite)")
    for joint in robot.joints:
        if joint.type in _AXIS_JOINTS and joint.axis is not None:
            axis = np.asarray(joint.axis, dtype=float)
            if not np.all(np.isfinite(axis)):
                raise ModelError(source, f"joint {joint.name!r} has a non-finite axis {axis.tolist()}")
            if not np.any(axis):
                raise ModelError(source, f"joint {joint.name!r} has a zero axis {axis.tolist()}")

    link_names = [link.name for link in robot.links]
    joint_names = [joint.name for joint in robot.joints]
    for kind, names in (("links", link_names), ("joints", joint_names)):
        seen: set[str] = set()
        for name in names:
            if name in seen:
                raise ModelError(source, f"two {kind} are named {name!r}")
            seen.add(name)
    known = set(link_names)
    parent_joint: dict[str, yourdfpy.Joint] = {}
    for joint in robot.joints:
        for role, name in (("parent", joint.parent), ("child", joint.child)):
            if name not in known:
                raise ModelError(source, f"joint {joint.name!r} has {role} link {name!r}, which the URDF does not have")
        if joint.child in parent_joint:
            first = parent_joint[joint.child].name
            raise ModelError(source, f"link {joint.child!r} is the child of two joints ({first!r} and {joint.name!r}): a closed kinematic loop")
        parent_joint[joint.child] = joint
        if joint.mimic is not None and joint.mimic.joint not in joint_names:
            raise ModelError(source, f"joint {joint.name!r} mimics joint {joint.mimic.joint!r}, which the URDF does not have")

    if not link_names:
        raise ModelError(source, "the URDF has no link")
    roots = [name for name in link_names if name not in parent_joint]
    if len(roots) > 1:
        raise ModelError(source, f"more than one root link: {', '.join(map(repr, roots))} (a URDF is one tree)")
    reached = set(roots)
    frontier = list(roots)
    children: dict[str, list[str]] = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint.child)
    while frontier:
        for child in children.get(frontier.pop(), []):
            if child not in reached:
                reached.add(child)
                frontier.append(child)
    unreached = [name for name in link_names if name not in reached]
    if unreached:  # every link has one parent, so following parents from here runs into the loop
        loop, link = [], unreached[0]
        while link not in loop:
            loop.append(link)
            link = parent_joint[link].parent
        loop = loop[loop.index(link) :]
        joints = ", ".join(repr(parent_joint[name].name) for name in loop)
        raise ModelError(source, f"closed kinematic loop through links {', '.join(map(repr, loop))} (joints {joints})")

    masses = [link.inertial.mass for link in robot.links if link.inertial is not None and link.inertial.mass is not None]
    return UrdfSummary(
        root_link=roots[0],
        total_mass=math.fsum(masses),
        mimic=MappingProxyType({joint.name: joint.mimic.joint for joint in robot.joints if joint.mimic is not None}),
        movable_joints=tuple(joint.name for joint in robot.joints if joint.type != "fixed"),
    )


def _robot_of(urdf, source: str) -> yourdfpy.Robot:
    """The yourdfpy ``Robot`` of any input :func:`check_urdf` accepts (strict XML parse first:
    yourdfpy alone would go on with what a recovering parser makes of a broken file)."""
    import yourdfpy  # here: it loads trimesh and scipy, a second of start-up the command line does not need

    if isinstance(urdf, yourdfpy.Robot):
        return urdf
    if isinstance(urdf, yourdfpy.URDF):
        return urdf.robot
    if isinstance(urdf, bytes):
        urdf = urdf.decode("utf-8", errors="replace")
    if not _is_text(urdf):
        try:
            urdf = Path(urdf).read_text(encoding="utf-8-sig")
        except (OSError, UnicodeDecodeError) as e:
            raise ModelError(source, f"cannot read the URDF ({e})") from e
    _read_xml(urdf, source, "malformed URDF", "XML: ")
    try:
        loaded = yourdfpy.URDF.load(
            io.BytesIO(urdf.encode("utf-8")),
            build_scene_graph=False,
            load_meshes=False,
            filename_handler=yourdfpy.filename_handler_null,
        )
    except (KeyError, AttributeError, TypeError, ValueError, IndexError) as e:
        raise ModelError(source, f"malformed URDF ({type(e).__name__}: {e})") from e
    return loaded.robot
