"""The damped least-squares (Levenberg-Marquardt) step shared by the polish and the steering's window polish.

For a residual ``r`` (m,) and its Jacobian ``J`` (m, k) in the durations, a step is

    delta = -(J^T J + lambda s I)^-1 J^T r,    s = tr(J^T J) / k + 1e-12

(``s`` makes ``lambda`` relative to the Jacobian's scale). A step is tried
at most ``attempts`` times, ``lambda`` multiplied by 100 after each refused
one; an accepted step divides it by 10 (floor 1e-9) for the next call.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import numpy as np

T = TypeVar("T")

#: Tries of one step, the damping growing 100-fold after each refused one.
ATTEMPTS = 4
#: Smallest damping after accepted steps.
MIN_DAMPING = 1e-9


def damped_step(
    J: np.ndarray, residual: np.ndarray, damping: float, accept: Callable[[np.ndarray], T | None], attempts: int = ATTEMPTS
) -> tuple[T | None, float]:
    """Try damped Gauss-Newton steps until ``accept(delta)`` returns something (not None).

    Args:
        J: (m, k) Jacobian of the residual in the k variables.
        residual: (m,) residual at the current point.
        damping: ``lambda`` of the first try.
        accept: Evaluates the point moved by ``delta`` (k,); returns its answer, or None to refuse it.
        attempts: Tries before giving up.

    Returns:
        ``accept``'s answer (None if every try was refused) and the damping for the next step.
    """
    JtJ = J.T @ J
    k = JtJ.shape[0]
    for _ in range(attempts):
        delta = np.linalg.solve(JtJ + damping * (np.trace(JtJ) / k + 1e-12) * np.eye(k), -J.T @ residual)
        answer = accept(delta)
        if answer is not None:
            return answer, max(damping / 10, MIN_DAMPING)
        damping *= 100
    return None, damping
