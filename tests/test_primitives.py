"""Primitives: numbering, null directions (vs scipy), closed forms, sign continuity, singularity."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.linalg
from conftest import KINOVA_START, PAPER_START, PLANAR_URDF

from hdc_pin.exceptions import SingularPrimitive
from hdc_pin.model import load_floating_arm
from hdc_pin.momentum import compute_base_and_coupling_inertia
from hdc_pin.primitives import enumerate_primitives, make_rate_function, null_direction, primitive_rate
from hdc_pin.rollout import PathIntegrator, Segment


def test_planar_numbering_matches_paper_fig1(planar_arm):
    prims = enumerate_primitives(planar_arm)
    assert [(p.number, p.names) for p in prims] == [
        (1, ("joint1", "joint2")),
        (2, ("joint1", "joint3")),
        (3, ("joint2", "joint3")),
    ]


def test_spatial_counts(ur5_arm):
    prims = enumerate_primitives(ur5_arm)
    assert len(prims) == math.comb(6, 4) == 15
    assert prims[0].joints == (0, 1, 2, 3) and prims[-1].joints == (2, 3, 4, 5)
    assert [p.joints for p in prims] == list(itertools.combinations(range(6), 4))


@pytest.mark.parametrize("m", [1, 2, 3])
def test_null_direction_is_scipy_null_space_up_to_scale(m):
    rng = np.random.default_rng(m)
    for _ in range(20):
        H = rng.standard_normal((m, m + 1))
        n = null_direction(H)
        assert np.abs(H @ n).max() <= 1e-13 * np.abs(H).max() ** m  # exact up to rounding
        basis = scipy.linalg.null_space(H)
        assert basis.shape == (m + 1, 1)
        cosine = abs(basis[:, 0] @ n) / np.linalg.norm(n)
        assert cosine == pytest.approx(1.0, abs=1e-12)


def test_null_direction_of_rank_deficient_block_is_zero():
    H = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]])
    np.testing.assert_allclose(null_direction(H), 0.0, atol=1e-14)


@pytest.mark.parametrize(
    "arm_name, start", [("planar_arm", PAPER_START), ("ur5_arm", None), ("kinova_arm", KINOVA_START)]
)
def test_fast_rate_equals_reference_and_is_reactionless(arm_name, start, request, ur5_start):
    """Closed-form minors against numpy determinants; the kinova arm has continuous joints."""
    arm = request.getfixturevalue(arm_name)
    phi = ur5_start if start is None else start
    data = arm.create_data()
    rows = [r - 3 for r in arm.controlled_rows]
    for prim in enumerate_primitives(arm):
        for direction in (1, -1):
            reference = primitive_rate(arm, data, phi, prim, direction)
            rate = make_rate_function(arm, data, arm.configuration(phi), prim, direction)
            y = [phi[j] for j in prim.joints]
            fast = np.array(rate(y, y, 0.0))
            np.testing.assert_allclose(fast, reference[list(prim.joints)], atol=1e-13)
            # An RK4 stage point y + c k, away from the configuration the closure was made at.
            k = [0.3, -0.2, 0.1, 0.4][: len(y)]
            moved = phi.copy()
            moved[list(prim.joints)] += 0.5 * np.array(k)
            staged = np.array(rate(y, k, 0.5))
            np.testing.assert_allclose(staged, primitive_rate(arm, data, moved, prim, direction)[list(prim.joints)], atol=1e-12)
            assert np.linalg.norm(fast) == pytest.approx(1.0, abs=1e-14)  # unit mode
            _, H_bm = compute_base_and_coupling_inertia(arm, data, arm.configuration(phi))
            residual = H_bm[rows] @ reference
            assert np.abs(residual).max() <= 1e-12 * np.abs(H_bm).max()
            # direction +1 is +n with n the signed minors, columns in ascending order
            n = null_direction(H_bm[np.ix_(rows, prim.joints)])
            assert np.sign(reference[list(prim.joints)] @ n) == direction


def test_paper_mode_is_the_projection_of_xi(planar_arm):
    data = planar_arm.create_data()
    xi = np.array([0.0, 0.5])
    prim = enumerate_primitives(planar_arm)[0]
    rates = primitive_rate(planar_arm, data, PAPER_START, prim, 1, "paper", xi)[list(prim.joints)]
    _, H_bm = compute_base_and_coupling_inertia(planar_arm, data, planar_arm.configuration(PAPER_START))
    H_a = H_bm[2:3, list(prim.joints)]
    N = np.eye(2) - np.linalg.pinv(H_a) @ H_a  # the paper's eq. 11 projector
    np.testing.assert_allclose(rates, N @ xi, atol=1e-14)


@pytest.mark.parametrize("arm_name", ["planar_arm", "ur5_arm"])
def test_sign_is_continuous_along_a_path(arm_name, request, ur5_start):
    """Consecutive dense samples of each primitive's curve: the rate never flips."""
    arm = request.getfixturevalue(arm_name)
    start = PAPER_START if arm.n == 3 else ur5_start
    integrator = PathIntegrator(arm, start)
    for prim in integrator.primitives[:6]:
        try:
            traj = integrator.trajectory([Segment(prim.number, 1.0)])
        except SingularPrimitive:
            continue
        v = traj.joint_velocities[:, list(prim.joints)]
        v = v[np.linalg.norm(v, axis=1) > 0]  # drop the start sample, at rest before the first segment
        assert len(v) >= 100
        cosines = np.sum(v[1:] * v[:-1], axis=1)  # unit vectors, samples 0.01 rad apart
        assert cosines.min() > 0.9


MASSLESS_TAIL_URDF = PLANAR_URDF.read_text().replace(
    '<mass value="2.0"/>\n      <!-- Table I gives I = 0.5 kg m^2 about z; about y the same (slender rod), about its own axis 0.01 -->\n      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5"/>',
    "MASS",
)


def test_singular_primitive_is_reported(tmp_path):
    """Links 2 and 3 massless: joints 2 and 3 couple nothing, primitive 3 = (2, 3) is singular."""
    parts = MASSLESS_TAIL_URDF.split("MASS")
    assert len(parts) == 4  # three links
    real = '<mass value="2.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.5" iyz="0" izz="0.5"/>'
    zero = '<mass value="0.0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>'
    urdf = tmp_path / "massless.urdf"
    urdf.write_text(parts[0] + real + parts[1] + zero + parts[2] + zero + parts[3])
    arm = load_floating_arm(urdf, "ee", "z")
    data = arm.create_data()
    prim = enumerate_primitives(arm)[2]
    with pytest.raises(SingularPrimitive, match="primitive 3 is singular"):
        primitive_rate(arm, data, PAPER_START, prim)
    integrator = PathIntegrator(arm, PAPER_START)
    end = integrator.end_state([Segment(1, 0.2), Segment(3, 0.5), Segment(2, 0.3)])
    assert end.singular == 3
