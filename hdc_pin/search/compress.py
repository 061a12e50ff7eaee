"""Shorter long plans: the same goal with fewer segments and less joint arc.

Once a steered sequence reaches the goal:

1. *merge*: repeated primitives are joined and opposite ones cancelled
   (:func:`~hdc_pin.search.steer.append_segments`; exact: the same path);
2. *absorb*: each of the last ``long_window`` segments is removed, from
   the end backwards, where the polish of the durations of the segments
   after it brings the end effector back within the target, within the joint
   limits and clear of collisions (checked on the changed part of the path),
   with no more joint arc than before.

Every trial is a counted rollout; the pass stops when the budget is spent,
keeping what it has.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..exceptions import BudgetSpent
from ..rollout import Segment
from .context import SearchContext
from .steer import Steering, append_segments, arc_of


def merged(segments: Sequence[Segment]) -> list[Segment]:
    """``segments`` with repeated primitives joined and opposite ones cancelled (the same path)."""
    out: list[Segment] = []
    append_segments(out, segments)
    return out


def compress(ctx: SearchContext, segments: Sequence[Segment]) -> list[Segment]:
    """The shortened sequence (see the module docstring): no more segments and no more arc, still reaching the target."""
    sequence = merged(segments)
    steering = Steering(ctx)
    try:
        sequence = _absorb(ctx, steering, sequence)
    except BudgetSpent:
        pass
    return sequence


def _absorb(ctx: SearchContext, steering: Steering, sequence: list[Segment]) -> list[Segment]:
    """Remove segments of the last ``long_window`` whose effect the polish of the ones after them takes over."""
    problem = ctx.problem
    window = ctx.options.long_window
    first = max(0, len(sequence) - window - 1)
    start = steering.roll(sequence[:first], problem.start).joints  # where the tried part begins
    base_index = first
    bases = steering.states_along(sequence[first:], start)
    k = len(sequence) - 2
    while k >= base_index:
        trial = sequence[k + 1 :]
        if not trial:
            k -= 1
            continue
        start = bases[k - base_index]
        end = steering.roll(trial, start)
        polished, merit, end = steering.polish_window(start, list(trial), steering.merit(end), end)
        error = float(np.linalg.norm(end.ee_world - problem.goal))
        if error <= ctx.target and np.isfinite(merit) and steering.path_fault(polished, start) is None:
            kept = sequence[:k]
            append_segments(kept, polished)
            if len(kept) < len(sequence) and arc_of(kept) <= arc_of(sequence):
                sequence = kept
                del bases[k - base_index + 1 :]
                bases.extend(steering.states_along(sequence[k:], bases[-1])[1:])
        k -= 1
    return sequence
