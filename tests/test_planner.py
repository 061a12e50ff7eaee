"""The planner: the paper's study, random reachable targets, budgets, unreachable goals."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, ROOT

from hdc_pin.bench.planner import random_reachable_targets
from hdc_pin.cli import main
from hdc_pin.options import PlannerOptions
from hdc_pin.planner import plan
from hdc_pin.problem import Problem
from hdc_pin.rollout.fidelity import FAST_ERROR_FRACTION
from hdc_pin.search import Ledger, SearchContext
from hdc_pin.search.greedy import closest_clear_node
from hdc_pin.search.neighbourhood import neighbours
from hdc_pin.search.polish import polish, signed_step

PAPER_XI = PAPER_SCENARIO.with_name("paper_planar3_xi.toml")


@pytest.fixture(scope="module")
def paper_problem():
    return Problem.from_scenario(PAPER_SCENARIO)


def _context(problem: Problem) -> SearchContext:
    options = PlannerOptions()
    return SearchContext(problem, options, Ledger(options.max_evaluations))


@pytest.mark.parametrize("scenario", [PAPER_SCENARIO, PAPER_XI])
def test_paper_study_plans_and_verifies(scenario, tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", str(scenario), "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""  # --quiet
    doc = json.loads(out.read_text())
    assert doc["result"]["status"] == "reached"
    assert doc["result"]["position_error"] <= 1e-3
    assert doc["result"]["joint_limit_violation"] == 0.0 and doc["result"]["joint_limit_margin"] > 0
    assert main(["verify", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["attitude_deviation_max"] <= 1e-8
    assert report["end_effector_error_to_goal"] <= 1e-3
    assert report["joint_limit_violation"] == 0.0


def test_random_reachable_targets(paper_problem):
    for goal in random_reachable_targets(paper_problem, 6, seed=7):
        result = plan(Problem.from_scenario(PAPER_SCENARIO, target=goal), seed=0, max_evaluations=3000)
        assert result.reached, (goal, result.error)
        assert result.error <= 1e-3 and result.margin > 0


def test_budget_is_respected_and_seeded(paper_problem):
    far = Problem.from_scenario(PAPER_SCENARIO, target=[5.0, 0.0, 0.0])  # beyond the arm, within the crude bound
    first = plan(far, seed=3, max_evaluations=300)
    assert not first.reached and first.status == "not_reached"
    assert first.evaluations <= 300
    again = plan(far, seed=3, max_evaluations=300)
    assert again.primitives == first.primitives and again.durations == first.durations


def test_unreachable_target_exits_1_with_a_plan(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", str(PAPER_SCENARIO), "--target", "10,10,0", "--out", str(out)]) == 1
    assert "farther from the system's fixed centre of mass" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["result"]["status"] == "not_reached" and doc["result"]["stop"] == "unreachable"
    assert doc["result"]["position_error"] > 10
    out2 = tmp_path / "plan2.json"
    assert main(["plan", str(PAPER_SCENARIO), "--target", "5,0,0", "--max-evaluations", "200", "--out", str(out2)]) == 1
    assert "not every nearby point is reachable without reaction" in capsys.readouterr().out
    doc = json.loads(out2.read_text())
    assert doc["result"]["status"] == "not_reached" and doc["result"]["evaluations"] <= 200


def test_neighbourhood(paper_problem):
    c = (1, -3, 2, 0, 0, 0, 0, 0, 0, 0)
    found = neighbours(paper_problem.allowed_primitives, c)
    assert len(found) == len(set(found)) and c not in found
    assert all(len(n) == 10 and all(v in paper_problem.allowed_primitives for v in n) for n in found)
    assert (-1, -3, 2, 0, 0, 0, 0, 0, 0, 0) in found  # sign flip
    assert (1, 2, 0, 0, 0, 0, 0, 0, 0, 0) in found  # delete slot 2
    assert (-3, 1, 2, 0, 0, 0, 0, 0, 0, 0) in found  # swap
    assert (1, -3, 2, -2, 0, 0, 0, 0, 0, 0) in found  # extend
    assert (1, 1, 2, 0, 0, 0, 0, 0, 0, 0) in found  # change a slot


def test_positive_directions_only_are_respected():
    problem = Problem.from_scenario(PAPER_XI)
    assert problem.allowed_primitives == (0, 1, 2, 3)
    result = plan(problem)
    assert result.reached and all(p >= 0 for p in result.primitives)


@pytest.mark.parametrize("argv, message", [(["--seed", "-1"], "--seed"), (["--max-evaluations", "0"], "--max-evaluations")])
def test_plan_bad_options_exit_2(argv, message, tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", str(PAPER_SCENARIO), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_plan_result_fields(paper_problem):
    result = plan(paper_problem, seed=0)
    assert result.reached and result.evaluations > 0 and result.wall_time > 0
    # The history holds the search's (fast-fidelity) errors, the result the plan's own rollout.
    assert result.history and abs(result.history[-1][1] - result.error) <= FAST_ERROR_FRACTION * paper_problem.tolerance
    assert np.all(np.asarray(result.durations) >= 0)
    fine = plan(paper_problem, seed=0, options=paper_problem.task.planner.replace(search_rollout="fine"))
    assert fine.reached and fine.history[-1][1] == pytest.approx(fine.error)


def test_public_api_names():
    import hdc_pin
    import hdc_pin.planfile

    assert callable(hdc_pin.plan) and hdc_pin.plan is plan
    assert hdc_pin.planfile.load_plan is hdc_pin.load_plan
    assert set(hdc_pin.__all__) <= set(dir(hdc_pin))


SPATIAL = [ROOT / "scenarios" / f"{name}_satellite.toml" for name in ("ur5", "panda", "kinova")]


@pytest.mark.parametrize("scenario", SPATIAL, ids=lambda p: p.stem)
def test_spatial_arms_plan_and_verify(scenario, tmp_path, capsys):
    """Each spatial scenario: reached within 1 mm, all three axes held, within limits, no collision."""
    out = tmp_path / "plan.json"
    assert main(["plan", str(scenario), "--out", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert doc["result"]["status"] == "reached" and doc["result"]["position_error"] <= 1e-3
    assert np.linalg.norm(np.array(doc["goal"]["position"]) - doc["trajectory"]["end_effector"][0]) >= 0.1  # a 10+ cm goal
    capsys.readouterr()
    assert main(["verify", str(out), "--max-attitude-deviation", "1e-8", "--max-position-error", "1e-3", "--min-clearance", "0.0"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert max(report["attitude_deviation_max_per_axis"]) <= 1e-8
    assert report["joint_limit_violation"] == 0.0 and report["collision_free"] is True


def test_reversed_primitive_retraces_its_curve(paper_problem):
    """End point as a function of the signed duration is smooth through 0: -i for t undoes +i for t."""
    h = paper_problem.slots
    pad = [0] * (h - 2)
    there = paper_problem.evaluate([1, -1, *pad], [0.7, 0.7, *[0.0] * (h - 2)])
    np.testing.assert_allclose(there.joints, paper_problem.start, atol=1e-9)
    step = 1e-4
    ahead = paper_problem.evaluate([2, *pad, 0], [step, *[0.0] * (h - 1)]).end_effector
    behind = paper_problem.evaluate([-2, *pad, 0], [step, *[0.0] * (h - 1)]).end_effector
    start = paper_problem.rollout.ee_start_world
    # One-sided differences agree to first order: ahead + behind - 2 start is O(step^2).
    assert np.linalg.norm(ahead - start) > 1e-5
    assert np.linalg.norm(ahead + behind - 2 * start) < 1e-3 * np.linalg.norm(ahead - start)


def test_polish_continues_through_a_reversal(paper_problem):
    """A goal that needs primitive -1 is polished to from +1: the signed step flips the slot."""
    h = paper_problem.slots
    goal = paper_problem.evaluate([-1, 2, *[0] * (h - 2)], [0.25, 0.6, *[0.0] * (h - 2)]).end_effector
    problem = Problem.from_scenario(PAPER_SCENARIO, target=goal)
    ctx = _context(problem)
    c, x = signed_step(ctx, (1, 2, *[0] * (h - 2)), np.array([0.1, 0.6, *[0.0] * (h - 2)]), [0], np.array([-0.3]))
    assert c[0] == -1 and x[0] == pytest.approx(0.2)
    polished = polish(ctx, (1, 2, *[0] * (h - 2)), np.array([0.05, 0.55, *[0.0] * (h - 2)]))
    assert polished is not None and polished[0][0] == -1
    assert ctx.evaluate(*polished).error <= ctx.target  # the polish stops at the target


def test_greedy_node_choice_skips_colliding_curves(paper_problem, monkeypatch):
    """The nearest node behind a collision on its curve is dropped; the next best clear one wins."""
    from types import SimpleNamespace

    ctx = _context(paper_problem)
    monkeypatch.setattr(ctx.problem, "collides", lambda joints: joints[0] > 0.5)

    def scan(first_joint, distance):
        joints = np.zeros((len(first_joint), 3))
        joints[:, 0] = first_joint
        return SimpleNamespace(joints=joints, tau=np.arange(len(first_joint), dtype=float)), np.array(distance)

    scans = {1: scan([0, 0.2, 0.4, 0.6, 0.8], [np.inf, 0.5, 0.4, 0.3, 0.1]), 2: scan([0, 0.1, 0.2], [np.inf, 0.35, 0.45])}
    distance, code, tau, _ = closest_clear_node(ctx, scans, bound=1.0)
    assert (code, tau, distance) == (2, 1.0, 0.35)
    assert closest_clear_node(ctx, {1: scan([0, 0.6], [np.inf, 0.1])}, bound=1.0) is None
    assert closest_clear_node(ctx, {2: scan([0, 0.1], [np.inf, 0.35])}, bound=0.3) is None


def test_restarts_keep_to_their_share_of_the_budget():
    """An unreachable goal inside the crude bound: restarts run, within restart_share of the budget."""
    far = Problem.from_scenario(PAPER_SCENARIO, target=[5.0, 0.0, 0.0])
    used = {}
    for share in (0.2, 0.5):
        result = plan(far, seed=3, max_evaluations=2000, options=PlannerOptions(restart_share=share))
        assert result.evaluations <= 2000 and not result.reached
        used[share] = result.counts["restart_evaluations"]
        assert result.counts["random_restarts"] > 0
        # The share is checked before each restart, so the last one may overshoot by its own
        # cost (measured: 399 and 956 restart evaluations of 2000; a planar restart costs at
        # most about 150).
        assert used[share] <= share * result.evaluations + 150, used
    assert used[0.5] > used[0.2]
    with pytest.raises(ValueError, match="restart_share"):
        PlannerOptions(restart_share=1.5)


def test_random_restarts_reach_a_target_the_structured_search_misses():
    """Kinova random target 10 (seed 0): the greedy, finishing and polish steps stall at 4.3 mm
    (a stationary point of the durations) and MADS's extended poll then took the whole budget;
    the restarts, given their share, reach it (measured: 573 evaluations, 2 random restarts)."""
    scenario = ROOT / "scenarios" / "kinova_satellite.toml"
    goal = random_reachable_targets(Problem.from_scenario(scenario), 11, seed=0)[10]
    problem = Problem.from_scenario(scenario, target=goal)
    result = plan(problem, seed=0, max_evaluations=5000)
    assert result.reached and result.error <= 1e-3, (result.error, result.counts)
    assert result.counts["random_restarts"] >= 1
    again = plan(problem, seed=0, max_evaluations=5000)  # random restarts are seeded too
    assert again.primitives == result.primitives and again.durations == result.durations


def test_explain_names_a_singular_best_path(paper_problem):
    """A best path with no end point (a singular primitive from the start) says so, not 'best error inf m'."""
    import dataclasses
    import math

    from hdc_pin.planner import explain

    result = plan(paper_problem, seed=0, max_evaluations=5)
    singular = dataclasses.replace(result, reached=False, error=math.inf, stop="max_evaluations")
    text = explain(singular, paper_problem)
    assert "singular configuration" in text and "inf" not in text
