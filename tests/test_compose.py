"""Composition: an example-robot-data arm mounted on a box satellite from a scenario."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from hdc_pin.cli import main
from hdc_pin.problem import Problem

from conftest import ROOT, scenario_variant

UR5_SCENARIO = ROOT / "scenarios" / "ur5_satellite.toml"


def _variant(tmp_path, **replace):
    return scenario_variant(tmp_path, UR5_SCENARIO, **replace)


def test_composed_model_mass_and_mount(tmp_path):
    problem = Problem.from_scenario(UR5_SCENARIO)
    model = problem.arm.model
    ur5_mass = 3.7 + 8.393 + 2.275 + 1.219 + 1.219 + 0.1879 + 4.0  # example-robot-data UR5 links
    assert pin.computeTotalMass(model) == pytest.approx(500.0 + ur5_mass, rel=1e-3)
    assert model.names[1] == "root_joint" and model.frames[model.getFrameId("satellite")].parentJoint == 1
    data = model.createData()
    pin.framesForwardKinematics(model, data, problem.arm.configuration(np.zeros(6)))
    np.testing.assert_allclose(data.oMf[model.getFrameId("base_link")].translation, [0, 0, 0.6], atol=1e-12)
    assert len(problem.primitives) == 15


def test_plan_carries_its_composed_urdf(tmp_path, capsys):
    out = tmp_path / "plans" / "ur5.json"
    assert main(["simulate", str(UR5_SCENARIO), "--segments", "1:0.3,-4:0.3", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["robot"]["urdf"] == "ur5.urdf" and (out.parent / "ur5.urdf").is_file()
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert max(report["attitude_deviation_max_per_axis"]) <= 1e-8


@pytest.mark.parametrize(
    "replace, message",
    [
        ({'arm = "ur5"': 'arm = "ur55"'}, "unknown example-robot-data arm 'ur55'; known: "),
        ({"mass = 500.0": "mass = 0.0"}, "robot.base.mass: must be > 0"),
        ({"size = [1.2, 1.2, 1.2]": "size = [1.2, -1.0, 1.2]"}, "robot.base.size"),
        ({"mass = 500.0": "mass = 500.0\ncolour = 1"}, "robot.base.colour: unknown key"),
        ({'controlled_axes = "xyz"': 'controlled_axes = "xyz"\njoints = ["shoulder_pan_joint", "ee_fixed_joint"]'}, "not a movable joint: 'ee_fixed_joint'"),
        ({"[robot.base]": "[robot.bus]"}, "robot.bus"),
        ({"mount_xyz = [0.0, 0.0, 0.6]": "mount_xyz = [0.0, 0.0, 0.1]"}, "robot.base.mount_xyz: the arm is inside the satellite bus"),
        (
            {"joints = [0.5, -1.2, 1.8, -2.0, -1.57, 0.0]": "joints = [0.5, -1.2, 3.01, 2.48, -1.57, 0.0]"},
            "start.joints: the robot collides with itself at the start (shoulder_link_0 and forearm_link_0",
        ),
        ({"max_evaluations = 5000": "max_evaluations = 5000\ncollision_margin = -0.01"}, "planner.collision_margin: must be >= 0"),
        ({"max_evaluations = 5000": 'max_evaluations = 5000\navoid_collisions = "yes"'}, "planner.avoid_collisions: must be true or false"),
    ],
)
def test_bad_composition_exit_2(replace, message, tmp_path, capsys):
    scenario = _variant(tmp_path, **replace)
    out = tmp_path / "plan.json"
    assert main(["simulate", str(scenario), "--segments", "1:0.1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not out.exists()


def test_custom_urdf_with_world_root_continuous_joint_and_tool(tmp_path):
    """scripts/custom_urdf.py: its own arm, mounted via [robot.base], plans to 10 and 15 cm offsets."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("custom_urdf", ROOT / "scripts" / "custom_urdf.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(tmp_path) == 0
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert doc["result"]["status"] == "reached"
    assert doc["robot"]["joint_limits"][5] == [None, None]  # the continuous joint
    assert (tmp_path / "plan.urdf").is_file()
    from hdc_pin.planfile import load_plan
    from hdc_pin.verify import replay_plan

    for name, offset in (("plan.json", 0.10), ("plan_15cm.json", 0.15)):
        plan = load_plan(tmp_path / name)
        assert np.linalg.norm(plan.goal - plan.end_effector_path[0]) == pytest.approx(offset, abs=1e-9)
        report = replay_plan(plan).report
        assert max(report["attitude_deviation_max_per_axis"]) <= 1e-8
        assert report["end_effector_error_to_goal"] <= 1e-3
        assert report["joint_limit_violation"] == 0.0 and report["collision_free"] is not False


def _path_clearance(problem: Problem, primitives, durations) -> float:
    """Smallest exact distance over the checked pairs at every dense sample of the path."""
    path = problem.trajectory(primitives, durations)
    return min(problem.collision.clearance(problem.arm.configuration(j)).distance for j in path.joints)


def test_collision_margin_binds_the_planner(tmp_path):
    """UR5 scenario: the unconstrained plan passes 29.37 mm from the bus (the start keeps
    29.44 mm). Asking for 29.4 mm makes the planner find another path that keeps it."""
    from hdc_pin.planner import plan

    free = Problem.from_scenario(_variant(tmp_path, **{"max_evaluations = 5000": "max_evaluations = 5000\navoid_collisions = false"}))
    first = plan(free)
    assert first.reached and _path_clearance(free, first.primitives, first.durations) < 0.0294
    constrained = Problem.from_scenario(_variant(tmp_path, **{"max_evaluations = 5000": "max_evaluations = 5000\ncollision_margin = 0.0294"}))
    second = plan(constrained)
    assert second.reached and second.primitives != first.primitives
    assert _path_clearance(constrained, second.primitives, second.durations) >= 0.0294
    assert second.counts["collision_checks"] >= 1


def test_best_plan_returned_without_reaching_is_collision_free(tmp_path):
    """With 29.4 mm and 300 evaluations the planner does not reach the goal; the best plan
    it returns still keeps the margin: MADS's incumbent is collision-checked too."""
    from hdc_pin.planner import plan

    problem = Problem.from_scenario(_variant(tmp_path, **{"max_evaluations = 5000": "max_evaluations = 300\ncollision_margin = 0.0294"}))
    result = plan(problem)
    assert not result.reached
    assert _path_clearance(problem, result.primitives, result.durations) >= 0.0294


def test_margin_the_start_does_not_keep_exit_2(tmp_path, capsys):
    scenario = _variant(tmp_path, **{"max_evaluations = 5000": "max_evaluations = 5000\ncollision_margin = 0.05"})
    assert main(["plan", str(scenario), "--out", str(tmp_path / "plan.json")]) == 2
    err = capsys.readouterr().err
    assert "planner.collision_margin: 0.05 m is more than the start keeps (satellite_0 and upper_arm_link_0" in err
    assert not (tmp_path / "plan.json").exists()


def test_srdf_pairs_are_not_checked(tmp_path, capsys):
    """example-robot-data's UR5 SRDF disables 4 non-adjacent pairs (base_link-upper_arm,
    forearm-wrist 2 and 3, wrist 1-wrist 3); a robot.srdf of one's own replaces it, and the
    plan file carries the pairs to verify."""
    from hdc_pin.collision import CollisionChecker

    def links(problem):
        return {frozenset(n.rsplit("_", 1)[0] for n in pair) for pair in problem.collision.pair_names}

    default = Problem.from_scenario(UR5_SCENARIO)
    assert len(CollisionChecker(default.arm).pair_names) - len(default.collision.pair_names) == 4
    assert frozenset(("forearm_link", "wrist_2_link")) not in links(default)
    assert frozenset(("satellite", "upper_arm_link")) in links(default)
    srdf = tmp_path / "mine.srdf"
    srdf.write_text('<robot name="ur5"><disable_collisions link1="satellite" link2="upper_arm_link" reason="mine"/></robot>')
    scenario = _variant(tmp_path, **{'arm = "ur5"': f'arm = "ur5"\nsrdf = "{srdf}"'})
    mine = Problem.from_scenario(scenario)
    assert frozenset(("satellite", "upper_arm_link")) not in links(mine)
    assert frozenset(("forearm_link", "wrist_2_link")) in links(mine)
    out = tmp_path / "plan.json"
    assert main(["simulate", str(scenario), "--segments", "1:0.2", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["robot"]["disabled_collision_pairs"] == [["satellite", "upper_arm_link"]]
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["collision_pairs_checked"] == len(mine.collision.pair_names)


def test_unreadable_srdf_exit_2(tmp_path, capsys):
    srdf = tmp_path / "broken.srdf"
    srdf.write_text("<robot><disable_collisions")
    scenario = _variant(tmp_path, **{'arm = "ur5"': f'arm = "ur5"\nsrdf = "{srdf}"'})
    assert main(["simulate", str(scenario), "--segments", "1:0.2", "--out", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err
    assert "cannot read the SRDF" in err and err.count("\n") == 1
