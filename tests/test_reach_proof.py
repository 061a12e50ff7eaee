"""Issue 22, item 3: the proof that a goal is kinematically unreachable (branch and bound, rigorous bounds)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, ROOT

from hdc_pin.model import reach_bound
from hdc_pin.problem import Problem
from hdc_pin.reachability.goals import grid_goals
from hdc_pin.reachability.proof import chain_bounds, prove_unreachable
from hdc_pin.scenario import load_task


@pytest.fixture(scope="module")
def paper():
    return Problem(load_task(PAPER_SCENARIO))


@pytest.fixture(scope="module")
def ur5():
    return Problem(load_task(ROOT / "scenarios" / "ur5_satellite.toml"))


@pytest.mark.parametrize("name", ["paper", "ur5"])
def test_chain_bounds_bound_the_first_and_second_derivatives(name, request):
    problem = request.getfixturevalue(name)
    arm, rollout = problem.arm, problem.rollout
    L, M = chain_bounds(arm)
    assert np.all(L > 0) and np.allclose(M, M.T) and np.allclose(np.diag(M), L)
    lower, upper = np.where(np.isfinite(arm.lower), arm.lower, -np.pi), np.where(np.isfinite(arm.upper), arm.upper, np.pi)
    rng = np.random.default_rng(3)
    h, tightest = 1e-4, 0.0
    for _ in range(40):
        phi = rng.uniform(lower, upper)
        J = rollout.ee_jacobian(phi)
        norms = np.linalg.norm(J, axis=0)
        assert np.all(norms <= L * (1 + 1e-9)), (norms, L)
        tightest = max(tightest, float(np.max(norms / L)))
        for j in range(arm.n):  # d/dphi_j of J*: the second derivatives, by central differences
            step = np.zeros(arm.n)
            step[j] = h
            second = (rollout.ee_jacobian(phi + step) - rollout.ee_jacobian(phi - step)) / (2 * h)
            assert np.all(np.linalg.norm(second, axis=0) <= M[j] * (1 + 1e-6) + 1e-7), (j, second, M[j])
    assert tightest > 0.5  # the bounds are not vacuous: some configuration comes near them


def test_a_goal_beyond_the_reach_bound_is_proven_at_once(paper):
    far = np.asarray(paper.rollout.com_world) + [reach_bound(paper.arm) + 0.5, 0.0, 0.0]
    proof = prove_unreachable(paper.with_goal(far))
    assert proof.proven and proof.boxes < 100 and proof.why_not is None
    assert "proven by branch and bound" in proof.describe()


def test_the_closest_unreachable_goal_of_the_paper_map_is_proven(paper):
    """Goal 52 of the README map (0.2 m grid): 4.9 mm outside the workspace, the sharpest case of the map."""
    points = grid_goals(np.asarray(paper.rollout.ee_start_world), 0.2, [1.0], True).points
    proof = prove_unreachable(paper.with_goal(points[52]))
    assert proof.proven and 0.004 < proof.closest < 0.006


def test_a_reachable_goal_gives_a_witness_or_runs_out_of_boxes(paper):
    lower, upper = paper.arm.lower + paper.task.planner.limit_margin, paper.arm.upper - paper.task.planner.limit_margin
    centre = (lower + upper) / 2  # the first box's centre
    proof = prove_unreachable(paper.with_goal(paper.rollout.ee_and_base_in_world(centre)[0]))
    assert not proof.proven and proof.boxes == 1 and np.allclose(proof.witness, centre)
    assert "a configuration within the limits is 0 m from the goal" in proof.describe()
    budget = prove_unreachable(paper.with_goal(paper.rollout.ee_start_world), max_boxes=300)
    assert not budget.proven and budget.boxes == 300 and "after the budget of 300" in budget.describe()
