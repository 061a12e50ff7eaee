r"""Mixed-variable mesh adaptive direct search (MV-MADS).

This module minimises a blackbox over a *mixed* domain: a point is a pair
``(c, x)`` where ``c`` is a fixed-length tuple of categorical values (any
hashables, compared only for equality) and ``x`` is a vector of ``n`` bounded
continuous variables, ``lower <= x <= upper``.  It is generic (it knows
nothing about robots) and depends only on the standard library and numpy.

Problem
-------
::

    minimise  f(c, x)   subject to   g_j(c, x) <= 0,  lower <= x <= upper.

The blackbox returns ``(f, [g_1, ..., g_m])``.  A point whose ``f`` (or one of
whose ``g_j``) is NaN or infinite is *rejected*: it is cached and counted, but
never becomes an incumbent.

Iteration
---------
Each iteration ``k`` runs, until one of them *succeeds* (see "Success and
mesh update"):

1. the optional user **search** step (candidate points, opportunistic);
2. the **continuous poll** around the poll centres (OrthoMADS directions);
3. the **discrete poll**: the categorical neighbours of the poll centres;
4. the **extended poll** around the promising neighbours (MV-MADS),

then updates the mesh and the barrier threshold.

Mesh and frame (continuous variables)
-------------------------------------
Each continuous variable ``i`` has a scale ``s_i`` (``initial_frame_size``,
default ``(upper_i - lower_i) / 10``).  Sizes are kept *relative* to these
scales through an integer mesh index ``l`` (NOMAD-style frame/mesh pair, not
the granular mesh of NOMAD 4)::

    frame size  Delta = 2^-l                   (poll size)
    mesh size   delta = min(Delta, Delta^2)    (= 4^-l for l >= 0, 2^-l for l < 0)

so that the absolute sizes of variable ``i`` are ``Delta * s_i`` and
``delta * s_i``.  The run starts at ``l = 0`` (frame = scale).  On success
the frame is doubled (``l -= 1``, capped so that the frame never exceeds the
smallest ratio ``(upper_i - lower_i) / s_i``); on failure it is halved
(``l += 1``), which divides the mesh size by 4 -- the classical LTMADS /
OrthoMADS rule.  Powers of two keep the meshes nested and the runs exactly
reproducible.  Variables with ``lower == upper`` are fixed and not polled.

Poll directions (OrthoMADS with random Householder vectors)
-----------------------------------------------------------
At every poll a random vector ``v`` is drawn from the seeded
``numpy.random.Generator`` (instead of the Halton sequence of OrthoMADS) and
the Householder matrix ``H = |v|^2 I - 2 v v^T`` (orthogonal) is formed.
Each column ``h_j`` is scaled so that its largest component equals the
number of mesh steps in a frame, ``Delta / delta`` (``= 2^l`` or 1), and
rounded to integers ``b_j``: the poll points ``x + delta * s * b_j`` lie on
the mesh and on the boundary of the frame ``|x' - x|_inf <= Delta * s``.
The poll set is ``[B, -B]`` (2n directions, a maximal positive basis) or,
with ``n_plus_1=True``, ``[B, -sum_j b_j]`` with the last direction rescaled
and rounded the same way (n+1 directions, a minimal positive basis; if
rounding breaks positive spanning the 2n set is used for that poll).  If
rounding makes ``B`` singular a new ``v`` is drawn (as a last resort the
coordinate basis is used).  The last successful direction, rescaled to the
current frame, is polled first as an extra (n+2-th or 2n+1-th) direction,
and the others follow in decreasing cosine with it.  Poll points are
clipped to the bounds ("snap to bounds"), so points on a bound may leave the
mesh; the cache makes repeated snapped points free.

Discrete and extended poll (MV-MADS, Abramson et al. 2009)
----------------------------------------------------------
The discrete poll evaluates ``(y, x)`` for each categorical neighbour
``y in N(c)`` returned by the user function (the continuous part ``x`` is
carried over).  When neither the continuous nor the discrete poll succeeds,
the *extended poll* examines the evaluated neighbours ``(y, x)`` of the
primary poll centre ``p`` that are "almost as good"::

    f(y, x) < f(p) + xi    and    h(y, x) < h(p) + xi     (xi = extended_poll_trigger)

most promising (lowest ``f``) first.  From each of them a local MADS with
``y`` fixed is run on ``x``, starting at the current mesh index: poll around
the extended centre ``z``; if a poll point is better than ``z`` (feasible
beats infeasible, then lower ``f`` between feasible points, Pareto dominance
in ``(h, f)`` between infeasible ones) move there and double the local
frame, otherwise stop (the extended poll of ``y`` failed).  The extended
poll succeeds as soon as one of its points improves the primary incumbent
(the test of "Success" below).  ``xi = 0`` or ``-inf`` disables the
extended poll (a neighbour with ``f < f(p)`` and ``h < h(p)`` would already
have been a discrete-poll success).  At most ``_EXTENDED_POLL_MAX_STEPS``
local moves are made from one neighbour.

Constraints: progressive barrier (Audet & Dennis 2009)
-------------------------------------------------------
Constraint violation is aggregated as ``h(c, x) = sum_j max(g_j, 0)^2``
(``h = 0`` iff feasible).  Infeasible points with ``h <= h_max`` are kept in a
filter of mutually non-dominated points, where ``a`` dominates ``b`` iff
``h(a) <= h(b)``, ``f(a) <= f(b)`` and one inequality is strict; points with
``h > h_max`` are rejected by the barrier.  Two incumbents are kept:

* the feasible incumbent ``F``: the best feasible ``f`` so far;
* the infeasible incumbent ``I``: the filter point with the largest
  ``h <= h_max`` (equivalently, the best ``f`` of the filter).

The primary poll centre is ``F`` if it exists, else ``I``; the secondary
one is ``I`` when both exist.  Both are polled (continuous and discrete,
same directions), primary first.  With respect to the incumbents at the
start of the iteration, the iteration is

* *dominating* if it finds a feasible point better than ``F`` (or a first
  feasible point), or an infeasible point dominating ``I``;
* *improving* if not, but it finds an infeasible point with ``h < h(I)``;
* *unsuccessful* otherwise,

and ``h_max`` is updated as in the paper: ``h_max = h(I)`` after dominating
and unsuccessful iterations, ``h_max = max{h(v) : v in filter, h(v) < h(I)}``
after improving ones (so ``I`` moves to a less infeasible point), starting
from ``h_max = inf``.  An infeasible point found while there is no infeasible
incumbent only seeds the filter.

Success and mesh update
-----------------------
A trial point is a *success* when it improves the **primary** incumbent: a
feasible point with ``f < f(F)`` if ``F`` exists; otherwise a first feasible
point or an infeasible point dominating ``I``.  Successes drive the
opportunistic stops, the step statistics and the mesh:

* success: double the frame;
* no feasible point yet and an improving iteration: keep the frame (paper);
* otherwise: halve the frame.

This departs from the paper in one respect: once a feasible incumbent
exists, progress of the secondary (infeasible) incumbent neither stops the
poll nor keeps or enlarges the frame; it only moves ``I`` and ``h_max``.
Otherwise ``I`` can creep towards the boundary forever (``h -> 0`` in ever
smaller steps) while the frame never shrinks, and opportunistic stops on
``I`` cut the poll around ``F`` short.

Other features
--------------
* Optional user *search* step, called once per iteration before the poll
  and evaluated opportunistically; a successful search skips the poll.
* Opportunistic polling (default): stop at the first success.
* Cache keyed by ``(c, x)`` with ``x`` quantised to ``1e-13`` of each scale:
  no point is evaluated twice; cache hits are not evaluations.
* Exact budget: the blackbox is never called more than ``max_evaluations``
  times.
* ``callback(progress)`` after every blackbox evaluation; returning True stops.
* Stops: ``target_reached`` (feasible ``f <= target_objective``),
  ``max_evaluations``, ``max_iterations``, ``min_frame_size`` (frame below
  ``min_frame_size`` after an unsuccessful iteration, i.e. also no discrete
  or extended poll success; without continuous variables: the first
  unsuccessful iteration), ``stopped`` (callback).

References
----------
* M. A. Abramson, C. Audet, J. W. Chrissis, J. G. Walston, "Mesh adaptive
  direct search algorithms for mixed variable optimization", Optimization
  Letters 3(1):35-47, 2009.
* M. A. Abramson, C. Audet, J. E. Dennis Jr., S. Le Digabel, "OrthoMADS: a
  deterministic MADS instance with orthogonal directions", SIAM J. Optim.
  20(2):948-966, 2009.
* C. Audet, J. E. Dennis Jr., "A progressive barrier for derivative-free
  nonlinear programming", SIAM J. Optim. 20(1):445-472, 2009.
* C. Audet, J. E. Dennis Jr., "Mesh adaptive direct search algorithms for
  constrained optimization", SIAM J. Optim. 17(1):188-217, 2006.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "MadsOptions",
    "MadsProgress",
    "MadsResult",
    "SearchState",
    "minimize",
]

#: Maximum number of local moves of one extended poll (safety net: the local
#: frame doubles on every move, so a handful is normally enough).
_EXTENDED_POLL_MAX_STEPS = 50

#: Cache quantum, relative to each variable's scale.
_CACHE_QUANTUM = 1e-13

#: Evaluation steps, in the order of an iteration (keys of ``MadsResult.counts``).
_STEPS = ("initial", "search", "poll_continuous", "poll_discrete", "extended_poll")

# Iteration outcomes (ordered).
_NONE, _IMPROVING, _DOMINATING = 0, 1, 2


# --------------------------------------------------------------------------- #
# Public data classes
# --------------------------------------------------------------------------- #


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
        if not _is_int(self.max_evaluations) or self.max_evaluations < 1:
            raise ValueError(
                f"max_evaluations must be a positive integer, got {self.max_evaluations!r}"
            )
        if self.max_iterations is not None and (
            not _is_int(self.max_iterations) or self.max_iterations < 1
        ):
            raise ValueError(
                f"max_iterations must be None or a positive integer, got {self.max_iterations!r}"
            )
        if not _is_real(self.min_frame_size) or not (
            0.0 < self.min_frame_size < math.inf
        ):
            raise ValueError(
                f"min_frame_size must be a positive finite number, got {self.min_frame_size!r}"
            )
        if self.initial_frame_size is not None:
            sizes = self.initial_frame_size
            if _is_real(sizes):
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
            not _is_real(self.target_objective) or math.isnan(self.target_objective)
        ):
            raise ValueError(
                f"target_objective must be None or a number, got {self.target_objective!r}"
            )
        if not _is_real(self.extended_poll_trigger) or math.isnan(self.extended_poll_trigger):
            raise ValueError(
                "extended_poll_trigger must be a number (not NaN), "
                f"got {self.extended_poll_trigger!r}"
            )
        if self.extended_poll_limit is not None and (
            not _is_int(self.extended_poll_limit) or self.extended_poll_limit < 1
        ):
            raise ValueError(
                "extended_poll_limit must be None or a positive integer, "
                f"got {self.extended_poll_limit!r}"
            )
        if not isinstance(self.opportunistic, bool):
            raise ValueError(f"opportunistic must be a bool, got {self.opportunistic!r}")
        if not isinstance(self.n_plus_1, bool):
            raise ValueError(f"n_plus_1 must be a bool, got {self.n_plus_1!r}")
        if not _is_int(self.seed) or self.seed < 0:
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


# --------------------------------------------------------------------------- #
# Small helpers
# --------------------------------------------------------------------------- #


def _is_int(value: Any) -> bool:
    """Whether ``value`` is an integer (bools excluded)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (bools excluded)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, bool
    )


def _frame(level: int) -> float:
    """Relative frame (poll) size ``Delta = 2^-l``."""
    return 2.0 ** (-level)


def _mesh(level: int) -> float:
    """Relative mesh size ``delta = min(Delta, Delta^2)``."""
    return 4.0 ** (-level) if level >= 0 else 2.0 ** (-level)


def _steps_per_frame(level: int) -> float:
    """Number of mesh steps in a frame, ``Delta / delta``."""
    return 2.0**level if level > 0 else 1.0


@dataclass(frozen=True, slots=True, eq=False)
class _Point:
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


def _dominates(a: _Point, b: _Point) -> bool:
    """Pareto dominance in (h, f), as in the progressive barrier paper."""
    return a.h <= b.h and a.f <= b.f and (a.h < b.h or a.f < b.f)


def _locally_better(a: _Point, b: _Point, h_max: float) -> bool:
    """Whether ``a`` should replace ``b`` as centre of a (local) extended poll."""
    if not a.accepted or a.h > h_max:
        return False
    if b.feasible:
        return a.feasible and a.f < b.f
    if a.feasible or not b.accepted:
        return True
    return _dominates(a, b)


class _Stop(Exception):
    """Raised inside the evaluation machinery to end the run."""

    def __init__(self, status: str) -> None:
        super().__init__(status)
        self.status = status


# --------------------------------------------------------------------------- #
# Poll directions
# --------------------------------------------------------------------------- #


def _scale_to_frame(vector: np.ndarray, steps: float) -> np.ndarray:
    """Scale ``vector`` so its largest component is ``steps`` and round it."""
    return np.rint(vector * (steps / np.max(np.abs(vector))))


def _basis(rng: np.random.Generator, n: int, steps: float) -> np.ndarray:
    """Householder basis rounded to the mesh: an ``(n, n)`` array of directions (rows)."""
    for _ in range(10):
        v = rng.standard_normal(n)
        norm2 = float(v @ v)
        if norm2 == 0.0:
            continue
        householder = norm2 * np.eye(n) - 2.0 * np.outer(v, v)  # symmetric, orthogonal rows
        basis = np.array([_scale_to_frame(row, steps) for row in householder])
        if np.linalg.matrix_rank(basis) == n:
            return basis
    return steps * np.eye(n)


def _poll_directions(
    rng: np.random.Generator, n: int, level: int, n_plus_1: bool
) -> np.ndarray:
    """Poll directions in mesh units (rows), on the boundary of the frame."""
    if n == 0:
        return np.zeros((0, 0))
    steps = _steps_per_frame(level)
    basis = _basis(rng, n, steps)
    if n_plus_1:
        last = _scale_to_frame(-basis.sum(axis=0), steps)
        # [B; last] positively spans R^n iff last = B^T lam with all lam < 0.
        lam = np.linalg.solve(basis.T, last)
        if np.all(lam < 0.0):
            return np.vstack([basis, last])
    return np.vstack([basis, -basis])


def _order_directions(directions: np.ndarray, preferred: np.ndarray | None) -> np.ndarray:
    """Sort directions by decreasing cosine with the last successful one."""
    if preferred is None or len(directions) == 0:
        return directions
    norm = np.linalg.norm(preferred)
    if norm == 0.0:
        return directions
    cosines = directions @ preferred / (np.linalg.norm(directions, axis=1) * norm)
    return directions[np.argsort(-cosines, kind="stable")]


# --------------------------------------------------------------------------- #
# Evaluation (cache, budget, best point tracking, stopping tests)
# --------------------------------------------------------------------------- #


class _Evaluator:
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
        self._cache: dict[tuple, _Point] = {}
        self.on_new_point: Callable[[_Point], None] = lambda point: None
        self.evaluations = 0
        self.cache_hits = 0
        self.iterations = 0
        self.step = "initial"
        self.counts: dict[str, int] = {step: 0 for step in _STEPS}
        self.best_feasible: _Point | None = None
        self.best_infeasible: _Point | None = None
        self.history: list[tuple[int, float, float]] = []

    def _key(self, c: tuple, x: np.ndarray) -> tuple:
        """Cache key: ``c`` and ``x`` quantised relative to each scale."""
        grid = np.rint((x - self._lower) / self._quantum)
        return (c, tuple(int(v) for v in grid))

    def __call__(self, c: tuple, x: np.ndarray) -> _Point:
        """Evaluate ``(c, x)`` (cached); may raise :class:`_Stop`."""
        key = self._key(c, x)
        cached = self._cache.get(key)
        if cached is not None:
            self.cache_hits += 1
            return cached
        if self.evaluations >= self._options.max_evaluations:
            raise _Stop("max_evaluations")
        output = self._blackbox(c, x.copy())
        self.evaluations += 1
        self.counts[self.step] += 1
        point = _Point(c, x.copy(), *_aggregate(output))
        self._cache[key] = point
        if point.accepted:
            self._track_best(point)
            self.on_new_point(point)
        self._check_stop(point)
        return point

    def _track_best(self, point: _Point) -> None:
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

    def best(self) -> _Point | None:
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

    def _check_stop(self, point: _Point) -> None:
        """Raise :class:`_Stop` after an evaluation if a stopping rule fires."""
        target = self._options.target_objective
        if target is not None and point.feasible and point.f <= target:
            raise _Stop("target_reached")
        if self._callback is not None and self._callback(self.progress()) is True:
            raise _Stop("stopped")
        if self.evaluations >= self._options.max_evaluations:
            raise _Stop("max_evaluations")


def _aggregate(output: Any) -> tuple[float, float]:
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


# --------------------------------------------------------------------------- #
# Progressive barrier
# --------------------------------------------------------------------------- #


@dataclass(frozen=True)
class _Reference:
    """Incumbents and threshold frozen at the start of an iteration."""

    feasible: _Point | None
    infeasible: _Point | None
    h_max: float

    def classify(self, point: _Point) -> int:
        """Outcome that ``point`` gives to the iteration."""
        if not point.accepted:
            return _NONE
        if point.h == 0.0:
            if self.feasible is None or point.f < self.feasible.f:
                return _DOMINATING
            return _NONE
        if point.h > self.h_max:
            return _NONE
        if self.infeasible is None:
            # No incumbent at all (rejected start): any accepted point dominates.
            return _DOMINATING if self.feasible is None else _NONE
        if _dominates(point, self.infeasible):
            return _DOMINATING
        return _IMPROVING if point.h < self.infeasible.h else _NONE

    def improves_primary(self, point: _Point) -> bool:
        """Whether a dominating ``point`` improves the primary incumbent."""
        if self.feasible is not None:
            return point.feasible and point.f < self.feasible.f
        return self.classify(point) == _DOMINATING

    def centres(self) -> list[_Point]:
        """Primary then secondary poll centre."""
        return [p for p in (self.feasible, self.infeasible) if p is not None]


class _Barrier:
    """Feasible incumbent, filter of infeasible points and threshold ``h_max``."""

    def __init__(self) -> None:
        self.feasible: _Point | None = None
        self.infeasible: _Point | None = None
        self.h_max = math.inf
        self._filter: list[_Point] = []

    def reference(self) -> _Reference:
        """Freeze the incumbents and ``h_max`` at the start of an iteration."""
        return _Reference(self.feasible, self.infeasible, self.h_max)

    def add(self, point: _Point) -> None:
        """Offer an accepted point to the barrier (called on every evaluation)."""
        if point.h == 0.0:
            if self.feasible is None or point.f < self.feasible.f:
                self.feasible = point
            return
        if point.h > self.h_max:
            return  # rejected by the barrier
        for other in self._filter:
            if _dominates(other, point) or (other.h == point.h and other.f == point.f):
                return
        self._filter = [p for p in self._filter if not _dominates(point, p)]
        self._filter.append(point)

    def end_iteration(self, outcome: int, reference: _Reference) -> None:
        """Update ``h_max`` and the infeasible incumbent (Audet & Dennis 2009)."""
        previous = reference.infeasible
        if previous is not None:
            if outcome == _IMPROVING:
                below = [p.h for p in self._filter if p.h < previous.h]
                self.h_max = max(below) if below else previous.h
            else:
                self.h_max = previous.h
        self._filter = [p for p in self._filter if p.h <= self.h_max]
        # Largest h under the threshold = best f of the non-dominated filter.
        self.infeasible = (
            min(self._filter, key=lambda p: (p.f, -p.h)) if self._filter else None
        )


# --------------------------------------------------------------------------- #
# The algorithm
# --------------------------------------------------------------------------- #


class _Iteration:
    """Bookkeeping of one iteration.

    ``outcome`` (dominating / improving / none, over both incumbents) drives
    the barrier threshold; ``success`` (the *primary* incumbent improved)
    drives the mesh, the opportunistic stops and the step statistics.
    """

    def __init__(self, reference: _Reference) -> None:
        self.reference = reference
        self.outcome = _NONE
        self.success = False
        self.successful_step: str | None = None

    def note(self, point: _Point, step: str) -> bool:
        """Classify an evaluated point; return True if it improves the primary incumbent."""
        result = self.reference.classify(point)
        self.outcome = max(self.outcome, result)
        improved = result == _DOMINATING and self.reference.improves_primary(point)
        if improved and not self.success:
            self.success = True
            self.successful_step = step
        return improved


class _Solver:
    """State of one :func:`minimize` run."""

    def __init__(
        self,
        evaluate: _Evaluator,
        neighbours: Neighbours,
        search: SearchStep | None,
        options: MadsOptions,
        lower: np.ndarray,
        upper: np.ndarray,
        scale: np.ndarray,
        free: np.ndarray,
        n_categorical: int,
    ) -> None:
        self.evaluate = evaluate
        self.neighbours = neighbours
        self.search = search
        self.options = options
        self.lower = lower
        self.upper = upper
        self.scale = scale
        self.free = free
        self.n_free = int(free.size)
        self.n_categorical = n_categorical
        self.rng = np.random.default_rng(options.seed)
        self.barrier = _Barrier()
        self.level = 0
        ratios = (upper[free] - lower[free]) / scale[free]
        max_frame = max(1.0, float(np.min(ratios))) if self.n_free else 1.0
        self.min_level = -math.floor(math.log2(max_frame))
        self.last_direction: np.ndarray | None = None
        self.extended_polls = 0
        self.successes = {step: 0 for step in _STEPS[1:]}
        evaluate.on_new_point = self.barrier.add

    # -- trial points ------------------------------------------------------- #

    def _trial(self, x: np.ndarray, direction: np.ndarray, level: int) -> np.ndarray:
        """Poll point ``x + delta * s * direction``, snapped to the bounds."""
        trial = x.copy()
        trial[self.free] += _mesh(level) * self.scale[self.free] * direction
        return np.clip(trial, self.lower, self.upper)

    def _directions(self, level: int, preferred: np.ndarray | None) -> np.ndarray:
        """Poll directions at ``level``, the last successful one (rescaled) first."""
        directions = _poll_directions(self.rng, self.n_free, level, self.options.n_plus_1)
        if preferred is None:
            return directions
        extra = _scale_to_frame(preferred, _steps_per_frame(level))
        return np.vstack([extra[None, :], _order_directions(directions, preferred)])

    def _neighbours_of(self, c: tuple) -> list[tuple]:
        """Validated user neighbourhood of ``c``, without ``c`` itself."""
        result = []
        for y in self.neighbours(c):
            y = tuple(y)
            if len(y) != self.n_categorical:
                raise ValueError(
                    f"neighbours({c!r}) returned {y!r} of length {len(y)}, "
                    f"expected {self.n_categorical}"
                )
            if y != c:
                result.append(y)
        return result

    # -- steps ---------------------------------------------------------------- #

    def _search_step(self, it: _Iteration, centre: _Point) -> None:
        """Evaluate the user search candidates, stopping at the first success."""
        self.evaluate.step = "search"
        state = SearchState(
            categorical=centre.c,
            continuous=centre.x.copy(),
            objective=centre.f,
            violation=centre.h,
            frame_size=_frame(self.level) * self.scale,
            mesh_size=_mesh(self.level) * self.scale,
            iteration=self.evaluate.iterations,
            evaluations=self.evaluate.evaluations,
            lower=self.lower.copy(),
            upper=self.upper.copy(),
            rng=self.rng,
        )
        for candidate in self.search(state):  # type: ignore[misc]
            c, x = self._check_candidate(candidate)
            if it.note(self.evaluate(c, x), "search"):
                return  # opportunistic

    def _check_candidate(self, candidate: Any) -> tuple[tuple, np.ndarray]:
        """Validate a search candidate and snap it to the bounds."""
        try:
            c, x = candidate
            c = tuple(c)
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"search candidates must be pairs (categorical, continuous), got {candidate!r}"
            ) from None
        if len(c) != self.n_categorical or x.shape != self.lower.shape:
            raise ValueError(
                f"search candidate {candidate!r} has the wrong size: expected "
                f"{self.n_categorical} categorical and {self.lower.size} continuous values"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError(f"search candidate {candidate!r} is not finite")
        return c, np.clip(x, self.lower, self.upper)

    def _continuous_poll(self, it: _Iteration, centres: list[_Point]) -> None:
        """Poll the continuous variables around each centre (same directions)."""
        self.evaluate.step = "poll_continuous"
        directions = self._directions(self.level, self.last_direction)
        for centre in centres:
            for d in directions:
                point = self.evaluate(centre.c, self._trial(centre.x, d, self.level))
                if it.note(point, "poll_continuous"):
                    self.last_direction = d
                    if self.options.opportunistic:
                        return

    def _discrete_poll(self, it: _Iteration, centres: list[_Point]) -> list[_Point]:
        """Poll the neighbours; return the points of the primary centre's neighbours."""
        self.evaluate.step = "poll_discrete"
        primary_neighbours: list[_Point] = []
        for index, centre in enumerate(centres):
            for y in self._neighbours_of(centre.c):
                point = self.evaluate(y, centre.x)
                if index == 0:
                    primary_neighbours.append(point)
                if it.note(point, "poll_discrete") and self.options.opportunistic:
                    return primary_neighbours
        return primary_neighbours

    def _extended_poll(self, it: _Iteration, centre: _Point, candidates: list[_Point]) -> None:
        """Run the extended poll from every neighbour triggered by ``xi``."""
        self.evaluate.step = "extended_poll"
        xi = self.options.extended_poll_trigger
        triggered = [
            y
            for y in candidates
            if y.accepted and y.f < centre.f + xi and y.h < centre.h + xi
        ]
        triggered.sort(key=lambda p: (p.f, p.h))
        for y in triggered[: self.options.extended_poll_limit]:
            self.extended_polls += 1
            if self._extended_poll_from(it, y) and self.options.opportunistic:
                return

    def _extended_poll_from(self, it: _Iteration, start: _Point) -> bool:
        """Local MADS on ``x`` with ``start.c`` fixed; True if it improved the primary incumbent."""
        h_max = it.reference.h_max
        centre, level, preferred = start, self.level, None
        for _ in range(_EXTENDED_POLL_MAX_STEPS):
            best, best_direction = None, None
            for d in self._directions(level, preferred):
                point = self.evaluate(centre.c, self._trial(centre.x, d, level))
                if it.note(point, "extended_poll"):
                    return True
                if _locally_better(point, best or centre, h_max):
                    best, best_direction = point, d
                    if self.options.opportunistic:
                        break
            if best is None:
                return False
            centre, preferred = best, best_direction
            level = max(level - 1, self.min_level)
        return False

    # -- main loop ------------------------------------------------------------ #

    def run(self, start: _Point) -> str:
        """Iterate until a stopping rule fires; return the status."""
        options = self.options
        while True:
            if (
                options.max_iterations is not None
                and self.evaluate.iterations >= options.max_iterations
            ):
                return "max_iterations"
            reference = self.barrier.reference()
            centres = reference.centres() or [start]
            it = _Iteration(reference)
            if self.search is not None:
                self._search_step(it, centres[0])
            if not it.success:
                self._poll(it, centres)
            if it.successful_step is not None:
                self.successes[it.successful_step] += 1
            self.barrier.end_iteration(it.outcome, reference)
            self.evaluate.iterations += 1
            if it.success:
                self.level = max(self.level - 1, self.min_level)
            elif it.outcome == _NONE or reference.feasible is not None:
                if self.n_free == 0:
                    return "min_frame_size"  # no mesh: local optimum w.r.t. N(c)
                self.level += 1
                if _frame(self.level) < options.min_frame_size:
                    return "min_frame_size"

    def _poll(self, it: _Iteration, centres: list[_Point]) -> None:
        """Continuous, discrete, then extended poll (each only if still unsuccessful)."""
        opportunistic = self.options.opportunistic
        if self.n_free:
            self._continuous_poll(it, centres)
            if opportunistic and it.success:
                return
        candidates = self._discrete_poll(it, centres)
        if it.success or not self.n_free:
            return
        if centres[0].accepted:
            self._extended_poll(it, centres[0], candidates)


# --------------------------------------------------------------------------- #
# Entry point
# --------------------------------------------------------------------------- #


def _as_bounds(
    continuous0: Sequence[float] | np.ndarray,
    lower: Sequence[float] | np.ndarray,
    upper: Sequence[float] | np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate and convert the continuous starting point and the bounds."""
    arrays = []
    for name, value in (("continuous0", continuous0), ("lower", lower), ("upper", upper)):
        try:
            array = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a sequence of numbers, got {value!r}") from None
        if array.ndim != 1:
            raise ValueError(f"{name} must be one-dimensional, got shape {array.shape}")
        arrays.append(array)
    x0, lo, up = arrays
    if not (x0.size == lo.size == up.size):
        raise ValueError(
            "continuous0, lower and upper must have the same length, got "
            f"{x0.size}, {lo.size} and {up.size}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(up))):
        raise ValueError("lower and upper bounds must be finite")
    if np.any(lo > up):
        bad = int(np.flatnonzero(lo > up)[0])
        raise ValueError(f"lower > upper for variable {bad}: {lo[bad]} > {up[bad]}")
    if not np.all(np.isfinite(x0)):
        raise ValueError("continuous0 must be finite")
    if np.any(x0 < lo) or np.any(x0 > up):
        bad = int(np.flatnonzero((x0 < lo) | (x0 > up))[0])
        raise ValueError(
            f"continuous0[{bad}] = {x0[bad]} is outside its bounds [{lo[bad]}, {up[bad]}]"
        )
    return x0, lo, up


def _scales(options: MadsOptions, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Scale (= initial frame size) of every continuous variable."""
    n = lower.size
    sizes = options.initial_frame_size
    if sizes is None:
        return (upper - lower) / 10.0
    values = np.asarray(sizes, dtype=float).ravel()
    if values.size == 1:
        return np.full(n, values[0])
    if values.size != n:
        raise ValueError(
            f"initial_frame_size has {values.size} values, expected 1 or {n} (one per variable)"
        )
    return values


def minimize(
    blackbox: Blackbox,
    categorical0: Sequence[Hashable],
    continuous0: Sequence[float] | np.ndarray,
    lower: Sequence[float] | np.ndarray,
    upper: Sequence[float] | np.ndarray,
    neighbours: Neighbours,
    *,
    search: SearchStep | None = None,
    options: MadsOptions = MadsOptions(),
    callback: ProgressCallback | None = None,
) -> MadsResult:
    """Minimise a mixed categorical/continuous blackbox with MV-MADS.

    Args:
        blackbox: ``blackbox(c, x) -> (f, constraints)``; ``c`` is a tuple,
            ``x`` a float array (a copy).  Feasible iff every constraint is
            ``<= 0``.  NaN/inf values mark a point as not evaluable.
        categorical0: Starting categorical tuple.
        continuous0: Starting continuous vector, within the bounds.
        lower: Finite lower bounds of the continuous variables.
        upper: Finite upper bounds (``lower == upper`` fixes a variable).
        neighbours: ``neighbours(c)`` returns the discrete poll set N(c), an
            iterable of categorical tuples of the same length as ``c``.
        search: Optional ``search(state: SearchState)`` returning candidate
            ``(c, x)`` pairs, evaluated before the poll (snapped to bounds).
        options: Algorithm options.
        callback: Optional ``callback(progress: MadsProgress)`` called after
            every blackbox evaluation; returning True stops the run.

    Returns:
        The best point found and run statistics.

    Raises:
        ValueError: On invalid inputs (sizes, bounds, starting point, options
            type), on a malformed blackbox output, neighbour or search candidate.

    Note:
        Exceptions raised by the user functions propagate.  The starting point
        should be evaluable: if it is not (``f`` is NaN/inf), MADS polls around
        it with shrinking frames until a point is accepted or a stopping rule
        fires.
    """
    start_time = time.perf_counter()
    if not isinstance(options, MadsOptions):
        raise ValueError(f"options must be a MadsOptions, got {type(options).__name__}")
    for name, function in (("blackbox", blackbox), ("neighbours", neighbours)):
        if not callable(function):
            raise ValueError(f"{name} must be callable")
    for name, function in (("search", search), ("callback", callback)):
        if function is not None and not callable(function):
            raise ValueError(f"{name} must be callable or None")
    if isinstance(categorical0, (str, bytes)):
        raise ValueError("categorical0 must be a tuple of categorical values, not a string")
    try:
        c0 = tuple(categorical0)
        hash(c0)
    except TypeError:
        raise ValueError(
            f"categorical0 must be a sequence of hashable values, got {categorical0!r}"
        ) from None
    x0, lo, up = _as_bounds(continuous0, lower, upper)
    scale = _scales(options, lo, up)
    free = np.flatnonzero(up > lo)
    quantum = np.where(up > lo, _CACHE_QUANTUM * scale, 1.0)

    evaluate = _Evaluator(blackbox, lo, quantum, options, callback, start_time)
    solver = _Solver(evaluate, neighbours, search, options, lo, up, scale, free, len(c0))
    start = _Point(c0, x0, math.inf, math.inf)
    try:
        start = evaluate(c0, x0)
        solver.barrier.end_iteration(_NONE, solver.barrier.reference())
        status = solver.run(start)
    except _Stop as stop:
        status = stop.status

    best = evaluate.best() or start
    counts: dict[str, int] = dict(evaluate.counts)
    for step, successes in solver.successes.items():
        counts[f"{step}_successes"] = successes
    counts["extended_polls"] = solver.extended_polls
    return MadsResult(
        categorical=best.c,
        continuous=best.x.copy(),
        objective=best.f,
        violation=best.h if best.accepted else math.inf,
        feasible=best.feasible,
        status=status,
        evaluations=evaluate.evaluations,
        cache_hits=evaluate.cache_hits,
        iterations=evaluate.iterations,
        wall_time=time.perf_counter() - start_time,
        history=tuple(evaluate.history),
        counts=counts,
    )
