"""Issue 20, pose goals: ``[goal] rpy`` / ``quaternion_xyzw`` beside the point, ``plan --target-rpy``; planned as the
joint goal of a configuration at the pose (search/pose.py), measured by verify."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import PAPER_SCENARIO, ROOT, edited_plan, exit_2, exit_2_each, scenario_variant, shows_goal, verify_report

from hdc_pin.cli import main
from hdc_pin.planfile.format import load_plan
from hdc_pin.problem import Problem
from hdc_pin.scenario import load_task
from hdc_pin.search.pose import pose_error, pose_jacobian, pose_joint_tolerance, solve_pose_ik
from hdc_pin.task import rpy_quaternion
from hdc_pin.verify import replay_plan

UR5_SCENARIO = ROOT / "scenarios" / "ur5_satellite.toml"


def numbers(values) -> str:
    return ",".join(repr(float(v)) for v in values)


def test_rpy_is_urdfs():
    rng = np.random.default_rng(0)
    for rpy in rng.uniform(-3, 3, (20, 3)):
        q = pin.Quaternion(np.array(rpy_quaternion(rpy))).matrix()
        assert np.allclose(q, pin.rpy.rpyToMatrix(*rpy), atol=1e-12)


def test_pose_ik_finds_the_configuration_and_its_tolerance_holds():
    problem = Problem(load_task(UR5_SCENARIO))
    rng = np.random.default_rng(4)
    phi = problem.start + rng.uniform(-0.3, 0.3, problem.arm.n)
    p, R, _ = pose_jacobian(problem, phi)
    goal = problem.with_goal(p, orientation_xyzw=pin.Quaternion(R).coeffs())
    found = solve_pose_ik(goal, np.random.default_rng(0))
    assert found
    position, angle = pose_error(goal, found[0])
    assert position <= 0.01 * goal.tolerance and angle <= 0.01 * goal.task.goal.orientation_tolerance
    delta = pose_joint_tolerance(goal, found[0])
    assert 1e-6 < delta < 1e-3
    for signs in rng.choice([-1.0, 1.0], (20, problem.arm.n)):  # any joint error within delta keeps the pose within its tolerances
        position, angle = pose_error(goal, found[0] + delta * signs)
        assert position <= goal.tolerance and angle <= goal.task.goal.orientation_tolerance


@pytest.fixture(scope="module")
def pose_goal():
    """A pose of the paper arm 0.2-0.4 rad from its start: its point and the frame's roll-pitch-yaw."""
    problem = Problem(load_task(PAPER_SCENARIO))
    p, R, _ = pose_jacobian(problem, problem.start + np.array([0.3, -0.4, 0.2]))
    return p, pin.rpy.matrixToRpy(R)


@pytest.fixture(scope="module")
def pose_plan(tmp_path_factory, pose_goal):
    out = tmp_path_factory.mktemp("pose") / "pose.json"
    point, rpy = pose_goal
    assert main(["plan", str(PAPER_SCENARIO), f"--target={numbers(point)}", f"--target-rpy={numbers(rpy)}", "--out", str(out)]) == 0
    return out


def test_a_pose_goal_is_reached_exactly_reactionless_and_verify_measures_it(pose_plan, pose_goal, capsys):
    doc = json.loads(pose_plan.read_text())
    assert doc["goal"]["kind"] == "pose" and doc["goal"]["orientation_tolerance"] == 1e-3
    assert np.allclose(pin.Quaternion(np.array(doc["goal"]["orientation_xyzw"])).matrix(), pin.rpy.rpyToMatrix(*pose_goal[1]))
    assert doc["kind"] == "primitives" and doc["result"]["status"] == "reached"
    assert "pose_configuration" in doc["result"]["closure"]
    report = replay_plan(load_plan(pose_plan)).report
    assert report["goal_kind"] == "pose" and report["goal_reached"] and not report["record_mismatches"]
    assert report["orientation_error_to_goal"] <= 1e-3 and report["end_effector_error_to_goal"] <= 1e-3
    assert report["attitude_deviation_max"] <= 1e-8
    assert abs(doc["result"]["orientation_error"] - report["orientation_error_to_goal"]) <= 1e-12
    capsys.readouterr()
    assert main(["verify", str(pose_plan), "--max-orientation-error", "1e-3", "--max-attitude-deviation", "1e-8"]) == 0
    assert main(["verify", str(pose_plan), "--max-orientation-error", "0"]) == 1


def test_verify_catches_a_pose_the_plan_does_not_end_at(pose_plan, tmp_path, capsys):
    def turn(doc):
        R = pin.Quaternion(np.array(doc["goal"]["orientation_xyzw"])).matrix() @ pin.exp3(np.array([0.0, 0.0, 0.01]))
        doc["goal"]["orientation_xyzw"] = pin.Quaternion(R).coeffs().tolist()

    report = verify_report(capsys, [edited_plan(pose_plan, tmp_path, turn), "--max-orientation-error", "1e-3"], 1)
    assert not report["goal_reached"] and report["orientation_error_to_goal"] >= 0.009
    assert any("result.orientation_error" in m for m in report["record_mismatches"])


def test_figures_and_replay_show_the_pose(pose_plan, tmp_path):
    shows_goal(pose_plan, tmp_path, "fig8_pose_error.png", 5, "goal frame (the pose goal)")


def test_an_orientation_the_arm_cannot_take_is_a_miss_with_its_reason(tmp_path, capsys):
    out = tmp_path / "tilted.json"
    problem = Problem(load_task(PAPER_SCENARIO))
    # the planar arm's frame turns about z only: a roll of 1 rad has no configuration
    assert main(["plan", str(PAPER_SCENARIO), f"--target={numbers(problem.goal)}", "--target-rpy", "1,0,0", "--out", str(out)]) == 1
    assert "no configuration within the joint limits" in capsys.readouterr().out
    assert json.loads(out.read_text())["result"]["stop"] == "pose_unreachable"


def test_bad_pose_goals_exit_2(tmp_path, capfd, pose_plan):
    out = tmp_path / "out"
    out.mkdir()
    plan = ["plan", PAPER_SCENARIO, "--out", out / "p.json"]
    exit_2_each(capfd, plan, [
        (["--target-rpy", "0,nan,0"], "--target-rpy"),
        (["--target-rpy", "0,0"], "--target-rpy"),
        (["--target-rpy", "1e308,0,0"], "--target-rpy: roll is 1e+308 rad, more than a turn"),
        (["--target-rpy", "0,0,1", "--base-rpy", "0,0,1"], "--target-rpy: a pose goal is a point and an orientation"),
    ], out)
    cases = {
        "quaternion_xyzw = [0.0, 0.0, 0.5, 0.5]\n": "goal.quaternion_xyzw: is not a unit quaternion",
        "rpy = [0.0, 0.0, 0.1]\nquaternion_xyzw = [0.0, 0.0, 0.0, 1.0]\n": "goal.rpy: give rpy or quaternion_xyzw, not both",
        "rpy = [0.0, 0.0, 0.1]\norientation_tolerance = 0\n": "goal.orientation_tolerance",
        "orientation_tolerance = 0.01\n": "goal.orientation_tolerance: is the tolerance of a pose goal",
    }
    for text, message in cases.items():
        variant = scenario_variant(tmp_path, PAPER_SCENARIO, **{"[goal]\n": "[goal]\n" + text})
        exit_2(capfd, ["plan", variant, "--out", out / "p.json"], message, out)

    def tolerance(doc):
        doc["goal"]["orientation_tolerance"] = -1.0

    def not_unit(doc):
        doc["goal"]["orientation_xyzw"] = [0.0, 0.0, 0.0, 2.0]

    for edit, message in ((tolerance, "goal.orientation_tolerance must be a finite number > 0"), (not_unit, "not a unit quaternion")):
        exit_2(capfd, ["verify", edited_plan(pose_plan, tmp_path, edit)], message)
    point = edited_plan(pose_plan, tmp_path, lambda doc: doc["goal"].pop("kind"), name="point.json")
    exit_2(capfd, ["verify", point, "--max-orientation-error", "1e-3"], "--max-orientation-error: the plan's goal is not a pose")


def test_a_scenario_pose_reads():
    task = load_task(PAPER_SCENARIO)
    goal = type(task.goal)(position=(1.0, 1.0, 0.0), orientation_xyzw=rpy_quaternion((0.0, 0.0, math.pi / 4)), orientation_tolerance=2e-3)
    assert goal.kind == "pose"
    problem = Problem(task.replace(goal=goal))
    assert np.allclose(problem.goal_rotation, pin.rpy.rpyToMatrix(0.0, 0.0, math.pi / 4))


def test_a_pose_map_plans_every_goal_as_a_pose(tmp_path, capsys):
    from hdc_pin.reachability.map import task_digest

    task = load_task(PAPER_SCENARIO)
    posed = task.with_goal((1.0, 1.0, 0.0), orientation_xyzw=rpy_quaternion((0.0, 0.0, 0.2)))
    assert task_digest(posed, "urdf") != task_digest(task, "urdf")  # a pose map never resumes a point map
    out = tmp_path / "map"
    argv = ["reach", str(PAPER_SCENARIO), "--radius", "0.1", "--directions", "2", "--target-rpy=0,0,0.2", "--max-time", "30",
            "--workers", "1", "--no-pictures", "--out", str(out)]
    assert main(argv) == 0
    plans = sorted((out / "plans").glob("*.json"))
    assert plans
    for path in plans:
        plan = load_plan(path)
        assert plan.goal_kind == "pose" and np.allclose(pin.Quaternion(plan.goal_orientation_xyzw).matrix(), pin.rpy.rpyToMatrix(0.0, 0.0, 0.2))
        report = replay_plan(plan).report
        assert report["goal_reached"] and report["orientation_error_to_goal"] <= 1e-3
