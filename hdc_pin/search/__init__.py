"""The planner's search step: one file per search idea, behind one protocol.

MADS (:mod:`hdc_pin.mads`) calls the search step once per iteration with the
incumbent (a :class:`~hdc_pin.mads.SearchState`); the step asks each idea of
:data:`DEFAULT_IDEAS` in turn for candidate points and MADS evaluates them in
order, stopping at the first that improves its incumbent (the rest is never
computed). An idea is an object with a ``name`` and

    propose(state: SearchState, context: SearchContext) -> Iterable[Point]

where :class:`~hdc_pin.search.context.SearchContext` holds the problem, the
options, the memoised blackbox and the :class:`~hdc_pin.search.ledger.Ledger`,
the one place that counts evaluations. Ideas and their order:

- ``construct`` (:mod:`.construct`): the first iteration's construction from
  the start (tangent finish, greedy scans);
- ``polish`` (:mod:`.polish`): the incumbent's durations polished;
- ``extend`` (:mod:`.extend`): the incumbent's free slots filled;
- ``restarts`` (:mod:`.restarts`): new sequences from the start.

Their building blocks are :mod:`.greedy` (curve scans), :mod:`.finish`
(tangent finish) and :mod:`.polish` (Levenberg-Marquardt); MADS's discrete
poll uses :mod:`.neighbourhood`. A new idea is one file with a class like
these and one entry in :data:`IDEAS` (and in :data:`DEFAULT_IDEAS` to run by
default).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Protocol

from ..mads import SearchState
from .construct import Construct
from .context import Point, SearchContext
from .extend import Extend
from .ledger import Counts, Ledger
from .polish import PolishIncumbent
from .restarts import Restarts


class SearchIdea(Protocol):
    """One idea of the search step."""

    name: str

    def propose(self, state: SearchState, context: SearchContext) -> Iterable[Point]:
        """Candidate points for this iteration, best first (computed lazily)."""
        ...


#: Idea name -> factory of a fresh idea (ideas may keep state over one run).
IDEAS: dict[str, Callable[[], SearchIdea]] = {
    "construct": Construct,
    "polish": PolishIncumbent,
    "extend": Extend,
    "restarts": Restarts,
}
#: The slot planner's ideas, in the order the search step asks them.
DEFAULT_IDEAS = ("construct", "polish", "extend", "restarts")


def build_ideas(names: Sequence[str] = DEFAULT_IDEAS) -> list[SearchIdea]:
    """Fresh ideas by name, in order.

    Raises:
        ValueError: An unknown name.
    """
    unknown = [name for name in names if name not in IDEAS]
    if unknown:
        raise ValueError(f"unknown search idea {unknown[0]!r}; known: {', '.join(IDEAS)}")
    return [IDEAS[name]() for name in names]


__all__ = ["Counts", "DEFAULT_IDEAS", "IDEAS", "Ledger", "Point", "SearchContext", "SearchIdea", "build_ideas"]
