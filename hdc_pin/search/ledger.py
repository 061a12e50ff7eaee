"""The one place that counts the planner's evaluations, and the budget.

Two kinds of work count as an evaluation, because each costs about one
rollout: a rollout of a sequence (:meth:`Problem.evaluate`) and a scan of one
primitive's curve. A dense collision pass is counted apart (it is not an
evaluation; its cost depends on how close the bodies pass).

Evaluations are also attributed to the search activities that spent them
(``polish``, ``greedy_restart``, ...): :meth:`Ledger.charge` opens an
activity, and every evaluation spent while it is open counts for it (for
all open ones when they nest).
"""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

from ..exceptions import BudgetSpent

EVALUATION_KINDS = ("rollouts", "scans")


@dataclass(frozen=True)
class Counts:
    """A snapshot of the ledger.

    Attributes:
        rollouts: Sequence rollouts (evaluations).
        scans: Curve scans (evaluations).
        collision_checks: Dense collision passes of a path (not evaluations).
        by_activity: Evaluations spent inside each search activity.
        events: Other counted events (``random_restarts``: restarts started, ...).
    """

    rollouts: int = 0
    scans: int = 0
    collision_checks: int = 0
    by_activity: Mapping[str, int] = field(default_factory=dict)
    events: Mapping[str, int] = field(default_factory=dict)

    @property
    def evaluations(self) -> int:
        """Rollouts plus curve scans: what the budget counts."""
        return self.rollouts + self.scans

    def as_dict(self) -> dict[str, int]:
        """Flat ``{name: count}`` for the plan file's ``result.counts``."""
        restarts = self.by_activity.get("greedy_restart", 0) + self.by_activity.get("random_restart", 0)
        return {
            "rollouts": self.rollouts,
            "scans": self.scans,
            "polish_rollouts": self.by_activity.get("polish", 0),
            "collision_checks": self.collision_checks,
            "restart_evaluations": restarts,
            **{f"{name}_evaluations": count for name, count in sorted(self.by_activity.items()) if name != "polish"},
            "random_restarts": self.events.get("random_restarts", 0),
            **dict(sorted(self.events.items())),
        }


class Ledger:
    """Counts evaluations against a budget.

    Args:
        budget: Largest number of evaluations (rollouts plus scans).
    """

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self._kinds: Counter[str] = Counter()
        self._activities: Counter[str] = Counter()
        self._events: Counter[str] = Counter()
        self._open: list[str] = []

    @property
    def evaluations(self) -> int:
        """Evaluations spent so far."""
        return self._kinds["rollouts"] + self._kinds["scans"]

    @property
    def exhausted(self) -> bool:
        """No evaluation is left."""
        return self.evaluations >= self.budget

    def check(self, count: int = 1) -> None:
        """Raise :class:`BudgetSpent` if ``count`` more evaluations would exceed the budget."""
        if self.evaluations + count > self.budget:
            raise BudgetSpent

    def spend(self, kind: str, count: int = 1) -> None:
        """Count ``count`` evaluations of ``kind`` (``"rollouts"`` or ``"scans"``), within the budget.

        Raises:
            BudgetSpent: They would exceed the budget (nothing is counted).
        """
        if kind not in EVALUATION_KINDS:
            raise ValueError(f"kind must be one of {EVALUATION_KINDS}, got {kind!r}")
        self.check(count)
        self._kinds[kind] += count
        for activity in set(self._open):
            self._activities[activity] += count

    def note(self, event: str, count: int = 1) -> None:
        """Count an event that is not an evaluation (``collision_checks``, ``random_restarts``, ...)."""
        if event == "collision_checks":
            self._kinds[event] += count
        else:
            self._events[event] += count

    def spent_on(self, activity: str) -> int:
        """Evaluations spent inside ``activity`` so far."""
        return self._activities[activity]

    @contextlib.contextmanager
    def charge(self, activity: str) -> Iterator[None]:
        """Attribute every evaluation spent inside the ``with`` block to ``activity``."""
        self._open.append(activity)
        try:
            yield
        finally:
            self._open.pop()

    def counts(self) -> Counts:
        """A snapshot of every count."""
        return Counts(
            rollouts=self._kinds["rollouts"],
            scans=self._kinds["scans"],
            collision_checks=self._kinds["collision_checks"],
            by_activity=dict(self._activities),
            events=dict(self._events),
        )
