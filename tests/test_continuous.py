"""``planner.kind = "continuous"``: the optimised path as a plan file, measured by the independent replay."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, ROOT, edited_plan, exit_2, scenario_variant

from hdc_pin.cli import main
from hdc_pin.planfile.format import load_plan
from hdc_pin.planfile.read import arm_of_plan
from hdc_pin.planfile.write import write_plan
from hdc_pin.planner import plan
from hdc_pin.problem import Problem
from hdc_pin.verify import record_mismatches, replay_plan

UR5_SCENARIO = ROOT / "scenarios" / "ur5_satellite.toml"


@pytest.fixture(scope="module")
def paper_continuous(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("continuous") / "paper.json"
    assert main(["plan", str(PAPER_SCENARIO), "--kind", "continuous", "--out", str(out), "--quiet"]) == 0
    return out


def test_paper_continuous_plan_moves_every_joint_and_holds_the_attitude_by_the_replay(paper_continuous):
    plan_file = load_plan(paper_continuous)
    assert plan_file.kind == "continuous" and plan_file.segments == ()
    arm = arm_of_plan(plan_file)
    report = replay_plan(plan_file).report
    assert report["attitude_deviation_max"] <= 1e-9
    assert report["end_effector_error_to_goal"] <= 1e-6
    assert record_mismatches(plan_file, arm, report) == []
    # all three joints move at once somewhere (a primitive of the planar arm moves two)
    moving = np.abs(plan_file.joint_velocities) > 1e-3
    assert moving.all(axis=1).any()
    result = plan_file.result
    assert result["mode"] == "continuous" and result["status"] == "reached"
    assert result["closure"]["max_gap"] <= 1e-8
    # the closed path is the optimiser's, within a percent of its arc; the duration is the arc at 1 rad/s
    assert abs(result["arc"] - result["continuous_arc"]) <= 0.01 * result["continuous_arc"]
    assert math.isclose(plan_file.time[-1], result["arc"], rel_tol=1e-9)
    # the stored rates are the path's: the mean rate over each sample interval matches the chord
    dt = np.diff(plan_file.time)
    inside = dt > 0
    chords = np.diff(plan_file.joints_path, axis=0)[inside] / dt[inside, None]
    means = 0.5 * (plan_file.joint_velocities[:-1] + plan_file.joint_velocities[1:])[inside]
    assert np.abs(chords - means).max() <= 1e-3 * np.abs(chords).max()


def test_a_continuous_plan_bent_out_of_the_null_space_is_caught_by_the_replay(paper_continuous, tmp_path):
    """A smooth bump on one joint (values and rates consistent) leaves the reaction null space: the replay sees the base turn."""

    def bend(doc):
        t = np.array(doc["trajectory"]["time"])
        s = t / t[-1]
        joints, rates = np.array(doc["trajectory"]["joints"]), np.array(doc["trajectory"]["joint_velocities"])
        joints[:, 0] += 0.05 * np.sin(np.pi * s)
        rates[:, 0] += 0.05 * np.pi / t[-1] * np.cos(np.pi * s)
        doc["trajectory"]["joints"], doc["trajectory"]["joint_velocities"] = joints.tolist(), rates.tolist()

    report = replay_plan(load_plan(edited_plan(paper_continuous, tmp_path, bend))).report
    assert report["attitude_deviation_max"] > 1e-4


def test_continuous_ur5_plan_keeps_clear_of_collisions(tmp_path):
    problem = Problem.from_scenario(UR5_SCENARIO)
    result = plan(problem, options=problem.task.planner.replace(kind="continuous"))
    assert result.reached and result.mode == "continuous", result.optimal_reason
    doc, report = write_plan(problem, tmp_path / "ur5.json", result.primitives, result.durations, result.result_block(), continuous=result.continuous)
    assert doc["kind"] == "continuous" and doc["segments"] == []
    assert report["attitude_deviation_max"] <= 1e-9
    assert report["collision_distance_min"] >= problem.task.collision.collision_margin
    assert report["end_effector_error_to_goal"] <= problem.tolerance
    assert result.stages["optimiser"] > 0 and result.stages["realisation"] > 0


def test_the_scenario_key_and_bad_kinds(tmp_path, capfd):
    variant = scenario_variant(tmp_path, PAPER_SCENARIO, **{"[planner]\n": '[planner]\nkind = "continuous"\n'})
    assert Problem.from_scenario(variant).task.planner.kind == "continuous"
    bad = scenario_variant(tmp_path, PAPER_SCENARIO, **{"[planner]\n": '[planner]\nkind = "curved"\n'})
    exit_2(capfd, ["plan", bad, "--out", tmp_path / "p.json"], "planner.kind", folder=tmp_path)
    timed = scenario_variant(tmp_path, PAPER_SCENARIO, **{"[planner]\n": '[planner]\nkind = "continuous"\ntime_scaling = "limits"\n'})
    exit_2(capfd, ["plan", timed, "--out", tmp_path / "p.json"], "planner.kind: a continuous plan cannot be timed", folder=tmp_path)


def test_plan_files_with_a_bad_kind_and_retime_of_a_continuous_plan_are_refused(paper_continuous, tmp_path, capfd):
    unknown = edited_plan(paper_continuous, tmp_path, lambda doc: doc.update(kind="curved"), "unknown.json")
    exit_2(capfd, ["verify", unknown], "kind must be one of 'primitives', 'continuous', got 'curved'")

    def add_segment(doc):
        doc["segments"] = [{"primitive": 1, "joints": [], "direction": 1, "duration": float(doc["trajectory"]["time"][-1])}]

    segmented = edited_plan(paper_continuous, tmp_path, add_segment, "segmented.json")
    exit_2(capfd, ["verify", segmented], "a continuous plan has no segments, this one has 1")
    exit_2(capfd, ["retime", paper_continuous, "--out", tmp_path / "timed.json"], "is a continuous plan", folder=tmp_path)


def test_a_primitive_plan_without_kind_still_loads(tmp_path):
    from conftest import simulate_plan

    out = simulate_plan(PAPER_SCENARIO, "1:0.5,-2:0.4", tmp_path / "p.json")
    doc = json.loads(out.read_text())
    assert doc["kind"] == "primitives"
    doc.pop("kind")
    out.write_text(json.dumps(doc))
    assert load_plan(out).kind == "primitives"


def test_the_optimiser_guess_tries_other_ik_starts_and_a_miss_gives_its_evidence():
    from hdc_pin.optimal.hermite import HermiteOptimizer
    from hdc_pin.optimal.ik import solve_ik, solve_ik_starts

    problem = Problem.from_scenario(PAPER_SCENARIO)
    optimizer = HermiteOptimizer(problem.arm, intervals=8, limit_margin=0.02)
    target = problem.goal - optimizer.com(problem.start)
    # from the start the damped least squares stops on the limits short of the paper's goal
    _, from_start = solve_ik(optimizer.chain, target, problem.start, optimizer.lower, optimizer.upper)
    assert from_start > 0.1
    phi, error = solve_ik_starts(optimizer.chain, target, problem.start, optimizer.lower, optimizer.upper)
    assert error <= 1e-6 and np.all(phi >= optimizer.lower) and np.all(phi <= optimizer.upper)
    assert np.array_equal(phi, solve_ik_starts(optimizer.chain, target, problem.start, optimizer.lower, optimizer.upper)[0])
    assert optimizer.solve(problem.start, problem.goal).success
    # a goal beyond the arm's reach: no convergence, and the evidence says how far off it stayed
    far = optimizer.solve(problem.start, problem.goal + np.array([5.0, 0.0, 0.0]))
    assert not far.success and far.goal_error > 1.0 and far.violation > 0.1
    assert "largest constraint violation" in far.failure() and far.status in far.failure()


def test_a_penalised_point_solve_starts_at_rest_and_closes_on_the_goal_as_its_weight_grows():
    from hdc_pin.optimal.hermite import HermiteOptimizer

    problem = Problem.from_scenario(PAPER_SCENARIO)
    optimizer = HermiteOptimizer(problem.arm, intervals=8, limit_margin=0.02)
    line = optimizer.solve(problem.start, problem.goal)
    pulled, errors = None, []
    for weight in (1e4, 1e6):
        pulled = optimizer.solve(problem.start, problem.goal, guess=pulled, penalty=weight)
        assert pulled.status == "Solve_Succeeded" and not pulled.success  # the goal is a penalty, not a row
        residual = max(np.abs(optimizer.chain.coupling(p) @ v).max() for p, v in zip(pulled.joints, pulled.rates))
        assert residual <= 1e-9  # every reactionless row holds
        errors.append(pulled.goal_error)
    # the least energy plus w d^2: d falls as 1/w, 2.3 m away at the start
    assert 1e-5 < errors[0] < 1e-3 and errors[1] == pytest.approx(errors[0] / 100, rel=0.05)
    fixed = optimizer.solve(problem.start, problem.goal, guess=pulled)
    assert fixed.success and fixed.arc == pytest.approx(line.arc, rel=1e-6)
    # a deadline already past stops IPOPT at its first iteration; the next solve without one is unaffected
    stopped = optimizer.solve(problem.start, problem.goal, deadline=time.perf_counter() - 1.0)
    assert stopped.status == "User_Requested_Stop" and stopped.iterations == 0 and not stopped.success
    assert optimizer.solve(problem.start, problem.goal).success
