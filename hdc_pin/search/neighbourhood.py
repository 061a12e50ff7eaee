"""The categorical neighbourhood of a sequence: MADS's discrete poll set.

Sequences one edit away from ``c``: a slot's sign flipped (the cheapest
idea), a slot given another primitive, a slot deleted (its duration goes
with it), two neighbouring active slots swapped, and the first empty slot
given any primitive.
"""

from __future__ import annotations

from collections.abc import Sequence


def neighbours(codes: Sequence[int], c: tuple) -> list[tuple]:
    """The neighbours of ``c`` over the allowed signed ``codes`` (0 included), without repeats."""
    out: list[tuple] = []
    seen = {c}

    def add(candidate: list[int]) -> None:
        t = tuple(candidate)
        if t not in seen:
            seen.add(t)
            out.append(t)

    active = [i for i, code in enumerate(c) if code != 0]
    for i in active:  # sign flips first
        if -c[i] in codes:
            add([*c[:i], -c[i], *c[i + 1 :]])
    for i in active:  # another primitive in this slot
        for code in codes:
            if code not in (0, c[i], -c[i]):
                add([*c[:i], code, *c[i + 1 :]])
    for i in active:  # delete a slot
        add([*c[:i], *c[i + 1 :], 0])
    for a, b in zip(active, active[1:]):  # swap neighbouring active slots
        swapped = list(c)
        swapped[a], swapped[b] = swapped[b], swapped[a]
        add(swapped)
    empty = [i for i, code in enumerate(c) if code == 0]
    if empty:  # extend: the first empty slot takes any primitive
        i = empty[0]
        for code in codes:
            if code != 0:
                add([*c[:i], code, *c[i + 1 :]])
    return out
