"""H_b and H_bm from the centroidal map, checked against the joint-space inertia (crba)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hdc_pin.exceptions import ScenarioError
from hdc_pin.model import load_floating_arm
from hdc_pin.momentum import check_free_axes_stay_still, compute_base_and_coupling_inertia, solve_base_twist

# Both sides are exact linear algebra on the same model; 1e-10 relative leaves
# room for the conditioning of the 6x6 solves (base inertia ~ 1e1..1e3).
RTOL = 1e-10


def _random_configurations(arm, count, seed):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
    hi = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
    for _ in range(count):
        phi = rng.uniform(lo, hi)
        q = arm.configuration(phi)
        # A random base pose: the base-frame quantities must not depend on it.
        q[:7] = pin.SE3ToXYZQUAT(pin.SE3.Random())
        yield q, rng.standard_normal(arm.n)


@pytest.mark.parametrize("arm_name", ["planar_arm", "ur5_arm"])
def test_base_twist_centroidal_vs_crba(arm_name, request):
    """Zero momentum two ways: A_g (about the CoM) and M[:6] (base-frame momentum) agree."""
    arm = request.getfixturevalue(arm_name)
    data = arm.create_data()
    arm_cols = list(arm.v_index)
    for q, qdot in _random_configurations(arm, 10, seed=1):
        xi_centroidal = solve_base_twist(arm, data, q, qdot)
        M = pin.crba(arm.model, data, q)
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
        xi_crba = np.linalg.solve(M[:6, :6], -M[:6, arm_cols] @ qdot)
        np.testing.assert_allclose(xi_centroidal, xi_crba, rtol=RTOL, atol=RTOL * np.abs(xi_crba).max())


@pytest.mark.parametrize("arm_name", ["planar_arm", "ur5_arm"])
def test_angular_rows_decouple(arm_name, request):
    """A_g[3:6, 0:3] = 0, so the base angular velocity is -H_b^-1 H_bm qdot."""
    arm = request.getfixturevalue(arm_name)
    data = arm.create_data()
    for q, qdot in _random_configurations(arm, 10, seed=2):
        A_g = pin.computeCentroidalMap(arm.model, data, q)
        scale = np.abs(A_g).max()
        assert np.abs(A_g[3:6, 0:3]).max() <= 1e-12 * scale
        H_b, H_bm = compute_base_and_coupling_inertia(arm, data, q)
        w_from_tilde = -np.linalg.solve(H_b, H_bm @ qdot)
        w_full = solve_base_twist(arm, data, q, qdot)[3:]
        np.testing.assert_allclose(w_from_tilde, w_full, rtol=RTOL, atol=RTOL * np.abs(w_full).max())


def test_H_b_is_the_system_inertia_about_the_com_at_rest(planar_arm):
    """With the arm straight along x: H_b = sum of the bodies' inertia about the system CoM (z axis)."""
    data = planar_arm.create_data()
    H_b, _ = compute_base_and_coupling_inertia(planar_arm, data, planar_arm.configuration(np.zeros(3)))
    masses = np.array([40.0, 2.0, 2.0, 2.0])
    x = np.array([0.0, 1.0, 2.0, 3.0])  # base CoM and link mid-points
    com = masses @ x / masses.sum()
    izz = 25.0 + 3 * 0.5 + masses @ (x - com) ** 2
    assert abs(H_b[2, 2] - izz) <= 1e-12 * izz


def test_planar_arm_may_hold_z_only(planar_arm):
    check_free_axes_stay_still(planar_arm)  # must not raise


def test_spatial_arm_refuses_partial_axes(ur5_urdf):
    arm = load_floating_arm(ur5_urdf, "tool0", "z")
    with pytest.raises(ScenarioError, match="free to rotate"):
        check_free_axes_stay_still(arm)
