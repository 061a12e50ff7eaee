"""Thinning what the HTML replay draws: keep only the samples that linear interpolation cannot reproduce.

The viewer interpolates an animation track linearly between its keyframes
(quaternions by slerp) and draws a path as straight segments between its
points. A sample ``k`` between two kept samples ``a < k < b`` is not needed
when the straight interpolation at its parameter reproduces it::

    s = (u_k - u_a) / (u_b - u_a),    |v_k - ((1 - s) v_a + s v_b)|_inf <= tol

(``u``: the keyframe time, or the arc length along a path; ``v``: the values,
scaled so that ``tol`` is 1 in every component). :func:`keep_indices` selects
such a subset by Ramer-Douglas-Peucker splitting: keep both ends; while some
sample between two kept ones deviates by more than ``tol``, keep the one that
deviates most. Every dropped sample is then within ``tol`` of what the viewer
shows in its place (checked by :func:`interpolation_error`), so the replay looks
the same, while stretches of steady motion (a link that does not move, a
primitive turning at constant rate) shrink to a few samples.
"""

from __future__ import annotations

import numpy as np

#: Path and keyframe positions are kept to this fraction of the scene's radius (0.1 mm for a 1 m scene).
POSITION_FRACTION = 1e-4
#: Keyframe quaternions are kept to this per component (about 2e-4 rad of rotation).
QUATERNION_TOLERANCE = 1e-4


def _deviations(u: np.ndarray, v: np.ndarray, a: int, b: int) -> np.ndarray:
    """|v_k - lerp(v_a, v_b)|_inf for a < k < b (parameter ``u``)."""
    span = u[b] - u[a]
    s = (u[a + 1 : b] - u[a]) / span if span > 0 else np.zeros(b - a - 1)
    line = v[a] + s[:, None] * (v[b] - v[a])
    return np.max(np.abs(v[a + 1 : b] - line), axis=1)


def keep_indices(u: np.ndarray, values: np.ndarray, tolerance: float | np.ndarray, fixed: np.ndarray | None = None) -> np.ndarray:
    """Indices (sorted) of the samples to keep (module docstring).

    Args:
        u: (k,) non-decreasing parameter (time [s] or arc length [m]).
        values: (k,) or (k, d) samples.
        tolerance: Largest deviation allowed, one or one per component (> 0).
        fixed: Indices that must be kept (e.g. where a path changes colour); both ends always are.
    """
    u = np.asarray(u, dtype=float)
    v = np.asarray(values, dtype=float).reshape(len(u), -1) / np.asarray(tolerance, dtype=float)
    count = len(u)
    if count <= 2:
        return np.arange(count)
    extra = np.zeros(0, dtype=int) if fixed is None else np.asarray(fixed, dtype=int)
    anchors = np.unique(np.r_[np.array([0, count - 1]), extra]).astype(int)
    keep = np.zeros(count, dtype=bool)
    keep[anchors] = True
    stack = [(int(a), int(b)) for a, b in zip(anchors[:-1], anchors[1:]) if b - a > 1]
    while stack:
        a, b = stack.pop()
        deviation = _deviations(u, v, a, b)
        worst = int(np.argmax(deviation))
        if deviation[worst] > 1.0:
            k = a + 1 + worst
            keep[k] = True
            stack.extend(pair for pair in ((a, k), (k, b)) if pair[1] - pair[0] > 1)
    return np.flatnonzero(keep)


def interpolation_error(u: np.ndarray, values: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """(d,) largest deviation per component of the samples from the interpolation of the ``kept`` ones."""
    v = np.asarray(values, dtype=float).reshape(len(u), -1)
    rebuilt = np.column_stack([np.interp(u, np.asarray(u)[kept], v[kept, j]) for j in range(v.shape[1])])
    return np.max(np.abs(rebuilt - v), axis=0)


def arc_parameter(points: np.ndarray) -> np.ndarray:
    """(k,) cumulative length along the polyline ``points`` (k, 3) [m], from 0."""
    steps = np.linalg.norm(np.diff(np.asarray(points, dtype=float), axis=0), axis=1)
    return np.r_[0.0, np.cumsum(steps)]
