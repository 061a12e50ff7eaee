"""Tests of the MV-MADS solver :mod:`hdc_pin.mads` on analytic problems.

Every run goes through :class:`CountingBlackbox`, which counts the real
blackbox calls and fails the test if a point ``(c, x)`` is evaluated twice,
so the budget and the cache are checked on every test that solves something.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/problems.py
import problems  # noqa: E402

from hdc_pin.mads import MadsOptions, MadsProgress, MadsResult, SearchState, minimize

# Budgets: about twice the largest number of evaluations observed over 30
# seeds for each problem (runs normally end on min_frame_size well before).
BUDGET = {
    "rosenbrock": 3000,  # observed 1464 max
    "bounded_quadratic": 1200,  # observed 590 max
    "integer_wall": 1000,  # observed 441 max
    "disk_constrained": 2000,  # observed 920 max (100 seeds)
    "vertex_constrained": 1500,  # observed 771 max (100 seeds)
    "three_slots": 2500,  # observed 1382 max
}

#: Evaluation steps reported in ``MadsResult.counts``.
STEPS = ("initial", "search", "poll_continuous", "poll_discrete", "extended_poll")


class CountingBlackbox:
    """Wraps a blackbox: counts calls and asserts no point is evaluated twice."""

    def __init__(self, blackbox):
        self.blackbox = blackbox
        self.calls = 0
        self.seen: set = set()
        self.points: list = []

    def __call__(self, c, x):
        key = (c, tuple(float(v) for v in x))
        assert key not in self.seen, f"point evaluated twice: {key}"
        self.seen.add(key)
        self.points.append(key)
        self.calls += 1
        return self.blackbox(c, x)


def solve(problem, *, search=None, callback=None, **option_values):
    """Run :func:`minimize` on a :class:`problems.KnownProblem` with checks."""
    option_values.setdefault("max_evaluations", BUDGET[problem.name])
    options = MadsOptions(**option_values)
    counter = CountingBlackbox(problem.blackbox)
    result = minimize(
        counter,
        problem.categorical0,
        problem.continuous0,
        problem.lower,
        problem.upper,
        problem.neighbours,
        search=search,
        options=options,
        callback=callback,
    )
    assert isinstance(result, MadsResult)
    assert result.evaluations == counter.calls <= options.max_evaluations
    assert np.all(result.continuous >= problem.lower)
    assert np.all(result.continuous <= problem.upper)
    return result, counter


def assert_optimum(result, problem, *, f_tol, x_tol):
    assert result.categorical == problem.categorical_opt
    assert result.feasible
    assert result.violation == 0.0
    assert result.objective - problem.objective_opt <= f_tol
    # The known optimum is global: nothing feasible can be (much) better.
    assert result.objective >= problem.objective_opt - 1e-12
    assert np.max(np.abs(result.continuous - problem.continuous_opt)) <= x_tol


# --------------------------------------------------------------------------- #
# Known optima
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize("n_plus_1", [False, True])
def test_rosenbrock_reaches_optimum(n_plus_1):
    problem = problems.rosenbrock()
    result, _ = solve(problem, n_plus_1=n_plus_1)
    assert result.status == "min_frame_size"
    # f within 1e-6 (observed <= 2e-8 over 30 seeds).  In the curved valley
    # f grows like |x - x*|^2 only along the floor, so f = 1e-8 still allows
    # |x - x*| ~ 1e-4: x is checked to 1e-3 (observed <= 2.5e-4).
    assert_optimum(result, problem, f_tol=1e-6, x_tol=1e-3)


@pytest.mark.parametrize("n_plus_1", [False, True])
def test_bounded_quadratic_optimum_on_bound(n_plus_1):
    problem = problems.bounded_quadratic()
    result, _ = solve(problem, n_plus_1=n_plus_1)
    # Well-conditioned quadratic, final frame 1e-6 * scale (scale = 0.2):
    # f to 1e-8 and x to 1e-4 (observed 4e-12 and 3e-6 over 30 seeds); the
    # variable at its upper bound must be exactly on it (snap to bounds).
    assert_optimum(result, problem, f_tol=1e-8, x_tol=1e-4)
    assert result.continuous[0] == 1.0


@pytest.mark.parametrize("limit", [None, 1])
def test_integer_wall_needs_extended_poll(limit):
    problem = problems.integer_wall()
    result, counter = solve(problem, extended_poll_limit=limit)
    if limit is not None:  # at most `limit` extended polls per iteration
        assert result.counts["extended_polls"] <= limit * result.iterations
    # Quadratic around the optimum, final frame 1e-6 * scale (scale = 1):
    # f to 1e-8 and x to 1e-4 (observed 3e-14 and 2e-6 over 30 seeds).
    assert_optimum(result, problem, f_tol=1e-8, x_tol=1e-4)
    assert result.counts["extended_poll_successes"] >= 1
    assert result.counts["extended_poll"] > 0
    # The discrete poll re-evaluates the neighbours of the trap: cache hits.
    assert result.cache_hits > 0


@pytest.mark.parametrize("trigger", [0.0, -math.inf])
def test_integer_wall_without_extended_poll_stops_at_the_wall(trigger):
    problem = problems.integer_wall()
    result, counter = solve(problem, extended_poll_trigger=trigger)
    # Provable by construction: p minimises every decoy, so x never leaves
    # p, category 2 is only evaluated at p and never looks better.
    assert result.categorical == (3,)
    assert result.objective == 0.0
    assert np.array_equal(result.continuous, problems.WALL_DECOY_OPTIMUM)
    assert result.status == "min_frame_size"
    assert result.counts["extended_polls"] == 0
    assert result.counts["extended_poll"] == 0
    deep_points = {x for c, x in counter.points if c == (2,)}
    assert deep_points == {tuple(problems.WALL_DECOY_OPTIMUM)}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_disk_constrained_from_infeasible_start(seed):
    problem = problems.disk_constrained()
    result, _ = solve(problem, seed=seed)
    # The start is infeasible: the history starts with infeasible entries
    # (best f = inf, best h decreasing) and ends with feasible ones.
    assert result.history[0] == (1, math.inf, 12.25)
    infeasible = [entry for entry in result.history if entry[1] == math.inf]
    assert all(a[2] > b[2] for a, b in zip(infeasible, infeasible[1:]))
    assert result.history[-1][2] == 0.0
    # Curved active constraint: near the optimum the cone of feasible descent
    # directions narrows, and 2n random directions per iteration may all
    # miss it while the frame shrinks, so MADS (without models) stalls
    # slightly off the optimum: median f error 1.4e-4, worst 1.1e-2 over 100
    # seeds.  Hence f to 2e-2 and x to 0.1 only; the vertex problem below
    # checks the barrier tightly.
    assert_optimum(result, problem, f_tol=2e-2, x_tol=0.1)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("n_plus_1", [False, True])
def test_vertex_constrained_from_infeasible_start(seed, n_plus_1):
    problem = problems.vertex_constrained()
    result, _ = solve(problem, seed=seed, n_plus_1=n_plus_1)
    assert result.history[0][1:] == (math.inf, 12.5)
    # Two active linear constraints with positive multipliers: the feasible
    # descent cone does not degenerate, MADS converges to the vertex.  f and
    # x to 1e-3 (observed <= 2.4e-4 over 100 seeds with 2n directions and
    # <= 1.5e-4 over 30 seeds with n+1).
    assert_optimum(result, problem, f_tol=1e-3, x_tol=1e-3)


@pytest.mark.parametrize("seed", [0, 1])
def test_three_slots_reaches_optimum(seed):
    problem = problems.three_slots()
    assert problem.categorical_opt == (2, -2, 1)
    result, _ = solve(problem, seed=seed)
    # Convex quadratic in x for the optimal codes: f to 1e-8 and x to 1e-4
    # (observed 2e-12 and 2e-6 over 30 seeds).
    assert_optimum(result, problem, f_tol=1e-8, x_tol=1e-4)
    assert result.counts["poll_discrete_successes"] >= 3  # three slots changed


# --------------------------------------------------------------------------- #
# Budget, cache, determinism
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize(
    "factory, budget",
    [
        (problems.rosenbrock, 1),
        (problems.rosenbrock, 57),
        (problems.integer_wall, 40),  # stops inside the discrete / extended polls
        (problems.integer_wall, 131),
        (problems.disk_constrained, 33),
        (problems.three_slots, 250),
    ],
)
def test_budget_is_exact(factory, budget):
    problem = factory()
    result, counter = solve(problem, max_evaluations=budget)
    assert result.status == "max_evaluations"
    assert counter.calls == result.evaluations == budget
    assert sum(result.counts[step] for step in STEPS) == budget


@pytest.mark.parametrize("factory", problems.ALL_PROBLEMS)
def test_cache_no_point_evaluated_twice(factory):
    # CountingBlackbox raises on a second evaluation of the same (c, x).
    problem = factory()
    result, counter = solve(problem, opportunistic=False)
    assert len(counter.seen) == counter.calls == result.evaluations


def result_signature(result):
    return (
        result.categorical,
        result.continuous.tobytes(),
        result.objective,
        result.violation,
        result.status,
        result.evaluations,
        result.cache_hits,
        result.iterations,
        result.history,
        result.counts,
    )


@pytest.mark.parametrize("factory", [problems.integer_wall, problems.disk_constrained])
def test_same_seed_same_result(factory):
    problem = factory()
    first, counter_a = solve(problem, seed=7)
    second, counter_b = solve(problem, seed=7)
    assert result_signature(first) == result_signature(second)
    assert counter_a.points == counter_b.points


def test_different_seed_different_path_still_solves():
    problem = problems.integer_wall()
    first, counter_a = solve(problem, seed=3)
    second, counter_b = solve(problem, seed=4)
    assert counter_a.points != counter_b.points
    for result in (first, second):
        # Same tolerances as test_integer_wall_needs_extended_poll.
        assert_optimum(result, problem, f_tol=1e-8, x_tol=1e-4)


# --------------------------------------------------------------------------- #
# Stopping rules and callback
# --------------------------------------------------------------------------- #


def test_target_objective_stops_early():
    problem = problems.rosenbrock()
    full, _ = solve(problem)
    early, counter = solve(problem, target_objective=1e-3)
    assert early.status == "target_reached"
    assert early.feasible and early.objective <= 1e-3
    assert early.evaluations < full.evaluations
    # The run stops at the evaluation that reached the target.
    assert early.history[-1][0] == early.evaluations


def test_target_objective_requires_feasibility():
    problem = problems.disk_constrained()
    # The start (f = 12.5) and the unconstrained region reach f <= 2 long
    # before any feasible point does: only a feasible point may stop the run.
    result, counter = solve(problem, target_objective=2.0)
    assert result.status == "target_reached"
    assert result.feasible and result.objective <= 2.0
    assert any(
        problem.blackbox(c, np.array(x))[0] <= 2.0
        and max(problem.blackbox(c, np.array(x))[1]) > 0.0
        for c, x in counter.points
    )


def test_callback_returning_true_stops():
    problem = problems.rosenbrock()
    seen: list[MadsProgress] = []

    def callback(progress):
        seen.append(progress)
        return progress.evaluations >= 10

    result, counter = solve(problem, callback=callback)
    assert result.status == "stopped"
    assert result.evaluations == counter.calls == 10
    assert [p.evaluations for p in seen] == list(range(1, 11))
    assert all(isinstance(p, MadsProgress) for p in seen)
    objectives = [p.best_feasible_objective for p in seen]
    assert all(a >= b for a, b in zip(objectives, objectives[1:]))
    assert all(p.best_violation == 0.0 and p.elapsed >= 0.0 for p in seen)
    assert seen[-1].best_feasible_objective == result.objective


def test_callback_sees_violation_before_feasibility():
    problem = problems.disk_constrained()
    seen: list[MadsProgress] = []
    solve(problem, callback=lambda p: seen.append(p) or p.evaluations >= 5)
    assert seen[0].best_feasible_objective == math.inf
    assert seen[0].best_violation == 12.25


def test_max_iterations():
    problem = problems.rosenbrock()
    result, _ = solve(problem, max_iterations=7)
    assert result.status == "max_iterations"
    assert result.iterations == 7


# --------------------------------------------------------------------------- #
# Search step, history, special cases
# --------------------------------------------------------------------------- #


def test_search_step_success_skips_poll():
    problem = problems.bounded_quadratic()
    states: list[SearchState] = []

    def search(state):
        states.append(state)
        if state.iteration == 0:
            # Outside the box on purpose: the candidate is snapped to bounds.
            yield (0,), np.array([5.0, -0.5, 0.25])

    result, counter = solve(problem, search=search)
    assert counter.points[1] == ((0,), (1.0, -0.5, 0.25))
    assert result.counts["search"] == 1
    assert result.counts["search_successes"] == 1
    assert result.objective == problem.objective_opt
    first = states[0]
    assert first.categorical == (0,) and first.iteration == 0 and first.evaluations == 1
    assert np.array_equal(first.continuous, problem.continuous0)
    assert np.allclose(first.frame_size, 0.2) and np.allclose(first.mesh_size, 0.2)
    assert isinstance(first.rng, np.random.Generator)
    # After the successful search the frame doubled (capped at 8 scales).
    assert np.allclose(states[1].frame_size, 0.4)


def test_history_is_monotone_and_ends_at_result():
    problem = problems.three_slots()
    result, _ = solve(problem)
    indices = [entry[0] for entry in result.history]
    values = [entry[1] for entry in result.history]
    assert indices == sorted(set(indices)) and indices[0] == 1
    assert all(a > b for a, b in zip(values, values[1:]))
    assert result.history[-1][1] == result.objective


def test_not_evaluable_points_are_rejected():
    # f is NaN (not evaluable) for x > 0.5, the unconstrained optimum is 1.
    def blackbox(c, x):
        return (math.nan if x[0] > 0.5 else float((x[0] - 1.0) ** 2)), []

    result = minimize(blackbox, ("a",), [0.0], [-1.0], [2.0], problems.no_neighbours)
    assert result.feasible and result.objective == pytest.approx(0.25, abs=1e-6)
    assert result.continuous[0] <= 0.5


def test_infeasible_problem_returns_least_infeasible_point():
    def blackbox(c, x):
        return float(x[0]), [1.0 + x[0] ** 2]

    result = minimize(blackbox, (0,), [0.5], [-1.0], [1.0], problems.no_neighbours)
    assert not result.feasible
    assert result.violation == pytest.approx(1.0, abs=1e-9)
    assert abs(result.continuous[0]) < 1e-4
    assert all(entry[1] == math.inf for entry in result.history)


def test_purely_categorical_problem():
    def blackbox(c, x):
        return float((c[0] - 3) ** 2 + (c[1] + 1) ** 2), []

    def neighbours(c):
        return [(c[0] + d, c[1]) for d in (-1, 1)] + [(c[0], c[1] + d) for d in (-1, 1)]

    result = minimize(blackbox, (0, 0), [], [], [], neighbours)
    assert result.categorical == (3, -1) and result.objective == 0.0
    assert result.status == "min_frame_size"
    assert result.continuous.shape == (0,)


def test_fixed_variable_is_not_moved():
    def blackbox(c, x):
        return float((x[0] - 0.3) ** 2 + (x[2] + 0.2) ** 2), []

    result = minimize(
        blackbox, (0,), [0.0, 5.0, 0.0], [-1, 5, -1], [1, 5, 1], problems.no_neighbours
    )
    assert result.continuous[1] == 5.0
    assert result.objective < 1e-10


# --------------------------------------------------------------------------- #
# Validation
# --------------------------------------------------------------------------- #


@pytest.mark.parametrize(
    "values",
    [
        {"max_evaluations": 0},
        {"max_evaluations": -5},
        {"max_evaluations": 10.5},
        {"max_evaluations": True},
        {"max_iterations": 0},
        {"min_frame_size": 0.0},
        {"min_frame_size": -1e-6},
        {"min_frame_size": math.nan},
        {"min_frame_size": math.inf},
        {"initial_frame_size": 0.0},
        {"initial_frame_size": [1.0, -1.0]},
        {"initial_frame_size": [1.0, math.inf]},
        {"initial_frame_size": "large"},
        {"target_objective": math.nan},
        {"extended_poll_trigger": math.nan},
        {"extended_poll_limit": 0},
        {"extended_poll_limit": 2.5},
        {"opportunistic": "yes"},
        {"n_plus_1": 1},
        {"seed": -1},
        {"seed": 1.5},
    ],
)
def test_invalid_options_raise(values):
    with pytest.raises(ValueError):
        MadsOptions(**values)


def test_valid_options_are_normalised():
    options = MadsOptions(initial_frame_size=[0.1, 0.2], extended_poll_trigger=-math.inf)
    assert options.initial_frame_size == (0.1, 0.2)
    hash(options)  # frozen and hashable


def _quadratic(c, x):
    return float(np.sum(x**2)), []


@pytest.mark.parametrize(
    "args, message",
    [
        (((0,), [2.0, 0.0], [-1, -1], [1, 1]), "outside its bounds"),
        (((0,), [0.0, 0.0, 0.0], [-1, -1], [1, 1]), "same length"),
        (((0,), [0.0, 0.0], [-1, -1, -1], [1, 1]), "same length"),
        (((0,), [0.0, 0.0], [1, -1], [-1, 1]), "lower > upper"),
        (((0,), [0.0, 0.0], [-math.inf, -1], [1, 1]), "finite"),
        (((0,), [0.0, 0.0], [-1, -1], [1, math.nan]), "finite"),
        (((0,), [[0.0, 0.0]], [-1, -1], [1, 1]), "one-dimensional"),
        (((0,), [math.nan, 0.0], [-1, -1], [1, 1]), "finite"),
        (([[1]], [0.0, 0.0], [-1, -1], [1, 1]), "hashable"),
        (("ab", [0.0, 0.0], [-1, -1], [1, 1]), "string"),
    ],
)
def test_invalid_inputs_raise(args, message):
    with pytest.raises(ValueError, match=message):
        minimize(_quadratic, *args, problems.no_neighbours)


def test_invalid_callables_and_outputs_raise():
    bounds = ((0,), [0.5], [-1.0], [1.0])
    with pytest.raises(ValueError, match="initial_frame_size"):
        options = MadsOptions(initial_frame_size=[0.1, 0.1])
        minimize(_quadratic, *bounds, problems.no_neighbours, options=options)
    with pytest.raises(ValueError, match="options"):
        minimize(_quadratic, *bounds, problems.no_neighbours, options={"seed": 1})
    with pytest.raises(ValueError, match="callable"):
        minimize(_quadratic, *bounds, None)
    with pytest.raises(ValueError, match="pair"):
        minimize(lambda c, x: 1.0, *bounds, problems.no_neighbours)
    with pytest.raises(ValueError, match="length"):
        minimize(_quadratic, *bounds, lambda c: [(1, 2)])
    with pytest.raises(ValueError, match="wrong size"):
        search = lambda state: [((0,), [0.1, 0.2])]  # noqa: E731
        minimize(_quadratic, *bounds, problems.no_neighbours, search=search)
