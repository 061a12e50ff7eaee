"""What every search idea shares: the problem, the options, the ledger and the memoised blackbox.

A point of the search is ``(c, x)``: ``c`` the h signed primitive codes
``P``, ``x`` the h durations ``T`` [s]. :meth:`SearchContext.evaluate` is the
only way the ideas roll a point out: it is memoised (MADS re-evaluating a
search point costs nothing), counted by the ledger, and it checks the path
for collisions lazily, only for points that would improve the best feasible
one (a dense pass costs tens of rollouts).

The joint-limit constraint is ``g = limit_margin - margin(P, T) <= 0``, with
``margin`` the smallest distance to a limit over every integration node
[rad]; a singular primitive or a collision makes a point infeasible outright.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import SingularPrimitive
from ..options import PlannerOptions
from ..problem import Evaluation, Problem
from .ledger import Ledger

#: Evaluations a search's fine twin may spend on checking and polishing its answers.
FINE_BUDGET = 200
#: A point of the search: (signed primitive codes P, durations T [s]).
Point = tuple[tuple[int, ...], np.ndarray]
#: ``progress(evaluations, best_error [m], elapsed [s])``.
Progress = Callable[[int, float, float], None]


def point_key(c: Sequence[int], x: np.ndarray) -> tuple:
    """The memo key of a point: its codes and its durations rounded to 1e-12 s."""
    return tuple(c), tuple(np.round(np.asarray(x, dtype=float), 12))


def last_active_slot(c: Sequence[int]) -> int:
    """Index of the last slot with a moving primitive, -1 if none."""
    return max((i for i, code in enumerate(c) if code != 0), default=-1)


@dataclass(eq=False)
class SearchContext:
    """State shared by the blackbox, the search ideas and the neighbourhood.

    Attributes:
        problem: The planning problem.
        options: The planner options.
        ledger: Counts every evaluation against ``options.max_evaluations``.
        progress: Called when the best feasible error improves (and as a heartbeat).
        memo: Evaluations by :func:`point_key`.
        polished: Keys of points the polish would not improve (already polished).
        collision_checked: Keys whose path was checked for collisions.
        best_error: Best feasible error of all evaluations [m].
        history: ``(evaluations, best error)`` whenever it improved.
        h: Number of slots.
        codes: The allowed signed codes (0 included).
        lower, upper: Bounds of the durations [s].
        target: Error at which the search stops: ``target_fraction * tolerance`` [m].
        joint_target: Of a joint goal, the largest joint error at which it stops:
            ``target_fraction * goal.joint_tolerance`` [rad].
        reserve: Slots the greedy construction leaves to the finishing step.
        rng: Seeded generator of the ideas that run outside MADS (the steering).
    """

    problem: Problem
    options: PlannerOptions
    ledger: Ledger
    progress: Progress | None = None
    memo: dict = field(default_factory=dict)
    polished: set = field(default_factory=set)
    collision_checked: set = field(default_factory=set)
    best_error: float = math.inf
    history: list = field(default_factory=list)
    start_time: float = field(default_factory=time.perf_counter)

    def __post_init__(self) -> None:
        p = self.problem
        #: The fidelity of the search's rollouts, and that rollout (:meth:`Problem.rollout_for`).
        self.fidelity = self.options.search_rollout
        self.rollout = p.rollout_for(self.fidelity)
        self._fine: SearchContext | None = self if self.fidelity == "fine" else None
        self.h = p.slots
        self.codes = p.allowed_primitives
        self.lower = np.zeros(self.h)
        self.upper = np.full(self.h, p.max_duration)
        self.target = self.options.target_fraction * p.tolerance
        self.joint_target = self.options.target_fraction * p.task.goal.joint_tolerance
        self.reserve = min(3, max(0, self.h - 1))  # one slot per task dimension
        self.rng = np.random.default_rng(self.options.seed)  # the ideas outside MADS (MADS has its own)

    @property
    def elapsed(self) -> float:
        """Seconds since the search started."""
        return time.perf_counter() - self.start_time

    def heartbeat(self) -> None:
        """Call :attr:`progress` with the best error so far (a heartbeat): MADS after each of its iterations,
        and the stages whose work is optimiser solves, not rollouts (optimal, continuous, manoeuvre), after
        each solve, so a long run shows it is alive."""
        if self.progress is not None:
            self.progress(self.ledger.evaluations, self.best_error, self.elapsed)

    def evaluate(self, c: Sequence[int], x: np.ndarray) -> Evaluation:
        """One rollout of ``(c, x)``, memoised and counted.

        Raises:
            BudgetSpent: The budget is spent (memo hits still answer).
        """
        key = point_key(c, x)
        found = self.memo.get(key)
        if found is not None:
            return found
        self.ledger.spend("rollouts")
        found = self.memo[key] = self.problem.evaluate(key[0], key[1], self.fidelity)
        if self.feasible(found) and found.error < self.best_error:
            found = self.check_collision(key)
            if self.feasible(found):
                self.best_error = found.error
                self.history.append((self.ledger.evaluations, found.error))
                if self.progress is not None:
                    self.progress(self.ledger.evaluations, found.error, self.elapsed)
        return found

    def check_collision(self, key: tuple) -> Evaluation:
        """The memoised evaluation of ``key`` with its path checked for collisions (once)."""
        found = self.memo[key]
        if key not in self.collision_checked:
            self.collision_checked.add(key)
            self.ledger.note("collision_checks")
            try:
                hit = self.problem.first_collision(*key, fidelity=self.fidelity)
            except SingularPrimitive as e:  # met at the dense steps only: the plan cannot be sampled
                found = self.memo[key] = dataclasses.replace(found, singular=e.primitive)
            else:
                if hit is not None:
                    found = self.memo[key] = dataclasses.replace(found, first_collision=hit)
        return found

    def constraint(self, e: Evaluation) -> float:
        """``g = limit_margin - margin`` [rad]; feasible when <= 0 (inf if singular or colliding)."""
        if e.singular is not None or e.first_collision is not None:
            return math.inf
        return self.options.limit_margin - e.margin

    def feasible(self, e: Evaluation) -> bool:
        """Within the limits' margin, not singular, no collision found."""
        return self.constraint(e) <= 0.0

    def merit(self, c: Sequence[int], x: np.ndarray) -> tuple[bool, float]:
        """Sort key of a point: feasible first, then by error."""
        e = self.evaluate(c, x)
        return (not self.feasible(e), e.error)

    def state_after(self, c: Sequence[int], x: np.ndarray, slots: int) -> np.ndarray:
        """Joint values (n,) after the first ``slots`` slots of ``(c, x)``; costs one rollout."""
        self.ledger.spend("rollouts")
        segments = self.problem.to_segments(c[:slots], x[:slots])
        return self.rollout.end_state(segments).joints

    def fine(self) -> SearchContext:
        """This search at the task's own rollout fidelity (itself if it is already fine).

        It shares the problem and the options (but ``search_rollout = "fine"``), hence the
        target; it has no progress callback, its own memo and a ledger of :data:`FINE_BUDGET` evaluations,
        so that it can check and polish an answer after the search's budget is spent
        (its rollouts are noted as ``fine_rollouts`` in the search's ledger).
        """
        if self._fine is None:
            self._fine = SearchContext(self.problem, self.options.replace(search_rollout="fine"), Ledger(FINE_BUDGET))
        return self._fine

    def answer(self, key: tuple) -> Evaluation:
        """The evaluation of ``key`` at the task's own fidelity, collision-checked if feasible.

        This is what the plan file and ``verify`` will see; at the ``fast`` fidelity
        the search's own numbers only ranked the candidates. Not counted in the budget.
        """
        fine = self.fine()
        found = fine.memo.get(key)
        if found is None:
            found = fine.memo[key] = self.problem.evaluate(*key)
            if fine is not self:
                self.ledger.note("fine_rollouts")
        return fine.check_collision(key) if fine.feasible(found) else found


def past(deadline: float | None) -> bool:
    """``deadline`` (``time.perf_counter()``) is given and past."""
    return deadline is not None and time.perf_counter() > deadline
