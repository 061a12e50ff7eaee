"""Analytic test problems with known optima for :mod:`hdc_pin.mads`.

Each factory returns a :class:`KnownProblem`: the blackbox, the starting
point, the bounds, the neighbourhood function and the known optimum.  The
blackboxes follow the ``blackbox(c, x) -> (f, constraints)`` convention of
:func:`hdc_pin.mads.minimize` (feasible iff every constraint is ``<= 0``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class KnownProblem:
    """A test problem and its known global optimum.

    Attributes:
        name: Short identifier.
        blackbox: ``blackbox(c, x) -> (f, constraints)``.
        categorical0: Starting categorical tuple.
        continuous0: Starting continuous vector.
        lower: Lower bounds.
        upper: Upper bounds.
        neighbours: Discrete neighbourhood ``N(c)``.
        categorical_opt: Categorical part of the global optimum.
        continuous_opt: Continuous part of the global optimum.
        objective_opt: Optimal objective value.
    """

    name: str
    blackbox: Callable[[tuple, np.ndarray], tuple[float, list[float]]]
    categorical0: tuple
    continuous0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    neighbours: Callable[[tuple], Iterable[tuple]]
    categorical_opt: tuple
    continuous_opt: np.ndarray
    objective_opt: float


def no_neighbours(c: tuple) -> list[tuple]:
    """Neighbourhood of a problem with a single categorical value."""
    return []


# --------------------------------------------------------------------------- #
# 1. Purely continuous problems
# --------------------------------------------------------------------------- #


def rosenbrock() -> KnownProblem:
    """Bounded 2-D Rosenbrock function, a single categorical value.

    ``f = (1 - x1)^2 + 100 (x2 - x1^2)^2`` on ``[-2, 2] x [-2, 3]``, started at
    ``(-1.5, 2)`` on the far side of the curved valley; optimum ``(1, 1)``,
    ``f* = 0``.
    """

    def blackbox(c: tuple, x: np.ndarray) -> tuple[float, list[float]]:
        return (1.0 - x[0]) ** 2 + 100.0 * (x[1] - x[0] ** 2) ** 2, []

    return KnownProblem(
        name="rosenbrock",
        blackbox=blackbox,
        categorical0=("only",),
        continuous0=np.array([-1.5, 2.0]),
        lower=np.array([-2.0, -2.0]),
        upper=np.array([2.0, 3.0]),
        neighbours=no_neighbours,
        categorical_opt=("only",),
        continuous_opt=np.array([1.0, 1.0]),
        objective_opt=0.0,
    )


def bounded_quadratic() -> KnownProblem:
    """Anisotropic 3-D quadratic whose minimiser lies outside the box.

    ``f = sum_i w_i (x_i - a_i)^2`` with ``a = (3, -0.5, 0.25)`` and the box
    ``[-1, 1]^3``: the optimum is the projection ``(1, -0.5, 0.25)`` (first
    variable at its upper bound), ``f* = w_1 * 2^2 = 4``.
    """
    weights = np.array([1.0, 10.0, 0.5])
    centre = np.array([3.0, -0.5, 0.25])

    def blackbox(c: tuple, x: np.ndarray) -> tuple[float, list[float]]:
        return float(weights @ (x - centre) ** 2), []

    return KnownProblem(
        name="bounded_quadratic",
        blackbox=blackbox,
        categorical0=(0,),
        continuous0=np.array([-0.9, 0.9, -0.9]),
        lower=-np.ones(3),
        upper=np.ones(3),
        neighbours=no_neighbours,
        categorical_opt=(0,),
        continuous_opt=np.array([1.0, -0.5, 0.25]),
        objective_opt=4.0,
    )


# --------------------------------------------------------------------------- #
# 2. Mixed problem where the integer order of the categories is misleading
# --------------------------------------------------------------------------- #

#: Continuous optimum shared by the decoy categories (and the start).
WALL_DECOY_OPTIMUM = np.array([2.0, 1.0])
#: Continuous optimum of the deep category 2.
WALL_DEEP_OPTIMUM = np.array([-3.0, -2.0])
#: ``f(2, x)`` at the decoys' optimum, above the best decoy value 0.
WALL_GAP = 0.05


def integer_wall() -> KnownProblem:
    """Ten categories whose integer order hides the global optimum behind a wall.

    Construction (one categorical slot ``k in 0..9``, ``x in [-5, 5]^2``, the
    neighbourhood is the integer order ``N(k) = {k - 1, k + 1}``):

    * every *decoy* category ``k != 2`` has its minimum at the common point
      ``p = (2, 1)``: ``f(k, x) = a_k + (1 + 0.1 k) |x - p|^2`` with
      ``a_k = 0.25 (k - 3)`` for ``k >= 3`` and ``a_1 = 0.6``, ``a_0 = 0.9``;
    * category 2 is deep but far: ``f(2, x) = -1 + (1 + gap) |x - q|^2 / |p - q|^2``
      with ``q = (-3, -2)`` and ``gap = 0.05``, so ``f(2, p) = 0.05``.

    The search starts at ``(9, p)``.  Along the integer order, ``f(k, p)``
    decreases from 9 down to 3 (``a_3 = 0``) and then jumps *up* at ``k = 2``
    (0.05, a "wall"), so any method that compares categories at a fixed
    continuous part -- or treats ``k`` as an integer -- stops at 3.  Since
    ``p`` minimises every decoy, the continuous poll never moves ``x`` away
    from ``p`` and category 2 is only ever evaluated at ``p``: without the
    extended poll MADS provably ends at ``(3, p)`` with ``f = 0``.  The MV-MADS
    extended poll is triggered at ``(3, p)`` because ``f(2, p) = 0.05 < 0 +
    xi`` (``xi = 0.1`` by default): re-optimising ``x`` for category 2 reveals
    the global optimum ``(2, q)`` with ``f* = -1``.
    """
    p, q = WALL_DECOY_OPTIMUM, WALL_DEEP_OPTIMUM
    depth = {0: 0.9, 1: 0.6, **{k: 0.25 * (k - 3) for k in range(3, 10)}}
    deep_scale = (1.0 + WALL_GAP) / float((p - q) @ (p - q))

    def blackbox(c: tuple, x: np.ndarray) -> tuple[float, list[float]]:
        (k,) = c
        if k == 2:
            return -1.0 + deep_scale * float((x - q) @ (x - q)), []
        return depth[k] + (1.0 + 0.1 * k) * float((x - p) @ (x - p)), []

    def neighbours(c: tuple) -> list[tuple]:
        (k,) = c
        return [(j,) for j in (k - 1, k + 1) if 0 <= j <= 9]

    return KnownProblem(
        name="integer_wall",
        blackbox=blackbox,
        categorical0=(9,),
        continuous0=p.copy(),
        lower=np.full(2, -5.0),
        upper=np.full(2, 5.0),
        neighbours=neighbours,
        categorical_opt=(2,),
        continuous_opt=q.copy(),
        objective_opt=-1.0,
    )


# --------------------------------------------------------------------------- #
# 3. Constrained problem (progressive barrier)
# --------------------------------------------------------------------------- #


def disk_constrained() -> KnownProblem:
    """Quadratic outside the unit disk, constrained to the disk, infeasible start.

    ``f = (x1 - 2)^2 + (x2 - 1)^2`` subject to ``g1 = x1^2 + x2^2 - 1 <= 0``
    and the inactive ``g2 = -x1 - x2 - 1 <= 0``, on ``[-2, 2]^2``.  The
    unconstrained minimiser ``(2, 1)`` is infeasible; the constrained optimum
    is its projection on the disk, ``(2, 1)/sqrt(5)``, with
    ``f* = (sqrt(5) - 1)^2``.  The start ``(-1.5, 1.5)`` is infeasible
    (``h = 3.5^2``).
    """

    def blackbox(c: tuple, x: np.ndarray) -> tuple[float, list[float]]:
        f = (x[0] - 2.0) ** 2 + (x[1] - 1.0) ** 2
        return f, [x[0] ** 2 + x[1] ** 2 - 1.0, -x[0] - x[1] - 1.0]

    return KnownProblem(
        name="disk_constrained",
        blackbox=blackbox,
        categorical0=(0,),
        continuous0=np.array([-1.5, 1.5]),
        lower=np.full(2, -2.0),
        upper=np.full(2, 2.0),
        neighbours=no_neighbours,
        categorical_opt=(0,),
        continuous_opt=np.array([2.0, 1.0]) / math.sqrt(5.0),
        objective_opt=(math.sqrt(5.0) - 1.0) ** 2,
    )


def vertex_constrained() -> KnownProblem:
    """Quadratic constrained by two half-planes whose optimum is their vertex.

    ``f = (x1 - 2)^2 + (x2 - 2)^2`` subject to ``x1 + 2 x2 - 2 <= 0`` and
    ``2 x1 + x2 - 2 <= 0`` on ``[-2, 2]^2``.  The unconstrained minimiser
    ``(2, 2)`` is infeasible; the constrained optimum is the vertex
    ``(2/3, 2/3)`` (both multipliers ``8/9 > 0``), ``f* = 32/9``.  Started from
    the infeasible ``(1.5, 1.5)``.
    """

    def blackbox(c: tuple, x: np.ndarray) -> tuple[float, list[float]]:
        f = (x[0] - 2.0) ** 2 + (x[1] - 2.0) ** 2
        return f, [x[0] + 2.0 * x[1] - 2.0, 2.0 * x[0] + x[1] - 2.0]

    return KnownProblem(
        name="vertex_constrained",
        blackbox=blackbox,
        categorical0=(0,),
        continuous0=np.array([1.5, 1.5]),
        lower=np.full(2, -2.0),
        upper=np.full(2, 2.0),
        neighbours=no_neighbours,
        categorical_opt=(0,),
        continuous_opt=np.array([2.0, 2.0]) / 3.0,
        objective_opt=32.0 / 9.0,
    )


# --------------------------------------------------------------------------- #
# 4. Multi-slot categorical tuple
# --------------------------------------------------------------------------- #

#: Codes allowed in every slot (like primitive codes -z..z with z = 2).
SLOT_CODES = (-2, -1, 0, 1, 2)
#: Per-slot cost of each code (rows: slots, columns: codes -2..2).
SLOT_COSTS = np.array(
    [
        [0.9, 0.3, 0.8, 0.5, 0.0],
        [0.0, 0.6, 0.7, 0.4, 0.9],
        [0.5, 0.2, 0.9, 0.1, 0.6],
    ]
)
#: Weight of the total-duration term coupling the slots.
SLOT_TOTAL_WEIGHT = 1.0
#: Target total duration.
SLOT_TOTAL_TARGET = 6.0


def slot_duration(code: int) -> float:
    """Ideal duration of a slot holding ``code`` (in ``[1.3, 2.7]``)."""
    return 2.0 + 0.35 * code


def _slot_optimum(codes: tuple) -> tuple[float, np.ndarray]:
    """Optimal value and durations of the three-slot problem for fixed codes.

    Minimising ``1/2 |x - d|^2 + mu/2 (sum x - S)^2`` over ``x`` gives
    ``x = d + t 1`` with ``t = -mu (sum d - S) / (1 + n mu)`` and the value
    ``mu/2 (sum d - S)^2 / (1 + n mu)`` (n = 3 slots).
    """
    ideal = np.array([slot_duration(code) for code in codes])
    mu, excess, n = SLOT_TOTAL_WEIGHT, float(ideal.sum() - SLOT_TOTAL_TARGET), len(codes)
    shift = -mu * excess / (1.0 + n * mu)
    cost = sum(SLOT_COSTS[i, code + 2] for i, code in enumerate(codes))
    return float(cost + 0.5 * mu * excess**2 / (1.0 + n * mu)), ideal + shift


def three_slots() -> KnownProblem:
    """Three categorical slots with codes -2..2 and one duration per slot.

    ``f(c, x) = sum_i C[i, c_i] + 1/2 sum_i (x_i - d(c_i))^2
    + mu/2 (sum_i x_i - S)^2`` with ``d(code) = 2 + 0.35 code``, ``mu = 1``,
    ``S = 6`` and ``x in [0, 4]^3``: each code has a per-slot cost and an
    ideal duration, and the slots are coupled by a soft total-duration
    target.  For fixed codes the optimal durations are in closed form (see
    :func:`_slot_optimum`, they stay inside the box), so the global optimum
    is found by enumerating the 125 code tuples.  Changing a code without
    adapting the durations costs about ``1/2 (0.35 * change)^2``, so some
    improving codes look worse than they are until the durations move.
    Neighbourhood: change one slot to any other code (12 neighbours); start
    ``((0, 0, 0), (2, 2, 2))``.
    """

    def blackbox(c: tuple, x: np.ndarray) -> tuple[float, list[float]]:
        ideal = np.array([slot_duration(code) for code in c])
        cost = sum(SLOT_COSTS[i, code + 2] for i, code in enumerate(c))
        mismatch = 0.5 * float((x - ideal) @ (x - ideal))
        total = 0.5 * SLOT_TOTAL_WEIGHT * (float(x.sum()) - SLOT_TOTAL_TARGET) ** 2
        return float(cost) + mismatch + total, []

    def neighbours(c: tuple) -> list[tuple]:
        result = []
        for i, current in enumerate(c):
            for code in SLOT_CODES:
                if code != current:
                    result.append(c[:i] + (code,) + c[i + 1 :])
        return result

    best = min(itertools.product(SLOT_CODES, repeat=3), key=lambda c: _slot_optimum(c)[0])
    value, durations = _slot_optimum(best)
    return KnownProblem(
        name="three_slots",
        blackbox=blackbox,
        categorical0=(0, 0, 0),
        continuous0=np.full(3, 2.0),
        lower=np.zeros(3),
        upper=np.full(3, 4.0),
        neighbours=neighbours,
        categorical_opt=tuple(best),
        continuous_opt=durations,
        objective_opt=value,
    )


ALL_PROBLEMS = (
    rosenbrock,
    bounded_quadratic,
    integer_wall,
    disk_constrained,
    vertex_constrained,
    three_slots,
)
