"""Evaluated points and the progressive barrier (Audet & Dennis 2009): incumbents, filter, ``h_max``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .types import DOMINATING, IMPROVING, NONE


@dataclass(frozen=True, slots=True, eq=False)
class Point:
    """An evaluated point: ``f`` and ``h`` are inf when rejected."""

    c: tuple
    x: np.ndarray
    f: float
    h: float

    @property
    def accepted(self) -> bool:
        return math.isfinite(self.f) and math.isfinite(self.h)

    @property
    def feasible(self) -> bool:
        return self.accepted and self.h == 0.0


def dominates(a: Point, b: Point) -> bool:
    """Pareto dominance in (h, f), as in the progressive barrier paper."""
    return a.h <= b.h and a.f <= b.f and (a.h < b.h or a.f < b.f)


def locally_better(a: Point, b: Point, h_max: float) -> bool:
    """Whether ``a`` should replace ``b`` as centre of a (local) extended poll."""
    if not a.accepted or a.h > h_max:
        return False
    if b.feasible:
        return a.feasible and a.f < b.f
    if a.feasible or not b.accepted:
        return True
    return dominates(a, b)


@dataclass(frozen=True)
class Reference:
    """Incumbents and threshold frozen at the start of an iteration."""

    feasible: Point | None
    infeasible: Point | None
    h_max: float

    def classify(self, point: Point) -> int:
        """Outcome that ``point`` gives to the iteration."""
        if not point.accepted:
            return NONE
        if point.h == 0.0:
            if self.feasible is None or point.f < self.feasible.f:
                return DOMINATING
            return NONE
        if point.h > self.h_max:
            return NONE
        if self.infeasible is None:
            # No incumbent at all (rejected start): any accepted point dominates.
            return DOMINATING if self.feasible is None else NONE
        if dominates(point, self.infeasible):
            return DOMINATING
        return IMPROVING if point.h < self.infeasible.h else NONE

    def improves_primary(self, point: Point) -> bool:
        """Whether a dominating ``point`` improves the primary incumbent."""
        if self.feasible is not None:
            return point.feasible and point.f < self.feasible.f
        return self.classify(point) == DOMINATING

    def centres(self) -> list[Point]:
        """Primary then secondary poll centre."""
        return [p for p in (self.feasible, self.infeasible) if p is not None]


class Barrier:
    """Feasible incumbent, filter of infeasible points and threshold ``h_max``."""

    def __init__(self) -> None:
        self.feasible: Point | None = None
        self.infeasible: Point | None = None
        self.h_max = math.inf
        self._filter: list[Point] = []

    def reference(self) -> Reference:
        """Freeze the incumbents and ``h_max`` at the start of an iteration."""
        return Reference(self.feasible, self.infeasible, self.h_max)

    def add(self, point: Point) -> None:
        """Offer an accepted point to the barrier (called on every evaluation)."""
        if point.h == 0.0:
            if self.feasible is None or point.f < self.feasible.f:
                self.feasible = point
            return
        if point.h > self.h_max:
            return  # rejected by the barrier
        for other in self._filter:
            if dominates(other, point) or (other.h == point.h and other.f == point.f):
                return
        self._filter = [p for p in self._filter if not dominates(point, p)]
        self._filter.append(point)

    def end_iteration(self, outcome: int, reference: Reference) -> None:
        """Update ``h_max`` and the infeasible incumbent (Audet & Dennis 2009)."""
        previous = reference.infeasible
        if previous is not None:
            if outcome == IMPROVING:
                below = [p.h for p in self._filter if p.h < previous.h]
                self.h_max = max(below) if below else previous.h
            else:
                self.h_max = previous.h
        self._filter = [p for p in self._filter if p.h <= self.h_max]
        # Largest h under the threshold = best f of the non-dominated filter.
        self.infeasible = (
            min(self._filter, key=lambda p: (p.f, -p.h)) if self._filter else None
        )
