"""Restarts: new sequences from the start when the incumbent stalls.

Two kinds, alternated so that each gets half of the restarts' evaluations:

- the greedy construction with its first slot forced to each signed
  primitive in turn (each code once per run);
- random sequences of 1-3 primitives with durations in [0.1, 2] s (seeded by
  MADS's generator),

each improved (polish, finish). A search step runs restarts until one beats
the incumbent or the restarts have used ``restart_share`` of all evaluations
so far (at least one runs per step), a budget share like NOMAD's VNS search
trigger; it proposes the improving one, else the best of the step.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from ..mads import SearchState
from .context import Point, SearchContext
from .finish import improve
from .greedy import greedy_fill

GREEDY, RANDOM = "greedy_restart", "random_restart"


class Restarts:
    """Search idea: restarts from the start, within their share of the budget."""

    name = "restarts"

    def __init__(self) -> None:
        self.forced: list[int] | None = None  # codes not yet forced into the first slot

    def propose(self, state: SearchState, ctx: SearchContext) -> Iterator[Point]:
        if not ctx.options.greedy or state.objective <= ctx.target:
            return
        if self.forced is None:
            self.forced = [code for code in ctx.codes if code != 0]
        ledger = ctx.ledger
        best, best_merit = None, (True, math.inf)
        while True:
            before = ledger.evaluations
            point = self._restart(ctx, state.continuous, state.rng)
            if point is not None:
                e = ctx.evaluate(*point)
                if ctx.feasible(e) and (state.violation > 0 or e.error < state.objective):
                    yield point
                    return
                merit = ctx.merit(*point)
                if merit < best_merit:
                    best, best_merit = point, merit
            spent_nothing = ledger.evaluations == before  # nothing left to try
            used = ledger.spent_on(GREEDY) + ledger.spent_on(RANDOM)
            if spent_nothing or used >= ctx.options.restart_share * ledger.evaluations:
                break
        if best is not None:
            yield best

    def _restart(self, ctx: SearchContext, x: np.ndarray, rng: np.random.Generator) -> Point | None:
        """One restart, improved; None if it gives nothing feasible. ``x``: the template durations."""
        ledger = ctx.ledger
        if self.forced and ledger.spent_on(GREEDY) <= ledger.spent_on(RANDOM):
            with ledger.charge(GREEDY):
                built = greedy_fill(ctx, ctx.problem.initial_primitives, x, first_slot=0, forced=self.forced.pop(0))
                return None if built is None else improve(ctx, *built)
        with ledger.charge(RANDOM):
            return self._random(ctx, rng)

    def _random(self, ctx: SearchContext, rng: np.random.Generator) -> Point | None:
        """A random sequence of 1-3 primitives from the start, improved; None if infeasible."""
        moving = [code for code in ctx.codes if code != 0]
        if not moving:
            return None
        ctx.ledger.note("random_restarts")
        k = int(rng.integers(1, min(3, ctx.h) + 1))
        c = [int(code) for code in rng.choice(moving, size=k)] + [0] * (ctx.h - k)
        durations = np.zeros(ctx.h)
        durations[:k] = rng.uniform(0.1, min(2.0, ctx.problem.max_duration), size=k)
        if not ctx.feasible(ctx.evaluate(c, durations)):
            return None
        return improve(ctx, tuple(c), durations)
