"""Greedy scans: fill slots one by one with the primitive curve that gets closest to the goal.

Every primitive's path from a configuration is a curve, cheap to scan
(:meth:`~hdc_pin.rollout.base.RolloutBackend.scan`, one evaluation each).
Slot by slot, every allowed signed primitive's curve is scanned from the
configuration reached so far, within the joint limits (``limit_margin``) and
free of collisions, and the node closest to the goal is kept; the
construction stops when no curve gets closer, or at the target. The last
``reserve`` slots are left to the tangent finish.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .context import Point, SearchContext


def greedy_fill(
    ctx: SearchContext, c: Sequence[int], x: np.ndarray, first_slot: int, forced: int | None = None
) -> Point | None:
    """Fill slots ``first_slot..h-reserve-1`` greedily from the configuration reached before them.

    ``forced`` restricts the first filled slot to one signed primitive (a
    restart), even if its curve gets no closer. Returns the new point, or
    None if no curve gets closer to the goal.
    """
    problem = ctx.problem
    rollout, goal = problem.rollout, problem.goal
    c, x = list(c), np.array(x, dtype=float)
    phi = ctx.state_after(c, x, first_slot) if first_slot else problem.start.copy()
    current = float(np.linalg.norm(rollout.ee_and_base_in_world(phi)[0] - goal))
    changed = False
    for slot in range(first_slot, max(first_slot, ctx.h - ctx.reserve)):
        scans = {}
        for code in ctx.codes:
            if code == 0 or (forced is not None and slot == first_slot and code != forced):
                continue
            ctx.ledger.spend("scans")
            scan = ctx.rollout.scan(phi, code, problem.max_duration, spacing=problem.task.rollout.step)
            inside = np.min(problem.arm.limit_margin(scan.joints), axis=1) >= ctx.options.limit_margin
            distance = np.where(inside, np.linalg.norm(scan.ee_world - goal, axis=1), np.inf)
            distance[0] = np.inf  # the start of the curve is no move
            scans[code] = (scan, distance)
        bound = math.inf if forced is not None and slot == first_slot else current
        best = closest_clear_node(ctx, scans, bound)
        if best is None:
            break
        current, c[slot], x[slot], phi = best
        changed = True
        if current <= ctx.target:
            break
    for slot in range(ctx.h):  # a stop code keeps the incumbent's duration, harmless
        if c[slot] == 0 and slot >= first_slot:
            x[slot] = 0.0
    return (tuple(c), x) if changed else None


def closest_clear_node(ctx: SearchContext, scans: dict, bound: float) -> tuple[float, int, float, np.ndarray] | None:
    """The scanned node closest to the goal (closer than ``bound`` [m]) reached without collision.

    Args:
        ctx: The search context (its problem's collision test).
        scans: ``{code: (scan, distance)}``, ``distance`` (K,) to the goal of each
            node [m], ``inf`` where a node is excluded. Modified: a curve's
            distances are cut at its first collision.
        bound: Only nodes closer than this count.

    Returns:
        ``(distance, code, tau, joints)`` of the winner, or None.

    Only the winner's curve is checked, node by node up to the winner (the
    scan's spacing; the full evaluation checks densely later). A collision
    cuts that curve there and the next best node is tried.
    """
    checked = {code: 0 for code in scans}  # nodes known clear on each curve
    while scans:
        nearest = {code: int(np.argmin(distance)) for code, (_, distance) in scans.items()}
        code = min(nearest, key=lambda k: scans[k][1][nearest[k]])
        scan, distance = scans[code]
        k = nearest[code]
        if not distance[k] < bound:
            return None
        hit = next((i for i in range(checked[code] + 1, k + 1) if ctx.problem.collides(scan.joints[i])), None)
        if hit is None:
            return float(distance[k]), code, float(scan.tau[k]), scan.joints[k]
        distance[hit:] = np.inf  # the curve is cut at its first collision
        checked[code] = hit - 1
    return None
