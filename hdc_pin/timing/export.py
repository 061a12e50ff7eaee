"""Exports of a timed plan for robots and simulators: CSV, ROS 2 YAML, JSON.

Only a plan timed under limits (``hdc-pin retime``, or
``planner.time_scaling = "limits"``) is exported: it is at rest at every
switch, its times increase strictly and it records accelerations. Every
format holds the same samples:

- time ``t`` [s] from the start of the motion;
- joint positions [rad], velocities [rad/s], accelerations [rad/s^2] of the
  planned joints, in the order of ``robot.joints`` (the acceleration of a
  sample is the one of the interval that starts there, :mod:`hdc_pin.timing.retime`);
- the predicted base pose: position [m] and orientation (unit quaternion
  x, y, z, w) of the satellite base frame in the world frame (the base frame
  at the start; the system CoM is fixed in it).

Formats:

``csv``
    ``#`` comment lines (format, joints, units, frames), then a header row and
    one row per sample: ``time``, ``<joint>/position`` ..., ``<joint>/velocity``
    ..., ``<joint>/acceleration`` ..., ``base/x, base/y, base/z, base/qx,
    base/qy, base/qz, base/qw``. Numbers are written with 17 significant
    digits, so they read back to the same doubles.
``ros2``
    ``FILE``: a ``trajectory_msgs/msg/JointTrajectory`` as YAML (``header``,
    ``joint_names``, ``points`` with ``positions``, ``velocities``,
    ``accelerations``, ``effort: []`` and ``time_from_start: {sec, nanosec}``);
    ``<FILE stem>.base.yaml`` next to it: the base pose as a
    ``trajectory_msgs/msg/MultiDOFJointTrajectory`` (one joint, ``base``, in
    ``header.frame_id: world``; ``transforms`` with ``translation`` and
    ``rotation``, empty ``velocities``/``accelerations``). Times are rounded to
    the nanosecond (ROS 2's resolution). Floats always carry a ``.`` or an
    exponent with a mantissa dot, so YAML 1.1 readers (PyYAML, which ROS 2 tools
    use) read them as floats.
``json``
    ``{"format": "hdc-pin-trajectory", "version": 1, "units": {...},
    "frames": {...}, "joint_names", "time", "positions", "velocities",
    "accelerations", "base_position", "base_orientation_xyzw"}``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import PlanFileError, ScenarioError
from ..files import check_output_file, write_output
from ..planfile.format import Plan, load_plan
from ..planfile.read import plan_file_inputs

FORMATS = ("csv", "ros2", "json")
JSON_FORMAT = "hdc-pin-trajectory"
#: Name of the base's track in the multi-DOF trajectory and of the world frame.
BASE_JOINT = "base"
WORLD_FRAME = "world"
UNITS = {
    "time": "s",
    "position": "rad",
    "velocity": "rad/s",
    "acceleration": "rad/s^2",
    "base_position": "m",
    "base_orientation": "unit quaternion x, y, z, w",
}
FRAMES = {
    "world": "the satellite base frame at the start of the motion; the system centre of mass is fixed in it",
    "base_pose": "pose of the satellite base frame in the world frame (predicted from the fixed CoM, attitude held)",
}


@dataclass(frozen=True, eq=False)
class Samples:
    """The samples every export holds (see the module docstring).

    Attributes:
        joint_names: The planned joints.
        time: (N,) [s].
        positions, velocities, accelerations: (N, n) [rad, rad/s, rad/s^2].
        base_position: (N, 3) [m]; base_orientation_xyzw: (N, 4).
    """

    joint_names: tuple[str, ...]
    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    base_position: np.ndarray
    base_orientation_xyzw: np.ndarray


def samples_of_plan(plan: Plan) -> Samples:
    """The samples of a timed plan.

    Raises:
        PlanFileError: The plan has no accelerations (not timed under limits) or
            its times do not increase strictly.
    """
    if plan.joint_accelerations is None:
        raise PlanFileError(
            plan.path, "has no trajectory.joint_accelerations: it is not timed under joint limits; run 'hdc-pin retime' on it first"
        )
    if plan.time.size > 1 and np.any(np.diff(plan.time) <= 0):
        raise PlanFileError(plan.path, "trajectory.time does not increase strictly: a timed trajectory cannot be exported")
    return Samples(
        joint_names=plan.joints,
        time=plan.time,
        positions=plan.joints_path,
        velocities=plan.joint_velocities,
        accelerations=plan.joint_accelerations,
        base_position=plan.base_position,
        base_orientation_xyzw=plan.base_orientation_xyzw,
    )


def base_track_path(out: str | Path) -> Path:
    """Where the ``ros2`` export writes the base's multi-DOF track: ``<stem>.base.yaml`` next to ``out``."""
    out = Path(out)
    return out.with_name(out.stem + ".base.yaml")


def export_plan(plan: Plan | str | Path, fmt: str, out: str | Path) -> list[Path]:
    """Export a timed plan (``hdc-pin export``); returns the files written.

    Raises:
        ScenarioError: Unknown format.
        PlanFileError: A plan that is not timed (see :func:`samples_of_plan`).
        OutputError: An output that cannot be written or would overwrite an input (checked first).
    """
    if fmt not in FORMATS:
        raise ScenarioError("--format", f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    plan = plan if isinstance(plan, Plan) else load_plan(plan)
    samples = samples_of_plan(plan)
    inputs = plan_file_inputs(plan)
    if fmt == "ros2":
        base = base_track_path(out)
        check_output_file(base, inputs + [("the joint trajectory", Path(out))])
        inputs = inputs + [("the base track", base)]
        outputs = {Path(out): ros2_joint_yaml(samples), base: ros2_base_yaml(samples)}
    else:
        outputs = {Path(out): to_csv(samples) if fmt == "csv" else to_json(samples)}
    check_output_file(out, inputs)
    for path, text in outputs.items():
        write_output(path, text, "the export")
    return list(outputs)


# -- CSV --------------------------------------------------------------------------------


def _csv_columns(names: tuple[str, ...]) -> list[str]:
    return (
        ["time"]
        + [f"{j}/{what}" for what in ("position", "velocity", "acceleration") for j in names]
        + [f"base/{c}" for c in ("x", "y", "z", "qx", "qy", "qz", "qw")]
    )


def to_csv(samples: Samples) -> str:
    """The CSV text of the samples (see the module docstring)."""
    buffer = io.StringIO()
    units = ", ".join(f"{k} [{v}]" for k, v in UNITS.items())
    buffer.write(f"# {JSON_FORMAT} version 1 (CSV): joints {', '.join(samples.joint_names)}\n")
    buffer.write(f"# units: {units}\n")
    buffer.write(f"# world frame: {FRAMES['world']}; base/*: {FRAMES['base_pose']}\n")
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(_csv_columns(samples.joint_names))
    table = np.column_stack(
        [samples.time, samples.positions, samples.velocities, samples.accelerations, samples.base_position, samples.base_orientation_xyzw]
    )
    for row in table:
        writer.writerow([f"{x:.17g}" for x in row])
    return buffer.getvalue()


def read_csv(path: str | Path) -> Samples:
    """Read a CSV export back (the inverse of :func:`to_csv`)."""
    lines = [line for line in Path(path).read_text(encoding="utf-8").splitlines() if not line.startswith("#")]
    rows = list(csv.reader(lines))
    header, values = rows[0], np.array(rows[1:], dtype=float)
    n = (len(header) - 8) // 3
    names = tuple(h.rsplit("/", 1)[0] for h in header[1 : 1 + n])
    return Samples(
        joint_names=names,
        time=values[:, 0],
        positions=values[:, 1 : 1 + n],
        velocities=values[:, 1 + n : 1 + 2 * n],
        accelerations=values[:, 1 + 2 * n : 1 + 3 * n],
        base_position=values[:, 1 + 3 * n : 4 + 3 * n],
        base_orientation_xyzw=values[:, 4 + 3 * n :],
    )


# -- JSON -------------------------------------------------------------------------------


def to_json(samples: Samples) -> str:
    """The JSON text of the samples (see the module docstring)."""
    doc = {
        "format": JSON_FORMAT,
        "version": 1,
        "units": UNITS,
        "frames": FRAMES,
        "joint_names": list(samples.joint_names),
        "time": samples.time.tolist(),
        "positions": samples.positions.tolist(),
        "velocities": samples.velocities.tolist(),
        "accelerations": samples.accelerations.tolist(),
        "base_position": samples.base_position.tolist(),
        "base_orientation_xyzw": samples.base_orientation_xyzw.tolist(),
    }
    return json.dumps(doc, allow_nan=False) + "\n"


def read_json(path: str | Path) -> Samples:
    """Read a JSON export back (the inverse of :func:`to_json`)."""
    doc = json.loads(Path(path).read_text(encoding="utf-8"))
    return Samples(
        joint_names=tuple(doc["joint_names"]),
        **{k: np.asarray(doc[k], dtype=float) for k in ("time", "positions", "velocities", "accelerations", "base_position", "base_orientation_xyzw")},
    )


# -- ROS 2 ------------------------------------------------------------------------------


def yaml_float(x: float) -> str:
    """A float as YAML 1.1 reads it back as the same double (``1e-05`` -> ``1.0e-05``)."""
    text = repr(float(x))
    if not math.isfinite(x):
        raise ValueError(f"not a finite number: {x}")
    mantissa, e, exponent = text.partition("e")
    if "." not in mantissa:
        mantissa += ".0"
    return mantissa + (e + exponent if e else "")


def _yaml_list(values) -> str:
    return "[" + ", ".join(yaml_float(v) for v in values) + "]"


def time_from_start(t: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a time [s], rounded to the nanosecond."""
    total = round(t * 1e9)
    return total // 1_000_000_000, total % 1_000_000_000


def _header(frame: str) -> list[str]:
    return ["header:", "  stamp: {sec: 0, nanosec: 0}", f"  frame_id: '{frame}'"]


def _comment(what: str) -> list[str]:
    return [
        f"# {what} exported by hdc-pin ({JSON_FORMAT} samples)",
        f"# units: {', '.join(f'{k} [{v}]' for k, v in UNITS.items())}",
        f"# world frame: {FRAMES['world']}",
    ]


def ros2_joint_yaml(samples: Samples) -> str:
    """The ``trajectory_msgs/msg/JointTrajectory`` YAML of the samples."""
    lines = _comment("trajectory_msgs/msg/JointTrajectory") + _header("")
    lines.append("joint_names: [" + ", ".join(f"'{j}'" for j in samples.joint_names) + "]")
    lines.append("points:")
    for k, t in enumerate(samples.time):
        sec, nsec = time_from_start(float(t))
        lines += [
            f"- positions: {_yaml_list(samples.positions[k])}",
            f"  velocities: {_yaml_list(samples.velocities[k])}",
            f"  accelerations: {_yaml_list(samples.accelerations[k])}",
            "  effort: []",
            f"  time_from_start: {{sec: {sec}, nanosec: {nsec}}}",
        ]
    return "\n".join(lines) + "\n"


def ros2_base_yaml(samples: Samples) -> str:
    """The ``trajectory_msgs/msg/MultiDOFJointTrajectory`` YAML of the predicted base pose."""
    lines = _comment("trajectory_msgs/msg/MultiDOFJointTrajectory (predicted satellite base pose)") + _header(WORLD_FRAME)
    lines.append(f"joint_names: ['{BASE_JOINT}']")
    lines.append("points:")
    for k, t in enumerate(samples.time):
        sec, nsec = time_from_start(float(t))
        x, y, z = (yaml_float(v) for v in samples.base_position[k])
        qx, qy, qz, qw = (yaml_float(v) for v in samples.base_orientation_xyzw[k])
        lines += [
            f"- transforms: [{{translation: {{x: {x}, y: {y}, z: {z}}}, rotation: {{x: {qx}, y: {qy}, z: {qz}, w: {qw}}}}}]",
            "  velocities: []",
            "  accelerations: []",
            f"  time_from_start: {{sec: {sec}, nanosec: {nsec}}}",
        ]
    return "\n".join(lines) + "\n"


def read_ros2(path: str | Path) -> Samples:
    """Read a ``ros2`` export (the joint trajectory and its base track) back with PyYAML."""
    import yaml

    joint = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    base = yaml.safe_load(base_track_path(path).read_text(encoding="utf-8"))
    points = joint["points"]

    def seconds(p: dict) -> float:
        return p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]

    poses = [p["transforms"][0] for p in base["points"]]
    return Samples(
        joint_names=tuple(joint["joint_names"]),
        time=np.array([seconds(p) for p in points]),
        positions=np.array([p["positions"] for p in points], dtype=float),
        velocities=np.array([p["velocities"] for p in points], dtype=float),
        accelerations=np.array([p["accelerations"] for p in points], dtype=float),
        base_position=np.array([[t["translation"][c] for c in "xyz"] for t in poses], dtype=float),
        base_orientation_xyzw=np.array([[t["rotation"][c] for c in "xyzw"] for t in poses], dtype=float),
    )
