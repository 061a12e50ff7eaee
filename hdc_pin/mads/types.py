"""MV-MADS public types: options, result, progress and search state; the user callbacks' signatures."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Maximum number of local moves of one extended poll (safety net: the local
#: frame doubles on every move, so a handful is normally enough).
EXTENDED_POLL_MAX_STEPS = 50

#: Cache quantum, relative to each variable's scale.
CACHE_QUANTUM = 1e-13

#: Evaluation steps, in the order of an iteration (keys of ``MadsResult.counts``).
STEPS = ("initial", "search", "poll_continuous", "poll_discrete", "extended_poll")

# Iteration outcomes (ordered).
NONE, IMPROVING, DOMINATING = 0, 1, 2


def is_int(value: Any) -> bool:
    """Whether ``value`` is an integer (bools excluded)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (bools excluded)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, bool
    )


@dataclass(frozen=True)
class MadsOptions:
    """Options of :func:`minimize`.

    Attributes:
        max_evaluations: Maximum number of blackbox calls (exact budget).
        max_iterations: Maximum number of iterations, or None for no limit.
        min_frame_size: Stop when the frame size, relative to each variable's
            scale, falls below this value after an unsuccessful iteration.
        initial_frame_size: Initial frame size (absolute), a scalar for all
            continuous variables or one value per variable.  It is also the
            scale of each variable.  Default: ``(upper - lower) / 10``.
        target_objective: Stop as soon as a feasible point with
            ``f <= target_objective`` is found (None: never).
        extended_poll_trigger: ``xi``, in units of ``f`` (and ``h``): a
            neighbour triggers an extended poll when
            ``f(y) < f(p) + xi`` and ``h(y) < h(p) + xi``.  0 or ``-inf``
            disables the extended poll.
        extended_poll_limit: Largest number of triggered neighbours polled
            from per iteration, the best (lowest ``f``, then ``h``) first;
            None polls from all (as in the MV-MADS papers).
        opportunistic: Stop each step at the first success (improvement of
            the primary incumbent).
        n_plus_1: Use n+1 poll directions instead of 2n.
        seed: Seed of the ``numpy.random.Generator`` drawing the directions.
    """

    max_evaluations: int = 20000
    max_iterations: int | None = None
    min_frame_size: float = 1e-6
    initial_frame_size: float | Sequence[float] | None = None
    target_objective: float | None = None
    extended_poll_trigger: float = 0.1
    extended_poll_limit: int | None = None
    opportunistic: bool = True
    n_plus_1: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        if not is_int(self.max_evaluations) or self.max_evaluations < 1:
            raise ValueError(
                f"max_evaluations must be a positive integer, got {self.max_evaluations!r}"
            )
        if self.max_iterations is not None and (
            not is_int(self.max_iterations) or self.max_iterations < 1
        ):
            raise ValueError(
                f"max_iterations must be None or a positive integer, got {self.max_iterations!r}"
            )
        if not is_real(self.min_frame_size) or not (
            0.0 < self.min_frame_size < math.inf
        ):
            raise ValueError(
                f"min_frame_size must be a positive finite number, got {self.min_frame_size!r}"
            )
        if self.initial_frame_size is not None:
            sizes = self.initial_frame_size
            if is_real(sizes):
                values: tuple[float, ...] = (float(sizes),)
            else:
                try:
                    values = tuple(float(v) for v in sizes)  # type: ignore[union-attr]
                except (TypeError, ValueError):
                    raise ValueError(
                        "initial_frame_size must be None, a number or a sequence of numbers, "
                        f"got {sizes!r}"
                    ) from None
                object.__setattr__(self, "initial_frame_size", values)
            if not all(0.0 < v < math.inf for v in values):
                raise ValueError(
                    f"initial_frame_size values must be positive and finite, got {sizes!r}"
                )
        if self.target_objective is not None and (
            not is_real(self.target_objective) or math.isnan(self.target_objective)
        ):
            raise ValueError(
                f"target_objective must be None or a number, got {self.target_objective!r}"
            )
        if not is_real(self.extended_poll_trigger) or math.isnan(self.extended_poll_trigger):
            raise ValueError(
                "extended_poll_trigger must be a number (not NaN), "
                f"got {self.extended_poll_trigger!r}"
            )
        if self.extended_poll_limit is not None and (
            not is_int(self.extended_poll_limit) or self.extended_poll_limit < 1
        ):
            raise ValueError(
                "extended_poll_limit must be None or a positive integer, "
                f"got {self.extended_poll_limit!r}"
            )
        if not isinstance(self.opportunistic, bool):
            raise ValueError(f"opportunistic must be a bool, got {self.opportunistic!r}")
        if not isinstance(self.n_plus_1, bool):
            raise ValueError(f"n_plus_1 must be a bool, got {self.n_plus_1!r}")
        if not is_int(self.seed) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")


@dataclass(frozen=True, eq=False)
class MadsResult:
    """Outcome of :func:`minimize`.

    Attributes:
        categorical: Categorical part of the best point: the best feasible
            point if one was found, else the least infeasible one.
        continuous: Continuous part of the best point.
        objective: ``f`` at the best point (inf if no point could be evaluated).
        violation: ``h = sum max(g_j, 0)^2`` at the best point (0.0 if feasible).
        feasible: Whether the best point is feasible.
        status: ``"target_reached"``, ``"max_evaluations"``, ``"min_frame_size"``,
            ``"max_iterations"`` or ``"stopped"`` (callback).
        evaluations: Number of blackbox calls (cache hits excluded).
        cache_hits: Number of trial points answered by the cache.
        iterations: Number of completed iterations.
        wall_time: Elapsed seconds.
        history: One ``(evaluation_index, best_feasible_f or inf, best_h)``
            entry per evaluation that improved the best point;
            ``evaluation_index`` is 1 for the starting point.
        counts: Blackbox evaluations per step (``"initial"``, ``"search"``,
            ``"poll_continuous"``, ``"poll_discrete"``, ``"extended_poll"``),
            the number of iterations each step made successful
            (``"<step>_successes"``) and the number of extended polls run
            (``"extended_polls"``).
    """

    categorical: tuple
    continuous: np.ndarray
    objective: float
    violation: float
    feasible: bool
    status: str
    evaluations: int
    cache_hits: int
    iterations: int
    wall_time: float
    history: tuple
    counts: dict


@dataclass(frozen=True)
class MadsProgress:
    """Argument of the user callback, passed after every blackbox evaluation.

    Attributes:
        evaluations: Blackbox calls so far.
        iterations: Completed iterations so far.
        best_feasible_objective: Best feasible ``f`` so far (inf if none).
        best_violation: ``h`` of the best point (0.0 once a feasible point is
            known, inf if no point was accepted yet).
        elapsed: Seconds since the start of :func:`minimize`.
    """

    evaluations: int
    iterations: int
    best_feasible_objective: float
    best_violation: float
    elapsed: float


@dataclass(frozen=True, eq=False)
class SearchState:
    """Argument of the user search step, passed once per iteration.

    Attributes:
        categorical: Categorical part of the primary poll centre (incumbent).
        continuous: Continuous part of the incumbent (a copy).
        objective: ``f`` of the incumbent.
        violation: ``h`` of the incumbent.
        frame_size: Absolute frame (poll) size per continuous variable.
        mesh_size: Absolute mesh size per continuous variable.
        iteration: Index of the current iteration (0-based).
        evaluations: Blackbox calls so far.
        lower: Lower bounds.
        upper: Upper bounds.
        rng: The algorithm's random generator (using it keeps runs seeded).
    """

    categorical: tuple
    continuous: np.ndarray
    objective: float
    violation: float
    frame_size: np.ndarray
    mesh_size: np.ndarray
    iteration: int
    evaluations: int
    lower: np.ndarray
    upper: np.ndarray
    rng: np.random.Generator


Blackbox = Callable[[tuple, np.ndarray], "tuple[float, Sequence[float]]"]
Neighbours = Callable[[tuple], Iterable[tuple]]
SearchStep = Callable[[SearchState], Iterable["tuple[tuple, np.ndarray]"]]
ProgressCallback = Callable[[MadsProgress], Any]
