"""Issue 14: timing under joint velocity and acceleration limits (hdc_pin.retime, hdc-pin retime).

The geometry stays the rollout's own: the time law only. Checked here: the
curve's second derivative two ways, the limits at every sample (both sides)
and between samples, time-optimality (some limit active on every interval),
rest at every switch, strictly increasing times, the same end point as the
unit-rate rollout, the independent replay of the timed plan, and the bad
inputs of ``hdc-pin retime`` and of ``[robot] max_acceleration``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, PLANAR_SEGMENTS, ROOT, exit_2, scenario_variant, simulate_plan

from hdc_pin.cli import main
from hdc_pin.planfile import load_plan
from hdc_pin.rollout import PathIntegrator, RolloutOptions, Segment
from hdc_pin.timing.limits import DEFAULT_MAX_ACCELERATION, RATE_LIMIT_TOLERANCE
from hdc_pin.timing.retime import CurvePath, curvature_along, retime_segments, segment_law
from hdc_pin.verify import replay_plan

#: The URDF entry of the paper scenario, as scenario_variant leaves it (absolute).
PLANAR_URDF_ENTRY = f'"{ROOT / "models"}/planar3_satellite.urdf"'
#: A limit that some joint reaches within this fraction is active (TOPP-RA's optimum is bang-bang).
ACTIVE = 2e-5  # TOPP-RA plans to SOLVER_MARGIN = 1e-5 inside the limits


@pytest.fixture(scope="module")
def planar_rollout(planar_arm) -> PathIntegrator:
    return PathIntegrator(planar_arm, np.radians([15.0, 15.0, -25.0]), RolloutOptions())


def test_curvature_is_the_derivative_of_the_rate_along_the_curve(planar_rollout):
    """``Df f`` by a central difference along ``f`` equals d f / d tau from finely spaced curve samples."""
    tau = np.linspace(0.0, 1.0, 2001)  # 5e-4 rad apart: a centred difference of f has error ~ 1e-7 * |f'''|
    joints, rate = planar_rollout.curve_samples(planar_rollout.start, 1, tau)
    curvature = curvature_along(planar_rollout, joints, rate, 1)
    numeric = np.gradient(rate, tau, axis=0)
    inner = slice(5, -5)  # np.gradient is one-sided (first order) at the ends
    scale = np.max(np.abs(curvature))
    assert scale > 0.01  # the curve does bend (primitive 1 from this start: about 0.018 rad^-1)
    assert np.max(np.abs(curvature[inner] - numeric[inner])) < 1e-4 * scale


def test_curve_path_answers_off_the_grid_from_the_rollout(planar_rollout):
    """toppra's path object: at grid points from the stored curve, elsewhere from the rollout itself."""
    tau = np.linspace(0.0, 1.0, 11)
    joints, rate = planar_rollout.curve_samples(planar_rollout.start, 2, tau)
    curvature = curvature_along(planar_rollout, joints, rate, 2)
    path = CurvePath(planar_rollout, planar_rollout.start, 2, tau, joints, rate, curvature, [0, 2])
    assert path.dof == 2 and np.array_equal(path.path_interval, [0.0, 1.0])
    assert np.array_equal(path(tau, 1), rate[:, [0, 2]]) and np.array_equal(path(0.5, 0), joints[5, [0, 2]])
    off = np.array([0.73, 0.05])
    j_off, r_off = planar_rollout.curve_samples(planar_rollout.start, 2, np.array([0.0, 0.05, 0.73]))
    assert np.allclose(path(off, 0), j_off[[2, 1]][:, [0, 2]], atol=1e-12, rtol=0)
    assert np.allclose(path(off, 1), r_off[[2, 1]][:, [0, 2]], atol=1e-12, rtol=0)
    assert np.allclose(path(off, 2), curvature_along(planar_rollout, j_off, r_off, 2)[[2, 1]][:, [0, 2]], atol=1e-9, rtol=0)


def test_segment_law_holds_the_limits_and_is_time_optimal(planar_rollout):
    v_lim, a_lim = np.array([0.8, 0.6, 0.7]), np.array([1.5, 0.5, 1.0])
    law, between = segment_law(planar_rollout, planar_rollout.start, Segment(2, 1.5), v_lim, a_lim, 0.01)
    assert max(between) <= 1.0  # refined until the midpoints hold the limits too
    assert law.sdot[0] == 0.0 and law.sdot[-1] == 0.0 and np.all(law.sdot[1:-1] > 0)
    assert np.all(np.diff(law.time) > 0)
    v_ratio = np.abs(law.velocities) / v_lim
    after = np.abs(law.accelerations("after")) / a_lim
    before = np.abs(law.accelerations("before")) / a_lim
    bound = 1.0 + RATE_LIMIT_TOLERANCE
    assert v_ratio.max() <= bound and after.max() <= bound and before.max() <= bound
    # Time-optimal: on every interval a limit is active, the acceleration of the interval at one
    # of its ends, or the velocity at one of its ends.
    accel_active = np.maximum(after[:-1].max(axis=1), before[1:].max(axis=1)) >= 1 - ACTIVE
    speed_active = np.maximum(v_ratio[:-1].max(axis=1), v_ratio[1:].max(axis=1)) >= 1 - ACTIVE
    assert np.all(accel_active | speed_active)
    assert speed_active.any()  # the 0.6 rad/s limit is reached on this 1.5 rad segment


def test_retimed_samples_stay_on_the_curve_rest_at_switches(planar_rollout):
    segments = [Segment(1, 1.2), Segment(-2, 0.9), Segment(0, 0.5), Segment(3, 1.5)]
    v_lim, a_lim = np.full(3, 10.0), np.full(3, 1.0)
    retimed = retime_segments(planar_rollout, segments, v_lim, a_lim)
    path = retimed.trajectory
    unit = planar_rollout.trajectory(segments)
    assert np.all(np.diff(path.time) > 0)  # strictly increasing: rest to rest, no doubled sample
    assert np.array_equal(path.joints[-1], unit.joints[-1])  # the planning end point, bit for bit
    assert np.allclose(retimed.taus, [1.2, 0.9, 0.5, 1.5])
    assert abs(retimed.durations.sum() - path.time[-1]) < 1e-12
    assert retimed.durations[2] == 0.5  # a stay keeps its duration
    # at rest at every boundary between segments, and at both ends
    boundaries = [0] + [int(np.flatnonzero(path.segment == k)[0]) for k in (1, 2, 3)] + [path.time.size - 1]
    assert np.all(path.joint_velocities[boundaries] == 0.0)
    # every sample lies on the curve of its segment: the unit-rate rollout at the same tau
    first = path.segment == 0
    tau = np.cumsum(np.concatenate([[0.0], np.linalg.norm(np.diff(path.joints[first], axis=0), axis=1)]))  # unit mode: arc
    joints, _ = planar_rollout.curve_samples(planar_rollout.start, 1, tau)
    assert np.max(np.abs(joints - path.joints[first])) < 1e-6  # chord vs arc length: O(h^2 kappa), h = 0.01 rad
    stats = retimed.stats
    assert stats["velocity_limit_ratio"] <= 1 + RATE_LIMIT_TOLERANCE
    assert stats["acceleration_limit_ratio"] <= 1 + RATE_LIMIT_TOLERANCE
    assert stats["acceleration_limit_ratio_between_samples"] <= 1 + RATE_LIMIT_TOLERANCE
    assert stats["duration"] > stats["unit_duration"]  # 1 rad/s^2 cannot keep up the unit rate at the switches


def test_retime_command_writes_a_verified_plan(tmp_path, planar_plan, capsys):
    out = tmp_path / "timed.json"
    assert main(["retime", str(planar_plan), "--out", str(out), "--max-acceleration", "2.0"]) == 0
    assert "unit rate" in capsys.readouterr().out
    plan = load_plan(out)
    assert plan.data["rollout"]["time_scaling"] == "limits"
    assert plan.data["robot"]["acceleration_limits"] == [2.0, 2.0, 2.0]
    assert plan.data["robot"]["velocity_limits"] == [10.0, 10.0, 10.0]  # the URDF's
    assert [row["tau"] for row in plan.data["segments"]] == [row["duration"] for row in load_plan(planar_plan).data["segments"]]
    report = replay_plan(plan).report
    assert report["attitude_deviation_max"] <= 1e-8 and report["record_mismatches"] == []
    assert report["rate_limits_held"] and report["joint_velocity_jumps"] == 0
    assert main(["verify", str(out), "--max-attitude-deviation", "1e-8"]) == 0
    # retiming a timed plan again keeps its limits and its geometry
    again = tmp_path / "again.json"
    assert main(["retime", str(out), "--out", str(again)]) == 0
    second = load_plan(again)
    assert second.data["robot"]["acceleration_limits"] == [2.0, 2.0, 2.0]
    assert np.array_equal(second.joints_path, plan.joints_path) and np.array_equal(second.time, plan.time)


def test_verify_fails_when_a_limit_is_exceeded(tmp_path, planar_plan):
    out = tmp_path / "timed.json"
    assert main(["retime", str(planar_plan), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    doc["robot"]["acceleration_limits"] = [0.5 * DEFAULT_MAX_ACCELERATION] * 3  # the samples reach the default
    tampered = tmp_path / "tampered.json"
    tampered.write_text(json.dumps(doc))
    report = replay_plan(load_plan(tampered)).report
    assert report["joint_acceleration_limit_ratio"] == pytest.approx(2.0, rel=2e-5) and not report["rate_limits_held"]
    assert main(["verify", str(tampered)]) == 1
    # a URDF velocity limit below the unit rate: the unit-rate plan fails, its timed plan passes
    urdf = tmp_path / "slow.urdf"
    urdf.write_text((ROOT / "models" / "planar3_satellite.urdf").read_text().replace('velocity="10"', 'velocity="0.3"'))
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{PLANAR_URDF_ENTRY: f'"{urdf}"'})
    unit = simulate_plan(scenario, PLANAR_SEGMENTS, tmp_path / "unit.json")
    report = replay_plan(load_plan(unit)).report
    assert report["joint_velocity_limit_ratio"] > 1 and not report["rate_limits_held"] and not report["rate_limits_claimed"]
    assert main(["verify", str(unit)]) == 0  # the paper's durations claim no limits
    assert main(["verify", str(unit), "--check-rate-limits"]) == 1
    timed = tmp_path / "slow_timed.json"
    assert main(["retime", str(unit), "--out", str(timed)]) == 0
    report = replay_plan(load_plan(timed)).report
    assert report["joint_velocity_limit_ratio"] == pytest.approx(1.0, abs=2e-5) and report["rate_limits_held"]
    assert main(["verify", str(timed), "--check-rate-limits"]) == 0


def test_time_scaling_limits_in_the_scenario(tmp_path):
    scenario = scenario_variant(
        tmp_path,
        PAPER_SCENARIO,
        **{'rate_mode = "unit"': 'rate_mode = "unit"\ntime_scaling = "limits"', 'end_effector = "ee"': 'end_effector = "ee"\nmax_acceleration = [1.0, 2.0, 3.0]'},
    )
    out = tmp_path / "plan.json"
    assert main(["plan", str(scenario), "--out", str(out), "--quiet"]) == 0
    plan = load_plan(out)
    assert plan.joint_accelerations is not None and plan.data["robot"]["acceleration_limits"] == [1.0, 2.0, 3.0]
    assert np.all(np.diff(plan.time) > 0)
    timing = plan.data["timing"]
    assert timing["library"] == "toppra" and timing["duration"] == pytest.approx(plan.time[-1])
    report = replay_plan(plan).report
    assert report["attitude_deviation_max"] <= 1e-8 and report["rate_limits_held"] and not report["record_mismatches"]
    assert plan.result["status"] == "reached" and report["goal_reached"]
    sim = tmp_path / "sim.json"
    assert main(["simulate", str(scenario), "--segments", PLANAR_SEGMENTS, "--out", str(sim)]) == 0
    assert load_plan(sim).joint_accelerations is not None


@pytest.mark.parametrize(
    "value, message",
    [
        ("0.0", "robot.max_acceleration: must be a finite number > 0"),
        ("-1.0", "robot.max_acceleration: must be a finite number > 0"),
        ("nan", "robot.max_acceleration: must be a finite number > 0"),
        ("inf", "robot.max_acceleration: must be a finite number > 0"),
        ('"fast"', "robot.max_acceleration: must be a number"),
        ("[]", "robot.max_acceleration: must be a number or a non-empty list"),
        ("[1.0, 2.0]", "robot.max_acceleration: has 2 values; give one, or one per planned joint (3"),
    ],
)
def test_bad_max_acceleration_in_the_scenario(tmp_path, capfd, value, message):
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{'end_effector = "ee"': f'end_effector = "ee"\nmax_acceleration = {value}'})
    out = tmp_path / "out"
    out.mkdir()
    exit_2(capfd, ["plan", scenario, "--out", out / "plan.json", "--quiet"], message, out)


def test_limits_need_velocity_limits_in_the_urdf(tmp_path, capfd):
    urdf = tmp_path / "no_velocity.urdf"
    urdf.write_text((ROOT / "models" / "planar3_satellite.urdf").read_text().replace('velocity="10"', 'velocity="0"'))
    scenario = scenario_variant(
        tmp_path,
        PAPER_SCENARIO,
        **{PLANAR_URDF_ENTRY: f'"{urdf}"', 'rate_mode = "unit"': 'rate_mode = "unit"\ntime_scaling = "limits"'},
    )
    out = tmp_path / "out"
    out.mkdir()
    exit_2(capfd, ["plan", scenario, "--out", out / "plan.json", "--quiet"], "joint 'joint1' has no velocity limit", out)
    unit = scenario_variant(tmp_path, PAPER_SCENARIO, **{PLANAR_URDF_ENTRY: f'"{urdf}"'})
    plan = simulate_plan(unit, PLANAR_SEGMENTS, tmp_path / "unit.json")
    exit_2(capfd, ["retime", plan, "--out", out / "timed.json"], "joint 'joint1' has no velocity limit", out)


def test_retime_bad_inputs(tmp_path, capfd, planar_plan):
    out = tmp_path / "out"
    out.mkdir()
    exit_2(capfd, ["retime", tmp_path / "missing.json", "--out", out / "t.json"], "plan file not found", out)
    broken = out / "broken.json"
    broken.write_text('{"format": "hdc-pin-plan", "version": 1')
    exit_2(capfd, ["retime", broken, "--out", out / "t.json"], "not valid JSON", out)
    for value, message in (
        ("0", "--max-acceleration: must be a finite number > 0"),
        ("-2", "--max-acceleration: must be a finite number > 0"),
        ("nan", "--max-acceleration: must be a finite number > 0"),
        ("inf", "--max-acceleration: must be a finite number > 0"),
        ("1,x", "--max-acceleration: expected A or A1,...,An"),
        ("1,2", "--max-acceleration: has 2 values"),
        ("1,2,nan", "--max-acceleration[2]: must be a finite number > 0"),
    ):
        exit_2(capfd, ["retime", planar_plan, "--out", out / "t.json", "--max-acceleration", value], message, out)
    copy = out / "plan.json"
    doc = json.loads(Path(planar_plan).read_text())
    doc["robot"]["urdf"] = str(load_plan(planar_plan).urdf_path)  # absolute: the copy lives elsewhere
    copy.write_text(json.dumps(doc))
    exit_2(capfd, ["retime", copy, "--out", copy], "is an input file (the plan file)", out)
    exit_2(capfd, ["retime", copy, "--out", out], "is a folder", out)
    doc = json.loads(copy.read_text())
    doc["segments"][0]["tau"] = -1.0
    bad_tau = out / "bad_tau.json"
    bad_tau.write_text(json.dumps(doc))
    exit_2(capfd, ["retime", bad_tau, "--out", out / "t.json"], "segments[0].tau must be a finite number >= 0", out)
    doc["segments"][0]["tau"] = 1.2
    doc["robot"]["acceleration_limits"] = [1.0, 0.0, 1.0]
    bad_limits = out / "bad_limits.json"
    bad_limits.write_text(json.dumps(doc))
    exit_2(capfd, ["retime", bad_limits, "--out", out / "t.json"], "robot.acceleration_limits must hold 3 finite numbers > 0", out)
    exit_2(capfd, ["verify", bad_limits], "robot.acceleration_limits must hold 3 finite numbers > 0")
