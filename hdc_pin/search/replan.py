"""Receding realisation: follow an optimised path in stretches, re-optimising from where the primitives got.

A primitive sequence that follows a joint path strays from it: each step's
symmetric composition leaves an error along the brackets of the fields,
outside the distribution the primitives span, and no later step can take it
back (:func:`~hdc_pin.search.track.track_path` corrects only the part of the
offset they span). On long paths the stray adds up (measured: 1.6-2.1 rad off
a 6 rad UR5 path, exactly reactionless or not), and the end misses the goal
by centimetres. What matters is the end effector, not the path: so the path
is followed for one stretch (``1 / stretches`` of its knots), the trajectory
optimiser solves again from the joints the tracking reached (warm-started on
the rest of the old path), and the next stretch follows the new path; the
last stretch ends on a path that leads to the goal from where the primitives
actually are. Each stretch is a primitive sequence, so the result is exactly
reactionless; the polish (:func:`~hdc_pin.search.track.polish_sequence`)
closes what is left.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..problem import Problem
from ..rollout import Segment
from .steer import append_segments, arc_of
from .track import Tracked, track_path

#: A re-solve from joints ``phi`` (n,) warm-started on the joint path ``guess`` (K, n): the new knots
#: (K', n) from ``phi`` to the goal, or None when the optimiser does not converge.
Resolve = Callable[[np.ndarray, np.ndarray], "np.ndarray | None"]


def follow_replanning(
    problem: Problem, knots: np.ndarray, resolve: Resolve, stretches: int = 4, max_arc: float = math.inf
) -> Tracked:
    """Follow the path through ``knots`` (K+1, n) from the problem's start in ``stretches`` stretches,
    re-optimised (``resolve``) from the reached joints before each stretch but the first (module
    docstring). A re-solve that does not converge keeps the rest of the old path. ``max_arc`` [rad]
    bounds the whole sequence's arc, as in :func:`~hdc_pin.search.track.track_path`."""
    phi = np.array(problem.start, dtype=float)
    sequence: list[Segment] = []
    deviation, singular, gave_up = 0.0, None, False
    for stretch in range(stretches):
        if stretch > 0:
            renewed = resolve(phi, knots)
            knots = renewed if renewed is not None else np.vstack([phi, knots[1:]])
        left = stretches - stretch
        count = len(knots) - 1 if left == 1 else max(1, math.ceil((len(knots) - 1) / left))
        part = track_path(problem, knots[: count + 1], max_arc=max_arc - arc_of(sequence), start=phi)
        append_segments(sequence, part.segments)
        deviation, singular = max(deviation, part.deviation), singular or part.singular
        phi, knots, gave_up = part.end.joints, knots[count:], part.gave_up
        if gave_up or len(knots) < 2:
            break
    return Tracked(tuple(sequence), problem.rollout.end_state(sequence or [Segment(0, 0.0)]), deviation, singular, gave_up)
