"""Issue 21 (second hardening round): the defects of retime, export and the plan records.

As in ``tests/test_hardening.py``: each test drives the command line through
``main([...])``, asserts the exit code, the one-line message and that nothing
was written or damaged. Test names carry the issue's item numbers.
"""

from __future__ import annotations

import csv
import errno
import json
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import PAPER_SCENARIO, edited_plan, exit_2, scenario_variant, snapshot

from hdc_pin.cli import main
from hdc_pin.exceptions import RetimeError
from hdc_pin.planfile.format import load_plan
from hdc_pin.planfile.read import arm_of_plan, rollout_options_of_plan
from hdc_pin.rollout import Segment, make_rollout
from hdc_pin.timing.export import Samples, base_track_path, check_joint_names, ros2_joint_yaml, samples_of_plan
from hdc_pin.timing.limits import urdf_velocity_limits
from hdc_pin.timing.retime import retime_segments

SEGMENTS = "1:1.2,-2:0.9,3:1.5,0:2"


@pytest.fixture(scope="module")
def plans(tmp_path_factory) -> tuple[Path, Path]:
    """(a constant-speed plan, the same plan retimed) of the paper's planar arm."""
    folder = tmp_path_factory.mktemp("plans")
    unit, timed = folder / "unit.json", folder / "timed.json"
    assert main(["simulate", str(PAPER_SCENARIO), "--segments", SEGMENTS, "--out", str(unit)]) == 0
    assert main(["retime", str(unit), "--out", str(timed)]) == 0
    return unit, timed


def test_01_export_refuses_samples_that_break_their_limits(plans, tmp_path, capfd):
    """Velocities x100 (verify exits 1 on it), and a constant-speed plan whose doubled
    boundary samples were pulled 1 ns apart with accelerations of 0 (with and without
    acceleration limits added): export refuses each, writing nothing."""
    unit, timed = plans
    out = tmp_path / "out"
    out.mkdir()

    def faster(doc):
        doc["trajectory"]["joint_velocities"] = [[100 * v for v in row] for row in doc["trajectory"]["joint_velocities"]]

    fast = edited_plan(timed, out, faster, "fast.json")
    assert main(["verify", str(fast)]) == 1
    for fmt in ("csv", "ros2", "json"):
        exit_2(capfd, ["export", fast, "--format", fmt, "--out", out / f"t.{fmt}"], "its samples break its joint limits", out)

    def pulled_apart(doc, limits=False):
        t = doc["trajectory"]["time"]
        shift = 0.0
        for i in range(1, len(t)):
            if t[i] + shift <= t[i - 1]:
                shift += 1e-9
            t[i] += shift
        doc["trajectory"]["joint_accelerations"] = [[0.0] * len(row) for row in doc["trajectory"]["joints"]]
        if limits:
            doc["robot"]["acceleration_limits"] = [1.0] * len(doc["robot"]["joints"])

    assert any(a == b for a, b in zip(load_plan(unit).time[1:], load_plan(unit).time[:-1]))  # it has doubled samples
    apart = edited_plan(unit, out, pulled_apart, "apart.json")
    assert np.all(np.diff(load_plan(apart).time) > 0)
    exit_2(capfd, ["export", apart, "--format", "csv", "--out", out / "t.csv"], "has no robot.acceleration_limits", out)
    claimed = edited_plan(unit, out, lambda d: pulled_apart(d, limits=True), "claimed.json")
    exit_2(capfd, ["export", claimed, "--format", "csv", "--out", out / "t.csv"], "its samples break its joint limits", out)

    plan = load_plan(timed)
    peak = float(np.max(np.abs(plan.joint_velocities) / urdf_velocity_limits(arm_of_plan(plan))))
    factor = peak / 1.5  # the times shrunk: the joints move at 1.5 x their limit, the velocity column unchanged

    def shrunk(doc):
        doc["trajectory"]["time"] = [factor * t for t in doc["trajectory"]["time"]]

    assert peak < 1 and main(["verify", str(edited_plan(timed, out, shrunk, "hidden.json"))]) == 1
    exit_2(capfd, ["export", out / "hidden.json", "--format", "json", "--out", out / "t.json"], "largest ratio to the limit: velocity from the positions 1.", out)
    # the plan itself exports
    assert main(["export", str(timed), "--format", "csv", "--out", str(out / "t.csv")]) == 0


def test_02_ros2_export_writes_both_files_or_neither(plans, tmp_path, capfd, monkeypatch):
    """The disk fills while the base track is written: the pair stays plan A's, both files."""
    _, timed = plans
    other = tmp_path / "b.json"
    assert main(["retime", str(plans[0]), "--out", str(other), "--max-acceleration", "2.5"]) == 0
    out = tmp_path / "traj.yaml"
    assert main(["export", str(timed), "--format", "ros2", "--out", str(out)]) == 0
    before = snapshot(tmp_path)

    import hdc_pin.files

    real_fsync, calls = hdc_pin.files.os.fsync, []

    def fsync(fd):
        calls.append(fd)
        if len(calls) == 2:  # the second file: the base track
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    monkeypatch.setattr(hdc_pin.files.os, "fsync", fsync)
    err = exit_2(capfd, ["export", other, "--format", "ros2", "--out", out], "No space left on device", tmp_path)
    assert "none of its files was written" in err
    assert snapshot(tmp_path) == before
    monkeypatch.setattr(hdc_pin.files.os, "fsync", real_fsync)
    assert main(["export", str(other), "--format", "ros2", "--out", str(out)]) == 0  # and then it works
    joint, base = yaml.safe_load(out.read_text()), yaml.safe_load(base_track_path(out).read_text())
    assert len(joint["points"]) == len(base["points"]) == load_plan(other).time.size


def test_03_a_tampered_tau_fails_verify_and_retime(plans, tmp_path, capfd):
    """``segments[1].tau`` changed by 10 %: verify lists it in record_mismatches (exit 1),
    retime refuses the plan naming the record (exit 2), and the plan itself is clean."""
    _, timed = plans

    def longer(doc):
        doc["segments"][1]["tau"] *= 1.1

    bad = edited_plan(timed, tmp_path, longer, "tau.json")
    capfd.readouterr()
    assert main(["verify", str(bad)]) == 1
    report = json.loads(capfd.readouterr().out)
    assert any(m.startswith("segments[1].tau") for m in report["record_mismatches"]), report["record_mismatches"]
    exit_2(capfd, ["retime", bad, "--out", tmp_path / "again.json"], "segments[1].tau", tmp_path)
    assert main(["verify", str(timed)]) == 0
    assert json.loads(capfd.readouterr().out)["record_mismatches"] == []


# -- Medium ------------------------------------------------------------------------------


def test_08_retime_has_a_sample_bound(plans, tmp_path, capfd):
    """A ``tau`` of 1e4 or 1e9 is refused at once (exit 2), and the time-law function
    refuses more than 200000 samples before it allocates them."""
    _, timed = plans
    for tau in (1e4, 1e9):

        def huge(doc, tau=tau):
            doc["segments"][0]["tau"] = tau

        bad = edited_plan(timed, tmp_path, huge, "huge.json")
        tic = time.perf_counter()
        exit_2(capfd, ["retime", bad, "--out", tmp_path / "again.json"], "segments[0].tau", tmp_path)
        assert time.perf_counter() - tic < 20
    plan = load_plan(timed)
    arm = arm_of_plan(plan)
    rollout = make_rollout(arm, plan.start, rollout_options_of_plan(plan))
    with pytest.raises(RetimeError, match="more than 200000 trajectory samples"):
        retime_segments(rollout, [Segment(1, 1e9)], urdf_velocity_limits(arm), np.ones(arm.n))


def test_11_extreme_long_mode_options_exit_2_naming_the_key(tmp_path, capfd):
    for key in ("long_commutator_step", "long_clearance_zone", "limit_margin", "long_limit_zone", "long_first_order_step"):
        scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{'directions = "both"': f'directions = "both"\n{key} = 1e300'})
        exit_2(capfd, ["plan", scenario, "--mode", "long", "--out", tmp_path / "plan.json"], f"planner.{key}: must be <=", tmp_path)


def test_13_ros2_joint_names_are_quoted(tmp_path):
    """A joint named ``j1', 'evil`` stays one name (three names, three positions per point);
    a name with a line break is refused."""
    names = ("j1', 'evil", "j2", 'j"3')
    n = len(names)
    samples = Samples(names, np.array([0.0, 1.0]), np.zeros((2, n)), np.zeros((2, n)), np.zeros((2, n)), np.zeros((2, 3)), np.tile([0, 0, 0, 1.0], (2, 1)))
    doc = yaml.safe_load(ros2_joint_yaml(samples))
    assert tuple(doc["joint_names"]) == names
    assert all(len(p["positions"]) == n for p in doc["points"])
    from hdc_pin.exceptions import PlanFileError

    for bad in ("a\nb", "", "tab\there"):
        with pytest.raises(PlanFileError, match="cannot be written to a ROS 2 JointTrajectory"):
            check_joint_names(names + (bad,))
    check_joint_names(names)


# -- Low ---------------------------------------------------------------------------------


def test_14_ros2_base_track_never_replaces_an_unrelated_file(plans, tmp_path, capfd):
    _, timed = plans
    out = tmp_path / "traj.yaml"
    base_track_path(out).write_text("my notes\n")
    exit_2(capfd, ["export", timed, "--format", "ros2", "--out", out], "traj.base.yaml: exists and is not a base track written by hdc-pin", tmp_path)
    base_track_path(out).unlink()
    for _ in range(2):  # an earlier export's base track is replaced
        assert main(["export", str(timed), "--format", "ros2", "--out", str(out)]) == 0


def test_15_retime_messages_name_the_limit_and_the_plan(plans, tmp_path, capfd):
    unit, _ = plans
    exit_2(capfd, ["retime", unit, "--max-acceleration", "1e-300", "--out", tmp_path / "t.json"], "acceleration limits 1e-300 rad/s^2", tmp_path)

    def unknown(doc):
        doc["segments"][0]["primitive"] = 999

    bad = edited_plan(unit, tmp_path, unknown, "p999.json")
    exit_2(capfd, ["retime", bad, "--out", tmp_path / "t.json"], f"{bad}: its records disagree with its samples: segments[0].primitive is 999", tmp_path)


def test_17_retime_refuses_a_plan_of_zero_length(tmp_path, capfd):
    still = tmp_path / "still.json"
    assert main(["simulate", str(PAPER_SCENARIO), "--segments", "1:0,0:0", "--out", str(still)]) == 0
    exit_2(capfd, ["retime", still, "--out", tmp_path / "timed.json"], "every segment's tau is 0", tmp_path)


def test_19_the_scenario_acceleration_limits_travel_with_the_plan(tmp_path, capsys):
    """``[robot] max_acceleration = 2.0``: simulate records it, retime times under it and says so."""
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{"joint_limits_deg = [-150, 150]": "joint_limits_deg = [-150, 150]\nmax_acceleration = 2.0"})
    plan = tmp_path / "plan.json"
    assert main(["simulate", str(scenario), "--segments", SEGMENTS, "--out", str(plan)]) == 0
    doc = json.loads(plan.read_text())
    assert doc["robot"]["max_acceleration"] == [2.0, 2.0, 2.0] and "acceleration_limits" not in doc["robot"]
    assert main(["verify", str(plan)]) == 0  # recorded, not claimed: a constant-speed plan still verifies
    capsys.readouterr()
    timed = tmp_path / "timed.json"
    assert main(["retime", str(plan), "--out", str(timed)]) == 0
    assert "acceleration limits 2 rad/s^2, from the plan's robot.max_acceleration" in capsys.readouterr().out
    timed_doc = json.loads(timed.read_text())
    assert timed_doc["robot"]["acceleration_limits"] == [2.0, 2.0, 2.0]
    assert max(np.abs(np.array(timed_doc["trajectory"]["joint_accelerations"])).max(axis=0)) > 1.5  # uses the 2 rad/s^2


def test_20_csv_export_starts_with_its_header(plans, tmp_path):
    _, timed = plans
    out = tmp_path / "t.csv"
    assert main(["export", str(timed), "--format", "csv", "--out", str(out)]) == 0
    with out.open(newline="") as f:
        rows = list(csv.DictReader(f))
    plan = load_plan(timed)
    assert list(rows[0])[:2] == ["time_s", f"{plan.joints[0]}_position_rad"]
    assert {f"{j}_velocity_rad_s" for j in plan.joints} | {f"{j}_acceleration_rad_s2" for j in plan.joints} <= set(rows[0])
    assert len(rows) == plan.time.size
    assert np.array_equal([float(r["time_s"]) for r in rows], plan.time)
    assert np.array_equal([float(r[f"{plan.joints[1]}_position_rad"]) for r in rows], plan.joints_path[:, 1])
    assert np.array_equal(samples_of_plan(plan).base_orientation_xyzw[:, 3], [float(r["base_qw"]) for r in rows])
