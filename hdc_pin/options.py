"""Every option of hdc-pin, its default, its unit and its check, in one place.

Four frozen option objects, each owning some keys of a scenario's
``[planner]`` table (docs/formats.md lists them all):

- :class:`RolloutOptions`: how a primitive sequence is integrated;
- :class:`SearchSpace`: the variables ``(P, T)`` of the search;
- :class:`CollisionOptions`: the collision constraint;
- :class:`PlannerOptions`: the run (seed, budget) and the search ideas.

A field has one name from the TOML file to the plan file: the field
``step`` is the scenario key ``planner.step`` and the plan file's
``rollout.step``. Each field declares its scenario key and its check in its
metadata; the object checks every field in ``__post_init__``, so an option
object made in Python is checked exactly as one read from a file, and a bad
value raises :class:`~hdc_pin.exceptions.OptionError` naming the key.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

from .exceptions import OptionError, ScenarioError

RATE_MODES = ("unit", "paper")
TIME_SCALINGS = ("constant", "smooth", "limits")
DIRECTIONS = ("both", "positive")
PLANNER_MODES = ("auto", "slots", "long", "optimal")
#: ``planner.kind``: a sequence of primitives (the paper's) or one continuous path (all joints at once).
PLAN_KINDS = ("primitives", "continuous")
#: Upper bound of the angle options of the long mode and of ``planner.limit_margin`` [rad]
#: (a step or a zone wider than half a turn means nothing, and 1e300 overflows the steering).
MAX_ANGLE_OPTION = math.pi
#: Upper bound of ``planner.long_clearance_zone`` [m].
MAX_CLEARANCE_ZONE = 10.0
#: Upper bound of the steering merit's weights (``planner.long_limit_weight``, ``long_clearance_weight``).
MAX_WEIGHT_OPTION = 1e6
#: Largest number of dense samples of one trajectory: a plan file's size, the memory of a
#: rollout or a retiming (``simulate``, ``plan`` and ``retime`` refuse more).
MAX_TRAJECTORY_SAMPLES = 200_000
#: Rollouts the search may use (:mod:`hdc_pin.rollout.fidelity`).
SEARCH_ROLLOUTS = ("fast", "fine")

Check = Callable[[str, Any], Any]
O = TypeVar("O", bound="_Options")


# -- value checks (key, value) -> the value, normalised ----------------------------


def check_number(key: str, value: Any, *, positive: bool = False, nonnegative: bool = False) -> float:
    """A finite real number (bool refused), optionally > 0 or >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise OptionError(key, f"must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise OptionError(key, f"must be finite, got {value!r}")
    if positive and x <= 0:
        raise OptionError(key, f"must be > 0, got {value!r}")
    if nonnegative and x < 0:
        raise OptionError(key, f"must be >= 0, got {value!r}")
    return x


def check_positive(key: str, value: Any) -> float:
    """A finite number > 0 (bool refused), as a float: the one check of a positive quantity
    given as an argument (a grid spacing, a radius, an acceleration limit)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        raise ScenarioError(key, f"must be a finite number > 0, got {value!r}")
    return float(value)


def check_integer(key: str, value: Any, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer (bool refused), optionally within ``[minimum, maximum]``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise OptionError(key, f"must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise OptionError(key, f"must be >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise OptionError(key, f"must be <= {maximum}, got {value!r}")
    return int(value)


def check_vector(key: str, value: Any, length: int | None = None) -> list[float]:
    """A list of finite numbers, optionally of a given length."""
    if not isinstance(value, (list, tuple)):
        raise OptionError(key, f"must be a list of numbers, got {value!r}")
    if length is not None and len(value) != length:
        raise OptionError(key, f"must have {length} entries, got {len(value)}")
    return [check_number(f"{key}[{i}]", v) for i, v in enumerate(value)]


def number(
    *,
    positive: bool = False,
    nonnegative: bool = False,
    below: float | None = None,
    at_most: float | None = None,
    at_least: float | None = None,
) -> Check:
    """Check: a finite number, optionally > 0 / >= 0, >= ``at_least``, < ``below``, <= ``at_most``."""

    def check(key: str, value: Any) -> float:
        x = check_number(key, value, positive=positive, nonnegative=nonnegative)
        if at_least is not None and not x >= at_least:
            raise OptionError(key, f"must be >= {at_least:g}, got {value!r}")
        if below is not None and not x < below:
            raise OptionError(key, f"must be < {below:g}, got {value!r}")
        if at_most is not None and not x <= at_most:
            raise OptionError(key, f"must be <= {at_most:g}, got {value!r}")
        return x

    return check


def integer(*, minimum: int | None = None, maximum: int | None = None) -> Check:
    """Check: an integer within ``[minimum, maximum]``."""
    return lambda key, value: check_integer(key, value, minimum=minimum, maximum=maximum)


def choice(*values: str) -> Check:
    """Check: one of the given strings."""

    def check(key: str, value: Any) -> str:
        if value not in values:
            raise OptionError(key, f"must be one of {values}, got {value!r}")
        return value

    return check


def boolean(key: str, value: Any) -> bool:
    """Check: true or false."""
    if not isinstance(value, bool):
        raise OptionError(key, f"must be true or false, got {value!r}")
    return value


def optional(check: Check) -> Check:
    """Check: None, or what ``check`` accepts."""
    return lambda key, value: None if value is None else check(key, value)


def numbers(*, nonnegative: bool = False, nonempty: bool = False) -> Check:
    """Check: a list of finite numbers, as a tuple."""

    def check(key: str, value: Any) -> tuple[float, ...]:
        values = check_vector(key, value)
        if nonempty and not values:
            raise OptionError(key, "must be a non-empty list of numbers")
        return tuple(check_number(f"{key}[{i}]", v, nonnegative=nonnegative) for i, v in enumerate(values))

    return check


def integers(*, minimum: int | None = None, nonempty: bool = False) -> Check:
    """Check: a list of integers, as a tuple."""

    def check(key: str, value: Any) -> tuple[int, ...]:
        if not isinstance(value, (list, tuple)) or (nonempty and not value):
            raise OptionError(key, "must be a " + ("non-empty " if nonempty else "") + "list of integers")
        return tuple(check_integer(f"{key}[{i}]", v, minimum=minimum) for i, v in enumerate(value))

    return check


def option(default: Any, key: str, check: Check) -> Any:
    """A dataclass field with its scenario key and its check."""
    return field(default=default, metadata={"key": key, "check": check})


# -- the option objects ---------------------------------------------------------------


@dataclass(frozen=True)
class _Options:
    """Base of the option objects: checks every field against its metadata."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = f.metadata["check"](f.metadata["key"], getattr(self, f.name))
            object.__setattr__(self, f.name, value)

    @classmethod
    def keys(cls) -> dict[str, str]:
        """``{field name: scenario key}``."""
        return {f.name: f.metadata["key"] for f in fields(cls)}

    @classmethod
    def from_table(cls: type[O], table: Mapping[str, Any]) -> O:
        """The options of the entries of ``table`` this object owns (by last key part), defaults for the rest."""
        names = {f.metadata["key"].rsplit(".", 1)[-1]: f.name for f in fields(cls)}
        return cls(**{names[k]: v for k, v in table.items() if k in names})

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON data (tuples as lists), under their names."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def replace(self: O, **changes: Any) -> O:
        """A copy with some fields replaced (and checked)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class RolloutOptions(_Options):
    """How a primitive sequence is integrated (:mod:`hdc_pin.rollout`).

    Attributes:
        step: Largest integration step, in joint motion [rad] (unit mode: arc); at least
            1e-3 rad (the step is adaptive, so a finer bound only costs time).
        step_tolerance: Local error bound of one step [rad].
        rate_mode: ``"unit"`` (a duration is a joint arc [rad]) or ``"paper"`` (eq. 11).
        xi: The paper's constant ``xi`` (m_b + 1,) [rad/s], needed in paper mode.
        time_scaling: ``"constant"`` (the paper's constant ``xi``), ``"smooth"``
            (rest to rest per segment, same path) or ``"limits"`` (the plan file's
            samples timed rest to rest and time-optimally under the joint velocity and
            acceleration limits, :mod:`hdc_pin.timing.retime`; the rollout itself is ``constant``).
        sample_spacing: Dense output: largest joint motion between samples [rad],
            in [1e-4, 0.1] (the problem also bounds the samples of a whole trajectory).
        backend: The rollout backend (:func:`hdc_pin.rollout.available_backends`); ``"auto"``:
            ``compiled`` where its extension was built, else ``rk4``.
    """

    step: float = option(0.1, "planner.step", number(positive=True, at_least=1e-3))
    step_tolerance: float = option(1e-9, "planner.step_tolerance", number(positive=True))
    rate_mode: str = option("unit", "planner.rate_mode", choice(*RATE_MODES))
    xi: tuple[float, ...] | None = option(None, "planner.xi", optional(numbers(nonempty=True)))
    time_scaling: str = option("constant", "planner.time_scaling", choice(*TIME_SCALINGS))
    sample_spacing: float = option(0.01, "planner.sample_spacing", number(positive=True, at_least=1e-4, at_most=0.1))
    backend: str = option("auto", "planner.backend", lambda key, value: _string(key, value))

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.rate_mode == "paper" and (self.xi is None or not any(self.xi)):
            raise OptionError("planner.xi", "paper rate mode needs a finite, non-zero xi")


@dataclass(frozen=True)
class SearchSpace(_Options):
    """The variables of the search: ``h`` slots of signed primitives ``P`` and durations ``T``.

    Attributes:
        segments: h, the number of primitive slots, 1..1000.
        primitives: Primitive numbers the planner may use (None: all).
        directions: ``"both"`` (``+-i``) or ``"positive"`` (``+i`` only, as in the paper).
        max_duration: Upper bound of each duration [s], at most 1e6 (None: one turn, ``2 pi`` rad of
            joint motion at the rollout's speed).
        initial_primitives: Initial guess P (h,), None: all 0 (stay); an empty list is refused.
        initial_durations: Initial guess T (h,) [s], None: ``min(8, max_duration)`` each;
            an empty list is refused.
    """

    segments: int = option(10, "planner.segments", integer(minimum=1, maximum=1000))
    primitives: tuple[int, ...] | None = option(None, "planner.primitives", optional(integers(minimum=1, nonempty=True)))
    directions: str = option("both", "planner.directions", choice(*DIRECTIONS))
    max_duration: float | None = option(None, "planner.max_duration", optional(number(positive=True, at_most=1e6)))
    initial_primitives: tuple[int, ...] | None = option(None, "planner.initial_primitives", optional(integers(nonempty=True)))
    initial_durations: tuple[float, ...] | None = option(
        None, "planner.initial_durations", optional(numbers(nonnegative=True, nonempty=True))
    )


@dataclass(frozen=True)
class CollisionOptions(_Options):
    """The collision constraint (models with collision geometry).

    Attributes:
        avoid_collisions: Refuse paths on which a checked pair of collision
            bodies comes closer than ``collision_margin``.
        collision_margin: Smallest allowed distance between checked bodies [m].
    """

    avoid_collisions: bool = option(True, "planner.avoid_collisions", boolean)
    collision_margin: float = option(0.005, "planner.collision_margin", number(nonnegative=True))


@dataclass(frozen=True)
class PlannerOptions(_Options):
    """The planner's run and its search ideas (:mod:`hdc_pin.planner`, :mod:`hdc_pin.search`).

    Attributes:
        seed: Seed of MADS's random generator (also drives the random restarts).
        max_evaluations: Budget: rollouts plus curve scans.
        max_time: Wall-time limit of one plan [s] (None: none).
        mode: ``"slots"``: MADS over the ``h`` slots with the structured search
            step; ``"long"``: long-horizon steering from the start
            (:mod:`hdc_pin.search.steer`); ``"optimal"``: the trajectory optimiser
            and its realisation by primitives (:mod:`hdc_pin.search.optimal`); ``"auto"``:
            slots, and when the slot search stalls short of the goal, the optimiser
            (``optimal = true``), then steering on from the slot search's best plan.
        stall_evaluations: ``auto`` mode: the slot search has stalled when its best
            feasible error has not fallen by 10 % over this many evaluations.
        long_from_slots: ``auto`` mode: steer on from the stalled slot search's best
            plan (True) or from the start (False).
        target_fraction: Stop when the error is below this fraction of the goal
            tolerance (margin for the dense re-rollout of the plan).
        limit_margin: Required distance to the joint limits at the integration nodes [rad].
        greedy: Use the greedy construction, the extension and the restarts.
        polish: Use the Levenberg-Marquardt polish and the tangent finish.
        polish_iterations: Largest number of LM steps per polish.
        finite_difference: Step of the finite-difference Jacobian [s].
        extended_poll_trigger: MV-MADS's xi [m].
        extended_poll_limit: MADS's extended polls per iteration (None: all).
        restart_share: Largest fraction of all evaluations so far that the
            search step's restarts may have used when it starts another one
            (at least one restart runs per search step).
        finish_trust: Largest first-order step of one slot in the tangent finish [rad].
        long_first_order_step: Steering: largest first-order move [rad].
        long_commutator_step: Steering: largest segment ``e`` of a commutator [rad].
        long_candidates: Steering: predicted moves rolled out per iteration.
        long_polish_candidates: Steering: improving moves window-polished per iteration, best first.
        long_window: Steering: segments whose durations the window polish adjusts.
        long_window_iterations: Steering: Levenberg-Marquardt steps of one window polish.
        long_limit_zone: Steering merit: joints closer than this to a limit are penalised [rad].
        long_limit_weight: Steering merit: weight of the joint-limit term [m/rad^2].
        long_clearance_zone: Steering merit: bodies closer than this are penalised [m].
        long_clearance_weight: Steering merit: weight of the clearance term [1/m].
        long_waypoints: Steering: joint-space waypoints (end effector at the goal) tried when
            the descent on the end-effector error stalls.
        compress: Shorten a long plan once it reaches the goal (:mod:`hdc_pin.search.compress`).
        optimal: ``auto`` mode: when the slot search stalls, optimise a reactionless path
            and realise it with primitives (:mod:`hdc_pin.search.optimal`) before steering.
        optimal_intervals: Intervals of the trajectory optimiser's Hermite-Simpson collocation.
        optimal_refinements: Times the optimiser is run again with twice the intervals when its
            realisation misses the goal (the finer path is closer to a truly reactionless one).
        optimal_after_evaluations: ``auto`` mode: a slot plan that took more evaluations than this
            is compared with the optimal stage's, and the shorter verified one kept.
        optimal_clearance: Collision clearance as constraints of the optimiser (a sphere cover,
            :mod:`hdc_pin.optimal.clearance`), held for the pairs the unconstrained path brings
            too close, activated in rounds (:mod:`hdc_pin.search.optimal`); false: none.
        kind: ``"primitives"``: the plan is a sequence of primitives (the paper's; ``mode`` chooses
            how it is found); ``"continuous"``: the optimised path itself, every joint moving at
            once in the reaction null space, closed exactly reactionless to the integrator's
            accuracy (:mod:`hdc_pin.search.continuous`; ``mode`` is not used).
        search_rollout: ``"fast"``: the slot search rolls out at the fast fidelity
            (:mod:`hdc_pin.rollout.fidelity`) and the answer again at the task's own
            (``"fine"``), polished there if it misses; ``"fine"``: the search uses the task's own.
    """

    seed: int = option(0, "planner.seed", integer(minimum=0))
    max_evaluations: int = option(20000, "planner.max_evaluations", integer(minimum=1))
    max_time: float | None = option(None, "planner.max_time", optional(number(positive=True)))
    mode: str = option("auto", "planner.mode", choice(*PLANNER_MODES))
    kind: str = option("primitives", "planner.kind", choice(*PLAN_KINDS))
    stall_evaluations: int = option(1500, "planner.stall_evaluations", integer(minimum=1))
    long_from_slots: bool = option(True, "planner.long_from_slots", boolean)
    target_fraction: float = option(0.5, "planner.target_fraction", number(positive=True, at_most=1.0))
    limit_margin: float = option(0.005, "planner.limit_margin", number(nonnegative=True, at_most=MAX_ANGLE_OPTION))
    greedy: bool = option(True, "planner.greedy", boolean)
    polish: bool = option(True, "planner.polish", boolean)
    polish_iterations: int = option(20, "planner.polish_iterations", integer(minimum=1))
    finite_difference: float = option(1e-6, "planner.finite_difference", number(positive=True))
    extended_poll_trigger: float = option(0.05, "planner.extended_poll_trigger", number())
    extended_poll_limit: int | None = option(8, "planner.extended_poll_limit", optional(integer(minimum=1)))
    restart_share: float = option(0.5, "planner.restart_share", number(nonnegative=True, at_most=1.0))
    finish_trust: float = option(1.0, "planner.finish_trust", number(positive=True))
    long_first_order_step: float = option(0.4, "planner.long_first_order_step", number(positive=True, at_most=MAX_ANGLE_OPTION))
    long_commutator_step: float = option(0.5, "planner.long_commutator_step", number(positive=True, at_most=MAX_ANGLE_OPTION))
    long_candidates: int = option(10, "planner.long_candidates", integer(minimum=1))
    long_polish_candidates: int = option(3, "planner.long_polish_candidates", integer(minimum=1))
    long_window: int = option(8, "planner.long_window", integer(minimum=1, maximum=64))
    long_window_iterations: int = option(6, "planner.long_window_iterations", integer(minimum=0))
    long_limit_zone: float = option(0.3, "planner.long_limit_zone", number(nonnegative=True, at_most=MAX_ANGLE_OPTION))
    long_limit_weight: float = option(0.02, "planner.long_limit_weight", number(nonnegative=True, at_most=MAX_WEIGHT_OPTION))
    long_clearance_zone: float = option(0.02, "planner.long_clearance_zone", number(nonnegative=True, at_most=MAX_CLEARANCE_ZONE))
    long_clearance_weight: float = option(10.0, "planner.long_clearance_weight", number(nonnegative=True, at_most=MAX_WEIGHT_OPTION))
    long_waypoints: int = option(4, "planner.long_waypoints", integer(minimum=0))
    compress: bool = option(True, "planner.compress", boolean)
    search_rollout: str = option("fast", "planner.search_rollout", choice(*SEARCH_ROLLOUTS))
    optimal: bool = option(True, "planner.optimal", boolean)
    optimal_intervals: int = option(16, "planner.optimal_intervals", integer(minimum=2, maximum=256))
    optimal_refinements: int = option(1, "planner.optimal_refinements", integer(minimum=0, maximum=4))
    optimal_clearance: bool = option(True, "planner.optimal_clearance", boolean)
    optimal_after_evaluations: int = option(200, "planner.optimal_after_evaluations", integer(minimum=0))


def _string(key: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise OptionError(key, f"must be a non-empty string, got {value!r}")
    return value


#: The option objects that share the scenario's ``[planner]`` table.
PLANNER_TABLE = (RolloutOptions, SearchSpace, CollisionOptions, PlannerOptions)


def planner_table_keys() -> set[str]:
    """Every key of the ``[planner]`` table (last key part)."""
    return {key.rsplit(".", 1)[-1] for cls in PLANNER_TABLE for key in cls.keys().values()}


def check_max_acceleration(key: str, value: Any) -> float | tuple[float, ...]:
    """``[robot] max_acceleration``: one number > 0 or a non-empty list of numbers > 0, all finite [rad/s^2]."""
    values = value if isinstance(value, (list, tuple)) else [value]
    if not values:
        raise ScenarioError(key, "must be a number or a non-empty list of numbers [rad/s^2]")
    checked = []
    for i, v in enumerate(values):
        name = key if not isinstance(value, (list, tuple)) else f"{key}[{i}]"
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(name, f"must be a number [rad/s^2], got {v!r}")
        if not (math.isfinite(v) and v > 0):
            raise ScenarioError(name, f"must be a finite number > 0 [rad/s^2], got {v!r}")
        checked.append(float(v))
    return tuple(checked) if isinstance(value, (list, tuple)) else checked[0]
