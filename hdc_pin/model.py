"""Load a URDF arm on a free-floating base into Pinocchio.

This is the only module that builds Pinocchio models. The URDF's root link
becomes the satellite base, attached to the universe by a free-flyer joint:

    q = [r_b (3), quaternion xyzw (4), arm joints ...]      (model.nq)
    v = [v_b (3), w_b (3), arm joint rates ...]             (model.nv)

with ``v_b`` and ``w_b`` in the base's local frame. The *world frame* is the
base frame at the start of the motion, so the base starts at the origin
with identity orientation.

The planner works on the vector ``phi`` (n,) [rad or m] of the *arm joints*
it moves, in the order of :attr:`FloatingArm.joint_names`. Revolute and
prismatic joints take one configuration entry; continuous joints (Pinocchio's
unbounded revolute, nq = 2, stored as ``(cos phi, sin phi)``) are mapped from
their angle here, so everything downstream sees one angle per joint. Movable
joints that are not planned with are locked at a fixed value.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import FrameNotFound, JointNotFound, ModelError, ScenarioError
from .urdf_cache import checked_urdf

AXES = "xyz"

#: Pinocchio joint models with one configuration entry per velocity entry.
_BOUNDED_JOINTS = {
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
}
#: Continuous URDF joints: nq = 2 (cos, sin), nv = 1.
_CONTINUOUS_JOINTS = {
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
}


@dataclass(frozen=True, eq=False)
class FloatingArm:
    """A Pinocchio model of base + arm with the bookkeeping of the planned joints.

    Attributes:
        model: Pinocchio model with a free-flyer root (joint 1).
        urdf_path: The URDF file the model was built from (absolute), or None
            when it was built from text (a composed satellite).
        urdf_text: The URDF XML the model was built from.
        end_effector: Name of the end-effector frame.
        ee_frame_id: Its Pinocchio frame index.
        joint_names: The n planned arm joints, in the order of ``phi``.
        q_index: ``model.idx_qs`` of each planned joint.
        v_index: ``model.idx_vs`` of each planned joint (column in ``v``).
        continuous: True where the joint is continuous (nq = 2).
        lower: (n,) lower joint limits [rad or m] (``-inf`` if unbounded).
        upper: (n,) upper joint limits [rad or m] (``+inf`` if unbounded).
        controlled_axes: Base attitude axes held fixed, a subset of ``"xyz"``.
        locked_joints: Movable joints not planned with, and their fixed value.
        q_reference: (nq,) configuration with the base at the origin, identity
            orientation, locked joints at their value and planned joints zero.
    """

    model: pin.Model
    urdf_path: Path | None
    end_effector: str
    ee_frame_id: int
    joint_names: tuple[str, ...]
    q_index: tuple[int, ...]
    v_index: tuple[int, ...]
    continuous: tuple[bool, ...]
    lower: np.ndarray
    upper: np.ndarray
    controlled_axes: str
    locked_joints: dict[str, float] = field(default_factory=dict)
    q_reference: np.ndarray = field(default_factory=lambda: np.zeros(0))
    urdf_text: str = ""

    @property
    def n(self) -> int:
        """Number of planned arm joints."""
        return len(self.joint_names)

    @property
    def m_b(self) -> int:
        """Number of base attitude axes held fixed."""
        return len(self.controlled_axes)

    @property
    def controlled_rows(self) -> tuple[int, ...]:
        """Rows of the centroidal map (0..5, angular = 3..5) of the held axes."""
        return tuple(3 + AXES.index(a) for a in self.controlled_axes)

    def create_data(self) -> pin.Data:
        """A fresh Pinocchio data object for this model."""
        return self.model.createData()

    def configuration(self, phi: Sequence[float], out: np.ndarray | None = None) -> np.ndarray:
        """Full configuration ``q`` (nq,) for arm joints ``phi``, base at the origin.

        Args:
            phi: (n,) planned joint values [rad or m].
            out: Optional array to write into (its base part is left as it is).
        """
        q = self.q_reference.copy() if out is None else out
        for value, iq, cont in zip(phi, self.q_index, self.continuous):
            if cont:
                q[iq] = math.cos(value)
                q[iq + 1] = math.sin(value)
            else:
                q[iq] = value
        return q

    def configuration_with_base(
        self, phi: Sequence[float], base_position: Sequence[float], base_orientation_xyzw: Sequence[float]
    ) -> np.ndarray:
        """Full configuration ``q`` (nq,) for arm joints ``phi`` and a base pose in the world frame.

        Args:
            phi: (n,) planned joint values [rad or m].
            base_position: (3,) base frame origin [m].
            base_orientation_xyzw: (4,) base orientation quaternion (normalised here).
        """
        q = self.configuration(phi)
        q[:3] = base_position
        xyzw = np.asarray(base_orientation_xyzw, dtype=float)
        q[3:7] = xyzw / np.linalg.norm(xyzw)
        return q

    def joint_values(self, q: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`configuration`: planned joint values (n,) from ``q``."""
        phi = np.empty(self.n)
        for k, (iq, cont) in enumerate(zip(self.q_index, self.continuous)):
            phi[k] = math.atan2(q[iq + 1], q[iq]) if cont else q[iq]
        return phi

    def limit_margin(self, phi: np.ndarray) -> np.ndarray:
        """Signed distance (n,) to the nearest joint limit; negative outside."""
        phi = np.asarray(phi, dtype=float)
        return np.minimum(phi - self.lower, self.upper - phi)


def joint_error(joints: Sequence[float] | np.ndarray, goal_joints: Sequence[float] | np.ndarray) -> float:
    """A joint goal's error: the largest ``|phi_j - phi_goal,j|`` over the joints [rad] (no wrapping of
    continuous joints: the goal is the value, not the angle modulo a turn)."""
    return float(np.max(np.abs(np.asarray(joints, dtype=float) - np.asarray(goal_joints, dtype=float))))


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The angle between two orientations, ``|log3(R_a^T R_b)|`` [rad] (a pose's or a manoeuvre's error)."""
    return float(np.linalg.norm(pin.log3(np.asarray(R_a).T @ np.asarray(R_b))))


@contextlib.contextmanager
def _captured_c_stderr() -> Iterator[list[str]]:
    """Capture what C++ code (urdfdom) prints on file descriptor 2.

    urdfdom reports parse problems on stderr before Pinocchio raises; we keep
    them for the error message so the user sees one line, not a dump.
    """
    captured: list[str] = []
    try:
        fd = os.dup(2)
    except OSError:  # no usable stderr: nothing to capture
        yield captured
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(fd, 2)
            os.close(fd)
            sink.seek(0)
            text = sink.read().decode(errors="replace")
            captured.extend(line.strip() for line in text.splitlines() if line.strip())


def read_urdf_file(urdf_path: Path) -> str:
    """The text of a URDF file.

    Raises:
        ModelError: Missing or unreadable file.
    """
    if not urdf_path.is_file():
        raise ModelError(str(urdf_path), "URDF file not found")
    try:
        return urdf_path.read_text(encoding="utf-8-sig")  # a BOM is not part of the XML
    except (OSError, UnicodeDecodeError) as e:
        raise ModelError(str(urdf_path), f"cannot read the URDF ({e})") from None


def _build_free_flyer_model(text: str, source: str) -> pin.Model:
    """Parse the URDF text (XML first, for a readable error) and build the model."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise ModelError(source, f"malformed URDF (XML: {e})") from e
    if root.tag != "robot":
        raise ModelError(source, f"malformed URDF: root element is <{root.tag}>, expected <robot>")
    with _captured_c_stderr() as messages:
        try:
            model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        except (ValueError, RuntimeError) as e:
            error = e
        else:
            error = None
    if error is not None:
        detail = "; ".join(messages[:2]) or str(error).splitlines()[0]
        raise ModelError(source, f"malformed URDF ({detail})") from error
    return model


def _movable_joints(model: pin.Model) -> dict[str, int]:
    """Movable joints after the free flyer: name -> Pinocchio joint id."""
    return {model.names[j]: j for j in range(2, model.njoints)}


def _check_moved_mass(model: pin.Model, planned: set[int], source: str) -> None:
    """Refuse a model whose planned joints move no mass (then ``H_bm = 0``: nothing reacts on the base).

    Raises:
        ModelError: Naming the links the planned joints move.
    """
    moved = set()
    for j in range(2, model.njoints):
        k = j
        while k > 1 and k not in planned:
            k = model.parents[k]
        if k > 1:
            moved.add(j)
    if any(model.inertias[j].mass > 0 for j in moved):
        return
    links = [f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint in moved]
    shown = ", ".join(map(repr, links[:8])) + (", ..." if len(links) > 8 else "")
    raise ModelError(
        source, f"the links the planned joints move have no mass ({shown}); give them their <inertial> masses"
    )


def parse_controlled_axes(axes: str) -> str:
    """Validate ``controlled_axes`` (a non-empty subset of ``"xyz"``), sorted."""
    if not isinstance(axes, str) or not axes or any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
        raise ScenarioError("robot.controlled_axes", f"must be a non-empty subset of 'xyz' without repeats, got {axes!r}")
    return "".join(a for a in AXES if a in axes)


def load_floating_arm(
    urdf_path: str | os.PathLike[str] | None,
    end_effector: str,
    controlled_axes: str = "xyz",
    joints: Sequence[str] | None = None,
    joint_limits: Sequence[tuple[float, float]] | None = None,
    locked_values: dict[str, float] | None = None,
    *,
    urdf_text: str | None = None,
    source: str | None = None,
    limits_key: str = "robot.joint_limits_deg",
) -> FloatingArm:
    """Build the free-floating model of a URDF and select the planned joints.

    Args:
        urdf_path: URDF file of the satellite base (root link) and the arm, or
            None with ``urdf_text``.
        end_effector: Name of a frame of the model (a link or a fixed joint).
        controlled_axes: Base attitude axes held fixed ("z" planar, "xyz" space).
        joints: Planned joints, in the order of ``phi``; default every movable
            joint. The others are locked (at ``locked_values``, else at 0
            clipped into their limits).
        joint_limits: Optional per-joint (lower, upper) override [rad or m];
            a single pair applies to every planned joint.
        locked_values: Values of locked joints [rad or m], by name.
        urdf_text: The URDF as XML text instead of a file.
        source: Name of the URDF in error messages (default: its path).
        limits_key: Name of ``joint_limits`` in error messages (the scenario's
            key by default; a plan file's is ``robot.joint_limits``).

    Raises:
        ModelError: Missing or malformed URDF (see :func:`hdc_pin.compose.check_urdf`),
            no movable joint, links moved by the joints that all have no mass,
            a planned joint coupled by ``<mimic>``, unsupported joint type,
            fewer joints than a primitive needs.
        FrameNotFound, JointNotFound, ScenarioError: Bad names or values.
    """
    path = None if urdf_path is None else Path(urdf_path).resolve()
    source = source or str(path)
    axes = parse_controlled_axes(controlled_axes)
    if urdf_text is None:
        if path is None:
            raise ValueError("load_floating_arm needs urdf_path or urdf_text")
        urdf_text = read_urdf_file(path)
    facts = checked_urdf(urdf_text, source)
    model = _build_free_flyer_model(urdf_text, source)
    movable = _movable_joints(model)
    if not movable:
        raise ModelError(source, "the URDF has no movable joint")

    if joints is None:
        names = list(movable)
    else:
        names = list(joints)
        for name in names:
            if name not in movable:
                reason = "not a movable joint:" if model.existFrame(name) else "unknown joint"
                raise JointNotFound(name, movable, reason)
        if len(set(names)) != len(names):
            raise ScenarioError("robot.joints", "lists a joint twice")
    _check_moved_mass(model, {movable[name] for name in names}, source)
    for follower, leader in facts.mimic.items():  # a mimic joint moves with its leader: not independent
        for name in (follower, leader):
            if name in names:
                raise ModelError(
                    source,
                    f"joint {name!r} is coupled by <mimic> ({follower!r} follows {leader!r}); plan without both "
                    "(leave them out of robot.joints: they are then locked)",
                )

    q_index, v_index, continuous = [], [], []
    for name in movable:  # check every movable joint, locked ones too
        jmodel = model.joints[movable[name]]
        kind = jmodel.shortname()
        if kind not in _BOUNDED_JOINTS and kind not in _CONTINUOUS_JOINTS:
            raise ModelError(source, f"joint {name!r} has unsupported type {kind}")
    for name in names:
        jmodel = model.joints[movable[name]]
        q_index.append(jmodel.idx_q)
        v_index.append(jmodel.idx_v)
        continuous.append(jmodel.shortname() in _CONTINUOUS_JOINTS)

    lower = np.array([-math.inf if c else model.lowerPositionLimit[i] for i, c in zip(q_index, continuous)])
    upper = np.array([math.inf if c else model.upperPositionLimit[i] for i, c in zip(q_index, continuous)])
    if joint_limits is not None:
        if len(joint_limits) == 1:  # one pair for every joint
            joint_limits = list(joint_limits) * len(names)
        if len(joint_limits) != len(names):
            raise ScenarioError(limits_key, f"needs {len(names)} (lower, upper) pairs, got {len(joint_limits)}")
        limits = np.asarray(joint_limits, dtype=float)
        if limits.shape != (len(names), 2) or np.any(np.isnan(limits)) or np.any(limits[:, 0] >= limits[:, 1]):
            raise ScenarioError(limits_key, "each pair must be numbers with lower < upper")
        lower, upper = limits[:, 0].copy(), limits[:, 1].copy()
    if np.any(lower >= upper):
        bad = names[int(np.argmax(lower >= upper))]
        raise ModelError(source, f"joint {bad!r} has no valid limit range (lower >= upper)")

    if not model.existFrame(end_effector):
        raise FrameNotFound(end_effector, [f.name for f in model.frames if f.name not in ("universe", "root_joint")])
    m_b = len(axes)
    if len(names) < m_b + 1:
        raise ModelError(
            source,
            f"a primitive needs {m_b + 1} joints for controlled_axes {axes!r}, the arm has {len(names)}",
        )

    q_ref = pin.neutral(model)
    locked: dict[str, float] = {}
    for name, jid in movable.items():
        if name in names:
            continue
        jmodel = model.joints[jid]
        value = float((locked_values or {}).get(name, 0.0))
        if jmodel.shortname() in _CONTINUOUS_JOINTS:
            q_ref[jmodel.idx_q : jmodel.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            value = float(np.clip(value, model.lowerPositionLimit[jmodel.idx_q], model.upperPositionLimit[jmodel.idx_q]))
            q_ref[jmodel.idx_q] = value
        locked[name] = value

    arm = FloatingArm(
        model=model,
        urdf_path=path,
        end_effector=end_effector,
        ee_frame_id=_frame_id(model, end_effector),
        joint_names=tuple(names),
        q_index=tuple(q_index),
        v_index=tuple(v_index),
        continuous=tuple(continuous),
        lower=lower,
        upper=upper,
        controlled_axes=axes,
        locked_joints=locked,
        q_reference=q_ref,
        urdf_text=urdf_text,
    )
    arm.configuration(np.zeros(arm.n), out=q_ref)
    return arm


def _frame_id(model: pin.Model, name: str) -> int:
    """The frame named ``name``; where a link and its fixed joint share the name, the link's (body) frame."""
    ids = [i for i, frame in enumerate(model.frames) if frame.name == name]
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or ids)[0]


def ee_and_com_in_base(arm: FloatingArm, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End-effector position and system CoM [m], in the frame of ``q``'s base pose.

    With the base at the origin and identity orientation (as in
    :meth:`FloatingArm.configuration`) both are in the base frame.
    """
    com = pin.centerOfMass(arm.model, data, q).copy()  # also runs forward kinematics
    ee = pin.updateFramePlacement(arm.model, data, arm.ee_frame_id).translation.copy()
    return ee, com


#: A planned joint whose end-effector motion has a z component below this [m/rad] moves in the plane.
PLANAR_JACOBIAN_TOLERANCE = 1e-9


def is_planar_arm(arm: FloatingArm, phi: Sequence[float]) -> bool:
    """True when the arm moves in a plane z = const: it holds only the z attitude and no
    planned joint moves the end effector along z at joints ``phi`` (position Jacobian).

    A held ``"z"`` alone is accepted only for arms whose other attitude axes
    cannot be excited (:func:`hdc_pin.momentum.check_free_axes_stay_still`), so
    such an arm keeps its end effector in the plane everywhere.
    """
    if arm.controlled_axes != "z":
        return False
    data = arm.create_data()
    J = pin.computeFrameJacobian(arm.model, data, arm.configuration(phi), arm.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    return bool(np.all(np.abs(J[2, list(arm.v_index)]) <= PLANAR_JACOBIAN_TOLERANCE))


def reach_bound(arm: FloatingArm) -> float:
    """An upper bound of ``|p_ee - c|`` over all configurations [m].

    ``|p_ee - c| <= |p_ee - r_b| + |r_b - c|``, and both terms are at most the
    length ``L`` of the kinematic tree (every joint offset, the largest body
    CoM offset and the end-effector frame offset), so ``2 L`` bounds the reach
    of the end effector from the fixed system CoM, whatever the joints do.
    """
    model = arm.model
    joints = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(2, model.njoints))
    lever = max(float(np.linalg.norm(model.inertias[j].lever)) for j in range(1, model.njoints))
    frame = model.frames[arm.ee_frame_id]
    return 2.0 * (joints + lever + float(np.linalg.norm(frame.placement.translation)))
