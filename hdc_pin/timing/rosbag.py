"""ROS 2 messages of a timed plan: the rosbag2 export (MCAP storage), time stamps, and CDR checks.

Written with the ``rosbags`` library (pure Python; its typestore knows the
standard message types and serialises them to CDR, its writer and reader
handle rosbag2 folders). ``hdc-pin export --format rosbag2 --out DIR``
(:func:`hdc_pin.timing.export.export_plan`) writes a new folder ``DIR``: a
rosbag2 bag of format version 9 (ROS 2 Jazzy and later; Iron and later read
MCAP bags) holding ``metadata.yaml`` and ``DIR.mcap``, with four topics:

``/robot_description`` (``std_msgs/msg/String``)
    One message, the plan's URDF as it is (the composed satellite and arm),
    offered with durability ``transient_local``, reliability ``reliable``,
    history ``keep_last`` depth 1 (as ``robot_state_publisher`` offers it;
    recorded in the metadata's ``offered_qos_profiles``), so a node that
    subscribes late still gets it when the bag is played.
``/joint_trajectory`` (``trajectory_msgs/msg/JointTrajectory``)
    One message, the exported points of the whole plan (every sample, or the
    points ``--point-spacing`` / ``--max-attitude-deviation`` chose): the
    planned joints' positions [rad], velocities [rad/s], accelerations
    [rad/s^2], ``effort`` empty, ``time_from_start`` = the sample time rounded
    to the nanosecond; ``header.stamp`` 0 ("start when received", as the
    ``ros2`` YAML export) and ``header.frame_id`` empty.
``/joint_states`` (``sensor_msgs/msg/JointState``)
    One message per plan sample: the planned joints' position and velocity,
    then the locked joints at their fixed value with velocity 0 (so
    ``robot_state_publisher`` places every link), ``effort`` empty.
``/tf`` (``tf2_msgs/msg/TFMessage``)
    One message per plan sample with one transform, ``world`` ->
    :func:`base_frame_name` (the URDF's root link, the satellite base): the
    predicted base pose, translation [m] and rotation (unit quaternion).
    ``world`` is the base frame at the start of the motion (the system CoM
    is fixed in it).

Time. A sample at plan time ``t`` [s] is stamped (``header.stamp`` and the
bag's log time alike) ``STAMP_ORIGIN_NS + round(t * 1e9)`` [ns]: the motion
starts at :data:`STAMP_ORIGIN_NS`, 2000-01-01T12:00:00 UTC (the nominal
J2000 epoch, 946 728 000 s after the Unix epoch), a fixed origin so that the
same plan gives the same bag, and not 0, which tf2 reads as "the latest
transform". ``/robot_description`` and ``/joint_trajectory`` are logged at
the origin, before the first sample.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import OutputError
from ..files import check_output_file, same_file

if TYPE_CHECKING:
    from .export import Samples

#: Bag time [ns] of the plan's t = 0: 2000-01-01T12:00:00 UTC (nominal J2000), after the Unix epoch.
STAMP_ORIGIN_NS = 946_728_000 * 1_000_000_000
#: The world frame of ``/tf`` (the base frame at the start).
WORLD_FRAME = "world"
#: The ROS distribution whose message definitions (and their type hashes) the bag records.
TYPESTORE = "ROS2_JAZZY"
#: rosbag2 metadata version written (9: ROS 2 Jazzy and later).
BAG_VERSION = 9
TOPICS = {
    "/robot_description": "std_msgs/msg/String",
    "/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/tf": "tf2_msgs/msg/TFMessage",
}
#: History depth offered per topic (reliable; ``/robot_description`` transient-local, the others volatile).
QOS_DEPTH = {"/robot_description": 1, "/joint_trajectory": 10, "/joint_states": 10, "/tf": 100}
_NS = 1_000_000_000


def nanoseconds(t) -> np.ndarray:
    """Times [s] as whole nanoseconds (int64), rounded to the nearest: ROS 2's resolution."""
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def time_from_start(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time [s], rounded to the nanosecond."""
    total = int(nanoseconds(t))
    return total // _NS, total % _NS


def typestore():
    """The ``rosbags`` typestore of :data:`TYPESTORE` (the standard ROS 2 message types)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, TYPESTORE))


def base_frame_name(urdf_text: str) -> str:
    """The URDF's root link: the one link that is no joint's child (the satellite base).

    Raises:
        ValueError: Not exactly one root link.
    """
    import xml.etree.ElementTree as ET

    robot = ET.fromstring(urdf_text)
    links = [link.get("name") for link in robot.findall("link")]
    children = {child.get("link") for joint in robot.findall("joint") for child in joint.findall("child")}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise ValueError(f"the URDF has {len(roots)} root links ({roots}), expected one")
    return roots[0]


# -- messages ---------------------------------------------------------------------------


def _time(store, stamp_ns: int):
    return store.types["builtin_interfaces/msg/Time"](sec=int(stamp_ns // _NS), nanosec=int(stamp_ns % _NS))


def _header(store, stamp_ns: int, frame: str):
    return store.types["std_msgs/msg/Header"](stamp=_time(store, stamp_ns), frame_id=frame)


def _floats(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64)


def joint_trajectory_message(store, points: Samples):
    """The ``trajectory_msgs/msg/JointTrajectory`` of the exported points (see the module docstring)."""
    Point = store.types["trajectory_msgs/msg/JointTrajectoryPoint"]
    Duration = store.types["builtin_interfaces/msg/Duration"]
    rows = []
    for k, t_ns in enumerate(nanoseconds(points.time)):
        rows.append(
            Point(
                positions=_floats(points.positions[k]),
                velocities=_floats(points.velocities[k]),
                accelerations=_floats(points.accelerations[k]),
                effort=_floats([]),
                time_from_start=Duration(sec=int(t_ns // _NS), nanosec=int(t_ns % _NS)),
            )
        )
    return store.types["trajectory_msgs/msg/JointTrajectory"](header=_header(store, 0, ""), joint_names=list(points.joint_names), points=rows)


def joint_state_message(store, stamp_ns: int, names: Sequence[str], position, velocity):
    """A ``sensor_msgs/msg/JointState`` (``effort`` empty) stamped ``stamp_ns`` [ns]."""
    return store.types["sensor_msgs/msg/JointState"](
        header=_header(store, stamp_ns, ""), name=list(names), position=_floats(position), velocity=_floats(velocity), effort=_floats([])
    )


def tf_message(store, stamp_ns: int, child: str, translation, rotation_xyzw):
    """A ``tf2_msgs/msg/TFMessage`` of one transform ``world -> child`` stamped ``stamp_ns`` [ns]."""
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    Quaternion = store.types["geometry_msgs/msg/Quaternion"]
    x, y, z = (float(v) for v in translation)
    qx, qy, qz, qw = (float(v) for v in rotation_xyzw)
    transform = store.types["geometry_msgs/msg/Transform"](translation=Vector3(x=x, y=y, z=z), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))
    stamped = store.types["geometry_msgs/msg/TransformStamped"](header=_header(store, stamp_ns, WORLD_FRAME), child_frame_id=child, transform=transform)
    return store.types["tf2_msgs/msg/TFMessage"](transforms=[stamped])


def _qos(topic: str):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    durability = QosDurability.TRANSIENT_LOCAL if topic == "/robot_description" else QosDurability.VOLATILE
    default = QosTime(0, 0)  # rmw's "default": no deadline, no lifespan, the default lease
    return Qos(QosHistory.KEEP_LAST, QOS_DEPTH[topic], QosReliability.RELIABLE, durability, default, default, QosLiveliness.AUTOMATIC, default, False)


# -- the bag ----------------------------------------------------------------------------


def check_bag_folder(out: str | Path, inputs) -> Path:
    """A bag is written to a new folder: ``out`` must not exist and its parent must take a new entry.

    Raises:
        OutputError: ``out`` exists (a folder or a file: never replaced), or its folder cannot be written.
    """
    out = Path(out)
    for what, source in inputs:
        if same_file(out, source):
            raise OutputError(out, f"is an input file ({what}); it would be overwritten: choose another output name")
    if out.exists() or out.is_symlink():
        raise OutputError(out, "exists: a rosbag2 bag is written to a new folder; remove it or choose another --out")
    check_output_file(out, inputs)
    return out


def write_bag(out: str | Path, points: Samples, states: Samples, locked: dict[str, float], urdf_text: str) -> Path:
    """Write the bag folder ``out`` (see the module docstring): all of it, or nothing.

    The bag is written in a temporary folder beside ``out`` and renamed into place
    when complete (a folder rename is atomic), so ``out`` never holds part of a bag.

    Args:
        out: The new bag folder (checked by :func:`check_bag_folder` first).
        points: The ``/joint_trajectory`` points.
        states: The samples of ``/joint_states`` and ``/tf`` (every plan sample).
        locked: The locked joints and their fixed values [rad or m], appended to ``/joint_states``.
        urdf_text: ``/robot_description``.

    Raises:
        OutputError: The folder cannot be written (nothing is left behind).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    out = Path(out)
    store = typestore()
    child = base_frame_name(urdf_text)
    names = list(states.joint_names) + list(locked)
    fixed = np.array(list(locked.values()), dtype=float)
    rest = np.zeros(len(locked))
    stamps = STAMP_ORIGIN_NS + nanoseconds(states.time)
    staging = None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)  # as every output's folder (hdc_pin.files)
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
        writer = Writer(staging / out.name, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        writer.open()
        try:
            conn = {
                topic: writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=[_qos(topic)])
                for topic, msgtype in TOPICS.items()
            }

            def put(topic: str, stamp: int, message) -> None:
                writer.write(conn[topic], int(stamp), store.serialize_cdr(message, TOPICS[topic]))

            put("/robot_description", STAMP_ORIGIN_NS, store.types["std_msgs/msg/String"](data=urdf_text))
            put("/joint_trajectory", STAMP_ORIGIN_NS, joint_trajectory_message(store, points))
            for k, stamp in enumerate(stamps):
                position = np.concatenate([states.positions[k], fixed])
                velocity = np.concatenate([states.velocities[k], rest])
                put("/joint_states", stamp, joint_state_message(store, int(stamp), names, position, velocity))
                put("/tf", stamp, tf_message(store, int(stamp), child, states.base_position[k], states.base_orientation_xyzw[k]))
        finally:
            writer.close()
        if out.exists() or out.is_symlink():  # appeared while the bag was written: never replaced
            raise OutputError(out, "appeared while the bag was being written; nothing was written")
        os.rename(staging / out.name, out)
    except OSError as e:
        raise OutputError(out, f"cannot write the bag ({e.strerror or e}); nothing was written") from e
    finally:
        if staging is not None:
            with contextlib.suppress(OSError):
                shutil.rmtree(staging)
    return out


# -- messages from YAML (the ros2 export's check) ---------------------------------------


_INTEGER_RANGES = {
    **{f"int{b}": (-(2 ** (b - 1)), 2 ** (b - 1) - 1) for b in (8, 16, 32, 64)},
    **{f"uint{b}": (0, 2**b - 1) for b in (8, 16, 32, 64)},
    "byte": (0, 255),
    "char": (0, 255),
    "octet": (0, 255),
}


def message_from_dict(store, msgtype: str, doc: Any, where: str = ""):
    """A message of ``msgtype`` built from its YAML/JSON form (as ``ros2 topic pub`` reads it), strictly.

    Every field of the type must be given and no other; strings must be strings,
    integers integers within their type's range, floats floats (a YAML ``1`` is no
    float64), booleans booleans; sequences are lists (fixed-size arrays of the
    right length). So a document that converts is a complete, well-typed message.

    Raises:
        ValueError: The first field that is missing, unknown or of the wrong type (named by its path).
    """
    from rosbags.typesys.base import Nodetype

    fields = store.fielddefs[msgtype][1]
    if not isinstance(doc, dict):
        raise ValueError(f"{where or msgtype}: expected a mapping for {msgtype}, got {type(doc).__name__}")
    names = [name for name, _ in fields]
    unknown = sorted(set(doc) - set(names))
    missing = [name for name in names if name not in doc]
    if unknown or missing:
        raise ValueError(f"{where or msgtype}: {msgtype} fields missing {missing}, unknown {unknown}")

    def base(kind: str, value: Any, path: str):
        if kind == "string":
            ok = isinstance(value, str)
        elif kind == "bool":
            ok = isinstance(value, bool)
        elif kind in ("float32", "float64"):
            ok = isinstance(value, float)
        else:
            lo, hi = _INTEGER_RANGES[kind]
            ok = isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi
        if not ok:
            raise ValueError(f"{path}: {value!r} is not a {kind}")
        return value

    def convert(node, value: Any, path: str):
        kind, detail = node
        if kind == Nodetype.BASE:
            return base(detail[0], value, path)
        if kind == Nodetype.NAME:
            return message_from_dict(store, detail, value, path)
        (element, length) = detail
        if not isinstance(value, list) or (kind == Nodetype.ARRAY and len(value) != length):
            raise ValueError(f"{path}: expected a list" + (f" of {length}" if kind == Nodetype.ARRAY else ""))
        items = [convert(element, v, f"{path}[{i}]") for i, v in enumerate(value)]
        if element[0] == Nodetype.BASE and element[1][0] not in ("string", "bool"):
            return np.array(items, dtype=element[1][0])
        return items

    values = {name: convert(node, doc[name], f"{where}.{name}" if where else name) for name, node in fields}
    return store.types[msgtype](**values)
