"""The mesh and frame of the continuous variables, and the OrthoMADS poll directions (package docstring)."""

from __future__ import annotations

import numpy as np


def frame_size(level: int) -> float:
    """Relative frame (poll) size ``Delta = 2^-l``."""
    return 2.0 ** (-level)


def mesh_size(level: int) -> float:
    """Relative mesh size ``delta = min(Delta, Delta^2)``."""
    return 4.0 ** (-level) if level >= 0 else 2.0 ** (-level)


def steps_per_frame(level: int) -> float:
    """Number of mesh steps in a frame, ``Delta / delta``."""
    return 2.0**level if level > 0 else 1.0


def scale_to_frame(vector: np.ndarray, steps: float) -> np.ndarray:
    """Scale ``vector`` so its largest component is ``steps`` and round it."""
    return np.rint(vector * (steps / np.max(np.abs(vector))))


def householder_basis(rng: np.random.Generator, n: int, steps: float) -> np.ndarray:
    """Householder basis rounded to the mesh: an ``(n, n)`` array of directions (rows)."""
    for _ in range(10):
        v = rng.standard_normal(n)
        norm2 = float(v @ v)
        if norm2 == 0.0:
            continue
        householder = norm2 * np.eye(n) - 2.0 * np.outer(v, v)  # symmetric, orthogonal rows
        basis = np.array([scale_to_frame(row, steps) for row in householder])
        if np.linalg.matrix_rank(basis) == n:
            return basis
    return steps * np.eye(n)


def poll_directions(
    rng: np.random.Generator, n: int, level: int, n_plus_1: bool
) -> np.ndarray:
    """Poll directions in mesh units (rows), on the boundary of the frame."""
    if n == 0:
        return np.zeros((0, 0))
    steps = steps_per_frame(level)
    basis = householder_basis(rng, n, steps)
    if n_plus_1:
        last = scale_to_frame(-basis.sum(axis=0), steps)
        # [B; last] positively spans R^n iff last = B^T lam with all lam < 0.
        lam = np.linalg.solve(basis.T, last)
        if np.all(lam < 0.0):
            return np.vstack([basis, last])
    return np.vstack([basis, -basis])


def order_directions(directions: np.ndarray, preferred: np.ndarray | None) -> np.ndarray:
    """Sort directions by decreasing cosine with the last successful one."""
    if preferred is None or len(directions) == 0:
        return directions
    norm = np.linalg.norm(preferred)
    if norm == 0.0:
        return directions
    cosines = directions @ preferred / (np.linalg.norm(directions, axis=1) * norm)
    return directions[np.argsort(-cosines, kind="stable")]
