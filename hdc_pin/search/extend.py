"""Extension: fill the incumbent's free slots after its last active one.

Once per incumbent that is short of the target and has a free slot: the
tangent finish, then the greedy construction from the configuration the
incumbent reaches, improved (polish, finish).
"""

from __future__ import annotations

from collections.abc import Iterator

from ..mads import SearchState
from .context import Point, SearchContext, last_active_slot, point_key
from .finish import finish, improve
from .greedy import greedy_fill


class Extend:
    """Search idea: extend the incumbent into its free slots (once per incumbent)."""

    name = "extend"

    def __init__(self) -> None:
        self.extended: set = set()  # keys of incumbents already extended

    def propose(self, state: SearchState, ctx: SearchContext) -> Iterator[Point]:
        if not ctx.options.greedy or state.objective <= ctx.target:
            return
        c, x = state.categorical, state.continuous
        key = point_key(c, x)
        first_free = last_active_slot(c) + 1
        if first_free >= ctx.h or key in self.extended:
            return
        self.extended.add(key)
        finished = finish(ctx, c, x) if ctx.options.polish else None
        if finished is not None:
            yield finished
        built = greedy_fill(ctx, c, x, first_slot=first_free)
        if built is not None:
            yield improve(ctx, *built)
