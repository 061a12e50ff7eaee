"""Damped least-squares inverse kinematics of ``r(phi) = p_ee - c`` (an initial guess for the optimiser).

With zero momentum the system CoM stays where it started, so a goal ``p`` in
the world is reached when ``r(phi) = p - c_0`` (attitude held). This solves
that position task, ignoring the reactionless constraint:

    e = r(phi) - r*,   dphi = -J^T (J J^T + lambda^2 I)^-1 e,   phi <- clip(phi + dphi)

with ``J = dr/dphi`` [m/rad] and a damping ``lambda`` [m] that shrinks after a
step that lowers ``|e|`` and grows after one that does not (Levenberg-Marquardt).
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
