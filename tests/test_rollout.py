"""Rollout: fixed CoM, CoM-formula end effector, accuracy, dense sampling, limits, time scaling."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import PAPER_START, PLANAR_SEQUENCE

from hdc_pin.rollout import PathIntegrator, RolloutOptions, Segment


def _q_in_world(arm, phi, base_position):
    q = arm.configuration(phi)
    q[:3] = base_position  # attitude held: identity orientation
    return q


def test_com_stays_fixed_and_ee_formula_matches_base_pose(case):
    arm, start, segments = case
    integrator = PathIntegrator(arm, start)
    traj = integrator.trajectory(segments)
    data = arm.create_data()
    for i in range(0, len(traj.time), 25):
        q = _q_in_world(arm, traj.joints[i], traj.base_position[i])
        com = pin.centerOfMass(arm.model, data, q)
        # 1e-12 m: both sides are forward kinematics of the same q, metres-sized lever arms.
        np.testing.assert_allclose(com, integrator.com_world, atol=1e-12)
        ee = pin.updateFramePlacement(arm.model, data, arm.ee_frame_id).translation
        np.testing.assert_allclose(ee, traj.end_effector[i], atol=1e-12)


def test_end_point_accuracy_against_10x_finer_step(case):
    arm, start, segments = case
    default = PathIntegrator(arm, start).end_state(segments)
    options = RolloutOptions()
    fine = PathIntegrator(
        arm, start, RolloutOptions(step=options.step / 10, step_tolerance=options.step_tolerance / 1e4)
    ).end_state(segments)
    arc = sum(s.duration for s in segments if s.primitive)
    # The target: <= 1e-8 rad of end-point error per rad of arc at the default step.
    assert np.abs(default.joints - fine.joints).max() / arc <= 1e-8
    assert np.linalg.norm(default.ee_world - fine.ee_world) <= 1e-8 * arc * 5  # lever arm < 5 m


def test_dense_samples_spacing_boundaries_and_end(case):
    arm, start, segments = case
    integrator = PathIntegrator(arm, start)
    traj = integrator.trajectory(segments)
    steps = np.abs(np.diff(traj.joints, axis=0)).max(axis=1)
    assert steps.max() <= 0.01 + 1e-12  # docs/formats.md: no joint moves more than 0.01 rad
    boundaries = np.cumsum([0.0] + [s.duration for s in segments])
    for t in boundaries:
        assert np.min(np.abs(traj.time - t)) <= 1e-12
    assert np.all(np.diff(traj.time) >= 0)
    end = integrator.end_state(segments)
    # dense (0.01 rad steps) vs planning (0.1 rad) end points: both within 1e-8 rad/rad of the truth
    np.testing.assert_allclose(traj.joints[-1], end.joints, atol=1e-8 * 5)
    np.testing.assert_allclose(traj.joints[0], start)
    # locked joints do not move within a segment
    for k, seg in enumerate(segments):
        rows = traj.segment == k
        moving = set() if seg.primitive == 0 else set(integrator.primitive(seg.primitive).joints)
        for j in set(range(arm.n)) - moving:
            assert np.ptp(traj.joints[rows, j]) == 0.0


def test_joint_limit_violation_is_seen_along_the_path_not_only_at_the_end(planar_arm):
    """Out and back along the same curve: the end is the start, the middle leaves the limits."""
    integrator = PathIntegrator(planar_arm, PAPER_START)
    end = integrator.end_state([Segment(1, 4.0), Segment(-1, 4.0)])
    np.testing.assert_allclose(end.joints, PAPER_START, atol=1e-8)
    assert end.violation > 0.1 and end.margin < -0.1
    traj = integrator.trajectory([Segment(1, 4.0), Segment(-1, 4.0)])
    assert traj.violation == pytest.approx(end.violation, abs=0.01)  # samples 0.01 rad apart
    inside = integrator.end_state([Segment(1, 0.5), Segment(-1, 0.5)])
    assert inside.violation == 0.0 and inside.margin > 0


def test_smooth_time_scaling_keeps_the_path(planar_arm):
    constant = PathIntegrator(planar_arm, PAPER_START).trajectory(PLANAR_SEQUENCE)
    smooth = PathIntegrator(planar_arm, PAPER_START, RolloutOptions(time_scaling="smooth")).trajectory(PLANAR_SEQUENCE)
    assert smooth.time[-1] == pytest.approx(constant.time[-1])
    np.testing.assert_allclose(smooth.joints[-1], constant.joints[-1], atol=1e-9)
    assert np.abs(np.diff(smooth.joints, axis=0)).max() <= 0.01 + 1e-12
    boundaries = np.cumsum([0.0] + [s.duration for s in PLANAR_SEQUENCE])
    for t in boundaries:  # rest to rest at every switch
        at = np.abs(smooth.time - t) <= 1e-12
        assert np.abs(smooth.joint_velocities[at]).max() <= 1e-12
    # peak joint speed 1.875 x the mean (quintic), against 1.0 at constant speed
    speed = np.linalg.norm(smooth.joint_velocities, axis=1).max()
    assert speed == pytest.approx(1.875, rel=1e-3)


def test_paper_rate_mode_follows_eq_11(planar_arm):
    xi = (0.0, 0.5)
    integrator = PathIntegrator(planar_arm, PAPER_START, RolloutOptions(rate_mode="paper", xi=xi))
    traj = integrator.trajectory([Segment(1, 2.0)])
    # |N xi| <= |xi| = 0.5 rad/s, so 2 s move each joint at most 1 rad
    assert np.linalg.norm(traj.joint_velocities, axis=1).max() <= 0.5 + 1e-12
    assert np.abs(traj.joints[-1] - PAPER_START).max() <= 1.0
    assert np.abs(traj.joints[-1] - PAPER_START).max() > 0.1


def test_bad_segments_are_refused(planar_arm):
    from hdc_pin.exceptions import ScenarioError

    integrator = PathIntegrator(planar_arm, PAPER_START)
    with pytest.raises(ScenarioError, match="out of range"):
        integrator.end_state([Segment(4, 1.0)])
    with pytest.raises(ScenarioError, match="duration"):
        integrator.end_state([Segment(1, -1.0)])
    with pytest.raises(ScenarioError, match="duration"):
        integrator.end_state([Segment(1, float("nan"))])


def test_crossing_a_singular_configuration_ends_the_curve(planar_arm):
    """Primitive -3 from the paper's start meets n = 0 within 30 rad: reported, no chattering."""
    from hdc_pin.momentum import compute_base_and_coupling_inertia
    from hdc_pin.primitives import null_direction

    integrator = PathIntegrator(planar_arm, PAPER_START)
    end = integrator.end_state([Segment(-3, 30.0), Segment(1, 0.5)])
    assert end.singular == -3
    data = planar_arm.create_data()
    _, H_bm = compute_base_and_coupling_inertia(planar_arm, data, planar_arm.configuration(end.joints))
    n = null_direction(H_bm[2:3, [1, 2]])
    # the curve stops within about one step of the singular point, where |n| -> 0
    assert np.linalg.norm(n) < 0.05 * np.abs(H_bm).max()
    # the scan used by the planner's search stops there too (with limits wide enough to get there)
    from conftest import PLANAR_URDF

    from hdc_pin.model import load_floating_arm

    wide = PathIntegrator(load_floating_arm(PLANAR_URDF, "ee", "z", joint_limits=[(-20.0, 20.0)]), PAPER_START)
    assert wide.scan(PAPER_START, -3, 30.0).stop == "singular"


def test_dense_samples_follow_the_planning_nodes_over_long_sequences(ur5_arm, ur5_start):
    """300 segments: the dense trajectory ends exactly where the planning rollout does (no drift), segment by
    segment as well as in one go, while every sample stays within the integrator's accuracy of its curve."""
    rng = np.random.default_rng(3)
    segments = [Segment(int(c), float(t)) for c, t in zip(rng.choice([1, -1, 4, -4, 9, -9, 14, -14], 300), rng.uniform(0.02, 0.1, 300))]
    integrator = PathIntegrator(ur5_arm, ur5_start)
    end = integrator.end_state(segments)
    dense = integrator.trajectory(segments)
    np.testing.assert_array_equal(dense.joints[-1], end.joints)
    phi = ur5_start.copy()
    for seg in segments[:20]:  # from any start as well
        phi_next = integrator.end_state([seg], start=phi).joints
        np.testing.assert_array_equal(integrator.trajectory([seg], start=phi).joints[-1], phi_next)
        phi = phi_next
    # Samples within a segment sit one RK4 step from a node: against a 20x finer rollout of the first segments.
    fine = PathIntegrator(ur5_arm, ur5_start, RolloutOptions(step=0.005, step_tolerance=1e-12))
    reference = fine.trajectory(segments[:10])
    np.testing.assert_allclose(dense.joints[: reference.time.size], reference.joints, atol=1e-8)


def test_singularity_test_does_not_depend_on_where_rate_functions_were_built(ur5_arm, ur5_start, monkeypatch):
    """A rate function first built away from the start (a scan, a tangent, a rollout from another
    state) tests singularity against the same scale: rollouts do not depend on what came before,
    which problems shared between goals and worker processes rely on."""
    import hdc_pin.primitives as primitives

    monkeypatch.setattr(primitives, "SINGULAR_RELATIVE_TOLERANCE", 0.01)  # a threshold these curves come near
    away = ur5_start + np.array([0.4, -0.3, 0.5, 0.2, -0.6, 0.3])
    fresh, used = PathIntegrator(ur5_arm, ur5_start), PathIntegrator(ur5_arm, ur5_start)
    segments = [Segment(code, 1.5) for code in (1, -3, 7, 12, -14)]
    for seg in segments:
        used.end_state([seg], start=away)  # builds every rate function at another configuration
    a, b = fresh.end_state(segments), used.end_state(segments)
    assert a.singular == b.singular
    np.testing.assert_array_equal(a.joints, b.joints)
