"""Duration polish: Levenberg-Marquardt on the signed durations of the active slots.

The end point ``p(T)`` of a fixed sequence is a smooth function of the
durations, and of the *signed* durations through zero: running ``-i`` for
``t`` retraces ``+i`` for ``t`` backwards (its rate is the exact opposite at
every point), so a duration pushed below zero reverses its primitive instead
of stopping at the bound. Each step solves

    (J^T J + mu tr(J^T J)/k I) delta = -J^T (p(T) - p_goal)

with a forward-difference Jacobian ``J`` (3 x k, step ``finite_difference``),
keeps it only if it improves while staying feasible (else raises ``mu``),
and stops at the target, after ``polish_iterations`` steps, or after three
steps in a row that gain under 10 % each (a bound or a local minimum). With
three or more active slots it converges quadratically where ``J`` has rank
3; with one it is the closest point along the curve.

As a search idea it polishes the incumbent once.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from ..mads import SearchState
from .context import Point, SearchContext, point_key
from .dls import damped_step


def polish(ctx: SearchContext, c: tuple, x: np.ndarray, only: Sequence[int] | None = None) -> Point | None:
    """LM on the active durations of ``(c, x)`` (or those in ``only``); the best feasible point found, or None."""
    active = [i for i, code in enumerate(c) if code != 0 and (only is None or i in only)]
    if not active:
        return None
    goal = ctx.problem.goal
    x = np.array(x, dtype=float)
    current = ctx.evaluate(c, x)
    if not ctx.feasible(current) and only is None:
        return None
    improved = False
    slow = 0  # consecutive steps that gained under 10 %
    damping = 1e-6
    eps = ctx.options.finite_difference
    for _ in range(ctx.options.polish_iterations):
        if current.error <= ctx.target:
            break
        r = current.end_effector - goal
        J = np.empty((3, len(active)))
        with ctx.ledger.charge("polish"):
            for col, i in enumerate(active):
                step = eps if x[i] + eps <= ctx.upper[i] else -eps
                probe = x.copy()
                probe[i] += step
                J[:, col] = (ctx.evaluate(c, probe).end_effector - current.end_effector) / step

        def accept(delta: np.ndarray, c=c, x=x, current=current):
            trial_c, trial = signed_step(ctx, c, x, active, delta)
            with ctx.ledger.charge("polish"):
                candidate = ctx.evaluate(trial_c, trial)
            return (trial_c, trial, candidate) if ctx.feasible(candidate) and candidate.error < current.error else None

        step, damping = damped_step(J, r, damping, accept)
        accepted = step is not None
        if accepted:
            trial_c, trial, candidate = step
            slow = slow + 1 if candidate.error > 0.9 * current.error else 0
            c, x, current, improved = trial_c, trial, candidate, True
        if not accepted or slow >= 3:
            break  # no step, or three under 10 %: not worth more
    ctx.polished.add(point_key(c, x))  # polishing it again would give the same answer
    return (c, x) if improved else None


def signed_step(ctx: SearchContext, c: tuple, x: np.ndarray, active: Sequence[int], delta: np.ndarray) -> Point:
    """Durations ``x + delta`` on the active slots, a duration driven below 0 reversing its primitive.

    Without the opposite code (``directions = "positive"``) the duration
    stops at 0. Durations are clipped to their bounds.
    """
    c2, x2 = list(c), np.array(x, dtype=float)
    for i, d in zip(active, delta):
        value = x2[i] + d
        if value < 0.0 and -c2[i] in ctx.codes:
            c2[i], value = -c2[i], -value
        x2[i] = min(max(value, ctx.lower[i]), ctx.upper[i])
    return tuple(c2), x2


class PolishIncumbent:
    """Search idea: polish MADS's incumbent, once per incumbent."""

    name = "polish"

    def propose(self, state: SearchState, ctx: SearchContext) -> Iterator[Point]:
        if not ctx.options.polish:
            return
        key = point_key(state.categorical, state.continuous)
        if key in ctx.polished:
            return
        ctx.polished.add(key)
        polished = polish(ctx, state.categorical, state.continuous)
        if polished is not None:
            yield polished
