"""Long-horizon steering: brackets, commutators, merging, the long and auto modes, the diagnosis."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, ROOT

import hdc_pin
from hdc_pin.cli import main
from hdc_pin.options import PlannerOptions
from hdc_pin.planfile import load_plan
from hdc_pin.planner import explain, plan
from hdc_pin.problem import Problem
from hdc_pin.rollout import Segment
from hdc_pin.search.lie import local_fields
from hdc_pin.search.steer import append_segments, arc_of
from hdc_pin.verify import replay_plan

UR5_SCENARIO = ROOT / "scenarios" / "ur5_satellite.toml"
KINOVA_SCENARIO = ROOT / "scenarios" / "kinova_satellite.toml"
#: A 12 cm UR5 goal on the thin side: the slot search alone stops centimetres short of it.
THIN_DIRECTION = np.array([1.0, -1.0, 0.0]) / np.sqrt(2.0)


@pytest.fixture(scope="module")
def ur5_problem():
    return Problem.from_scenario(UR5_SCENARIO)


@pytest.mark.parametrize(
    "scenario, pair", [(PAPER_SCENARIO, (1, 2)), (UR5_SCENARIO, (2, 9)), (UR5_SCENARIO, (1, 14)), (KINOVA_SCENARIO, (3, 11))]
)
def test_commutator_moves_by_the_bracket(scenario, pair):
    """i:e, j:e, -i:e, -j:e ends e^2 [f_i, f_j] + O(e^3) away: the relative misfit is O(e)."""
    problem = Problem.from_scenario(scenario)
    local = local_fields(problem.rollout, problem.start, [p.number for p in problem.primitives])
    i, j = pair
    bracket = local.brackets[(i, j)]
    assert np.linalg.norm(bracket) > 1e-3  # a real bracket, not a numerical zero
    misfit, cosine = [], 0.0
    for e in (0.02, 0.01, 0.005):
        loop = [Segment(i, e), Segment(j, e), Segment(-i, e), Segment(-j, e)]
        moved = problem.rollout.end_state(loop).joints - problem.start
        misfit.append(np.linalg.norm(moved - e * e * bracket) / (e * e * np.linalg.norm(bracket)))
        cosine = moved @ bracket / np.linalg.norm(moved) / np.linalg.norm(bracket)
    # First order in e: each halving of e about halves the misfit (0.5 +- 0.1).
    assert all(0.4 < b / a < 0.6 for a, b in zip(misfit, misfit[1:])), misfit
    assert cosine > 0.999


def test_brackets_are_antisymmetric_and_leave_the_reactionless_distribution(ur5_problem):
    """[f_i, f_j] = -[f_j, f_i] by construction; the brackets span joint directions the primitives do not."""
    local = local_fields(ur5_problem.rollout, ur5_problem.start, [p.number for p in ur5_problem.primitives])
    F = np.column_stack(list(local.fields.values()))
    B = np.column_stack(list(local.brackets.values()))
    assert np.linalg.matrix_rank(F, tol=1e-6) == 3  # the primitives span the 3-D reaction null space
    assert np.linalg.matrix_rank(np.hstack([F, B]), tol=1e-6) == 6  # with their brackets, all joints


def test_merging_keeps_the_path(ur5_problem):
    segments = [Segment(3, 0.4), Segment(3, 0.2), Segment(-3, 0.5), Segment(7, 0.3), Segment(-7, 0.3), Segment(2, 0.1)]
    merged: list[Segment] = []
    append_segments(merged, segments)
    assert merged == [Segment(3, pytest.approx(0.1)), Segment(2, 0.1)]
    a = ur5_problem.rollout.end_state(segments).joints
    b = ur5_problem.rollout.end_state(merged).joints
    # Retracing a curve undoes it to the integrator's accuracy (1e-9 per step).
    np.testing.assert_allclose(a, b, atol=1e-8)
    assert arc_of(merged) == pytest.approx(0.2)


def test_long_mode_reaches_a_thin_side_goal_and_verifies(ur5_problem, tmp_path):
    goal = ur5_problem.with_goal(ur5_problem.rollout.ee_start_world + 0.12 * THIN_DIRECTION)
    slots = plan(goal, options=goal.task.planner.replace(mode="slots", max_evaluations=1500))
    assert not slots.reached and slots.error > 0.01  # the slot search alone stops centimetres short
    result = plan(goal, options=goal.task.planner.replace(mode="long", max_evaluations=20000))
    assert result.reached and result.mode == "long" and result.error <= goal.tolerance, explain(result, goal)
    assert result.segment_count > 10 and result.arc == pytest.approx(sum(result.durations))
    c = result.compression
    assert c["segments_after"] <= c["segments_before"] and c["arc_after"] <= c["arc_before"] + 1e-9
    out = tmp_path / "long.json"
    hdc_pin.write_plan(goal, out, result.primitives, result.durations)
    report = replay_plan(load_plan(out)).report
    assert report["attitude_deviation_max"] <= 1e-8
    assert report["end_effector_error_to_goal"] <= goal.tolerance
    assert report["joint_limit_violation"] == 0.0
    assert report["collision_distance_min"] is None or report["collision_distance_min"] >= 0.005


def test_auto_mode_keeps_the_slot_plan_where_slots_reach():
    problem = Problem.from_scenario(PAPER_SCENARIO)
    auto = plan(problem, options=problem.task.planner.replace(mode="auto"))
    slots = plan(problem, options=problem.task.planner.replace(mode="slots"))
    assert auto.mode == "slots" and auto.reached
    assert (auto.primitives, auto.durations, auto.evaluations) == (slots.primitives, slots.durations, slots.evaluations)


def test_a_goal_not_reached_says_why(ur5_problem, tmp_path, capsys):
    far = ur5_problem.with_goal(ur5_problem.rollout.com_world + [50.0, 0.0, 0.0])
    assert "farther than the arm can reach" in explain(plan(far), far)
    goal = ur5_problem.with_goal(ur5_problem.rollout.ee_start_world + 0.12 * THIN_DIRECTION)
    result = plan(goal, options=PlannerOptions(mode="long", max_evaluations=300))
    assert not result.reached and result.stop == "max_evaluations"
    assert explain(result, goal).startswith("the budget of 300 evaluations was spent")
    out = tmp_path / "plan.json"
    target = ",".join(f"{v:.9f}" for v in goal.goal)
    argv = ["plan", str(UR5_SCENARIO), f"--target={target}", "--mode", "long", "--max-evaluations", "300", "--out", str(out)]
    assert main(argv) == 1
    printed = capsys.readouterr().out
    assert "why: the budget of 300 evaluations was spent" in printed and "long plan:" in printed
    doc = json.loads(out.read_text())
    assert doc["result"]["mode"] == "long" and doc["result"]["reason"].startswith("the budget")


def test_bad_mode_exits_2(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["plan", str(PAPER_SCENARIO), "--mode", "fast", "--out", str(out)]) == 2
    assert "--mode" in capsys.readouterr().err and not out.exists()
    assert main(["plan", str(PAPER_SCENARIO), "--max-time", "nan", "--out", str(out)]) == 2
    assert "planner.max_time: must be finite" in capsys.readouterr().err and not out.exists()


def test_a_goal_outside_the_workspace_says_so():
    """Beyond the stretched planar arm: the steering stalls, and inverse kinematics finds no configuration."""
    problem = Problem.from_scenario(PAPER_SCENARIO, target=[3.7, 0.85, 0.0])
    result = plan(problem)
    assert not result.reached
    assert "no configuration within the joint limits and clear of collisions puts the end effector at the goal" in explain(
        result, problem
    )
