"""One MV-MADS run: the iteration (search, continuous, discrete and extended poll) and :func:`minimize`."""

from __future__ import annotations

import math
import time
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np

from .barrier import Barrier, Point, Reference, locally_better
from .evaluator import Evaluator, Stop
from .mesh import frame_size, mesh_size, order_directions, poll_directions, scale_to_frame, steps_per_frame
from .types import (
    CACHE_QUANTUM,
    DOMINATING,
    EXTENDED_POLL_MAX_STEPS,
    NONE,
    STEPS,
    Blackbox,
    MadsOptions,
    MadsResult,
    Neighbours,
    ProgressCallback,
    SearchState,
    SearchStep,
)


class Iteration:
    """Bookkeeping of one iteration.

    ``outcome`` (dominating / improving / none, over both incumbents) drives
    the barrier threshold; ``success`` (the *primary* incumbent improved)
    drives the mesh, the opportunistic stops and the step statistics.
    """

    def __init__(self, reference: Reference) -> None:
        self.reference = reference
        self.outcome = NONE
        self.success = False
        self.successful_step: str | None = None

    def note(self, point: Point, step: str) -> bool:
        """Classify an evaluated point; return True if it improves the primary incumbent."""
        result = self.reference.classify(point)
        self.outcome = max(self.outcome, result)
        improved = result == DOMINATING and self.reference.improves_primary(point)
        if improved and not self.success:
            self.success = True
            self.successful_step = step
        return improved


class Solver:
    """State of one :func:`minimize` run."""

    def __init__(
        self,
        evaluate: Evaluator,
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
        self.barrier = Barrier()
        self.level = 0
        ratios = (upper[free] - lower[free]) / scale[free]
        max_frame = max(1.0, float(np.min(ratios))) if self.n_free else 1.0
        self.min_level = -math.floor(math.log2(max_frame))
        self.last_direction: np.ndarray | None = None
        self.extended_polls = 0
        self.successes = {step: 0 for step in STEPS[1:]}
        evaluate.on_new_point = self.barrier.add

    # -- trial points ------------------------------------------------------- #

    def _trial(self, x: np.ndarray, direction: np.ndarray, level: int) -> np.ndarray:
        """Poll point ``x + delta * s * direction``, snapped to the bounds."""
        trial = x.copy()
        trial[self.free] += mesh_size(level) * self.scale[self.free] * direction
        return np.clip(trial, self.lower, self.upper)

    def _directions(self, level: int, preferred: np.ndarray | None) -> np.ndarray:
        """Poll directions at ``level``, the last successful one (rescaled) first."""
        directions = poll_directions(self.rng, self.n_free, level, self.options.n_plus_1)
        if preferred is None:
            return directions
        extra = scale_to_frame(preferred, steps_per_frame(level))
        return np.vstack([extra[None, :], order_directions(directions, preferred)])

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

    def _search_step(self, it: Iteration, centre: Point) -> None:
        """Evaluate the user search candidates, stopping at the first success."""
        self.evaluate.step = "search"
        state = SearchState(
            categorical=centre.c,
            continuous=centre.x.copy(),
            objective=centre.f,
            violation=centre.h,
            frame_size=frame_size(self.level) * self.scale,
            mesh_size=mesh_size(self.level) * self.scale,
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

    def _continuous_poll(self, it: Iteration, centres: list[Point]) -> None:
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

    def _discrete_poll(self, it: Iteration, centres: list[Point]) -> list[Point]:
        """Poll the neighbours; return the points of the primary centre's neighbours."""
        self.evaluate.step = "poll_discrete"
        primary_neighbours: list[Point] = []
        for index, centre in enumerate(centres):
            for y in self._neighbours_of(centre.c):
                point = self.evaluate(y, centre.x)
                if index == 0:
                    primary_neighbours.append(point)
                if it.note(point, "poll_discrete") and self.options.opportunistic:
                    return primary_neighbours
        return primary_neighbours

    def _extended_poll(self, it: Iteration, centre: Point, candidates: list[Point]) -> None:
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

    def _extended_poll_from(self, it: Iteration, start: Point) -> bool:
        """Local MADS on ``x`` with ``start.c`` fixed; True if it improved the primary incumbent."""
        h_max = it.reference.h_max
        centre, level, preferred = start, self.level, None
        for _ in range(EXTENDED_POLL_MAX_STEPS):
            best, best_direction = None, None
            for d in self._directions(level, preferred):
                point = self.evaluate(centre.c, self._trial(centre.x, d, level))
                if it.note(point, "extended_poll"):
                    return True
                if locally_better(point, best or centre, h_max):
                    best, best_direction = point, d
                    if self.options.opportunistic:
                        break
            if best is None:
                return False
            centre, preferred = best, best_direction
            level = max(level - 1, self.min_level)
        return False

    # -- main loop ------------------------------------------------------------ #

    def run(self, start: Point) -> str:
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
            it = Iteration(reference)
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
            elif it.outcome == NONE or reference.feasible is not None:
                if self.n_free == 0:
                    return "min_frame_size"  # no mesh: local optimum w.r.t. N(c)
                self.level += 1
                if frame_size(self.level) < options.min_frame_size:
                    return "min_frame_size"

    def _poll(self, it: Iteration, centres: list[Point]) -> None:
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


def as_bounds(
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


def scales(options: MadsOptions, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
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
    x0, lo, up = as_bounds(continuous0, lower, upper)
    scale = scales(options, lo, up)
    free = np.flatnonzero(up > lo)
    quantum = np.where(up > lo, CACHE_QUANTUM * scale, 1.0)

    evaluate = Evaluator(blackbox, lo, quantum, options, callback, start_time)
    solver = Solver(evaluate, neighbours, search, options, lo, up, scale, free, len(c0))
    start = Point(c0, x0, math.inf, math.inf)
    try:
        start = evaluate(c0, x0)
        solver.barrier.end_iteration(NONE, solver.barrier.reference())
        status = solver.run(start)
    except Stop as stop:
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
