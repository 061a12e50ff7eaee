"""Issue 20, joint-configuration goals: ``[goal] joints`` / ``plan --target-joints``, planned with primitives
(the steering) or continuous, measured by verify."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, edited_plan, exit_2, scenario_variant, verify_report

from hdc_pin.cli import main
from hdc_pin.planfile.format import load_plan
from hdc_pin.problem import Problem
from hdc_pin.scenario import load_task
from hdc_pin.verify import replay_plan


def joints_text(values) -> str:
    return ",".join(repr(float(v)) for v in values)


@pytest.fixture(scope="module")
def reactionless_end(tmp_path_factory) -> np.ndarray:
    """Joints a reactionless path reaches from the paper arm's start: the end of its continuous plan to the scenario's goal."""
    out = tmp_path_factory.mktemp("joint_goal") / "to_point.json"
    assert main(["plan", str(PAPER_SCENARIO), "--kind", "continuous", "--out", str(out), "--quiet"]) == 0
    return load_plan(out).joints_path[-1]


@pytest.fixture(scope="module")
def joint_plan(tmp_path_factory, reactionless_end) -> Path:
    out = tmp_path_factory.mktemp("joint_goal") / "to_joints.json"
    assert main(["plan", str(PAPER_SCENARIO), "--kind", "continuous", f"--target-joints={joints_text(reactionless_end)}", "--out", str(out)]) == 0
    return out


def test_a_joint_goal_is_reached_and_verify_measures_the_joints(joint_plan, reactionless_end, capsys):
    doc = json.loads(joint_plan.read_text())
    assert doc["goal"]["kind"] == "joints" and doc["goal"]["joint_tolerance"] == 1e-3
    assert np.allclose(doc["goal"]["joints"], reactionless_end, atol=0, rtol=0)
    plan = load_plan(joint_plan)
    assert plan.goal_kind == "joints" and plan.kind == "continuous"
    report = replay_plan(plan).report
    assert report["goal_kind"] == "joints" and report["goal_reached"]
    assert report["joint_error_to_goal"] <= 1e-3 and report["attitude_deviation_max"] <= 1e-6
    assert abs(doc["result"]["joint_error"] - report["joint_error_to_goal"]) <= 1e-12
    # the goal's end-effector point is where its joints put the end effector (the CoM fixed)
    assert report["end_effector_error_to_goal"] <= 1e-6
    capsys.readouterr()
    assert main(["verify", str(joint_plan), "--max-joint-error", "1e-3", "--max-attitude-deviation", "1e-6"]) == 0


def test_verify_catches_a_joint_goal_the_plan_does_not_end_at(joint_plan, tmp_path, capsys):
    def move_goal(doc):
        doc["goal"]["joints"][0] += 0.01

    report = verify_report(capsys, [edited_plan(joint_plan, tmp_path, move_goal), "--max-joint-error", "1e-3"], 1)
    assert not report["goal_reached"] and report["joint_error_to_goal"] >= 0.0099
    assert any("result.joint_error" in m for m in report["record_mismatches"])


def test_a_scenario_joint_goal_reads(tmp_path, reactionless_end):
    path = scenario_variant(
        tmp_path, PAPER_SCENARIO, **{"[goal]\n": f"[goal]\njoints = [{joints_text(reactionless_end)}]\njoint_tolerance = 0.002\n"}
    )
    text = path.read_text()
    text = "\n".join(line for line in text.splitlines() if not line.startswith(("position", "offset")))
    path.write_text(text)
    task = load_task(path)
    assert task.goal.kind == "joints" and task.goal.joint_tolerance == 0.002
    problem = Problem(task)
    assert problem.joint_goal and np.allclose(problem.goal, problem.rollout.ee_and_base_in_world(reactionless_end)[0])


def test_bad_joint_goals_exit_2(tmp_path, capfd, reactionless_end):
    out = tmp_path / "out"
    out.mkdir()
    plan = ["plan", PAPER_SCENARIO, "--out", out / "p.json", "--kind", "continuous"]
    exit_2(capfd, [*plan, "--target-joints", "0.1,0.2"], "--target-joints: has 2 values, the arm has 3 joints", out)
    exit_2(capfd, [*plan, "--target-joints", "0.1,nan,0.2"], "--target-joints", out)
    exit_2(capfd, [*plan, "--target-joints", "0.1,3.0,0.2"], "joint 'joint2' is to end at 3.0000 rad", out)
    exit_2(capfd, [*plan, "--target-joints", "0.1,0.2,0.3", "--target", "1,1,0"], "give --target (an end-effector point) or --target-joints", out)
    both = scenario_variant(tmp_path, PAPER_SCENARIO, **{"[goal]\n": "[goal]\njoints = [0.1, 0.2, 0.3]\n"})
    exit_2(capfd, ["plan", both, "--out", out / "p.json"], "goal: give exactly one of position, offset, joints or base_rpy", out)
    tight = scenario_variant(tmp_path, PAPER_SCENARIO, **{"[goal]\n": "[goal]\njoint_tolerance = 0\n"})
    exit_2(capfd, ["plan", tight, "--out", out / "p.json"], "goal.joint_tolerance", out)


def test_broken_joint_goals_in_plan_files_exit_2(joint_plan, tmp_path, capfd):
    def kind(doc):
        doc["goal"]["kind"] = "twist"

    def short(doc):
        doc["goal"]["joints"] = doc["goal"]["joints"][:2]

    def tolerance(doc):
        doc["goal"]["joint_tolerance"] = -1.0

    for edit, message in ((kind, "goal.kind must be one of 'position', 'joints'"), (short, "goal.joints"), (tolerance, "goal.joint_tolerance")):
        exit_2(capfd, ["verify", edited_plan(joint_plan, tmp_path, edit)], message)
    point_plan = edited_plan(joint_plan, tmp_path, lambda doc: doc["goal"].pop("kind"), name="point.json")
    exit_2(capfd, ["verify", point_plan, "--max-joint-error", "1e-3"], "--max-joint-error: the plan's goal is an end-effector point")


def test_a_primitive_plan_reaches_a_random_joint_goal_exactly_reactionless(tmp_path, capsys):
    """A goal 0.2-0.5 rad from the start in every joint: bracket motion, by the steering's commutators."""
    problem = Problem(load_task(PAPER_SCENARIO))
    goal = problem.start + np.array([0.3, -0.5, 0.2])
    out = tmp_path / "primitives.json"
    assert main(["plan", str(PAPER_SCENARIO), f"--target-joints={joints_text(goal)}", "--out", str(out)]) == 0
    assert "joint goal: largest joint error" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["kind"] == "primitives" and doc["result"]["mode"] == "long" and doc["goal"]["kind"] == "joints"
    assert doc["result"]["joint_error"] <= 1e-3 and doc["result"]["planner_joint_error"] <= 1e-3
    assert main(["verify", str(out), "--max-joint-error", "1e-3", "--max-attitude-deviation", "1e-8"]) == 0
    figures = tmp_path / "figures"
    assert main(["figures", str(out), "--out-dir", str(figures)]) == 0
    assert (figures / "fig6_joint_error.png").stat().st_size > 10000 and len(list(figures.glob("*.png"))) == 5
    html = tmp_path / "replay.html"
    assert main(["replay", str(out), "--html", str(html)]) == 0
    assert "goal configuration (the joint goal)" in html.read_text()
    from hdc_pin.present.scene import build_scene, recording_visualizer

    vis, window = recording_visualizer()
    build_scene(vis, load_plan(out), play=False)
    ghost = [c for c in window.commands if b"goal_configuration" in c]
    assert ghost and any(b"set_object" in c for c in ghost) and any(b"set_transform" in c for c in ghost)
    timed = tmp_path / "timed.json"  # retime keeps the joint goal
    assert main(["retime", str(out), "--out", str(timed), "--max-acceleration", "2.0"]) == 0
    assert load_plan(timed).goal_kind == "joints" and main(["verify", str(timed), "--max-joint-error", "1e-3"]) == 0


def test_auto_keeps_the_shorter_of_the_steering_and_the_optimal_stage_for_a_joint_goal(tmp_path):
    """``auto`` on a joint goal: the steering from the start, then the optimal stage (optimise to the
    joints, realise, polish in joint space) with the time left; the shorter reached plan is kept."""
    import hdc_pin
    from hdc_pin.bench.configs import random_configurations
    from hdc_pin.planner import plan

    problem = Problem(load_task(PAPER_SCENARIO))
    cases = {"optimal": random_configurations(problem, 1, 0.5, 0)[0], "long": problem.start + np.array([0.3, -0.5, 0.2])}
    for kept, joints in cases.items():
        goal = problem.with_joint_goal(joints.tolist())
        both = plan(goal)
        alone = plan(goal, options=goal.task.planner.replace(mode="long"))
        assert both.reached and alone.reached and {"optimiser", "realisation", "polish", "steering"} <= set(both.stages)
        assert both.mode == kept and both.arc <= alone.arc + 1e-9  # measured: 6.2 against 8.8 rad; 7.1 (steering) against 8.0
        _, report = hdc_pin.write_plan(goal, tmp_path / f"{kept}.json", both.primitives, both.durations)
        assert report["joint_error_to_goal"] <= 1e-3 and report["attitude_deviation_max"] <= 1e-8


def test_a_result_whose_plan_meets_a_singular_primitive_writes_strict_json():
    """A steering plan that ends singular has an infinite planner error: the result block says null, not inf
    (found on a Kinova joint goal, whose plan file could not be written)."""
    import dataclasses
    import math

    from hdc_pin.planner import plan

    problem = Problem(load_task(PAPER_SCENARIO))
    result = dataclasses.replace(plan(problem, max_evaluations=50), error=math.inf, joint_error=math.inf)
    block = result.result_block()
    assert block["planner_error"] is None and "planner_joint_error" not in block
    json.dumps(block, allow_nan=False)


def test_bench_configs_with_joint_goals(capfd):
    """``bench planner --configs N --goal-kind joints``: the random configurations themselves are the goals."""
    from conftest import exit_2

    argv = ["bench", "planner", "--configs", "2", "--scenario", str(PAPER_SCENARIO), "--goal-kind", "joints", "--json"]
    capfd.readouterr()
    assert main(argv) == 0
    out = json.loads(capfd.readouterr().out)
    assert [g["arm"] for g in out["goals"]] == ["paper_planar3"] * 2
    for goal in out["goals"]:
        assert goal["mode"] in ("long", "optimal") and "joint_error" in goal
        assert goal["reached"] == (goal["joint_error"] <= 1e-3 and goal["reason"] == "")
        if goal["reached"]:
            assert goal["attitude_deviation"] <= 1e-8
    # measured: the first by the optimal stage (6.2 rad; the steering's 8.8), the second stalls 0.19 rad short
    assert out["summary"][0]["reached"] >= 1
    exit_2(capfd, ["bench", "planner", "--goal-kind", "joints"], "--goal-kind: needs --configs N")


def test_the_paper_arm_stows_reactionlessly(tmp_path):
    """The paper arm's stow posture (docs/method.md): the elbow folded to 120 / -120 deg, 1.83 rad from the start."""
    out = tmp_path / "stow.json"
    assert main(["plan", str(PAPER_SCENARIO), "--target-joints=0.2618,2.0944,-2.0944", "--out", str(out), "--quiet"]) == 0
    assert main(["verify", str(out), "--max-joint-error", "1e-3", "--max-attitude-deviation", "1e-8", "--min-clearance", "0.005"]) == 0


def test_a_continuous_joint_goal_more_than_a_turn_away_exits_2(tmp_path, capfd):
    """Kinova's joint 1 is continuous (no limits): a goal 1e300 rad away is refused, not planned for the whole budget."""
    from conftest import ROOT

    kinova = ROOT / "scenarios" / "kinova_satellite.toml"
    far = "--target-joints=1e300,2.618,4.7124,3.1415,2.618,0.0"
    exit_2(capfd, ["plan", kinova, far, "--out", tmp_path / "p.json"], "(continuous) is to end 1e+300 rad from its start, more than a turn", tmp_path)
