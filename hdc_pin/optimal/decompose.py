"""A reactionless rate as the L1-cheapest sum of primitive null vectors (the arc an HDC realisation pays).

A primitive ``a`` is a subset of ``m_b + 1`` joints (all ``C(n, m_b + 1)``, in
``itertools.combinations(range(n), m_b + 1)`` order). Its null vector is the
generalised cross product of the ``m_b x (m_b + 1)`` block ``H^a`` of
``H_held``: for the subset ``(j_0 .. j_mb)``

    n_a[j_i] = (-1)^i det(H^a without column i),   zero outside the subset,

so ``H_held n_a = 0`` exactly. A reactionless rate ``qdot`` (``H_held qdot = 0``)
is a combination ``qdot = sum_a c_a n_a``; with unit vectors ``u_a = n_a / |n_a|``
and ``b_a = c_a |n_a|`` the cheapest one solves the linear programme

    min sum_a |b_a|   s.t.  sum_a b_a u_a = qdot,

whose value is the joint speed [rad/s] a primitive-by-primitive realisation
(one primitive at a time, time-shared) spends for that instantaneous motion;
it is ``>= |qdot|`` by the triangle inequality. The equality is posed in an
orthonormal basis ``Z`` of the null space of ``H_held`` (``Z^T`` rows, full
rank), after projecting ``qdot`` onto it, and solved by HiGHS with
``b = b+ - b-``, ``b+-  >= 0``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from ..exceptions import ModelError
from ..model import FloatingArm
from ..momentum import compute_base_and_coupling_inertia

#: A primitive whose null vector is shorter than this times ``|H|^m_b`` is singular (left out).
SINGULAR_REL = 1e-10


def primitive_null_vectors(H_held: np.ndarray) -> np.ndarray:
    """Null vectors (C, n) of every primitive of the held rows ``H_held`` (m_b, n), unnormalised."""
    H_held = np.asarray(H_held, dtype=float)
    m_b, n = H_held.shape
    subsets = list(itertools.combinations(range(n), m_b + 1))
    out = np.zeros((len(subsets), n))
    for a, subset in enumerate(subsets):
        block = H_held[:, subset]
        for i, j in enumerate(subset):
            minor = np.delete(block, i, axis=1)
            out[a, j] = (-1) ** i * (np.linalg.det(minor) if m_b > 1 else minor[0, 0])
    return out


@dataclass(frozen=True)
class Decomposition:
    """The cheapest primitive combination of one rate.

    Attributes:
        coefficients: (C,) ``c_a`` with ``sum_a c_a n_a = qdot`` (0 for singular primitives).
        primitive_speed: ``sum_a |c_a| |n_a|`` [rad/s] (the LP's value).
        speed: ``|qdot|`` of the projected rate [rad/s].
        projection_residual: ``|qdot - P qdot|`` removed before the LP [rad/s]
            (how far the given rate was from reactionless).
        residual: ``|sum_a c_a n_a - P qdot|`` after the LP [rad/s].
    """

    coefficients: np.ndarray
    primitive_speed: float
    speed: float
    projection_residual: float
    residual: float


def decompose_rate(H_held: np.ndarray, qdot: np.ndarray) -> Decomposition:
    """Decompose a reactionless rate into primitive null vectors at minimal L1 arc.

    Args:
        H_held: (m_b, n) held rows of ``H_bm`` at the configuration [kg m^2].
        qdot: (n,) joint rate [rad/s], reactionless up to rounding.

    Raises:
        ModelError: ``H_held`` has lost rank, or the LP fails (no primitive spans the rate).
    """
    H_held = np.asarray(H_held, dtype=float)
    qdot = np.asarray(qdot, dtype=float)
    m_b = H_held.shape[0]
    _, s, Vt = np.linalg.svd(H_held)
    if s[-1] <= 1e-12 * s[0]:
        raise ModelError("H_bm", f"the held coupling rows lost rank (singular values {s})")
    Z = Vt[m_b:].T  # (n, n - m_b) orthonormal null basis
    projected = Z @ (Z.T @ qdot)
    vectors = primitive_null_vectors(H_held)
    lengths = np.linalg.norm(vectors, axis=1)
    usable = lengths > SINGULAR_REL * s[0] ** m_b
    units = vectors[usable] / lengths[usable, None]
    A = Z.T @ units.T  # (n - m_b, C')
    count = units.shape[0]
    result = linprog(
        np.ones(2 * count), A_eq=np.hstack([A, -A]), b_eq=Z.T @ qdot, bounds=(0, None), method="highs"
    )
    if result.status != 0:
        raise ModelError("H_bm", f"the primitive decomposition LP failed ({result.message})")
    b = result.x[:count] - result.x[count:]
    coefficients = np.zeros(len(vectors))
    coefficients[usable] = b / lengths[usable]
    return Decomposition(
        coefficients=coefficients,
        primitive_speed=float(np.abs(b).sum()),
        speed=float(np.linalg.norm(projected)),
        projection_residual=float(np.linalg.norm(qdot - projected)),
        residual=float(np.linalg.norm(coefficients @ vectors - projected)),
    )


def primitive_arc(
    arm: FloatingArm, times: np.ndarray, joints: np.ndarray, rates: np.ndarray, every: int = 1
) -> tuple[float, float]:
    """``(integral sum_a |c_a||n_a| dt, integral |qdot| dt)`` [rad] along sampled rates (trapezoid rule).

    Args:
        arm: The floating arm (``H_held`` from Pinocchio's centroidal map).
        times: (M,) sample times [s]; joints, rates: (M, n) [rad], [rad/s].
        every: Use every ``every``-th sample (the last one always).

    The ratio of the two is the arc a primitive-by-primitive (HDC) realisation
    of the same instantaneous motions would pay, relative to the continuous path.
    """
    data, rows = arm.create_data(), [r - 3 for r in arm.controlled_rows]
    index = sorted(set(range(0, len(times), max(1, every))) | {len(times) - 1})
    primitive, plain = [], []
    for i in index:
        _, H = compute_base_and_coupling_inertia(arm, data, arm.configuration(joints[i]))
        result = decompose_rate(H[rows], rates[i])
        primitive.append(result.primitive_speed)
        plain.append(result.speed)
    t = np.asarray(times)[index]
    return float(np.trapezoid(primitive, t)), float(np.trapezoid(plain, t))
