"""Model loading: free-flyer layout, joint bookkeeping, bad URDFs."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import PLANAR_URDF

from hdc_pin.exceptions import FrameNotFound, JointNotFound, ModelError, ScenarioError
from hdc_pin.model import load_floating_arm

CONTINUOUS_URDF = """<?xml version="1.0"?>
<robot name="cont">
  <link name="world"/>
  <joint name="world_fixed" type="fixed"><parent link="world"/><child link="base"/></joint>
  <link name="base"><inertial><mass value="10"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/><origin xyz="0.5 0 0"/><axis xyz="0 0 1"/></joint>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <joint name="tool" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="1 0 0"/></joint>
  <link name="tip"/>
</robot>
"""


def test_planar_model_layout(planar_arm):
    model = planar_arm.model
    assert model.joints[1].shortname() == "JointModelFreeFlyer"
    assert (model.nq, model.nv) == (7 + 3, 6 + 3)
    assert planar_arm.joint_names == ("joint1", "joint2", "joint3")
    assert planar_arm.q_index == (7, 8, 9) and planar_arm.v_index == (6, 7, 8)
    np.testing.assert_allclose(planar_arm.upper, np.radians(150), rtol=1e-12)
    # Table I: total mass 40 + 3 x 2 kg
    assert math.isclose(pin.computeTotalMass(model), 46.0, rel_tol=1e-12)


def test_start_end_effector_matches_paper_geometry(planar_arm):
    """EE at [15, 15, -25] deg: 0.5 m offset + three 1 m links, base at the origin."""
    phi = np.radians([15, 15, -25])
    data = planar_arm.create_data()
    q = planar_arm.configuration(phi)
    pin.framesForwardKinematics(planar_arm.model, data, q)
    angles = np.cumsum(phi)
    expected = np.array([0.5 + np.cos(angles).sum(), np.sin(angles).sum(), 0.0])
    np.testing.assert_allclose(data.oMf[planar_arm.ee_frame_id].translation, expected, atol=1e-12)


def test_continuous_joint_and_world_root(tmp_path):
    urdf = tmp_path / "cont.urdf"
    urdf.write_text(CONTINUOUS_URDF)
    arm = load_floating_arm(urdf, "tip", "z")
    assert arm.continuous == (True, False)
    assert arm.lower[0] == -math.inf and arm.upper[0] == math.inf
    phi = np.array([2.5, -0.7])
    q = arm.configuration(phi)
    np.testing.assert_allclose(q[arm.q_index[0] : arm.q_index[0] + 2], [math.cos(2.5), math.sin(2.5)])
    np.testing.assert_allclose(arm.joint_values(q), phi, atol=1e-15)


def test_joint_subset_locks_the_others(planar_arm):
    arm = load_floating_arm(PLANAR_URDF, "ee", "z", joints=["joint3", "joint1"])
    assert arm.joint_names == ("joint3", "joint1")
    assert arm.locked_joints == {"joint2": 0.0}


def test_limit_override_single_pair_applies_to_all():
    arm = load_floating_arm(PLANAR_URDF, "ee", "z", joint_limits=[(-1.0, 1.0)])
    np.testing.assert_array_equal(arm.lower, [-1.0] * 3)


@pytest.mark.parametrize(
    "text, message",
    [
        (None, "URDF file not found"),
        ("<robot><link name='a'>", "malformed URDF"),
        ("<notrobot/>", "malformed URDF"),
        ("<robot name='r'><link name='a'/><joint name='j' type='revolute'><parent link='a'/><child link='missing'/></joint></robot>", "joint 'j' has child link 'missing', which the URDF does not have"),
        ("<robot name='r'><link name='a'><inertial><mass value='1'/><inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' izz='1'/></inertial></link></robot>", "no movable joint"),
    ],
)
def test_bad_urdf(tmp_path, text, message):
    path = tmp_path / "bad.urdf"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ModelError, match=message):
        load_floating_arm(path, "ee", "z")


def test_unknown_frame_lists_available():
    with pytest.raises(FrameNotFound, match="unknown frame 'tip'.*ee"):
        load_floating_arm(PLANAR_URDF, "tip", "z")


def test_unknown_joint_and_fixed_joint():
    with pytest.raises(JointNotFound, match="unknown joint 'joint9'"):
        load_floating_arm(PLANAR_URDF, "ee", "z", joints=["joint1", "joint9"])
    with pytest.raises(JointNotFound, match="not a movable joint: 'ee_joint'"):
        load_floating_arm(PLANAR_URDF, "ee", "z", joints=["joint1", "ee_joint"])


@pytest.mark.parametrize("axes", ["", "w", "zz", "xyzx"])
def test_invalid_controlled_axes(axes):
    with pytest.raises(ScenarioError, match="controlled_axes"):
        load_floating_arm(PLANAR_URDF, "ee", axes)


def test_fewer_joints_than_a_primitive_needs():
    with pytest.raises(ModelError, match="a primitive needs 4 joints"):
        load_floating_arm(PLANAR_URDF, "ee", "xyz")


def test_end_effector_named_like_its_fixed_joint(tmp_path):
    """A link and the fixed joint above it may share a name (example-robot-data's z1 does): the link's frame is used."""
    same = tmp_path / "same_name.urdf"
    same.write_text(PLANAR_URDF.read_text().replace('<joint name="ee_joint" type="fixed">', '<joint name="ee" type="fixed">'))
    arm = load_floating_arm(same, "ee", "z")
    assert arm.model.frames[arm.ee_frame_id].type == pin.FrameType.BODY
    reference = load_floating_arm(PLANAR_URDF, "ee", "z")
    data, ref_data = arm.create_data(), reference.create_data()
    q = arm.configuration([0.3, -0.2, 0.5])
    pin.framesForwardKinematics(arm.model, data, q)
    pin.framesForwardKinematics(reference.model, ref_data, q)
    np.testing.assert_allclose(data.oMf[arm.ee_frame_id].translation, ref_data.oMf[reference.ee_frame_id].translation, atol=1e-15)
