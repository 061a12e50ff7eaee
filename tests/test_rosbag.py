"""Issue 22, item 1: the rosbag2 (MCAP) export, read back with rosbags' own reader, and the ros2 YAML through CDR.

The bag of a timed plan is opened with ``rosbags.rosbag2.Reader`` and every
message is deserialised with the typestore and compared with the plan's
samples: the same doubles, and times to the nanosecond (integers compared).
The ``ros2`` YAML export is built into a ``JointTrajectory`` (and its base
track into a ``MultiDOFJointTrajectory``) field by field, strictly, then
serialised to CDR and deserialised back.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT, exit_2, exit_2_each, simulate_plan, snapshot
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader

from hdc_pin.cli import main
from hdc_pin.planfile import load_plan
from hdc_pin.planfile.read import arm_of_plan
from hdc_pin.timing.export import base_track_path, samples_of_plan
from hdc_pin.timing.interpolation import point_indices
from hdc_pin.timing.rosbag import STAMP_ORIGIN_NS, message_from_dict, typestore

NS = 1_000_000_000


@pytest.fixture(scope="module")
def timed_plans(tmp_path_factory) -> dict[str, Path]:
    """Timed plans of the planar arm (no locked joint) and of the Panda (two locked finger joints, meshes)."""
    folder = tmp_path_factory.mktemp("bagplans")
    out = {}
    for name, scenario, segments in (
        ("planar", ROOT / "scenarios" / "paper_planar3.toml", "1:1.2,-2:0.9,0:0.5,3:1.5"),
        ("panda", ROOT / "scenarios" / "panda_satellite.toml", "1:0.3,-4:0.3"),
    ):
        unit = simulate_plan(scenario, segments, folder / f"{name}.json")
        out[name] = folder / f"{name}_timed.json"
        assert main(["retime", str(unit), "--out", str(out[name])]) == 0
    return out


def _ns(t: float) -> int:
    return round(float(t) * 1e9)


def _stamp(stamp) -> int:
    return stamp.sec * NS + stamp.nanosec


@pytest.mark.parametrize("name", ["planar", "panda"])
def test_bag_reads_back_message_by_message(timed_plans, tmp_path, name, capfd):
    plan = load_plan(timed_plans[name])
    samples, arm = samples_of_plan(plan), arm_of_plan(plan)
    out = tmp_path / "bag"
    assert main(["export", str(timed_plans[name]), "--format", "rosbag2", "--out", str(out)]) == 0
    assert "attitude deviation" in capfd.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["bag.mcap", "metadata.yaml"]
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"] for t in meta["topics_with_message_count"]}
    assert qos["/robot_description"][0]["durability"] == "transient_local"
    assert qos["/robot_description"][0]["reliability"] == "reliable" and qos["/robot_description"][0]["depth"] == 1
    assert all(q[0]["durability"] == "volatile" for topic, q in qos.items() if topic != "/robot_description")

    store = typestore()
    N, locked = samples.time.size, dict(plan.locked_joints)
    assert (name == "panda") == bool(locked)
    root = [f.name for f in arm.model.frames if f.parentJoint == 1 and f.type == pin.FrameType.BODY][0]  # the base link
    seen = {topic: 0 for topic in ("/robot_description", "/joint_trajectory", "/joint_states", "/tf")}
    with Reader(out) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/robot_description": "std_msgs/msg/String",
            "/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
            "/joint_states": "sensor_msgs/msg/JointState",
            "/tf": "tf2_msgs/msg/TFMessage",
        }
        for c in reader.connections:
            durability = QosDurability.TRANSIENT_LOCAL if c.topic == "/robot_description" else QosDurability.VOLATILE
            assert [q.durability for q in c.ext.offered_qos_profiles] == [durability]
            assert c.ext.offered_qos_profiles[0].reliability == QosReliability.RELIABLE
        assert reader.message_count == 2 + 2 * N
        # rosbags: end_time is "the timestamp in nanoseconds after the latest message"
        assert reader.start_time == STAMP_ORIGIN_NS and reader.end_time == STAMP_ORIGIN_NS + _ns(samples.time[-1]) + 1
        for connection, timestamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, connection.msgtype)
            k = seen[connection.topic]
            seen[connection.topic] += 1
            if connection.topic == "/robot_description":
                assert timestamp == STAMP_ORIGIN_NS and msg.data == plan.urdf_path.read_text(encoding="utf-8-sig")
            elif connection.topic == "/joint_trajectory":
                assert timestamp == STAMP_ORIGIN_NS and _stamp(msg.header.stamp) == 0 and msg.header.frame_id == ""
                assert tuple(msg.joint_names) == plan.joints and len(msg.points) == N
                for i, point in enumerate(msg.points):
                    assert _stamp(point.time_from_start) == _ns(samples.time[i])
                    assert np.array_equal(point.positions, samples.positions[i])
                    assert np.array_equal(point.velocities, samples.velocities[i])
                    assert np.array_equal(point.accelerations, samples.accelerations[i])
                    assert point.effort.size == 0
            elif connection.topic == "/joint_states":
                assert timestamp == _stamp(msg.header.stamp) == STAMP_ORIGIN_NS + _ns(samples.time[k])
                assert list(msg.name) == list(plan.joints) + list(locked)
                assert np.array_equal(msg.position, np.concatenate([samples.positions[k], list(locked.values())]))
                assert np.array_equal(msg.velocity, np.concatenate([samples.velocities[k], np.zeros(len(locked))]))
                assert msg.effort.size == 0
            else:
                (tf,) = msg.transforms
                assert timestamp == _stamp(tf.header.stamp) == STAMP_ORIGIN_NS + _ns(samples.time[k])
                assert tf.header.frame_id == "world" and tf.child_frame_id == root
                x, r = tf.transform.translation, tf.transform.rotation
                assert [x.x, x.y, x.z] == samples.base_position[k].tolist()
                assert [r.x, r.y, r.z, r.w] == samples.base_orientation_xyzw[k].tolist()
    assert seen == {"/robot_description": 1, "/joint_trajectory": 1, "/joint_states": N, "/tf": N}


def test_bag_points_follow_the_spacing(timed_plans, tmp_path):
    """With --point-spacing the trajectory holds the chosen samples (every segment's ends among them); the
    states and poses stay at every sample."""
    plan = load_plan(timed_plans["planar"])
    samples = samples_of_plan(plan)
    out = tmp_path / "bag"
    argv = ["export", str(timed_plans["planar"]), "--format", "rosbag2", "--out", str(out), "--point-spacing", "0.4"]
    assert main(argv + ["--max-attitude-deviation", "1e-2"]) == 0
    chosen = point_indices(plan.time, plan.segment_index, 0.4, plan.joint_velocities)
    switches = np.flatnonzero(np.diff(plan.segment_index)) + 1
    assert set(switches) <= set(chosen) and 5 < chosen.size < samples.time.size // 3
    store = typestore()
    with Reader(out) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        (_, _, raw), = list(reader.messages(connections=[c for c in reader.connections if c.topic == "/joint_trajectory"]))
    trajectory = store.deserialize_cdr(raw, "trajectory_msgs/msg/JointTrajectory")
    assert [_stamp(p.time_from_start) for p in trajectory.points] == [_ns(t) for t in samples.time[chosen]]
    assert np.array_equal(np.array([p.positions for p in trajectory.points]), samples.positions[chosen])
    assert counts["/joint_states"] == counts["/tf"] == samples.time.size


def test_bag_bad_outputs_and_options(timed_plans, tmp_path, capfd, planar_plan):
    timed = timed_plans["planar"]
    out = tmp_path / "out"
    out.mkdir()
    (out / "taken").mkdir()
    (out / "file").write_text("not a folder\n")
    bag = ["export", timed, "--format", "rosbag2", "--out"]
    exit_2(capfd, bag + [out / "taken"], "exists: a rosbag2 bag is written to a new folder", out)
    exit_2(capfd, bag + [out / "file"], "exists: a rosbag2 bag is written to a new folder", out)
    exit_2(capfd, bag + [out / "file" / "bag"], "is not a folder", out)
    exit_2(capfd, bag + [timed], "is an input file (the plan file)", out)
    exit_2(capfd, ["export", planar_plan, "--format", "rosbag2", "--out", out / "b"], "not timed under joint limits", out)
    exit_2_each(capfd, bag + [out / "b"], [
        (["--interpolation", "spline"], "--interpolation: unknown interpolation 'spline'"),
        (["--rate", "0"], "--rate: must be a finite number > 0"),
        (["--rate", "nan"], "--rate: must be a finite number > 0"),
        (["--rate", "-5"], "--rate: must be a finite number > 0"),
        (["--rate", "1e9"], "controller ticks"),
        (["--point-spacing", "nan"], "--point-spacing: must be a finite number > 0"),
        (["--point-spacing", "0"], "--point-spacing: must be a finite number > 0"),
        (["--max-attitude-deviation", "-1"], "--max-attitude-deviation: must be a finite number >= 0"),
        (["--point-spacing", "2", "--interpolation", "linear"], "more than the bound 1e-06 rad"),
    ], out)
    before = snapshot(out)
    assert main(["export", str(timed), "--format", "rosbag2", "--out", str(out / "b")]) == 0  # then it is written
    assert snapshot(out) != before and (out / "b" / "b.mcap").is_file()
    assert main(["export", str(timed), "--format", "rosbag2", "--out", str(out / "new" / "folders" / "c")]) == 0
    assert (out / "new" / "folders" / "c" / "c.mcap").is_file()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no staging folder left


def test_ros2_yaml_is_a_valid_joint_trajectory_in_cdr(timed_plans, tmp_path):
    """The YAML export builds a complete, well-typed JointTrajectory (MultiDOFJointTrajectory for the base)
    that survives CDR serialisation with every value."""
    plan = load_plan(timed_plans["panda"])
    samples = samples_of_plan(plan)
    out = tmp_path / "traj.yaml"
    assert main(["export", str(timed_plans["panda"]), "--format", "ros2", "--out", str(out)]) == 0
    store = typestore()
    for path, msgtype in ((out, "trajectory_msgs/msg/JointTrajectory"), (base_track_path(out), "trajectory_msgs/msg/MultiDOFJointTrajectory")):
        doc = yaml.safe_load(path.read_text())
        message = message_from_dict(store, msgtype, doc)
        raw = store.serialize_cdr(message, msgtype)
        back = store.deserialize_cdr(raw, msgtype)
        assert store.serialize_cdr(back, msgtype) == raw
        assert len(back.points) == samples.time.size
        for i, point in enumerate(back.points):
            assert _stamp(point.time_from_start) == _ns(samples.time[i])
            if msgtype.endswith("/JointTrajectory"):
                assert tuple(back.joint_names) == plan.joints
                assert np.array_equal(point.positions, samples.positions[i]) and np.array_equal(point.accelerations, samples.accelerations[i])
            else:
                (pose,) = point.transforms
                assert [pose.translation.x, pose.translation.y, pose.translation.z] == samples.base_position[i].tolist()
                assert [pose.rotation.x, pose.rotation.y, pose.rotation.z, pose.rotation.w] == samples.base_orientation_xyzw[i].tolist()


def test_message_check_refuses_what_is_not_a_joint_trajectory():
    """The strict conversion fails on a missing field, an unknown one, an int for a float64, an out-of-range sec."""
    store = typestore()
    good = {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": ["a"],
        "points": [{"positions": [1.0], "velocities": [0.0], "accelerations": [0.0], "effort": [], "time_from_start": {"sec": 1, "nanosec": 5}}],
    }
    message_from_dict(store, "trajectory_msgs/msg/JointTrajectory", good)
    point = good["points"][0]
    for edit, message in (
        (lambda d: d.pop("joint_names"), "missing ['joint_names']"),
        (lambda d: d["points"][0].update(effort_typo=[]), "unknown ['effort_typo']"),
        (lambda d: d["points"][0].update(positions=[1]), "points[0].positions[0]: 1 is not a float64"),
        (lambda d: d["points"][0]["time_from_start"].update(sec=2**31), "is not a int32"),
        (lambda d: d["points"][0]["time_from_start"].update(nanosec=-1), "is not a uint32"),
        (lambda d: d.update(joint_names="a"), "joint_names: expected a list"),
    ):
        doc = {**good, "header": dict(good["header"]), "points": [{**point, "time_from_start": dict(point["time_from_start"])}]}
        edit(doc)
        with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
            message_from_dict(store, "trajectory_msgs/msg/JointTrajectory", doc)
