"""Tangent finish: append up to three primitives whose end-effector tangents reach the goal.

At the end configuration of ``(c, x)`` every signed primitive moves the end
effector along a tangent ``a = J* qdot^a`` [m per unit of tau]. The
non-negative least squares problem

    min |A t - (p_goal - p_ee)|,   t >= 0

over all signed tangents (:func:`~hdc_pin.search.nnls.nnls`) picks at most three of them with
durations ``t``: a first-order step to the goal that uses well-spread
directions (where greedy choices all point the same way), trusted up to
``finish_trust`` per slot, which the polish then makes exact. It fills the
free slots after the last active one.

:func:`improve` is what every constructed point goes through: the polish,
then the finish if the point is still short of the target.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import SingularPrimitive
from .context import Point, SearchContext, last_active_slot
from .nnls import nnls
from .polish import polish


def finish(ctx: SearchContext, c: tuple, x: np.ndarray) -> Point | None:
    """The tangent finish of ``(c, x)`` in its free slots, polished there; None if it has nothing to add.

    Costs one evaluation for the prefix rollout (or, from the start, the
    tangents), then the polish's.
    """
    last_active = last_active_slot(c)
    free = ctx.h - 1 - last_active
    if free < 1:
        return None
    rollout = ctx.problem.rollout
    if last_active >= 0:
        phi = ctx.state_after(c, x, last_active + 1)
    else:
        ctx.ledger.spend("rollouts")
        phi = ctx.problem.start.copy()
    ee, _ = rollout.ee_and_base_in_world(phi)
    J = rollout.ee_jacobian(phi)
    codes, columns = [], []
    for code in ctx.codes:
        if code == 0:
            continue
        joints = list(rollout.primitive(code).joints)
        try:
            columns.append(J[:, joints] @ rollout.joint_rate(phi, code)[joints])
        except SingularPrimitive:
            continue
        codes.append(code)
    if not codes:
        return None
    t, _ = nnls(np.array(columns).T, ctx.problem.goal - ee)
    chosen = [k for k in np.argsort(-t) if t[k] > 0][:free]
    if not chosen:
        return None
    scale = min(1.0, ctx.options.finish_trust / max(float(t[k]) for k in chosen))
    c2, x2 = list(c), np.array(x, dtype=float)
    for slot, k in enumerate(chosen, start=last_active + 1):
        c2[slot], x2[slot] = codes[k], min(scale * float(t[k]), ctx.problem.max_duration)
    candidate = (tuple(c2), x2)
    polished = polish(ctx, *candidate, only=range(last_active + 1, ctx.h))
    return polished or candidate


def improve(ctx: SearchContext, c: tuple, x: np.ndarray) -> Point:
    """Polish a constructed point, then finish it in its free slots if still short of the target."""
    if not ctx.options.polish:
        return c, x
    c, x = polish(ctx, c, x) or (c, x)
    if ctx.evaluate(c, x).error > ctx.target:
        finished = finish(ctx, c, x)
        if finished is not None and ctx.evaluate(*finished).error < ctx.evaluate(c, x).error:
            return finished
    return c, x
