"""Evaluation of trial points: the cache, the exact budget, the best points, the stopping tests."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .barrier import Point
from .types import STEPS, Blackbox, MadsOptions, MadsProgress, ProgressCallback


class Stop(Exception):
    """Raised inside the evaluation machinery to end the run."""

    def __init__(self, status: str) -> None:
        super().__init__(status)
        self.status = status


class Evaluator:
    """Calls the blackbox through the cache and enforces the stopping rules."""

    def __init__(
        self,
        blackbox: Blackbox,
        lower: np.ndarray,
        quantum: np.ndarray,
        options: MadsOptions,
        callback: ProgressCallback | None,
        start: float,
    ) -> None:
        self._blackbox = blackbox
        self._lower = lower
        self._quantum = quantum
        self._options = options
        self._callback = callback
        self._start = start
        self._cache: dict[tuple, Point] = {}
        self.on_new_point: Callable[[Point], None] = lambda point: None
        self.evaluations = 0
        self.cache_hits = 0
        self.iterations = 0
        self.step = "initial"
        self.counts: dict[str, int] = {step: 0 for step in STEPS}
        self.best_feasible: Point | None = None
        self.best_infeasible: Point | None = None
        self.history: list[tuple[int, float, float]] = []

    def _key(self, c: tuple, x: np.ndarray) -> tuple:
        """Cache key: ``c`` and ``x`` quantised relative to each scale."""
        grid = np.rint((x - self._lower) / self._quantum)
        return (c, tuple(int(v) for v in grid))

    def __call__(self, c: tuple, x: np.ndarray) -> Point:
        """Evaluate ``(c, x)`` (cached); may raise :class:`Stop`."""
        key = self._key(c, x)
        cached = self._cache.get(key)
        if cached is not None:
            self.cache_hits += 1
            return cached
        if self.evaluations >= self._options.max_evaluations:
            raise Stop("max_evaluations")
        output = self._blackbox(c, x.copy())
        self.evaluations += 1
        self.counts[self.step] += 1
        point = Point(c, x.copy(), *aggregate(output))
        self._cache[key] = point
        if point.accepted:
            self._track_best(point)
            self.on_new_point(point)
        self._check_stop(point)
        return point

    def _track_best(self, point: Point) -> None:
        """Update the best feasible / least infeasible points and the history."""
        if point.feasible:
            if self.best_feasible is None or point.f < self.best_feasible.f:
                self.best_feasible = point
                self.history.append((self.evaluations, point.f, 0.0))
        elif self.best_infeasible is None or (point.h, point.f) < (
            self.best_infeasible.h,
            self.best_infeasible.f,
        ):
            self.best_infeasible = point
            if self.best_feasible is None:
                self.history.append((self.evaluations, math.inf, point.h))

    def best(self) -> Point | None:
        """Best feasible point, else least infeasible one, else None."""
        return self.best_feasible or self.best_infeasible

    def progress(self) -> MadsProgress:
        """Snapshot passed to the user callback."""
        best = self.best()
        return MadsProgress(
            evaluations=self.evaluations,
            iterations=self.iterations,
            best_feasible_objective=(
                self.best_feasible.f if self.best_feasible is not None else math.inf
            ),
            best_violation=best.h if best is not None else math.inf,
            elapsed=time.perf_counter() - self._start,
        )

    def _check_stop(self, point: Point) -> None:
        """Raise :class:`Stop` after an evaluation if a stopping rule fires."""
        target = self._options.target_objective
        if target is not None and point.feasible and point.f <= target:
            raise Stop("target_reached")
        if self._callback is not None and self._callback(self.progress()) is True:
            raise Stop("stopped")
        if self.evaluations >= self._options.max_evaluations:
            raise Stop("max_evaluations")


def aggregate(output: Any) -> tuple[float, float]:
    """Turn a blackbox output ``(f, constraints)`` into ``(f, h)``; inf if not evaluable."""
    try:
        f_raw, constraints = output
    except (TypeError, ValueError):
        raise ValueError(
            f"the blackbox must return a pair (f, constraints), got {output!r}"
        ) from None
    f = float(f_raw)
    g = np.asarray(constraints if constraints is not None else (), dtype=float).ravel()
    if not math.isfinite(f) or not np.all(np.isfinite(g)):
        return math.inf, math.inf
    h = float(np.sum(np.maximum(g, 0.0) ** 2))
    return f, h
