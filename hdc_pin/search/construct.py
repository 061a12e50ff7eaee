"""First construction: from the initial guess, in MADS's first iteration.

First the tangent finish alone (enough for a nearby goal), then, if that does
not reach the target, the greedy construction from the start, improved
(polish, finish). The better of the two is proposed first: MADS stops at the
first candidate that improves its incumbent.
"""

from __future__ import annotations

from collections.abc import Iterator

from ..mads import SearchState
from .context import Point, SearchContext
from .finish import finish, improve
from .greedy import greedy_fill


class Construct:
    """Search idea: build a sequence from the start (first iteration only)."""

    name = "construct"

    def propose(self, state: SearchState, ctx: SearchContext) -> Iterator[Point]:
        if state.iteration != 0:
            return
        c, x = state.categorical, state.continuous
        candidates = []
        finished = finish(ctx, c, x) if ctx.options.polish else None
        if finished is not None:
            candidates.append(finished)
        if finished is None or ctx.evaluate(*finished).error > ctx.target:
            built = greedy_fill(ctx, c, x, first_slot=0) if ctx.options.greedy else None
            if built is not None:
                candidates.append(improve(ctx, *built))
        yield from sorted(candidates, key=lambda p: ctx.merit(*p))
