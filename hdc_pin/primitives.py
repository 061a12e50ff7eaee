"""Primitives: subsets of ``m_b + 1`` joints with a one-dimensional reactionless direction.

A primitive ``a`` actuates ``m_b + 1`` arm joints and servo-locks the others
(the paper's eqs. 9-11). With the locked rates zero, the held rows of the
coupling inertia leave the ``m_b x (m_b + 1)`` block ``H^a`` whose null
space is one-dimensional. We span it with the *signed maximal minors*
(the generalized cross product of the rows of ``H^a``):

    n_i = (-1)^i det(H^a without column i),   i = 0..m_b,  columns in ascending joint order

``H^a n = 0`` exactly (it is the Laplace expansion of a determinant with a
repeated row), ``n`` is polynomial (so smooth) in the entries of ``H^a`` and
never flips sign on its own, unlike an SVD null vector. ``n = 0`` exactly
when ``H^a`` loses rank: the primitive is *singular* there.

Numbering: primitives are the ``C(n, m_b + 1)`` joint subsets in
lexicographic order of joint indices (``itertools.combinations``), numbered
from 1. For the planar 3-DOF arm: 1 = joints (1, 2), 2 = (1, 3), 3 = (2, 3);
primitive 1 is joints 1 and 2 as in the paper's Fig. 1. A signed number
``+-i`` selects the direction ``+-n``; ``0`` means "stay still".

Rate modes (the joint rates of the actuated joints, per unit of the
segment parameter):

- ``unit`` (default): ``qdot^a = s n / |n|``, unit joint speed, so a duration
  is an arc length in joint space [rad].
- ``paper``: ``qdot^a = N^a (s xi)``, ``N^a = n n^T / |n|^2``, the paper's
  eq. 11 with its constant ``xi`` (e.g. ``[0, 0.5]``) [rad/s].
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .exceptions import SingularPrimitive
from .model import FloatingArm
from .momentum import compute_base_and_coupling_inertia
from .options import RATE_MODES

#: ``|n|`` below this fraction of ``(max |H^a|)^m_b`` counts as singular
#: (relative rounding of the minors is ~1e-15; 1e-12 leaves a wide margin).
SINGULAR_RELATIVE_TOLERANCE = 1e-12


@dataclass(frozen=True)
class Primitive:
    """One primitive: its number (from 1) and the arm joints it actuates.

    Attributes:
        number: 1-based primitive number.
        joints: Indices into the planned arm joints (ascending).
        names: The joint names.
    """

    number: int
    joints: tuple[int, ...]
    names: tuple[str, ...]


def enumerate_primitives(arm: FloatingArm) -> tuple[Primitive, ...]:
    """All ``C(n, m_b + 1)`` primitives of ``arm``, numbered from 1 (lexicographic)."""
    subsets = itertools.combinations(range(arm.n), arm.m_b + 1)
    return tuple(
        Primitive(number=k, joints=s, names=tuple(arm.joint_names[j] for j in s))
        for k, s in enumerate(subsets, start=1)
    )


def null_direction(H_a: np.ndarray) -> np.ndarray:
    """Signed maximal minors of ``H_a`` (m, m + 1): ``n_i = (-1)^i det(H_a without column i)``.

    Reference implementation (numpy determinants); the integrator uses the
    closed forms of :func:`make_rate_function`, tested against this one.
    """
    H_a = np.asarray(H_a, dtype=float)
    m = H_a.shape[0]
    if H_a.shape != (m, m + 1):
        raise ValueError(f"H_a must be m x (m + 1), got {H_a.shape}")
    return np.array([(-1) ** i * np.linalg.det(np.delete(H_a, i, axis=1)) for i in range(m + 1)])


def primitive_rate(
    arm: FloatingArm,
    data: pin.Data,
    phi: np.ndarray,
    primitive: Primitive,
    direction: int = 1,
    mode: str = "unit",
    xi: Sequence[float] | None = None,
) -> np.ndarray:
    """Arm joint rates (n,) of a primitive at ``phi`` (locked joints zero).

    Reference implementation with numpy; see the module docstring for the modes.

    Raises:
        SingularPrimitive: ``H^a`` has lost rank at ``phi``.
    """
    _, H_bm = compute_base_and_coupling_inertia(arm, data, arm.configuration(phi))
    rows = [r - 3 for r in arm.controlled_rows]
    H_a = H_bm[np.ix_(rows, primitive.joints)]
    n = null_direction(H_a)
    norm = float(np.linalg.norm(n))
    if norm <= SINGULAR_RELATIVE_TOLERANCE * max(np.abs(H_a).max(), 1e-300) ** arm.m_b:
        raise SingularPrimitive(primitive.number, phi)
    rates = np.zeros(arm.n)
    if mode == "unit":
        rates[list(primitive.joints)] = direction * n / norm
    else:
        rates[list(primitive.joints)] = n * (direction * float(n @ np.asarray(xi, dtype=float)) / norm**2)
    return rates


def rate_bound(mode: str, xi: Sequence[float] | None) -> float:
    """Upper bound of ``|qdot^a|`` [rad per unit of segment parameter] in a mode."""
    return 1.0 if mode == "unit" else float(np.linalg.norm(np.asarray(xi, dtype=float)))


def singular_norm2_bound(arm: FloatingArm, data: pin.Data, reference: np.ndarray) -> float:
    """``|n|^2`` at or below which a primitive counts as singular.

    ``|n|`` is compared with ``(max |H_bm|)^m_b`` over the held rows at the
    ``reference`` configuration (a fixed one, so that the test does not depend
    on where the integration happens to be), scaled by
    :data:`SINGULAR_RELATIVE_TOLERANCE`.
    """
    _, H_bm = compute_base_and_coupling_inertia(arm, data, reference)
    scale = max(float(np.abs(H_bm[[r - 3 for r in arm.controlled_rows]]).max()), 1e-300)
    return (SINGULAR_RELATIVE_TOLERANCE * scale**arm.m_b) ** 2


RateFunction = Callable[[Sequence[float], Sequence[float], float], tuple[float, ...]]


def make_rate_function(
    arm: FloatingArm,
    data: pin.Data,
    q_work: np.ndarray,
    primitive: Primitive,
    direction: int,
    mode: str = "unit",
    xi: Sequence[float] | None = None,
    reference: np.ndarray | None = None,
) -> RateFunction:
    """Fast rate of one signed primitive, for the integrator's inner loop.

    The returned function ``rate(y, k, c)`` evaluates the actuated joint
    rates at the RK4 stage point ``x = y + c k`` (``y``, ``k``: m_b + 1
    floats; ``rate(y, y, 0.0)`` is the rate at ``y``) and returns them as a
    tuple. It writes ``x`` into ``q_work`` (the other joints keep their
    values there: they are locked), calls ``pin.computeCentroidalMap`` once
    and evaluates the signed minors in closed form on Python floats, which
    costs less than numpy's per-call overhead at these sizes. ``reference``
    is the configuration whose ``H^a`` scales the singularity test (default:
    ``q_work`` as it is now). Arms with
    continuous joints, and ``m_b = 2``, take a numpy path (same result, slower).

    Raises (when called):
        SingularPrimitive: ``H^a`` has lost rank at ``x``.
    """
    if mode not in RATE_MODES:
        raise ValueError(f"rate mode must be one of {RATE_MODES}, got {mode!r}")
    m = arm.m_b
    rows = arm.controlled_rows
    cols = [arm.v_index[j] for j in primitive.joints]
    slots = [(arm.q_index[j], arm.continuous[j]) for j in primitive.joints]
    model = arm.model
    centroidal_map = pin.computeCentroidalMap
    sqrt = math.sqrt
    unit = mode == "unit"
    s = float(direction)
    if unit:
        w = [0.0] * (m + 1)
    else:
        if xi is None or len(xi) != m + 1:
            raise ValueError(f"paper mode needs xi of length {m + 1}")
        w = [s * float(v) for v in xi]
    number = primitive.number

    singular_below2 = singular_norm2_bound(arm, data, q_work if reference is None else reference)

    def singular(x: Sequence[float]) -> SingularPrimitive:
        return SingularPrimitive(number, np.asarray(x))

    has_continuous = any(c for _, c in slots)
    cos, sin = math.cos, math.sin

    def put_continuous(values: Sequence[float]) -> None:
        """Write joint values into ``q_work``; a continuous joint takes (cos, sin)."""
        for (iq, cont), value in zip(slots, values):
            if cont:
                q_work[iq] = cos(value)
                q_work[iq + 1] = sin(value)
            else:
                q_work[iq] = value

    if m == 1:
        (r0,) = rows
        c0, c1 = cols
        (i0, _), (i1, _) = slots
        w0, w1 = w

        def rate(y: Sequence[float], k: Sequence[float], c: float) -> tuple[float, ...]:
            x0 = y[0] + c * k[0]
            x1 = y[1] + c * k[1]
            if has_continuous:
                put_continuous((x0, x1))
            else:
                q_work[i0] = x0
                q_work[i1] = x1
            A = centroidal_map(model, data, q_work)
            n0 = A.item(r0, c1)
            n1 = -A.item(r0, c0)
            norm2 = n0 * n0 + n1 * n1
            if norm2 <= singular_below2:
                raise singular((x0, x1))
            f = s / sqrt(norm2) if unit else (n0 * w0 + n1 * w1) / norm2
            return (n0 * f, n1 * f)

        return rate

    if m == 3:  # rows are the three angular rows 3, 4, 5
        k0, k1, k2, k3 = cols
        (i0, _), (i1, _), (i2, _), (i3, _) = slots
        w0, w1, w2, w3 = w

        def rate(y: Sequence[float], k: Sequence[float], c: float) -> tuple[float, ...]:
            x0 = y[0] + c * k[0]
            x1 = y[1] + c * k[1]
            x2 = y[2] + c * k[2]
            x3 = y[3] + c * k[3]
            if has_continuous:
                put_continuous((x0, x1, x2, x3))
            else:
                q_work[i0] = x0
                q_work[i1] = x1
                q_work[i2] = x2
                q_work[i3] = x3
            ra, rb, rc = centroidal_map(model, data, q_work)[3:6].tolist()
            a0, a1, a2, a3 = ra[k0], ra[k1], ra[k2], ra[k3]
            b0, b1, b2, b3 = rb[k0], rb[k1], rb[k2], rb[k3]
            # 2x2 minors of rows b, c, then Laplace expansion along row a.
            p01 = b0 * rc[k1] - b1 * rc[k0]
            p02 = b0 * rc[k2] - b2 * rc[k0]
            p03 = b0 * rc[k3] - b3 * rc[k0]
            p12 = b1 * rc[k2] - b2 * rc[k1]
            p13 = b1 * rc[k3] - b3 * rc[k1]
            p23 = b2 * rc[k3] - b3 * rc[k2]
            n0 = a1 * p23 - a2 * p13 + a3 * p12
            n1 = a2 * p03 - a0 * p23 - a3 * p02
            n2 = a0 * p13 - a1 * p03 + a3 * p01
            n3 = a1 * p02 - a0 * p12 - a2 * p01
            norm2 = n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3
            if norm2 <= singular_below2:
                raise singular((x0, x1, x2, x3))
            f = s / sqrt(norm2) if unit else (n0 * w0 + n1 * w1 + n2 * w2 + n3 * w3) / norm2
            return (n0 * f, n1 * f, n2 * f, n3 * f)

        return rate

    # General path: m_b = 2 (two held axes).
    row_list = list(rows)
    w_array = np.asarray(w)

    def rate(y: Sequence[float], k: Sequence[float], c: float) -> tuple[float, ...]:
        x = [a + c * b for a, b in zip(y, k)]
        put_continuous(x)
        A = centroidal_map(model, data, q_work)
        n = null_direction(A[np.ix_(row_list, cols)])
        norm2 = float(n @ n)
        if norm2 <= singular_below2:
            raise singular(x)
        f = s / sqrt(norm2) if unit else float(n @ w_array) / norm2
        return tuple((n * f).tolist())

    return rate
