"""Composition: an example-robot-data arm mounted on a box satellite from a scenario."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, scenario_variant

from hdc_pin.cli import main
from hdc_pin.compose import check_urdf, compose_satellite_xml, example_robot_urdf, mount_arm_on_box
from hdc_pin.exceptions import ModelError, ScenarioError
from hdc_pin.problem import Problem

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
    assert doc["robot"]["urdf"] == "ur5.robot.urdf" and (out.parent / "ur5.robot.urdf").is_file()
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
        ({"max_evaluations = 20000": "max_evaluations = 5000\ncollision_margin = -0.01"}, "planner.collision_margin: must be >= 0"),
        ({"max_evaluations = 20000": 'max_evaluations = 5000\navoid_collisions = "yes"'}, "planner.avoid_collisions: must be true or false"),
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
    assert (tmp_path / "plan.robot.urdf").is_file() and not (tmp_path / "plan.urdf").exists()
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
    return min(problem.collision_checker.clearance(problem.arm.configuration(j)).distance for j in path.joints)


def test_collision_margin_binds_the_planner(tmp_path):
    """UR5 scenario: the unconstrained plan passes 29.37 mm from the bus (the start keeps
    29.44 mm). Asking for 29.4 mm makes the planner find another path that keeps it."""
    from hdc_pin.planner import plan

    free = Problem.from_scenario(_variant(tmp_path, **{"max_evaluations = 20000": "max_evaluations = 5000\navoid_collisions = false"}))
    first = plan(free)
    assert first.reached and _path_clearance(free, first.primitives, first.durations) < 0.0294
    constrained = Problem.from_scenario(_variant(tmp_path, **{"max_evaluations = 20000": "max_evaluations = 5000\ncollision_margin = 0.0294"}))
    second = plan(constrained)
    assert second.reached and second.primitives != first.primitives
    assert _path_clearance(constrained, second.primitives, second.durations) >= 0.0294
    assert second.counts["collision_checks"] >= 1


def test_best_plan_returned_without_reaching_is_collision_free(tmp_path):
    """With 29.4 mm and 300 evaluations the planner does not reach the goal; the best plan
    it returns still keeps the margin: MADS's incumbent is collision-checked too."""
    from hdc_pin.planner import plan

    problem = Problem.from_scenario(_variant(tmp_path, **{"max_evaluations = 20000": "max_evaluations = 300\ncollision_margin = 0.0294"}))
    result = plan(problem)
    assert not result.reached
    assert _path_clearance(problem, result.primitives, result.durations) >= 0.0294


def test_margin_the_start_does_not_keep_exit_2(tmp_path, capsys):
    scenario = _variant(tmp_path, **{"max_evaluations = 20000": "max_evaluations = 5000\ncollision_margin = 0.05"})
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
        return {frozenset(n.rsplit("_", 1)[0] for n in pair) for pair in problem.collision_checker.pair_names}

    default = Problem.from_scenario(UR5_SCENARIO)
    assert len(CollisionChecker(default.arm).pair_names) - len(default.collision_checker.pair_names) == 4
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
    assert json.loads(capsys.readouterr().out)["collision_pairs_checked"] == len(mine.collision_checker.pair_names)


def test_unreadable_srdf_exit_2(tmp_path, capsys):
    srdf = tmp_path / "broken.srdf"
    srdf.write_text("<robot><disable_collisions")
    scenario = _variant(tmp_path, **{'arm = "ur5"': f'arm = "ur5"\nsrdf = "{srdf}"'})
    assert main(["simulate", str(scenario), "--segments", "1:0.2", "--out", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err
    assert "cannot read the SRDF" in err and err.count("\n") == 1


# -- composition in memory (yourdfpy) and URDF checks --------------------------------

SMALL_ARM = """<?xml version="1.0"?>
<robot name="small">
  <!-- a comment, dropped by the composition -->
  <link name="base"><inertial><origin xyz="0 0 0.025" rpy="0 0 0"/><mass value="1.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.02"/></inertial>
    <collision><geometry><mesh filename="meshes/base.stl" scale="0.001 0.001 0.001"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.05" rpy="0 0 -3.14159265359"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="50" velocity="2"/><dynamics damping="0.1" friction="0.2"/></joint>
  <link name="upper"><inertial><origin xyz="0.1 0 0" rpy="0.1 0.2 0.3"/><mass value="0.7"/>
    <inertia ixx="0.001" ixy="0.0001" ixz="0" iyy="0.002" iyz="0" izz="0.0025"/></inertial>
    <collision><origin xyz="0.1 0 0" rpy="0 1.57079632679 0"/><geometry><cylinder radius="0.03" length="0.2"/></geometry></collision></link>
  <joint name="j2" type="continuous"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.2 0 0" rpy="-1.57079632679 0 3.14159265359"/><axis xyz="0 1 0"/></joint>
  <link name="fore"><inertial><mass value="0.3"/><inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0001"/></inertial></link>
  <joint name="j3" type="prismatic"><parent link="fore"/><child link="finger"/>
    <origin xyz="0 0 0.1"/><axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
    <mimic joint="j1" multiplier="0.5" offset="0.01"/></joint>
  <link name="finger"><inertial><mass value="0.05"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type></transmission>
</robot>
"""


def _reference_satellite(mesh_dir) -> str:
    """SMALL_ARM on a 120 kg, 1 m cube mounted 0.5 m up, composed by hand."""
    body = SMALL_ARM.split("<robot name=\"small\">", 1)[1].replace("meshes/base.stl", f"{mesh_dir}/base.stl")
    return f"""<?xml version="1.0"?>
<robot name="small">
  <link name="satellite"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="120"/>
    <inertia ixx="20" ixy="0" ixz="0" iyy="20" iyz="0" izz="20"/></inertial>
    <visual><geometry><box size="1 1 1"/></geometry></visual><collision><geometry><box size="1 1 1"/></geometry></collision></link>
  <joint name="satellite_mount" type="fixed"><parent link="satellite"/><child link="base"/><origin xyz="0 0 0.5" rpy="0 0 0"/></joint>
{body}"""


def _assert_same_model(text_a: str, text_b: str, mimic: bool = False) -> pin.Model:
    """Pinocchio models of two URDF texts are equal, float for float."""
    a = pin.buildModelFromXML(text_a, pin.JointModelFreeFlyer(), mimic)
    b = pin.buildModelFromXML(text_b, pin.JointModelFreeFlyer(), mimic)
    assert list(a.names) == list(b.names) and list(a.parents) == list(b.parents)
    assert [j.shortname() for j in a.joints] == [j.shortname() for j in b.joints]
    assert (a.nq, a.nv) == (b.nq, b.nv)
    for ia, ib in zip(a.inertias, b.inertias):
        assert ia.mass == ib.mass and np.array_equal(ia.lever, ib.lever) and np.array_equal(ia.inertia, ib.inertia)
    for pa, pb in zip(a.jointPlacements, b.jointPlacements):
        assert np.array_equal(pa.homogeneous, pb.homogeneous)
    for name in ("lowerPositionLimit", "upperPositionLimit", "velocityLimit", "effortLimit", "damping", "friction"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert [(f.name, f.parentJoint, f.type) for f in a.frames] == [(f.name, f.parentJoint, f.type) for f in b.frames]
    for fa, fb in zip(a.frames, b.frames):
        assert np.array_equal(fa.placement.homogeneous, fb.placement.homogeneous), fa.name
    return a


def test_composed_model_equals_hand_written_reference(tmp_path):
    """Rotations such as rpy (0, 0, -3.14159265359), which a matrix round trip would turn
    into +pi, and the mimic joint come through unchanged."""
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "base.stl").write_text(
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n"
    )
    arm = tmp_path / "small.urdf"
    arm.write_text(SMALL_ARM)
    base = dict(mass=120.0, size=(1.0, 1.0, 1.0), mount_xyz=(0.0, 0.0, 0.5))
    text = compose_satellite_xml(arm, **base)
    reference = _reference_satellite(tmp_path.resolve() / "meshes")
    for mimic in (False, True):
        model = _assert_same_model(text, reference, mimic)
    assert model.joints[-1].shortname() == "JointModelMimic" and model.nq == 7 + 1 + 2  # j3 follows j1
    assert pin.computeTotalMass(model) == pytest.approx(120 + 1.5 + 0.7 + 0.3 + 0.05)
    geometry = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.COLLISION)
    reference_geometry = pin.buildGeomFromUrdfString(model, reference, pin.GeometryType.COLLISION)
    assert [(g.name, g.meshPath) for g in geometry.geometryObjects] == [(g.name, g.meshPath) for g in reference_geometry.geometryObjects]
    assert str(tmp_path.resolve() / "meshes" / "base.stl") in text and "<transmission" in text  # kept for other tools
    out = mount_arm_on_box(arm, tmp_path / "out" / "satellite.urdf", **base)
    assert out.is_absolute() and out.read_text() == text
    assert compose_satellite_xml(SMALL_ARM.replace("meshes/base.stl", str(tmp_path / "meshes" / "base.stl")), **base) == text


@pytest.mark.parametrize("arm", ["ur5", "kinova"])
def test_composition_keeps_the_arm_model(arm):
    """Every arm joint after the first (its placement includes the mount) has the same
    placement, body inertia and limits as in the model of the arm's own file."""
    urdf = example_robot_urdf(arm)
    alone = pin.buildModelFromUrdf(str(urdf))
    composed = pin.buildModelFromXML(compose_satellite_xml(urdf, mass=200.0, size=(0.8, 0.8, 0.8), mount_xyz=(0.0, 0.0, 0.4)), pin.JointModelFreeFlyer())
    assert list(composed.names)[2:] == list(alone.names)[1:]
    for j in range(2, alone.njoints):
        assert np.array_equal(composed.jointPlacements[j + 1].homogeneous, alone.jointPlacements[j].homogeneous), alone.names[j]
    for j in range(1, alone.njoints):
        a, c = alone.inertias[j], composed.inertias[j + 1]
        assert a.mass == c.mass and np.array_equal(a.lever, c.lever) and np.array_equal(a.inertia, c.inertia)
    for name, start in (("lowerPositionLimit", 7), ("upperPositionLimit", 7), ("velocityLimit", 6), ("effortLimit", 6)):
        assert np.array_equal(getattr(composed, name)[start:], getattr(alone, name)), name


def test_base_numbers_are_written_with_their_precision():
    """The bus's mass, size and inertia with 6 significant digits, the mount pose with 12."""
    import xml.etree.ElementTree as ET

    text = compose_satellite_xml(example_robot_urdf("kinova"), mass=200.0, size=(0.8, 0.8, 0.8), mount_xyz=(0.0, 0.0, 0.4))
    root = ET.fromstring(text)
    inertia = root.find("link[@name='satellite']/inertial/inertia")
    assert [inertia.get(k) for k in ("ixx", "iyy", "izz")] == ["21.3333"] * 3
    assert root.find("joint[@name='satellite_mount']/origin").get("xyz") == "0 0 0.4"


def test_compose_errors_name_the_file(tmp_path):
    base = dict(mass=100.0, size=(1.0, 1.0, 1.0))
    missing = tmp_path / "missing.urdf"
    with pytest.raises(ModelError, match="cannot read arm URDF") as error:
        compose_satellite_xml(missing, **base)
    assert error.value.source == str(missing.resolve())
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="cannot read arm URDF") as error:
        compose_satellite_xml(broken, **base)
    assert error.value.source == str(broken.resolve())
    two_roots = tmp_path / "two_roots.urdf"
    two_roots.write_text("<robot name='x'><link name='a'/><link name='b'/></robot>")
    with pytest.raises(ModelError, match=r"expected one root link, found \['a', 'b'\]"):
        compose_satellite_xml(two_roots, **base)
    with pytest.raises(ScenarioError, match="robot.base.mass"):
        compose_satellite_xml(two_roots, mass=math.nan, size=(1.0, 1.0, 1.0))
    with pytest.raises(ScenarioError, match="robot.base.size"):
        compose_satellite_xml(two_roots, mass=1.0, size=(1.0, 0.0, 1.0))


def _bad(old: str, new: str) -> str:
    assert old in SMALL_ARM
    return SMALL_ARM.replace(old, new, 1)


@pytest.mark.parametrize(
    "text, message",
    [
        (_bad('<mass value="0.7"/>', '<mass value="nan"/>'), "link 'upper' has mass nan kg (must be finite and >= 0)"),
        (_bad('<mass value="0.7"/>', '<mass value="-0.7"/>'), "link 'upper' has mass -0.7 kg (must be finite and >= 0)"),
        (_bad('<mass value="0.3"/>', '<mass value="inf"/>'), "link 'fore' has mass inf kg"),
        (_bad('iyy="0.002"', 'iyy="inf"'), "link 'upper' has inertia iyy=inf (must be finite)"),
        (_bad('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'), "joint 'j2' has a zero axis [0.0, 0.0, 0.0]"),
        (_bad('<axis xyz="1 0 0"/>', '<axis xyz="1 nan 0"/>'), "joint 'j3' has a non-finite axis"),
        (
            _bad("</robot>", '<joint name="j4" type="fixed"><parent link="base"/><child link="fore"/></joint></robot>'),
            "link 'fore' is the child of two joints ('j2' and 'j4')",
        ),
        (_bad("</robot>", '<link name="spare"/></robot>'), "more than one root link: 'base', 'spare'"),
        (
            _bad(
                "</robot>",
                '<link name="p"/><link name="q"/><joint name="jp" type="fixed"><parent link="q"/><child link="p"/></joint>'
                '<joint name="jq" type="fixed"><parent link="p"/><child link="q"/></joint></robot>',
            ),
            "closed kinematic loop through links 'p', 'q' (joints 'jp', 'jq')",
        ),
        (_bad('<child link="fore"/>', '<child link="elbow"/>'), "joint 'j2' has child link 'elbow', which the URDF does not have"),
        (_bad('<mimic joint="j1"', '<mimic joint="j9"'), "joint 'j3' mimics joint 'j9', which the URDF does not have"),
        ("<robot name='x'><link name='a'>", "malformed URDF (XML: "),
    ],
)
def test_check_urdf_rejects(text, message):
    with pytest.raises(ModelError) as error:
        check_urdf(text, "small.urdf")
    assert error.value.source == "small.urdf" and message in error.value.reason, error.value.reason
    assert "\n" not in str(error.value)


def test_check_urdf_summary(tmp_path):
    summary = check_urdf(SMALL_ARM, "small.urdf")
    assert summary.root_link == "base" and summary.mimic == {"j3": "j1"}
    assert summary.movable_joints == ("j1", "j2", "j3") and summary.total_mass == pytest.approx(2.55)
    with pytest.raises(TypeError):
        summary.mimic["j2"] = "j1"  # read-only
    panda = example_robot_urdf("panda")
    summary = check_urdf(panda, str(panda))
    assert summary.mimic == {"panda_finger_joint2": "panda_finger_joint1"} and summary.root_link == "panda_link0"
    assert summary.total_mass == pytest.approx(pin.computeTotalMass(pin.buildModelFromUrdf(str(panda), pin.JointModelFreeFlyer())), rel=1e-12)
    composed = compose_satellite_xml(panda, mass=500.0, size=(1.2, 1.2, 1.2), mount_xyz=(0.0, 0.0, 0.6))
    on_base = check_urdf(composed, "composed panda")
    assert on_base.root_link == "satellite" and on_base.mimic == summary.mimic
    assert on_base.total_mass == pytest.approx(500.0 + summary.total_mass, rel=1e-12)
