"""Every registered rollout backend against an independent reference (scipy's DOP853 on the numpy rates)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hdc_pin.exceptions import OptionError
from hdc_pin.options import RolloutOptions
from hdc_pin.primitives import primitive_rate
from hdc_pin.rollout import Segment, available_backends, make_rollout

from conftest import PAPER_START



def reference_end(arm, start, segments, options=RolloutOptions()):
    """End joints of ``segments`` by scipy's DOP853 on the numpy reference rate (rtol 1e-12)."""
    data = arm.create_data()
    phi = np.array(start, dtype=float)
    primitives = {}
    from hdc_pin.primitives import enumerate_primitives

    for p in enumerate_primitives(arm):
        primitives[p.number] = p
    for seg in segments:
        if seg.primitive == 0 or seg.duration == 0:
            continue
        p, sign = primitives[abs(seg.primitive)], int(np.sign(seg.primitive))

        def f(_t, y, p=p, sign=sign):
            return primitive_rate(arm, data, y, p, sign, options.rate_mode, options.xi)

        phi = solve_ivp(f, (0.0, seg.duration), phi, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    return phi


@pytest.mark.parametrize("backend", available_backends())
def test_backend_matches_the_reference(backend, case):
    arm, start, segments = case
    rollout = make_rollout(arm, start, RolloutOptions(backend=backend))
    end = rollout.end_state(segments)
    truth = reference_end(arm, start, segments)
    arc = sum(s.duration for s in segments if s.primitive)
    # The planning accuracy target: 1e-8 rad of end-point error per rad of arc.
    assert np.abs(end.joints - truth).max() <= 1e-8 * arc
    # The dense trajectory ends at the same point (its steps are finer: same bound).
    dense = rollout.trajectory(segments)
    assert np.abs(dense.joints[-1] - truth).max() <= 1e-8 * arc
    ee, _ = rollout.ee_and_base_in_world(truth)
    np.testing.assert_allclose(end.ee_world, ee, atol=1e-8 * arc * 5)  # lever arms < 5 m


@pytest.mark.parametrize("backend", available_backends())
def test_backend_scan_lies_on_the_curve(backend, case):
    arm, start, segments = case
    rollout = make_rollout(arm, start, RolloutOptions(backend=backend))
    code = segments[0].primitive
    scan = rollout.scan(start, code, 0.5)
    assert scan.tau[0] == 0.0 and scan.tau[-1] == pytest.approx(0.5)
    for k in (1, len(scan.tau) // 2, len(scan.tau) - 1):
        truth = reference_end(arm, start, [Segment(code, float(scan.tau[k]))])
        assert np.abs(scan.joints[k] - truth).max() <= 1e-8


@pytest.mark.parametrize("backend", available_backends())
def test_backend_tangent_and_jacobian(backend, case):
    """The joint rate is the reference rate; the end-effector Jacobian matches finite differences."""
    arm, start, segments = case
    rollout = make_rollout(arm, start, RolloutOptions(backend=backend))
    data = arm.create_data()
    for p in rollout.primitives[:4]:
        for sign in (1, -1):
            expected = primitive_rate(arm, data, start, p, sign)
            np.testing.assert_allclose(rollout.joint_rate(start, sign * p.number), expected, atol=1e-12)
    J = rollout.ee_jacobian(start)
    eps = 1e-6
    for j in range(arm.n):
        step = np.zeros(arm.n)
        step[j] = eps
        ahead, _ = rollout.ee_and_base_in_world(start + step)
        behind, _ = rollout.ee_and_base_in_world(start - step)
        # Central differences: error O(eps^2) ~ 1e-12 m per rad, rounding ~1e-16 / 1e-6.
        np.testing.assert_allclose(J[:, j], (ahead - behind) / (2 * eps), atol=1e-8)


def test_unknown_backend_is_refused(planar_arm):
    with pytest.raises(OptionError, match="planner.backend: unknown rollout backend 'nope'; known: rk4"):
        make_rollout(planar_arm, PAPER_START, RolloutOptions(backend="nope"))
