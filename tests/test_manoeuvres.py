"""Issue 20, attitude manoeuvres: ``[goal] base_rpy`` / ``plan --base-rpy`` turn the base by arm motion alone,
the arm back at its start; verify measures the turn independently."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import PAPER_SCENARIO, ROOT, edited_plan, exit_2, exit_2_each, scenario_variant, shows_goal, verify_report

from hdc_pin.cli import main
from hdc_pin.planfile.format import load_plan
from hdc_pin.problem import Problem
from hdc_pin.scenario import load_task
from hdc_pin.verify import integrate_base, replay_plan

UR5_SCENARIO = ROOT / "scenarios" / "ur5_satellite.toml"
TURN = math.radians(15.0)


@pytest.fixture(scope="module")
def manoeuvre_plan(tmp_path_factory) -> Path:
    """The paper arm turns its bus 15 deg about z and folds back to its start."""
    out = tmp_path_factory.mktemp("manoeuvre") / "turn.json"
    assert main(["plan", str(PAPER_SCENARIO), "--base-rpy", f"0,0,{TURN!r}", "--out", str(out), "--quiet"]) == 0
    return out


def test_a_manoeuvre_turns_the_base_and_verify_measures_it(manoeuvre_plan, capsys):
    doc = json.loads(manoeuvre_plan.read_text())
    assert doc["kind"] == "continuous" and doc["result"]["mode"] == "manoeuvre" and doc["result"]["status"] == "reached"
    assert doc["goal"]["kind"] == "base" and doc["goal"]["base_rpy"] == [0.0, 0.0, TURN] and doc["goal"]["base_tolerance"] == 1e-4
    plan = load_plan(manoeuvre_plan)
    assert plan.goal_kind == "base" and np.allclose(plan.goal_joints, plan.start, atol=0, rtol=0)  # back at the start
    report = replay_plan(plan).report
    assert report["goal_kind"] == "base" and report["goal_reached"] and not report["record_mismatches"]
    assert report["base_rotation_error"] <= 1e-6 and abs(report["base_rpy_final"][2] - TURN) <= 1e-6
    assert report["joint_error_to_goal"] <= 1e-9
    # the attitude follows the plan's recorded one: the deviation is from it, not from the start
    assert report["attitude_deviation_max"] <= 1e-8
    turned = integrate_base(_arm(plan), plan.time, plan.joints_path, plan.joint_velocities)
    assert np.max(np.linalg.norm(turned.attitude_log(), axis=1)) >= TURN - 1e-6  # it really turns
    # the base turns about the fixed CoM, so the end effector ends turned with it: the goal point says where
    assert report["end_effector_error_to_goal"] <= 1e-6
    assert doc["result"]["arc"] > 0 and doc["result"]["closure"]["isoperimetric_arc"] > 0
    capsys.readouterr()
    assert main(["verify", str(manoeuvre_plan), "--max-rotation-error", "1e-4", "--max-attitude-deviation", "1e-6"]) == 0
    assert main(["verify", str(manoeuvre_plan), "--max-rotation-error", "0"]) == 1  # a check that can fail


def _arm(plan):
    from hdc_pin.planfile.read import arm_of_plan

    return arm_of_plan(plan)


def test_verify_catches_a_commanded_turn_the_plan_does_not_make(manoeuvre_plan, tmp_path, capsys):
    def more(doc):
        doc["goal"]["base_rpy"][2] += 0.01

    report = verify_report(capsys, [edited_plan(manoeuvre_plan, tmp_path, more), "--max-rotation-error", "1e-4"], 1)
    assert not report["goal_reached"] and abs(report["base_rotation_error"] - 0.01) <= 1e-6
    assert any("result.rotation_error" in m for m in report["record_mismatches"])
    assert any("commanded orientation" in m for m in report["record_mismatches"])


def test_the_optimisers_holonomy_is_the_replays(tmp_path):
    """The loop's own quaternion RK4 (the plan's recorded attitude) against verify's Magnus replay, on a 3-D arm."""
    from hdc_pin.optimal.manoeuvre import LoopOptimizer

    problem = Problem(load_task(UR5_SCENARIO))
    arm = problem.arm
    optimizer = LoopOptimizer(arm, (0, 1, 2), 0.05, steps=48, limit_points=4)
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 0.3, (2 * optimizer.K, arm.n))
    s = np.linspace(0.0, 1.0, 801)
    joints, slopes = optimizer.path(x, problem.start, np.zeros(arm.n), s)
    recorded = optimizer.orientations(x, problem.start, np.zeros(arm.n), s)
    replayed = integrate_base(arm, s, joints, slopes).base_q[:, 3:]
    angle = [np.linalg.norm(pin.log3(pin.Quaternion(a).matrix().T @ pin.Quaternion(b).matrix())) for a, b in zip(recorded, replayed)]
    turned = np.linalg.norm(pin.log3(pin.Quaternion(replayed[-1]).matrix()))
    assert turned > 1e-3 and max(angle) <= 1e-8, (turned, max(angle))
    # the NLP's coarse RK4 (48 steps) agrees with the fine one (the defect correction closes what is left)
    coarse = np.asarray(optimizer.f_q1(x, problem.start, np.zeros(arm.n))).ravel()
    assert np.linalg.norm(pin.log3(pin.Quaternion(coarse).matrix().T @ pin.Quaternion(recorded[-1]).matrix())) <= 1e-5


def test_a_manoeuvre_to_another_end_configuration_and_a_stay(tmp_path, capsys):
    problem = Problem(load_task(PAPER_SCENARIO))
    end = problem.start + np.array([0.2, -0.3, 0.1])
    out = tmp_path / "elsewhere.json"
    values = ",".join(repr(float(v)) for v in end)
    assert main(["plan", str(PAPER_SCENARIO), "--base-rpy", "0,0,-0.1", f"--target-joints={values}", "--out", str(out)]) == 0
    assert "manoeuvre: base orientation error (replay)" in capsys.readouterr().out
    report = replay_plan(load_plan(out)).report
    assert report["goal_reached"] and np.allclose(load_plan(out).joints_path[-1], end, atol=1e-9)
    assert abs(report["base_rpy_final"][2] + 0.1) <= 1e-6
    still = tmp_path / "still.json"
    assert main(["plan", str(PAPER_SCENARIO), "--base-rpy", "0,0,0", "--out", str(still), "--quiet"]) == 0
    assert load_plan(still).time.size == 2  # already there: a stay


def test_figures_and_replay_show_the_manoeuvre(manoeuvre_plan, tmp_path, capfd):
    shows_goal(manoeuvre_plan, tmp_path, "fig7_base_attitude.png", 6, "the commanded base attitude (manoeuvre)")
    from hdc_pin.present.scene import _goal_base_pose

    plan = load_plan(manoeuvre_plan)
    position, quaternion = _goal_base_pose(_arm(plan), plan)  # the ghost: the commanded attitude about the fixed CoM
    assert np.allclose(position, plan.base_position[-1], atol=1e-6) and abs(abs(np.dot(quaternion, plan.base_orientation_xyzw[-1])) - 1) <= 1e-9
    exit_2(capfd, ["retime", manoeuvre_plan, "--out", tmp_path / "timed.json"], "is a continuous plan")


def test_bad_manoeuvres_exit_2(tmp_path, capfd, manoeuvre_plan):
    out = tmp_path / "out"
    out.mkdir()
    plan = ["plan", PAPER_SCENARIO, "--out", out / "p.json"]
    exit_2_each(capfd, plan, [
        (["--base-rpy", "0.1,0,0"], "about x, an axis this arm cannot turn"),
        (["--base-rpy", "0,0,nan"], "--base-rpy"),
        (["--base-rpy", "0,0"], "--base-rpy"),
        (["--base-rpy", "0,0,3.14159265"], "half turn"),
        (["--base-rpy", "0,0,1e300"], "--base-rpy: yaw is 1e+300 rad, more than a turn"),
        (["--base-rpy", "0,0,0.1", "--target", "1,1,0"], "a manoeuvre with an end-effector goal is not supported"),
    ], out)
    tight = scenario_variant(tmp_path, PAPER_SCENARIO, **{"[goal]\n": "[goal]\nbase_tolerance = 1e-4\n"})
    exit_2(capfd, ["plan", tight, "--out", out / "p.json"], "goal.base_tolerance: is the tolerance of a manoeuvre", out)
    both = scenario_variant(tmp_path, PAPER_SCENARIO, **{"[goal]\n": "[goal]\nbase_rpy = [0, 0, 0.1]\n"})
    exit_2(capfd, ["plan", both, "--out", out / "p.json"], "goal.base_rpy: a manoeuvre with an end-effector goal", out)
    exit_2(capfd, ["verify", manoeuvre_plan, "--max-rotation-error", "-1"], "--max-rotation-error", out)


def test_broken_manoeuvres_in_plan_files_exit_2(manoeuvre_plan, tmp_path, capfd):
    def tolerance(doc):
        doc["goal"]["base_tolerance"] = 0.0

    def rpy(doc):
        doc["goal"]["base_rpy"] = [0.0, 0.1]

    def not_a_manoeuvre(doc):
        doc["goal"]["kind"] = "joints"

    for edit, message in ((tolerance, "goal.base_tolerance must be a finite number > 0"), (rpy, "goal.base_rpy"),
                          (not_a_manoeuvre, "turns the base, but the goal is not a manoeuvre")):
        exit_2(capfd, ["verify", edited_plan(manoeuvre_plan, tmp_path, edit)], message)
    position = tmp_path / "position.json"
    assert main(["plan", str(PAPER_SCENARIO), "--out", str(position), "--quiet"]) == 0
    exit_2(capfd, ["verify", position, "--max-rotation-error", "1e-4"], "--max-rotation-error: the plan is not a manoeuvre")


def test_a_scenario_manoeuvre_reads():
    task = load_task(PAPER_SCENARIO)
    goal = type(task.goal)(base_rpy=(0.0, 0.0, 0.2), base_tolerance=2e-4)
    assert goal.kind == "base"
    problem = Problem(task.replace(goal=goal))
    assert problem.base_rotation is not None and np.allclose(problem.goal_joints, problem.start)
    assert abs(pin.rpy.matrixToRpy(problem.base_rotation)[2] - 0.2) <= 1e-12


def test_another_goal_of_a_manoeuvre_problem_is_no_manoeuvre():
    """``with_goal`` and ``with_joint_goal`` take every derived goal field from the new task (the base
    rotation was kept before), and ``with_base_goal`` shares the model."""
    problem = Problem(load_task(PAPER_SCENARIO))
    turned = problem.with_base_goal((0.0, 0.0, 0.2))
    assert turned.arm is problem.arm and turned.rollout is problem.rollout
    assert turned.base_rotation is not None and np.allclose(turned.goal_joints, problem.start)
    point = turned.with_goal(problem.goal)
    assert point.base_rotation is None and point.goal_joints is None and point.task.goal.kind == "position"
    joints = turned.with_joint_goal(problem.start + 0.1)
    assert joints.base_rotation is None and joints.task.goal.kind == "joints"


def test_a_manoeuvre_split_into_runs_turns_the_base_by_their_product(tmp_path, monkeypatch):
    """A closed manoeuvre made as ``k`` runs of one loop (each turning the base by ``R_cmd^(1/k)``): the runs
    chain, and verify's replay of the whole plan measures the commanded turn."""
    monkeypatch.setattr("hdc_pin.search.manoeuvre.SPLITS", (8,))
    out = tmp_path / "runs.json"
    assert main(["plan", str(PAPER_SCENARIO), "--base-rpy", f"0,0,{TURN!r}", "--out", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert doc["result"]["status"] == "reached" and doc["result"]["closure"]["runs"] == 8
    plan = load_plan(out)
    back = np.flatnonzero(np.all(np.abs(plan.joints_path - plan.start) <= 1e-12, axis=1))
    assert len(back) >= 9  # the start, and the end of every run
    report = replay_plan(plan).report
    assert report["goal_reached"] and report["base_rotation_error"] <= 1e-6 and report["attitude_deviation_max"] <= 1e-8
    assert abs(report["base_rpy_final"][2] - TURN) <= 1e-6


def test_a_manoeuvre_reports_progress_while_it_optimises():
    """A manoeuvre makes no rollouts, so its progress is the optimiser stage's heartbeat after each solve."""
    import io

    from hdc_pin.planner import plan, terminal_progress

    calls = []
    problem = Problem(load_task(PAPER_SCENARIO)).with_base_goal([0.0, 0.0, TURN])
    result = plan(problem, progress=lambda evaluations, error, elapsed: calls.append((evaluations, error, elapsed)))
    assert result.reached and calls
    assert all(b[2] >= a[2] for a, b in zip(calls, calls[1:]))  # elapsed never goes back
    stream = io.StringIO()
    terminal_progress(stream, interval=0.0)(0, math.inf, 1.5)  # no best error yet: a dash, not "inf m"
    assert "best error -" in stream.getvalue() and "elapsed   1.50 s" in stream.getvalue()
