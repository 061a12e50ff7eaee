"""Damped least-squares inverse kinematics of ``r(phi) = p_ee - c`` (an initial guess for the optimiser).

With zero momentum the system CoM stays where it started, so a goal ``p`` in
the world is reached when ``r(phi) = p - c_0`` (attitude held). This solves
that position task, ignoring the reactionless constraint:

    e = r(phi) - r*,   dphi = -J^T (J J^T + lambda^2 I)^-1 e,   phi <- clip(phi + dphi)

with ``J = dr/dphi`` [m/rad] and a damping ``lambda`` [m] that shrinks after a
step that lowers ``|e|`` and grows after one that does not (Levenberg-Marquardt).

From the start alone it can stop at the joint limits short of a goal another
branch of the arm reaches (the paper's planar arm at its goal: 0.18 m short,
two joints on their limits). :func:`solve_ik_starts` then tries seeded random
starts within the bounds and keeps the solution nearest the start.
"""

from __future__ import annotations

import numpy as np

from .symbolic import SymbolicArm


def solve_ik(
    chain: SymbolicArm,
    target: np.ndarray,
    seed: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    tol: float = 1e-10,
    max_iter: int = 300,
    damping: float = 1e-2,
) -> tuple[np.ndarray, float]:
    """Joints ``phi`` with ``r(phi) = target``, starting from ``seed`` and kept within ``[lower, upper]``.

    Args:
        chain: The symbolic arm (for ``r`` and its Jacobian).
        target: (3,) wanted ``p_ee - c`` [m].
        seed: (n,) starting joints [rad or m].
        lower, upper: (n,) joint bounds (``+-inf`` allowed).
        tol: Stop when ``|e| <= tol`` [m].
        max_iter: Largest number of accepted or rejected steps.
        damping: Initial ``lambda`` [m].

    Returns:
        ``(phi, |e|)``: the best joints found and their error [m].
    """
    phi = np.clip(np.asarray(seed, dtype=float), lower, upper)
    target = np.asarray(target, dtype=float)
    error = chain.r_value(phi) - target
    norm = float(np.linalg.norm(error))
    lam = damping
    for _ in range(max_iter):
        if norm <= tol:
            break
        J = chain.jacobian(phi)
        step = -J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(3), error)
        trial = np.clip(phi + step, lower, upper)
        trial_error = chain.r_value(trial) - target
        trial_norm = float(np.linalg.norm(trial_error))
        if trial_norm < norm:
            phi, error, norm = trial, trial_error, trial_norm
            lam = max(lam * 0.3, 1e-9)
        else:
            lam *= 4.0
            if lam > 1e6:
                break
    return phi, norm


#: An IK solution counts as reaching the target within this [m].
IK_ACCEPT = 1e-6


def solve_ik_starts(
    chain: SymbolicArm,
    target: np.ndarray,
    seed: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    starts: int = 8,
    rng_seed: int = 0,
) -> tuple[np.ndarray, float]:
    """:func:`solve_ik` from ``seed``, then, if that misses (``> IK_ACCEPT``), from ``starts - 1``
    random joints within the bounds (``seed +- pi`` on an unbounded side; a fixed ``rng_seed``, so
    the result is reproducible). Returns the solution nearest ``seed`` among those within
    :data:`IK_ACCEPT`, else the one of least error, with its error [m]."""
    phi, norm = solve_ik(chain, target, seed, lower, upper)
    if norm <= IK_ACCEPT:
        return phi, norm
    seed = np.asarray(seed, dtype=float)
    low = np.where(np.isfinite(lower), lower, seed - np.pi)
    high = np.where(np.isfinite(upper), upper, seed + np.pi)
    rng = np.random.default_rng(rng_seed)
    best = (phi, norm)
    nearest: tuple[np.ndarray, float] | None = None
    for _ in range(starts - 1):
        trial, error = solve_ik(chain, target, rng.uniform(low, high), lower, upper)
        if error <= IK_ACCEPT and (nearest is None or np.linalg.norm(trial - seed) < np.linalg.norm(nearest[0] - seed)):
            nearest = (trial, error)
        if error < best[1]:
            best = (trial, error)
    return nearest if nearest is not None else best
