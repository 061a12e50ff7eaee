"""Non-negative least squares, ``min |A x - b|`` subject to ``x >= 0`` (Lawson and Hanson's active set).

The tangent finish solves one such problem of 3 rows per call. This is the
textbook algorithm (Lawson & Hanson, *Solving Least Squares Problems*, 1974,
ch. 23) on numpy's ``lstsq``; ``scipy.optimize.nnls`` computes the same, but
importing ``scipy.optimize`` costs half a second of every command's start-up
(tests/test_nnls.py checks the two agree).
"""

from __future__ import annotations

import numpy as np


def nnls(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """The non-negative least-squares solution of ``A x ~ b``, and ``|A x - b|``.

    Args:
        A: (m, n) matrix.
        b: (m,) right-hand side.

    Returns:
        ``x`` (n,) >= 0 and the residual norm.
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    m, n = A.shape
    x = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    tol = 10.0 * np.finfo(float).eps * max(m, n) * max(float(np.abs(A).sum(axis=0).max(initial=0.0)), 1.0)
    for _ in range(3 * n + 1):
        w = A.T @ (b - A @ x)  # the negative gradient: positive entries would lower the residual
        free = ~passive & (w > tol)
        if not free.any():
            break
        passive[int(np.argmax(np.where(free, w, -np.inf)))] = True
        while True:
            z = np.zeros(n)
            z[passive] = np.linalg.lstsq(A[:, passive], b, rcond=None)[0]
            if np.all(z[passive] > tol):
                x = z
                break
            # Step from x towards z until the first passive variable reaches 0; it leaves the set.
            leaving = passive & (z <= tol)
            alpha = float(np.min(x[leaving] / (x[leaving] - z[leaving])))
            x = x + alpha * (z - x)
            passive &= x > tol
            x[~passive] = 0.0
            if not passive.any():
                break
    return x, float(np.linalg.norm(A @ x - b))
