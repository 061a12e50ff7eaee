"""Exports of a timed plan for robots and simulators: CSV, ROS 2 YAML, JSON.

Only a plan timed under limits (``hdc-pin retime``, or
``planner.time_scaling = "limits"``) is exported: it is at rest at every
switch, its times increase strictly, it records accelerations and the
limits it was timed under (``robot.acceleration_limits``, and the URDF's
velocity limits), and its samples hold them, checked as ``hdc-pin verify``
does (:func:`hdc_pin.verify.rate_limit_report`): the velocity column, the
positions' own mean velocity between samples, the acceleration column and
the velocities' differences between samples all within the limits, and its
segment records agree with its samples (:func:`hdc_pin.verify.segment_mismatches`).
The columns a file carries cannot hide a motion its positions make. Every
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
    The first line is the header (units in the column names, so
    ``pandas.read_csv`` and spreadsheets read it as it is), then one row per
    sample: ``time_s``, ``<joint>_position_rad`` ..., ``<joint>_velocity_rad_s``
    ..., ``<joint>_acceleration_rad_s2`` ..., ``base_x_m, base_y_m, base_z_m,
    base_qx, base_qy, base_qz, base_qw``. No comment lines: the frames are
    those of the JSON export (``frames``) and docs/formats.md. Numbers are
    written with 17 significant digits, so they read back to the same doubles.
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
    use) read them as floats. Joint names are YAML single-quoted strings
    (a ``'`` doubled); a name a ROS message cannot carry (empty, or holding a
    control character, which YAML folds) is refused. Both files are written,
    or neither (:func:`hdc_pin.files.write_outputs_together`); an existing
    ``<stem>.base.yaml`` is replaced only if it is a base track hdc-pin wrote.
``json``
    ``{"format": "hdc-pin-trajectory", "version": 1, "units": {...},
    "frames": {...}, "joint_names", "time", "positions", "velocities",
    "accelerations", "base_position", "base_orientation_xyzw"}``.
``rosbag2``
    ``DIR``, a new folder: a ROS 2 bag with MCAP storage holding
    ``/robot_description``, ``/joint_trajectory`` (the points), and
    ``/joint_states`` and ``/tf`` at every sample (:mod:`hdc_pin.timing.rosbag`).

The points. A ``joint_trajectory_controller`` interpolates between the points
it is given, and any interpolation that leaves the primitives' curves turns
the base (:mod:`hdc_pin.timing.interpolation`). Every export is checked: its
points are replayed as the controller would (``interpolation``, default
``quintic``, the spline it uses on points with positions, velocities and
accelerations; at ``rate``, default 100 Hz) and the attitude deviation must
stay within ``bound`` [rad] (default 1e-6). The points are every sample, or
with ``spacing`` [s] the samples :func:`~hdc_pin.timing.interpolation.point_indices`
picks, or with only ``bound`` given the sparsest spacing that holds it
(:func:`~hdc_pin.timing.interpolation.choose_spacing`). The CSV, JSON and
YAML files and the bag's ``/joint_trajectory`` hold the points; the bag's
``/joint_states`` and ``/tf`` every sample.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import OutputError, PlanFileError, ScenarioError
from ..files import check_output_file, write_outputs_together
from ..planfile.format import Plan, load_plan
from ..planfile.read import arm_of_plan, plan_file_inputs, require_timed
from ..timing.limits import require_velocity_limits
from ..verify import rate_limit_report, refuse_mismatches
from .interpolation import (
    DEFAULT_INTERPOLATION,
    DEFAULT_MAX_DEVIATION,
    DEFAULT_RATE,
    SpacingChoice,
    check_interpolation,
    choose_spacing,
    evaluate_spacing,
)
from .rosbag import check_bag_folder, time_from_start, write_bag

FORMATS = ("csv", "ros2", "json", "rosbag2")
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

    def select(self, indices: np.ndarray) -> Samples:
        """The samples at ``indices`` (the exported points)."""
        return Samples(
            joint_names=self.joint_names,
            **{k: getattr(self, k)[indices] for k in ("time", "positions", "velocities", "accelerations", "base_position", "base_orientation_xyzw")},
        )


def samples_of_plan(plan: Plan) -> Samples:
    """The samples of a timed plan, checked against its limits (see the module docstring).

    Raises:
        PlanFileError: The plan has no accelerations or no ``robot.acceleration_limits``
            (not timed under limits), its times do not increase strictly, its
            samples break its limits, or its segment records disagree with them.
        ModelError: A planned joint without a URDF velocity limit.
    """
    require_timed(plan)
    arm = arm_of_plan(plan)
    require_velocity_limits(arm, str(plan.urdf_path))
    report = rate_limit_report(plan, arm)
    if not report["rate_limits_held"]:
        ratios = {
            "velocity": report["joint_velocity_limit_ratio"],
            "velocity from the positions": report["joint_velocity_limit_ratio_from_positions"],
            "acceleration": report["joint_acceleration_limit_ratio"],
        }
        worst = ", ".join(f"{k} {v:.4g}" for k, v in ratios.items() if v is not None and v > 1)
        jumps = f", {report['joint_velocity_jumps']} velocity jumps" if report["joint_velocity_jumps"] else ""
        raise PlanFileError(
            plan.path, f"its samples break its joint limits (largest ratio to the limit: {worst or 'none'}{jumps}); 'hdc-pin verify' fails it"
        )
    refuse_mismatches(plan, arm)  # segment records that disagree with the samples (a tampered tau)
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


@dataclass(frozen=True)
class Density:
    """How dense the exported points must be (see the module docstring).

    Attributes:
        spacing: Point spacing [s] (None: every sample, or the sparsest that holds ``bound``
            when ``bound`` is given).
        bound: Largest attitude deviation of the controller's replay [rad] (None: the default 1e-6,
            and then without ``spacing`` every sample is exported).
        interpolation: ``linear``, ``cubic`` or ``quintic``.
        rate: Controller rate [Hz].
    """

    spacing: float | None = None
    bound: float | None = None
    interpolation: str = DEFAULT_INTERPOLATION
    rate: float = DEFAULT_RATE

    def check(self) -> None:
        """Refuse values that are not numbers in range (before any work).

        Raises:
            ScenarioError: Naming the option.
        """
        check_interpolation(self.interpolation, self.rate, 0.0)
        if self.spacing is not None and not (math.isfinite(self.spacing) and self.spacing > 0):
            raise ScenarioError("--point-spacing", f"must be a finite number > 0 [s], got {self.spacing}")
        if self.bound is not None and not (math.isfinite(self.bound) and self.bound >= 0):
            raise ScenarioError("--max-attitude-deviation", f"must be a finite number >= 0 [rad], got {self.bound}")


@dataclass(frozen=True)
class Export:
    """Result of :func:`export_trajectory`: the files written, the points chosen and what they were checked with."""

    files: list[Path]
    choice: SpacingChoice
    density: Density
    bound: float


def export_plan(plan: Plan | str | Path, fmt: str, out: str | Path, density: Density | None = None) -> list[Path]:
    """Export a timed plan (``hdc-pin export``); returns the files written (see :func:`export_trajectory`)."""
    return export_trajectory(plan, fmt, out, density).files


def export_trajectory(plan: Plan | str | Path, fmt: str, out: str | Path, density: Density | None = None) -> Export:
    """Export a timed plan (``hdc-pin export``): choose its points, check them, write the files.

    Raises:
        ScenarioError: Unknown format, a bad density option.
        PlanFileError: A plan that is not timed (see :func:`samples_of_plan`), or whose points
            turn the base by more than the bound under the controller's interpolation.
        OutputError: An output that cannot be written or would overwrite an input (checked first).
    """
    if fmt not in FORMATS:
        raise ScenarioError("--format", f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    density = density or Density()
    density.check()
    plan = plan if isinstance(plan, Plan) else load_plan(plan)
    samples = samples_of_plan(plan)
    check_interpolation(density.interpolation, density.rate, float(samples.time[-1] - samples.time[0]))
    inputs = plan_file_inputs(plan)
    if fmt in ("ros2", "rosbag2"):
        check_joint_names(samples.joint_names, plan.path)
    if fmt == "ros2":
        base = base_track_path(out)
        check_output_file(base, inputs + [("the joint trajectory", Path(out))])
        _check_base_track_free(base)
        check_output_file(out, inputs + [("the base track", base)])
    elif fmt == "rosbag2":
        check_bag_folder(out, inputs)
    else:
        check_output_file(out, inputs)
    arm = arm_of_plan(plan)
    choice, bound = _points(plan, arm, samples, density)
    points = samples.select(choice.points)
    if fmt == "rosbag2":
        write_bag(out, points, samples, dict(arm.locked_joints), arm.urdf_text)
        return Export([Path(out)], choice, density, bound)
    if fmt == "ros2":
        outputs = {Path(out): ros2_joint_yaml(points), base: ros2_base_yaml(points)}
    else:
        outputs = {Path(out): to_csv(points) if fmt == "csv" else to_json(points)}
    write_outputs_together(outputs, "the export")
    return Export(list(outputs), choice, density, bound)


def _points(plan: Plan, arm, samples: Samples, density: Density) -> tuple[SpacingChoice, float]:
    """The exported points of ``density`` and the bound they hold (see the module docstring).

    Raises:
        PlanFileError: No points hold the bound (even every sample, or the spacing asked for).
    """
    bound = DEFAULT_MAX_DEVIATION if density.bound is None else density.bound
    arrays = (samples.time, samples.positions, samples.velocities, samples.accelerations, plan.segment_index)
    how = f"a {density.interpolation} controller at {density.rate:g} Hz"
    if density.bound is not None and density.spacing is None:
        choice = choose_spacing(arm, *arrays, density.interpolation, density.rate, bound)
        if choice is not None:
            return choice, bound
        choice = evaluate_spacing(arm, *arrays, None, density.interpolation, density.rate)
    else:
        choice = evaluate_spacing(arm, *arrays, density.spacing, density.interpolation, density.rate)
        if choice.deviation <= bound:
            return choice, bound
    which = "every sample as a point" if choice.spacing is None else f"points every {choice.spacing:g} s (--point-spacing)"
    raise PlanFileError(
        plan.path,
        f"with {which}, {how} turns the base by {choice.deviation:.3g} rad, more than the bound {bound:g} rad "
        "(--max-attitude-deviation); choose a smaller --point-spacing, a higher --rate or a looser bound",
    )


def _check_base_track_free(base: Path) -> None:
    """An existing ``<stem>.base.yaml`` is replaced only if it is a base track written by hdc-pin.

    Raises:
        OutputError: It is another file (it would be lost).
    """
    if not base.exists():
        return
    try:
        with open(base, "rb") as f:
            head = f.read(len(BASE_TRACK_MARK) + 2)
    except OSError as e:
        raise OutputError(base, f"cannot read the existing base track ({e.strerror or e})") from None
    if not head.startswith(BASE_TRACK_MARK):
        raise OutputError(
            base, "exists and is not a base track written by hdc-pin: the ros2 export would replace it; move it or choose another --out"
        )


# -- CSV --------------------------------------------------------------------------------


#: Suffixes of the joint columns of the CSV export (quantity and unit).
CSV_JOINT_COLUMNS = (("position", "_position_rad"), ("velocity", "_velocity_rad_s"), ("acceleration", "_acceleration_rad_s2"))
#: The base pose columns of the CSV export.
CSV_BASE_COLUMNS = ("base_x_m", "base_y_m", "base_z_m", "base_qx", "base_qy", "base_qz", "base_qw")


def _csv_columns(names: tuple[str, ...]) -> list[str]:
    return ["time_s"] + [f"{j}{suffix}" for _, suffix in CSV_JOINT_COLUMNS for j in names] + list(CSV_BASE_COLUMNS)


def to_csv(samples: Samples) -> str:
    """The CSV text of the samples: the header first, then one row per sample (see the module docstring)."""
    buffer = io.StringIO()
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
    lines = [line for line in Path(path).read_text(encoding="utf-8").splitlines() if not line.startswith("#")]  # older exports
    rows = list(csv.reader(lines))
    header, values = rows[0], np.array(rows[1:], dtype=float)
    n = (len(header) - 8) // 3
    suffix = CSV_JOINT_COLUMNS[0][1]
    names = tuple(h.removesuffix(suffix) if h.endswith(suffix) else h.rsplit("/", 1)[0] for h in header[1 : 1 + n])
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


def yaml_string(text: str) -> str:
    """A YAML single-quoted scalar of ``text`` (a ``'`` is written twice), read back as ``text``."""
    return "'" + text.replace("'", "''") + "'"


def check_joint_names(names, source: str | Path = "robot.joints") -> None:
    """Refuse joint names a ``JointTrajectory`` in YAML cannot carry as they are.

    Raises:
        PlanFileError: An empty name, or one holding a control character (a line break
            or a tab is folded by YAML, so another name would be read back).
    """
    for name in names:
        if not name or any(ord(c) < 32 or 127 <= ord(c) < 160 for c in name) or "\u2028" in name or "\u2029" in name:
            raise PlanFileError(source, f"robot.joints: joint name {name!r} cannot be written to a ROS 2 JointTrajectory (empty or a control character)")


def _yaml_list(values) -> str:
    return "[" + ", ".join(yaml_float(v) for v in values) + "]"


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
    lines.append("joint_names: [" + ", ".join(yaml_string(j) for j in samples.joint_names) + "]")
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


#: The first bytes of every base track hdc-pin writes (how an earlier one is recognised).
BASE_TRACK_MARK = b"# trajectory_msgs/msg/MultiDOFJointTrajectory (predicted satellite base pose) exported by hdc-pin"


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


def read_rosbag2(path: str | Path) -> Samples:
    """Read a ``rosbag2`` export's points back with ``rosbags``: ``/joint_trajectory``, and the base pose of
    the ``/tf`` message stamped at each point's time (each point is a plan sample)."""
    from rosbags.rosbag2 import Reader

    from .rosbag import STAMP_ORIGIN_NS, typestore

    store = typestore()
    poses: dict[int, tuple[list[float], list[float]]] = {}
    with Reader(path) as reader:
        for connection, _, raw in reader.messages():
            message = store.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == "/joint_trajectory":
                trajectory = message
            elif connection.topic == "/tf":
                tf = message.transforms[0]
                stamp = tf.header.stamp.sec * 1_000_000_000 + tf.header.stamp.nanosec - STAMP_ORIGIN_NS
                r, x = tf.transform.rotation, tf.transform.translation
                poses[stamp] = ([x.x, x.y, x.z], [r.x, r.y, r.z, r.w])
    points = trajectory.points
    stamps = [p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec for p in points]
    return Samples(
        joint_names=tuple(trajectory.joint_names),
        time=np.array(stamps, dtype=float) / 1e9,
        positions=np.array([p.positions for p in points], dtype=float),
        velocities=np.array([p.velocities for p in points], dtype=float),
        accelerations=np.array([p.accelerations for p in points], dtype=float),
        base_position=np.array([poses[s][0] for s in stamps], dtype=float),
        base_orientation_xyzw=np.array([poses[s][1] for s in stamps], dtype=float),
    )
