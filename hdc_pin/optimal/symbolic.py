"""CasADi expressions of a floating arm's kinematics and coupling inertia, base held at identity.

The ``pin`` wheel ships no ``pinocchio.casadi``, so the chain is rebuilt here
from the Pinocchio model itself (``model.joints``, ``model.jointPlacements``,
``model.inertias``, ``model.parents``): for every joint ``i`` after the free
flyer,

    oMi = oM_parent(i) * jointPlacements[i] * M_joint(q_i),

with ``M_joint`` a rotation ``exp([a]_x theta)`` (revolute about x, y, z or an
unaligned unit axis ``a``; continuous joints use their angle) or a
translation ``a d`` (prismatic). The base (joint 1) sits at the origin with
identity orientation, so world and base frames coincide. With body masses
``m_i``, CoMs ``c_i`` and rotational inertias ``I_i`` (about ``c_i``, in the
body frame):

    c = sum_i m_i c_i / sum_i m_i                                   [m]
    r(phi) = p_ee - c                                               [m]

and the angular rows of Pinocchio's centroidal map for the arm columns
(momentum about ``c``, world axes, base at rest): for a planned joint ``k``
with world axis ``a_k`` through ``o_k`` moving the subtree ``S_k``,

    revolute:   H_bm[:, k] = sum_{i in S_k} m_i (c_i - c) x (a_k x (c_i - o_k)) + R_i I_i R_i^T a_k
    prismatic:  H_bm[:, k] = sum_{i in S_k} m_i (c_i - c) x a_k                 [kg m^2 (/m)]

Zero momentum keeps ``c`` fixed in the world, so the end effector is at
``c_0 + r(phi)`` while the attitude is held, and the rates are reactionless
when ``H_bm[held rows](phi) qdot = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from ..exceptions import ModelError
from ..model import FloatingArm

_AXIS = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ"}
_REVOLUTE_UNALIGNED = {"JointModelRevoluteUnaligned", "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ"}
_PRISMATIC_UNALIGNED = {"JointModelPrismaticUnaligned"}
_CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}


def _joint_axis(jmodel: pin.JointModel, source: str, name: str) -> tuple[str, np.ndarray]:
    """``("R" or "P", unit axis in the joint frame)`` of a one-DOF joint, or ModelError."""
    kind = jmodel.shortname()
    if kind in _REVOLUTE or kind in _PRISMATIC:
        return ("R" if kind in _REVOLUTE else "P"), _AXIS[kind[-1]]
    if kind in _REVOLUTE_UNALIGNED or kind in _PRISMATIC_UNALIGNED:
        axis = np.asarray(jmodel.extract().axis, dtype=float)
        return ("R" if kind in _REVOLUTE_UNALIGNED else "P"), axis / np.linalg.norm(axis)
    raise ModelError(source, f"joint {name!r} has type {kind}, which the symbolic chain cannot express "
                             "(revolute or prismatic joints only, aligned or unaligned)")


def _rotation(axis: np.ndarray, angle: ca.SX | float) -> ca.SX:
    """Rotation matrix ``exp([axis]_x angle)`` (Rodrigues), ``axis`` a unit vector."""
    c, s = ca.cos(angle), ca.sin(angle)
    K = ca.DM(_skew(axis))
    return ca.DM.eye(3) + s * K + (1 - c) * ca.mtimes(K, K)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass(frozen=True, eq=False)
class SymbolicArm:
    """Symbolic ``r(phi) = p_ee - c`` and ``H_bm(phi)`` of a floating arm, and their compiled functions.

    Attributes:
        n: Number of planned joints.
        held_rows: Indices 0..2 (x, y, z) of the held attitude rows of ``H_bm``.
        phi: (n, 1) SX symbol of the planned joints [rad or m].
        ee: (3, 1) SX end-effector position, base frame [m].
        com: (3, 1) SX system CoM, base frame [m].
        r: (3, 1) SX ``ee - com`` [m].
        H_bm: (3, n) SX angular centroidal rows of the arm columns [kg m^2].
        H_held: (m_b, n) SX held rows of ``H_bm``.
        f_r: ``phi -> r`` (3,).
        f_J: ``phi -> dr/dphi`` (3, n).
        f_H: ``phi -> H_bm`` (3, n), all three rows.
        positions: (3, 1) SX origin of every joint frame of the model, base frame [m]
            (index: Pinocchio joint id; 0 the universe, 1 the base).
        rotations: (3, 3) SX orientation of every joint frame, base frame.
        H_b: (3, 3) SX locked rotational inertia of the whole system about its CoM, base
            frame [kg m^2]: the angular centroidal rows of the base's angular columns, so that
            zero momentum turns the base at ``w = -H_b^-1 H_bm phidot`` (base frame) [rad/s].
    """

    n: int
    held_rows: tuple[int, ...]
    phi: ca.SX
    ee: ca.SX
    com: ca.SX
    r: ca.SX
    H_bm: ca.SX
    H_held: ca.SX
    f_r: ca.Function
    f_J: ca.Function
    f_H: ca.Function
    positions: tuple = ()
    rotations: tuple = ()
    H_b: ca.SX | None = None

    def r_value(self, phi: np.ndarray) -> np.ndarray:
        """``r(phi)`` (3,) [m] as a numpy array."""
        return np.asarray(self.f_r(phi)).ravel()

    def jacobian(self, phi: np.ndarray) -> np.ndarray:
        """``dr/dphi`` (3, n) [m/rad] as a numpy array."""
        return np.asarray(self.f_J(phi))

    def coupling(self, phi: np.ndarray, held: bool = True) -> np.ndarray:
        """``H_bm`` at ``phi``: the held rows (m_b, n), or all three rows (3, n) [kg m^2]."""
        H = np.asarray(self.f_H(phi))
        return H[list(self.held_rows)] if held else H


def symbolic_arm(arm: FloatingArm, phi: ca.SX | None = None) -> SymbolicArm:
    """Build the CasADi chain of ``arm`` (locked joints at their value, base at identity).

    Args:
        arm: The floating arm (Pinocchio model with a free-flyer joint 1).
        phi: Optional (n, 1) SX symbol to build on; a fresh one by default.

    Raises:
        ModelError: A joint type the chain cannot express (spherical, planar,
            helical, composite, ...), or a root that is not a free flyer.
    """
    model = arm.model
    source = str(arm.urdf_path) if arm.urdf_path is not None else f"the model of {arm.end_effector!r}"
    if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
        raise ModelError(source, "the symbolic chain needs a free-flyer root joint (joint 1)")
    phi = ca.SX.sym("phi", arm.n) if phi is None else phi
    planned = {model.getJointId(name): k for k, name in enumerate(arm.joint_names)}

    rotations: list[ca.SX] = [ca.SX.eye(3), ca.SX.eye(3)]  # universe, base at identity
    positions: list[ca.SX] = [ca.SX.zeros(3), ca.SX.zeros(3)]
    axes_world: dict[int, tuple[str, ca.SX, ca.SX]] = {}  # planned joint id -> (kind, axis, origin)
    for j in range(2, model.njoints):
        jmodel = model.joints[j]
        kind, axis = _joint_axis(jmodel, source, model.names[j])
        if j in planned:
            value = phi[planned[j]]
        elif jmodel.shortname() in _CONTINUOUS:
            value = math.atan2(arm.q_reference[jmodel.idx_q + 1], arm.q_reference[jmodel.idx_q])
        else:
            value = float(arm.q_reference[jmodel.idx_q])
        placement = model.jointPlacements[j]
        parent = model.parents[j]
        R0 = ca.mtimes(rotations[parent], ca.DM(placement.rotation))
        p0 = positions[parent] + ca.mtimes(rotations[parent], ca.DM(placement.translation))
        if kind == "R":
            R, p = ca.mtimes(R0, _rotation(axis, value)), p0
        else:
            R, p = R0, p0 + ca.mtimes(R0, ca.DM(axis)) * value
        rotations.append(R)
        positions.append(p)
        if j in planned:
            axes_world[j] = (kind, ca.mtimes(R0, ca.DM(axis)), p0)

    bodies = range(1, model.njoints)
    masses = {i: float(model.inertias[i].mass) for i in bodies}
    total = sum(masses.values())
    coms = {i: positions[i] + ca.mtimes(rotations[i], ca.DM(model.inertias[i].lever)) for i in bodies}
    com = sum((masses[i] * coms[i] for i in bodies), ca.SX.zeros(3)) / total

    frame = model.frames[arm.ee_frame_id]
    ee = positions[frame.parentJoint] + ca.mtimes(rotations[frame.parentJoint], ca.DM(frame.placement.translation))

    # Subtree sums, leaves first (Pinocchio numbers a parent before its children):
    # mass M_S, first moment F_S = sum m_i c_i, and the inertia about the origin
    # G_S = sum R_i I_i R_i^T + m_i (|c_i|^2 I - c_i c_i^T).
    mass = {i: masses[i] for i in bodies}
    first = {i: masses[i] * coms[i] for i in bodies}
    second = {}
    for i in bodies:
        Ri = rotations[i]
        second[i] = ca.mtimes([Ri, ca.DM(model.inertias[i].inertia), Ri.T]) + masses[i] * (
            ca.dot(coms[i], coms[i]) * ca.DM.eye(3) - ca.mtimes(coms[i], coms[i].T)
        )
    # the whole system about its CoM: H_b = sum_i G_i - M (|c|^2 I - c c^T) (before the subtree sums)
    H_b = sum((second[i] for i in bodies), ca.SX.zeros(3, 3)) - total * (ca.dot(com, com) * ca.DM.eye(3) - ca.mtimes(com, com.T))
    for j in range(model.njoints - 1, 2, -1):
        parent = model.parents[j]
        if parent >= 2:
            mass[parent] += mass[j]
            first[parent] = first[parent] + first[j]
            second[parent] = second[parent] + second[j]

    # About the system CoM c: K_S = G_S - (2 c.F_S - M_S |c|^2) I + F_S c^T + c F_S^T - M_S c c^T, and
    # revolute:  H[:, k] = K_S a + g_S x (a x (c - o)),  prismatic: H[:, k] = g_S x a,  g_S = F_S - M_S c.
    columns = []
    for name in arm.joint_names:
        j = model.getJointId(name)
        kind, a, o = axes_world[j]
        g_S = first[j] - mass[j] * com
        if kind == "R":
            K_S = (
                second[j]
                - (2 * ca.dot(com, first[j]) - mass[j] * ca.dot(com, com)) * ca.DM.eye(3)
                + ca.mtimes(first[j], com.T)
                + ca.mtimes(com, first[j].T)
                - mass[j] * ca.mtimes(com, com.T)
            )
            columns.append(ca.mtimes(K_S, a) + ca.cross(g_S, ca.cross(a, com - o)))
        else:
            columns.append(ca.cross(g_S, a))
    H_bm = ca.horzcat(*columns)
    held = tuple(arm.controlled_rows[k] - 3 for k in range(arm.m_b))
    H_held = H_bm[list(held), :]
    r = ee - com
    opts = {"cse": True}
    return SymbolicArm(
        n=arm.n,
        held_rows=held,
        phi=phi,
        ee=ee,
        com=com,
        r=r,
        H_bm=H_bm,
        H_held=H_held,
        f_r=ca.Function("r", [phi], [r], opts),
        f_J=ca.Function("J", [phi], [ca.jacobian(r, phi)], opts),
        f_H=ca.Function("H_bm", [phi], [H_bm], opts),
        positions=tuple(positions),
        rotations=tuple(rotations),
        H_b=H_b,
    )
