"""Independent replay: reactionless plans measure ~0, a non-reactionless motion does not."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, ROOT, scenario_variant

import hdc_pin
from hdc_pin.planfile import load_plan, parse_plan
from hdc_pin.planfile.write import plan_document
from hdc_pin.problem import Problem
from hdc_pin.verify import replay_plan

PAPER_P = [1, -2, 3, -1, 2, 0]
PAPER_T = [1.2, 0.9, 1.5, 0.6, 1.0, 3.0]


@pytest.fixture(scope="module")
def paper_problem():
    return Problem.from_scenario(PAPER_SCENARIO)


def test_reactionless_plan_measures_below_1e_8(paper_problem, tmp_path):
    doc, report = hdc_pin.write_plan(paper_problem, tmp_path / "plan.json", PAPER_P, PAPER_T)
    assert report["attitude_deviation_max"] <= 1e-8
    assert report["end_effector_error_to_plan_end"] <= 1e-6
    assert report["com_drift_max"] <= 1e-9
    assert report["base_position_error_max"] <= 1e-9
    assert doc["result"]["attitude_deviation_max"] == report["attitude_deviation_max"]
    # Replay's own error: 4 Magnus sub-steps change the measured figures by far less than they are.
    fine = replay_plan(load_plan(tmp_path / "plan.json"), substeps=4).report
    assert abs(fine["attitude_deviation_max"] - report["attitude_deviation_max"]) <= 1e-10
    assert np.linalg.norm(np.subtract(fine["end_effector_final"], report["end_effector_final"])) <= 1e-10


def test_smooth_time_scaling_stays_reactionless(tmp_path):
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{'rate_mode = "unit"': 'rate_mode = "unit"\ntime_scaling = "smooth"'})
    problem = Problem.from_scenario(scenario)
    _, report = hdc_pin.write_plan(problem, tmp_path / "plan.json", PAPER_P, PAPER_T)
    assert report["attitude_deviation_max"] <= 1e-8


def test_spatial_plan_all_three_axes(ur5_arm, ur5_urdf, ur5_start, tmp_path):
    scenario = tmp_path / "ur5.toml"
    scenario.write_text(
        f"""
[robot]
urdf = "{ur5_urdf}"
end_effector = "tool0"
controlled_axes = "xyz"
[start]
joints = {ur5_start.tolist()}
[goal]
offset = [0.05, 0.0, 0.0]
"""
    )
    problem = Problem.from_scenario(scenario)
    _, report = hdc_pin.write_plan(problem, tmp_path / "plan.json", [1, -5, 9, -14], [0.4, 0.3, 0.4, 0.3])
    assert max(report["attitude_deviation_max_per_axis"]) <= 1e-8
    assert report["end_effector_error_to_plan_end"] <= 1e-6


def test_a_motion_that_is_not_reactionless_is_caught(paper_problem, tmp_path):
    """Joint 1 alone for 0.5 rad (no primitive): the base must turn, and the replay must see it."""
    doc, _ = plan_document(paper_problem, tmp_path / "plan.json", [1], [0.5])
    traj = doc["trajectory"]
    count = 51
    start = np.array(doc["start"]["joints"])
    joints = start + np.outer(np.linspace(0, 0.5, count), [1.0, 0.0, 0.0])
    traj["time"] = np.linspace(0, 1.0, count).tolist()
    traj["joints"] = joints.tolist()
    traj["joint_velocities"] = np.tile([0.5, 0.0, 0.0], (count, 1)).tolist()
    for key, width in (("base_position", 3), ("end_effector", 3)):
        traj[key] = np.zeros((count, width)).tolist()
    traj["base_orientation_xyzw"] = np.tile([0.0, 0.0, 0.0, 1.0], (count, 1)).tolist()
    traj["segment"] = [0] * count
    report = replay_plan(parse_plan(json.loads(json.dumps(doc)), tmp_path / "plan.json")).report
    # Rough size: H_bm/H_b ~ 0.1..0.5 for this arm, times 0.5 rad of joint motion.
    assert report["attitude_deviation_max"] > 1e-2
    assert report["attitude_deviation_max_per_axis"][2] == report["attitude_deviation_max"]


def test_collision_clearance_is_reported(paper_problem, tmp_path):
    """Folding link 3 back onto link 1 (joints at +-150 deg) brings them within 0.1 m."""
    _, report = hdc_pin.write_plan(paper_problem, tmp_path / "plan.json", PAPER_P, PAPER_T)
    assert report["collision_pairs_checked"] == 3  # base-link2, base-link3, link1-link3
    # The paper's path stays farther than the resolution: no exact number, but clear.
    assert report["collision_distance_min"] is None and report["collision_free"] is True
    from hdc_pin.collision import CollisionChecker

    checker = CollisionChecker(paper_problem.arm)
    folded = checker.clearance(paper_problem.arm.configuration(np.radians([0.0, 150.0, 150.0])))
    assert folded.pair == ("link1_0", "link3_0") and folded.distance < 0.0
    assert checker.collides(paper_problem.arm.configuration(np.radians([0.0, 150.0, 150.0])))


def test_screened_clearance_equals_the_full_distance(ur5_arm, ur5_start):
    """The screened minimum (boolean query, then distances of the flagged pairs) is the exact one."""
    from hdc_pin.collision import CollisionChecker

    checker = CollisionChecker(ur5_arm)
    rng = np.random.default_rng(0)
    compared = 0
    for _ in range(20):
        q = ur5_arm.configuration(ur5_start + rng.uniform(-0.6, 0.6, ur5_start.size))
        full = checker.clearance(q)
        screened = checker.clearance(q, below=0.05)
        if full.distance < 0.05:
            compared += 1
            assert screened.pair == full.pair and screened.distance == pytest.approx(full.distance, abs=1e-9)
        else:
            assert screened is None
        if full.distance > 1e-5:
            assert checker.collides(q, margin=full.distance + 1e-6) and not checker.collides(q, margin=full.distance - 1e-6)
        elif full.distance < 0.0:
            assert checker.collides(q)
    assert compared >= 3


def test_rigidly_attached_bodies_are_not_paired(tmp_path):
    """Panda's fingers, locked on the hand (not in ``joints``), touch each other: not a checked pair."""
    from hdc_pin.collision import CollisionChecker
    from hdc_pin.problem import Problem

    problem = Problem.from_scenario(ROOT / "scenarios" / "panda_satellite.toml")
    names = {frozenset(p) for p in CollisionChecker(problem.arm).pair_names}
    assert frozenset(("panda_leftfinger_3", "panda_rightfinger_3")) not in names
    assert any("panda_hand" in a and "panda_link5" in b or "panda_hand" in b and "panda_link5" in a for a, b in names)
