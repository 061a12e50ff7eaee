"""Plan files (JSON, format ``hdc-pin-plan``, version 1, or 2 compact; documented in docs/formats.md).

A plan holds everything needed to check it without the scenario: the URDF
it was made on (path relative to the plan file), the planned and locked
joints, start, goal, the segments ``(P, T)``, the dense trajectory and a
``result`` block. Files are written atomically (temporary file in the same
folder, then ``os.replace``) and validated on load. A compact file (version 2,
:mod:`hdc_pin.planfile.compact`) holds the trajectory arrays as encoded binary;
it loads to the very same numbers.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import PlanFileError
from ..files import write_output
from ..rollout import Segment, Trajectory
from .compact import COMPACT_VERSION, compact_document, decode_array, is_encoded

FORMAT = "hdc-pin-plan"
VERSION = 1
#: The versions this hdc-pin reads: 1 (the default file) and 2 (compact: encoded trajectory arrays).
VERSIONS = (VERSION, COMPACT_VERSION)
#: ``kind``: a sequence of primitives (absent in files written before it existed) or one continuous path.
KINDS = ("primitives", "continuous")


@dataclass(frozen=True, eq=False)
class Plan:
    """A loaded, validated plan file.

    Attributes:
        path: The plan file.
        data: The whole JSON document.
        urdf_path: Resolved path of ``robot.urdf``.
        end_effector, joints, controlled_axes, locked_joints: From ``robot``.
        joint_limits: (n, 2) [rad] or None when the file has none (use the URDF's).
        disabled_collision_pairs: Link-name pairs whose collisions are not checked
            (the scenario's SRDF ``disable_collisions``; empty if the file has none).
        start: (n,) [rad].
        goal: (3,) world frame [m].
        tolerance: [m].
        segments: The signed ``(P, T)`` segments.
        time, joints_path, joint_velocities, base_position, base_orientation_xyzw,
        end_effector_path, segment_index: The trajectory arrays.
        joint_accelerations: (N, n) [rad/s^2], or None when the file has none
            (only a plan timed under limits has them).
        kind: ``"primitives"`` (segments ``(P, T)``) or ``"continuous"`` (no segments: the
            samples are the path, every joint moving at once; ``planner.kind``).
        goal_joints: (n,) of a joint-configuration goal (``goal.kind = "joints"``) [rad], else None.
        joint_tolerance: Of a joint goal: largest joint error that counts as reached [rad], else None.
            Of a manoeuvre both are its end configuration's.
        base_rpy: (3,) of a manoeuvre (``goal.kind = "base"``): the commanded base orientation
            relative to the start, roll-pitch-yaw [rad], else None.
        base_tolerance: Of a manoeuvre: largest final base orientation error that counts as reached [rad].
        goal_orientation_xyzw: (4,) of a pose goal (``goal.kind = "pose"``): the end-effector frame's
            goal orientation, world frame, unit quaternion (x, y, z, w), else None.
        orientation_tolerance: Of a pose goal: largest final orientation error that counts as reached [rad].
    """

    path: Path
    data: dict
    urdf_path: Path
    end_effector: str
    joints: tuple[str, ...]
    controlled_axes: str
    locked_joints: dict[str, float]
    joint_limits: np.ndarray | None
    disabled_collision_pairs: tuple[tuple[str, str], ...]
    start: np.ndarray
    goal: np.ndarray
    tolerance: float
    segments: tuple[Segment, ...]
    time: np.ndarray
    joints_path: np.ndarray
    joint_velocities: np.ndarray
    base_position: np.ndarray
    base_orientation_xyzw: np.ndarray
    end_effector_path: np.ndarray
    segment_index: np.ndarray
    joint_accelerations: np.ndarray | None = None
    kind: str = "primitives"
    goal_joints: np.ndarray | None = None
    joint_tolerance: float | None = None
    base_rpy: np.ndarray | None = None
    base_tolerance: float | None = None
    goal_orientation_xyzw: np.ndarray | None = None
    orientation_tolerance: float | None = None

    @property
    def goal_kind(self) -> str:
        """``"pose"``, ``"base"`` (a manoeuvre), ``"joints"`` (a joint-configuration goal) or ``"position"`` (an end-effector point)."""
        if self.goal_orientation_xyzw is not None:
            return "pose"
        return "base" if self.base_rpy is not None else "joints" if self.goal_joints is not None else "position"

    @property
    def base_rotation(self) -> np.ndarray | None:
        """Of a manoeuvre: the commanded base orientation (3, 3) (``R = Rz(yaw) Ry(pitch) Rx(roll)``), else None."""
        if self.base_rpy is None:
            return None
        return pin.rpy.rpyToMatrix(*self.base_rpy)

    @property
    def result(self) -> dict:
        """The ``result`` block (may be empty)."""
        return self.data.get("result", {})


def build_plan(
    *,
    plan_path: Path,
    urdf_path: Path,
    end_effector: str,
    joints: Sequence[str],
    controlled_axes: str,
    locked_joints: dict[str, float],
    joint_limits: np.ndarray,
    disabled_collision_pairs: Sequence[tuple[str, str]],
    start: np.ndarray,
    goal: np.ndarray,
    tolerance: float,
    segments: Sequence[Segment],
    primitive_joints: dict[int, Sequence[str]],
    trajectory: Trajectory,
    rollout: dict[str, Any],
    result: dict[str, Any],
    segment_taus: Sequence[float] | None = None,
    rate_limits: dict[str, list[float]] | None = None,
    kind: str = "primitives",
) -> dict:
    """The JSON document of a plan (``robot.urdf`` made relative to the plan's folder).

    A plan timed under limits (:mod:`hdc_pin.timing.retime`) also gives ``segment_taus``
    (each segment's path-parameter span, written as ``segments[].tau``),
    ``rate_limits`` (``robot.velocity_limits`` [rad/s] and
    ``robot.acceleration_limits`` [rad/s^2]) and a trajectory with
    ``joint_accelerations``. A continuous plan (``kind = "continuous"``) has no segments.
    """
    try:
        urdf = os.path.relpath(urdf_path, Path(plan_path).resolve().parent)
    except ValueError:  # another drive on Windows
        urdf = str(urdf_path)
    seg_rows = []
    for k, seg in enumerate(segments):
        i = abs(seg.primitive)
        seg_rows.append(
            {
                "primitive": i,
                "joints": list(primitive_joints[i]) if i else [],
                "direction": (seg.primitive > 0) - (seg.primitive < 0),
                "duration": seg.duration,
                **({"tau": float(segment_taus[k])} if segment_taus is not None else {}),
            }
        )
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "robot": {
            "urdf": urdf,
            "end_effector": end_effector,
            "joints": list(joints),
            "controlled_axes": controlled_axes,
            "locked_joints": dict(locked_joints),
            # null for an unbounded side (continuous joints): JSON has no infinity
            "joint_limits": [[None if not math.isfinite(v) else v for v in pair] for pair in np.asarray(joint_limits).tolist()],
            "disabled_collision_pairs": [list(pair) for pair in disabled_collision_pairs],
        },
        "start": {"joints": np.asarray(start).tolist()},
        "goal": {"position": np.asarray(goal).tolist(), "tolerance": tolerance},
        "segments": seg_rows,
        "rollout": rollout,
        "trajectory": {
            "time": trajectory.time.tolist(),
            "joints": trajectory.joints.tolist(),
            "joint_velocities": trajectory.joint_velocities.tolist(),
            "base_position": trajectory.base_position.tolist(),
            "base_orientation_xyzw": trajectory.base_orientation_xyzw.tolist(),
            "end_effector": trajectory.end_effector.tolist(),
            "segment": trajectory.segment.tolist(),
        },
        "result": result,
    }
    if trajectory.joint_accelerations is not None:
        doc["trajectory"]["joint_accelerations"] = trajectory.joint_accelerations.tolist()
    if rate_limits:
        doc["robot"].update(rate_limits)
    return doc


def write_plan_document(path: str | Path, plan: dict, compact: bool = False) -> None:
    """Write a plan document atomically (strict JSON: no NaN or infinity).

    With ``compact``, the compact encoding (version 2, :func:`~hdc_pin.planfile.compact.compact_document`);
    the document itself is not changed.

    Raises:
        ValueError: The document holds a NaN or an infinity (nothing is written).
        OutputError: The file cannot be written (the target is unchanged).
    """
    if compact:
        plan = compact_document(plan)
    write_output(path, json.dumps(plan, allow_nan=False, separators=(",", ":")) + "\n", "the plan file")


# -- loading -------------------------------------------------------------------


def _get(doc: dict, key: str, kind: type | tuple[type, ...], path: Path) -> Any:
    node: Any = doc
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise PlanFileError(path, f"missing {key}")
        node = node[part]
    if not isinstance(node, kind) or isinstance(node, bool) and kind is not bool:
        raise PlanFileError(path, f"{key} has the wrong type")
    return node


def _array(doc: dict, key: str, shape: tuple[int | None, ...], path: Path) -> np.ndarray:
    compact = doc.get("version") == COMPACT_VERSION and key.startswith("trajectory.")
    raw = _get(doc, key, (list, dict) if compact else list, path)
    if is_encoded(raw):
        a = decode_array(raw, key, path)
    else:
        if not isinstance(raw, list):
            raise PlanFileError(path, f"{key} has the wrong type")
        try:
            a = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            raise PlanFileError(path, f"{key} is not a numeric array of consistent shape") from None
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape)):
        want = "x".join("N" if s is None else str(s) for s in shape)
        raise PlanFileError(path, f"{key} has shape {'x'.join(map(str, a.shape))}, expected {want}")
    if not np.all(np.isfinite(a)):
        raise PlanFileError(path, f"{key} has non-finite values")
    return a


def _is_number(value: Any) -> bool:
    """A JSON number (int or float; a bool is not a number)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _joint_limits(doc: dict, n: int, path: Path) -> np.ndarray:
    """``robot.joint_limits`` (n, 2) [rad]; null stands for an unbounded side."""
    raw = _get(doc, "robot.joint_limits", list, path)
    if len(raw) != n or not all(isinstance(p, list) and len(p) == 2 for p in raw):
        raise PlanFileError(path, f"robot.joint_limits must hold {n} (lower, upper) pairs")
    if not all(v is None or _is_number(v) for p in raw for v in p):
        raise PlanFileError(path, "robot.joint_limits holds a value that is not a number or null")
    try:
        limits = np.array([[(-math.inf, math.inf)[k] if v is None else float(v) for k, v in enumerate(p)] for p in raw])
    except (TypeError, ValueError):
        raise PlanFileError(path, "robot.joint_limits holds a value that is not a number or null") from None
    if np.any(np.isnan(limits)) or np.any(limits[:, 0] >= limits[:, 1]):
        raise PlanFileError(path, "robot.joint_limits needs lower < upper in every pair")
    return limits


def load_plan(path: str | Path) -> Plan:
    """Read and validate a plan file.

    Raises:
        PlanFileError: Missing, truncated or foreign file, not strict JSON
            (``NaN``, ``Infinity``), nested too deeply, another version,
            inconsistent arrays or values (see :func:`parse_plan`), or a URDF
            that no longer exists.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanFileError(path, "plan file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise PlanFileError(path, f"cannot read plan file ({e})") from None
    try:
        doc = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as e:
        raise PlanFileError(path, f"not valid JSON, truncated or corrupt ({e.msg} at line {e.lineno})") from None
    except _NonStrictJSON as e:
        raise PlanFileError(path, f"not strict JSON: {e} is not a number (plan files hold finite numbers)") from None
    except RecursionError:
        raise PlanFileError(path, "not a plan file: JSON nested too deeply") from None
    try:
        return parse_plan(doc, path)
    except RecursionError:  # a deep list inside a key that should hold numbers
        raise PlanFileError(path, "not a plan file: JSON nested too deeply") from None


class _NonStrictJSON(ValueError):
    """A ``NaN``, ``Infinity`` or ``-Infinity`` token: Python's json reads them, strict JSON has none."""


def _refuse_constant(token: str) -> None:
    raise _NonStrictJSON(token)


def parse_plan(doc: Any, path: str | Path) -> Plan:
    """Validate a plan document; ``path`` is where it lives (``robot.urdf`` is relative to it).

    Beyond types and shapes it refuses what would make a check meaningless:
    a version that is not the integer 1 or 2 (encoded trajectory arrays only in 2), non-numeric locked joint values, a
    goal tolerance that is not a finite number > 0, a segment whose direction
    does not go with its primitive (0 with 0 only), joints that move between
    two samples of the same time, and ``trajectory.segment`` entries that are
    not row numbers in order.

    Raises:
        PlanFileError: As :func:`load_plan`.
    """
    path = Path(path)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise PlanFileError(path, f"not an {FORMAT} file")
    version = doc.get("version")
    if type(version) is not int or version not in VERSIONS:  # not 1.0, not true
        raise PlanFileError(path, f"unsupported plan version {version!r} (this hdc-pin reads {' and '.join(map(str, VERSIONS))})")
    kind = doc.get("kind", "primitives")
    if kind not in KINDS:
        raise PlanFileError(path, f"kind must be one of {', '.join(map(repr, KINDS))}, got {kind!r}")

    joints = tuple(_get(doc, "robot.joints", list, path))
    if not joints or not all(isinstance(j, str) for j in joints):
        raise PlanFileError(path, "robot.joints must be a non-empty list of names")
    n = len(joints)
    urdf = Path(_get(doc, "robot.urdf", str, path))
    urdf_path = (urdf if urdf.is_absolute() else path.resolve().parent / urdf).resolve()
    if not urdf_path.is_file():
        raise PlanFileError(path, f"robot.urdf {str(urdf_path)!r} not found")
    locked = _get(doc, "robot.locked_joints", dict, path) if "locked_joints" in doc["robot"] else {}
    for name, value in locked.items():
        if not (_is_number(value) and math.isfinite(value)):
            raise PlanFileError(path, f"robot.locked_joints[{name!r}] must be a finite number, got {value!r}")
    limits = _joint_limits(doc, n, path) if "joint_limits" in doc["robot"] else None
    disabled = _get(doc, "robot.disabled_collision_pairs", list, path) if "disabled_collision_pairs" in doc["robot"] else []
    if not all(isinstance(p, list) and len(p) == 2 and all(isinstance(v, str) for v in p) for p in disabled):
        raise PlanFileError(path, "robot.disabled_collision_pairs must be a list of [link, link] name pairs")

    segments = []
    for k, row in enumerate(_get(doc, "segments", list, path)):
        try:
            primitive, direction, duration = row["primitive"], row["direction"], row["duration"]
        except (KeyError, TypeError):
            raise PlanFileError(path, f"segments[{k}] is malformed") from None
        if not (type(primitive) is int and type(direction) is int and _is_number(duration)):
            raise PlanFileError(path, f"segments[{k}] is malformed (primitive and direction integers, duration a number)")
        if primitive < 0 or direction not in (-1, 0, 1) or not math.isfinite(duration) or duration < 0:
            raise PlanFileError(path, f"segments[{k}] has invalid values")
        if (primitive == 0) != (direction == 0):
            raise PlanFileError(
                path, f"segments[{k}] has invalid values: direction {direction} with primitive {primitive} (0 goes with 0 only)"
            )
        segments.append(Segment(primitive * direction, float(duration)))

    if kind == "continuous" and segments:
        raise PlanFileError(path, f"a continuous plan has no segments, this one has {len(segments)}")
    time = _array(doc, "trajectory.time", (None,), path)
    N = time.size
    if N < 2:
        raise PlanFileError(path, "trajectory needs at least 2 samples")
    if np.any(np.diff(time) < 0):
        raise PlanFileError(path, "trajectory.time decreases")
    joints_path = _array(doc, "trajectory.joints", (N, n), path)
    still = np.flatnonzero((np.diff(time) == 0) & np.any(np.diff(joints_path, axis=0) != 0, axis=1))
    if still.size:  # equal times only at a doubled boundary sample, whose joints are the same
        i = int(still[0])
        raise PlanFileError(path, f"trajectory.joints move in zero time between samples {i} and {i + 1} (t = {float(time[i])!r} s)")
    quaternions = _array(doc, "trajectory.base_orientation_xyzw", (N, 4), path)
    if np.any(np.abs(np.linalg.norm(quaternions, axis=1) - 1.0) > 1e-6):
        raise PlanFileError(path, "trajectory.base_orientation_xyzw holds quaternions that are not unit length")
    segment_index = np.zeros(N, dtype=int)
    if "segment" in doc["trajectory"]:
        raw_index = _array(doc, "trajectory.segment", (N,), path)
        rows = max(1, len(segments))  # a plan without segments has its two samples in "row" 0
        if np.any(raw_index != np.round(raw_index)) or np.any(raw_index < 0) or np.any(raw_index >= rows):
            raise PlanFileError(path, f"trajectory.segment must hold row numbers of segments, 0..{rows - 1}")
        segment_index = raw_index.astype(int)
        if np.any(np.diff(segment_index) < 0):
            raise PlanFileError(path, "trajectory.segment decreases")
    tolerance = _get(doc, "goal.tolerance", (int, float), path)
    if not (math.isfinite(tolerance) and tolerance > 0):
        raise PlanFileError(path, f"goal.tolerance must be a finite number > 0, got {tolerance!r}")
    goal_joints, joint_tolerance = _joint_goal(doc, n, path)
    base_rpy, base_tolerance = _base_goal(doc, path)
    orientation, orientation_tolerance = _pose_goal(doc, path)
    if base_rpy is None and np.any(np.abs(quaternions[:, :3]) > 1e-9):
        raise PlanFileError(path, "trajectory.base_orientation_xyzw turns the base, but the goal is not a manoeuvre (goal.kind = \"base\")")
    return Plan(
        path=path,
        data=doc,
        urdf_path=urdf_path,
        end_effector=_get(doc, "robot.end_effector", str, path),
        joints=joints,
        controlled_axes=_get(doc, "robot.controlled_axes", str, path),
        locked_joints={str(k): float(v) for k, v in locked.items()},
        joint_limits=limits,
        disabled_collision_pairs=tuple((a, b) for a, b in disabled),
        start=_array(doc, "start.joints", (n,), path),
        goal=_array(doc, "goal.position", (3,), path),
        tolerance=float(tolerance),
        segments=tuple(segments),
        time=time,
        joints_path=joints_path,
        joint_velocities=_array(doc, "trajectory.joint_velocities", (N, n), path),
        base_position=_array(doc, "trajectory.base_position", (N, 3), path),
        base_orientation_xyzw=quaternions,
        end_effector_path=_array(doc, "trajectory.end_effector", (N, 3), path),
        segment_index=segment_index,
        joint_accelerations=_array(doc, "trajectory.joint_accelerations", (N, n), path)
        if "joint_accelerations" in doc["trajectory"]
        else None,
        kind=kind,
        goal_joints=goal_joints,
        joint_tolerance=joint_tolerance,
        base_rpy=base_rpy,
        base_tolerance=base_tolerance,
        goal_orientation_xyzw=orientation,
        orientation_tolerance=orientation_tolerance,
    )


#: ``goal.kind``: an end-effector point (absent in files written before joint goals), a joint
#: configuration, or a manoeuvre (the base turned; ``goal.joints`` its end configuration).
GOAL_KINDS = ("position", "joints", "base", "pose")


def add_joint_goal(doc: dict, goal_joints: np.ndarray | None, joint_tolerance: float | None) -> None:
    """Record a joint goal in a plan document's ``goal`` block (nothing for an end-effector goal)."""
    if goal_joints is not None:
        doc["goal"].update(kind="joints", joints=np.asarray(goal_joints, dtype=float).tolist(), joint_tolerance=float(joint_tolerance))


def add_base_goal(doc: dict, base_rpy: tuple[float, float, float], base_tolerance: float) -> None:
    """Record a manoeuvre in a plan document's ``goal`` block (after :func:`add_joint_goal`, which gave its end joints)."""
    doc["goal"].update(kind="base", base_rpy=[float(v) for v in base_rpy], base_tolerance=float(base_tolerance))


def add_pose_goal(doc: dict, orientation_xyzw: Sequence[float], orientation_tolerance: float) -> None:
    """Record a pose goal in a plan document's ``goal`` block (its point is ``goal.position``)."""
    doc["goal"].update(kind="pose", orientation_xyzw=[float(v) for v in orientation_xyzw], orientation_tolerance=float(orientation_tolerance))


def _tolerance(doc: dict, key: str, path: Path) -> float:
    """The goal tolerance ``key`` (``goal.joint_tolerance``, ...), a finite number > 0."""
    tolerance = _get(doc, key, (int, float), path)
    if isinstance(tolerance, bool) or not (math.isfinite(tolerance) and tolerance > 0):
        raise PlanFileError(path, f"{key} must be a finite number > 0, got {tolerance!r}")
    return float(tolerance)


def _pose_goal(doc: dict, path: Path) -> tuple[np.ndarray | None, float | None]:
    """``goal.orientation_xyzw`` (4,) and ``goal.orientation_tolerance`` [rad] of a pose goal, or (None, None)."""
    if doc["goal"].get("kind", "position") != "pose":
        return None, None
    tolerance = _tolerance(doc, "goal.orientation_tolerance", path)
    q = _array(doc, "goal.orientation_xyzw", (4,), path)
    if abs(float(np.linalg.norm(q)) - 1.0) > 1e-6:
        raise PlanFileError(path, "goal.orientation_xyzw is not a unit quaternion")
    return q, tolerance


def _base_goal(doc: dict, path: Path) -> tuple[np.ndarray | None, float | None]:
    """``goal.base_rpy`` (3,) [rad] and ``goal.base_tolerance`` [rad] of a manoeuvre, or (None, None)."""
    if doc["goal"].get("kind", "position") != "base":
        return None, None
    return _array(doc, "goal.base_rpy", (3,), path), _tolerance(doc, "goal.base_tolerance", path)


def _joint_goal(doc: dict, n: int, path: Path) -> tuple[np.ndarray | None, float | None]:
    """``goal.joints`` (n,) [rad] and ``goal.joint_tolerance`` [rad] of a joint goal, or (None, None)."""
    kind = doc["goal"].get("kind", "position")
    if kind not in GOAL_KINDS:
        raise PlanFileError(path, f"goal.kind must be one of {', '.join(map(repr, GOAL_KINDS))}, got {kind!r}")
    if kind in ("position", "pose"):  # a pose goal has no joints of its own
        return None, None
    return _array(doc, "goal.joints", (n,), path), _tolerance(doc, "goal.joint_tolerance", path)
