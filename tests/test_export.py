"""Issue 14: the retimed plan of every scenario, and its exports (hdc_pin.export, hdc-pin export).

Each scenario is planned, retimed with the default acceleration limit and
checked: the independent replay holds the attitude within 1e-8 rad, every
sample is within the joint velocity and acceleration limits, times increase
strictly, and each export (CSV, ROS 2 YAML with its base track, JSON) reads
back to the same samples. The durations are printed against the unit-rate
ones (``pytest -s`` shows them).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import ROOT, exit_2

from hdc_pin.cli import main
from hdc_pin.planfile import load_plan
from hdc_pin.planfile.read import arm_of_plan, recorded_acceleration_limits
from hdc_pin.timing.export import (
    FORMATS,
    base_track_path,
    read_csv,
    read_json,
    read_ros2,
    read_rosbag2,
    samples_of_plan,
    time_from_start,
    yaml_float,
)
from hdc_pin.timing.limits import RATE_LIMIT_TOLERANCE, urdf_velocity_limits
from hdc_pin.verify import replay_plan

SCENARIOS = ("paper_planar3", "paper_planar3_xi", "ur5_satellite", "panda_satellite", "kinova_satellite")
#: ROS 2 stores time_from_start in whole nanoseconds.
NANOSECOND = 1e-9

READERS = {"csv": read_csv, "ros2": read_ros2, "json": read_json, "rosbag2": read_rosbag2}


@pytest.fixture(scope="module", params=SCENARIOS)
def timed_plan(request, tmp_path_factory) -> tuple[str, Path, Path]:
    """(scenario, unit-rate plan, retimed plan) of a scenario."""
    folder = tmp_path_factory.mktemp(request.param)
    unit, timed = folder / "plan.json", folder / "timed.json"
    assert main(["plan", str(ROOT / "scenarios" / f"{request.param}.toml"), "--out", str(unit), "--quiet"]) == 0
    assert main(["retime", str(unit), "--out", str(timed)]) == 0
    return request.param, unit, timed


def test_retimed_scenario_plan_verifies_within_limits(timed_plan):
    name, unit, timed = timed_plan
    plan = load_plan(timed)
    report = replay_plan(plan).report
    assert report["attitude_deviation_max"] <= 1e-8
    assert report["record_mismatches"] == [] and report["non_finite"] == []
    assert report["goal_reached"]
    assert report["rate_limits_held"] and report["rate_limits_claimed"] and report["joint_velocity_jumps"] == 0
    assert main(["verify", str(timed), "--max-attitude-deviation", "1e-8"]) == 0
    assert np.all(np.diff(plan.time) > 0)
    arm = arm_of_plan(plan)
    v_lim, a_lim = urdf_velocity_limits(arm), recorded_acceleration_limits(plan)
    bound = 1 + RATE_LIMIT_TOLERANCE
    assert np.all(np.abs(plan.joint_velocities) <= bound * v_lim)
    assert np.all(np.abs(plan.joint_accelerations) <= bound * a_lim)
    timing = plan.data["timing"]
    assert timing["acceleration_limit_ratio"] <= bound and timing["velocity_limit_ratio"] <= bound
    assert timing["acceleration_limit_ratio_between_samples"] <= bound
    unit_plan = load_plan(unit)
    assert timing["unit_duration"] == pytest.approx(sum(s.duration for s in unit_plan.segments), rel=1e-12)
    assert np.allclose(plan.end_effector_path[-1], unit_plan.end_effector_path[-1], atol=1e-9, rtol=0)  # same path end
    print(
        f"\n{name}: unit rate {timing['unit_duration']:.3f} s, timed {timing['duration']:.3f} s, attitude "
        f"{report['attitude_deviation_max']:.2e} rad, v/vmax {report['joint_velocity_limit_ratio']:.4f}, "
        f"a/amax {report['joint_acceleration_limit_ratio']:.10f} (between samples "
        f"{timing['acceleration_limit_ratio_between_samples']:.10f})"
    )


@pytest.mark.parametrize("fmt", FORMATS)
def test_exports_round_trip_within_limits(timed_plan, tmp_path, fmt):
    _, _, timed = timed_plan
    out = tmp_path / f"trajectory.{fmt}"
    assert main(["export", str(timed), "--format", fmt, "--out", str(out)]) == 0
    plan = load_plan(timed)
    original = samples_of_plan(plan)
    back = READERS[fmt](out)
    assert back.joint_names == plan.joints
    exact = 0.0 if fmt not in ("ros2", "rosbag2") else NANOSECOND  # ROS 2 rounds times to the nanosecond
    assert np.max(np.abs(back.time - original.time)) <= exact
    assert np.all(np.diff(back.time) > 0)
    for key in ("positions", "velocities", "accelerations", "base_position", "base_orientation_xyzw"):
        assert np.array_equal(getattr(back, key), getattr(original, key)), key  # the same doubles
    arm = arm_of_plan(plan)
    bound = 1 + RATE_LIMIT_TOLERANCE
    assert np.all(np.abs(back.velocities) <= bound * urdf_velocity_limits(arm))
    assert np.all(np.abs(back.accelerations) <= bound * recorded_acceleration_limits(plan))


def test_ros2_yaml_is_joint_trajectory_shaped(tmp_path, planar_plan):
    timed = tmp_path / "timed.json"
    assert main(["retime", str(planar_plan), "--out", str(timed)]) == 0
    out = tmp_path / "traj.yaml"
    assert main(["export", str(timed), "--format", "ros2", "--out", str(out)]) == 0
    joint = yaml.safe_load(out.read_text())
    assert set(joint) == {"header", "joint_names", "points"}
    assert joint["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    point = joint["points"][1]
    assert set(point) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
    assert all(isinstance(v, float) for k in ("positions", "velocities", "accelerations") for v in point[k])
    assert set(point["time_from_start"]) == {"sec", "nanosec"} and all(isinstance(v, int) for v in point["time_from_start"].values())
    base = yaml.safe_load(base_track_path(out).read_text())
    assert base["joint_names"] == ["base"] and base["header"]["frame_id"] == "world"
    transform = base["points"][0]["transforms"][0]
    assert set(transform) == {"translation", "rotation"} and set(transform["rotation"]) == set("xyzw")
    assert len(base["points"]) == len(joint["points"])


def test_yaml_numbers_and_times():
    for x in (0.0, -0.0, 1.0, 1e-05, -2.5e-300, 123456789.123, 1e22, 5e-324):
        assert yaml.safe_load(yaml_float(x)) == x and isinstance(yaml.safe_load(yaml_float(x)), float)
    assert time_from_start(1.5) == (1, 500_000_000)
    assert time_from_start(2.9999999999) == (3, 0)
    sec, nsec = time_from_start(12.345678901)
    assert sec == 12 and nsec == 345_678_901
    with pytest.raises(ValueError):
        yaml_float(math.nan)


def test_export_bad_inputs(tmp_path, capfd, planar_plan):
    out = tmp_path / "out"
    out.mkdir()
    exit_2(capfd, ["export", tmp_path / "missing.json", "--format", "csv", "--out", out / "t.csv"], "plan file not found", out)
    exit_2(capfd, ["export", planar_plan, "--format", "xml", "--out", out / "t.xml"], "--format: unknown format 'xml'", out)
    exit_2(capfd, ["export", planar_plan, "--format", "csv", "--out", out / "t.csv"], "not timed under joint limits; run 'hdc-pin retime'", out)
    timed = out / "timed.json"
    assert main(["retime", str(planar_plan), "--out", str(timed)]) == 0
    for fmt in FORMATS:
        exit_2(capfd, ["export", timed, "--format", fmt, "--out", timed], "is an input file (the plan file)", out)
        if fmt != "rosbag2":  # a bag is a new folder (tests/test_rosbag.py)
            exit_2(capfd, ["export", timed, "--format", fmt, "--out", out], "is a folder", out)
    (out / "t.base.yaml").mkdir()  # the base track's name is taken: nothing at all is written
    exit_2(capfd, ["export", timed, "--format", "ros2", "--out", out / "t.yaml"], "t.base.yaml: is a folder", out)
    doc = json.loads(timed.read_text())
    doc["trajectory"]["joint_accelerations"][3][0] = float("nan")
    bad = out / "bad.json"
    bad.write_text(json.dumps(doc))  # Python writes NaN: not strict JSON
    exit_2(capfd, ["export", bad, "--format", "csv", "--out", out / "t.csv"], "not strict JSON", out)
