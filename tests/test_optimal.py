"""The reactionless trajectory optimiser (hdc_pin.optimal): symbolic chain, collocation, realisation, primitives."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from hdc_pin.exceptions import ModelError, OptionError
from hdc_pin.model import FloatingArm, ee_and_com_in_base
from hdc_pin.momentum import compute_base_and_coupling_inertia, solve_base_twist
from hdc_pin.optimal.collocation import ReactionlessOptimizer
from hdc_pin.optimal.decompose import decompose_rate, primitive_null_vectors
from hdc_pin.optimal.realise import attitude_deviation, realise
from hdc_pin.optimal.symbolic import symbolic_arm
from hdc_pin.problem import Problem

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ["paper_planar3", "ur5_satellite", "panda_satellite", "kinova_satellite"]


@pytest.fixture(scope="module")
def problems() -> dict[str, Problem]:
    return {name: Problem.from_scenario(ROOT / "scenarios" / f"{name}.toml") for name in SCENARIOS}


@pytest.fixture(scope="module")
def planar_solution(problems):
    """The planar paper arm, its optimiser and the optimised path to (1, 1, 0)."""
    problem = problems["paper_planar3"]
    optimizer = ReactionlessOptimizer(problem.arm, intervals=16)
    path = optimizer.solve(problem.start, problem.goal, guesses=("rest", "line", "ik:0"))
    return problem, optimizer, path


def _random_joints(arm: FloatingArm, rng: np.random.Generator) -> np.ndarray:
    lo = np.where(np.isfinite(arm.lower), arm.lower, -math.pi)
    hi = np.where(np.isfinite(arm.upper), arm.upper, math.pi)
    return rng.uniform(lo, hi)


@pytest.mark.parametrize("name", SCENARIOS)
def test_symbolic_chain_matches_pinocchio(problems, name):
    arm = problems[name].arm
    chain = symbolic_arm(arm)
    data = arm.create_data()
    rng = np.random.default_rng(3)
    for _ in range(10):
        phi = _random_joints(arm, rng)
        q = arm.configuration(phi)
        ee, com = ee_and_com_in_base(arm, data, q)
        _, H_bm = compute_base_and_coupling_inertia(arm, data, q)
        assert np.allclose(chain.r_value(phi), ee - com, rtol=0, atol=1e-12)
        assert np.allclose(chain.coupling(phi, held=False), H_bm, rtol=0, atol=1e-12 * max(1.0, np.abs(H_bm).max()))
        rows = [r - 3 for r in arm.controlled_rows]
        assert np.allclose(chain.coupling(phi), H_bm[rows], rtol=0, atol=1e-12 * max(1.0, np.abs(H_bm).max()))
        # the Jacobian of r against central differences
        J = chain.jacobian(phi)
        e = 1e-6
        fd = np.column_stack([(chain.r_value(phi + e * u) - chain.r_value(phi - e * u)) / (2 * e) for u in np.eye(arm.n)])
        assert np.allclose(J, fd, atol=1e-8)


def test_symbolic_chain_refuses_spherical_joint(problems):
    model = pin.Model()
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(base, pin.Inertia.FromBox(10.0, 1, 1, 1), pin.SE3.Identity())
    ball = model.addJoint(base, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(ball, pin.Inertia.FromBox(1.0, 0.1, 0.1, 0.5), pin.SE3.Identity())
    model.addFrame(pin.Frame("ee", ball, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    planar = problems["paper_planar3"].arm
    arm = FloatingArm(
        model=model, urdf_path=None, end_effector="ee", ee_frame_id=model.getFrameId("ee"), joint_names=("ball",),
        q_index=(7,), v_index=(6,), continuous=(False,), lower=np.array([-1.0]), upper=np.array([1.0]),
        controlled_axes="z", q_reference=pin.neutral(model),
    )
    with pytest.raises(ModelError, match="JointModelSpherical"):
        symbolic_arm(arm)
    with pytest.raises(OptionError):
        ReactionlessOptimizer(planar, objective="time")


def test_optimiser_reaches_the_paper_goal_reactionless(planar_solution):
    problem, _, path = planar_solution
    arm = problem.arm
    assert path.success, path.attempts
    assert path.joints.shape == (17, arm.n) and np.allclose(path.joints[0], problem.start)
    data = arm.create_data()
    ee, com = ee_and_com_in_base(arm, data, arm.configuration(path.joints[-1]))
    c0 = ee_and_com_in_base(arm, data, arm.configuration(path.joints[0]))[1]
    assert np.linalg.norm(c0 + ee - com - problem.goal) <= 1e-6
    assert path.goal_error <= 1e-6
    # reactionless at every collocation point (the interval midpoints for degree 1), by Pinocchio
    for k in range(len(path.joints) - 1):
        mid = path.interior[k, 0]
        rate = (path.joints[k + 1] - path.joints[k]) / (path.times[k + 1] - path.times[k])
        _, H = compute_base_and_coupling_inertia(arm, data, arm.configuration(mid))
        assert abs(H[2] @ rate) <= 1e-8 * np.linalg.norm(H[2]) * max(1.0, np.linalg.norm(rate))
    assert np.all(path.joints >= arm.lower) and np.all(path.joints <= arm.upper)
    assert path.arc > np.linalg.norm(path.joints[-1] - path.joints[0])


def test_realisation_is_reactionless_by_an_independent_integration(planar_solution):
    problem, optimizer, path = planar_solution
    arm = problem.arm
    real = realise(arm, path, problem.goal, chain=optimizer.chain, steps=16, jacobian_steps=4)
    assert real.ee_error <= 1e-4 and real.max_gap <= 1e-8
    check = attitude_deviation(arm, real.pieces)
    assert check.max_deviation <= 1e-6
    # a second, cruder check: midpoint rates of the samples through solve_base_twist, rotations composed
    data, R = arm.create_data(), np.eye(3)
    for piece in real.pieces:
        for i in range(len(piece.times) - 1):
            dt = piece.times[i + 1] - piece.times[i]
            mid = 0.5 * (piece.joints[i] + piece.joints[i + 1])
            w = solve_base_twist(arm, data, arm.configuration(mid), (piece.joints[i + 1] - piece.joints[i]) / dt)[3:]
            R = R @ pin.exp3(w * dt)
    assert np.linalg.norm(pin.log3(R)) <= 1e-5
    # the optimiser's own straight-line path is not exactly reactionless; the realised one is
    assert real.reactionless_residual <= 1e-9


def test_primitive_null_vectors_and_decomposition(problems):
    rng = np.random.default_rng(5)
    for name in ("paper_planar3", "ur5_satellite", "panda_satellite"):
        arm = problems[name].arm
        data = arm.create_data()
        rows = [r - 3 for r in arm.controlled_rows]
        _, H = compute_base_and_coupling_inertia(arm, data, arm.configuration(_random_joints(arm, rng)))
        H = H[rows]
        vectors = primitive_null_vectors(H)
        subsets = list(itertools.combinations(range(arm.n), arm.m_b + 1))
        assert vectors.shape == (len(subsets), arm.n)
        for a, subset in enumerate(subsets):
            outside = [j for j in range(arm.n) if j not in subset]
            assert np.all(vectors[a, outside] == 0.0)
            assert np.allclose(H @ vectors[a], 0.0, atol=1e-10 * np.abs(H).max() ** (arm.m_b + 1))
        # a random reactionless rate
        _, _, Vt = np.linalg.svd(H)
        qdot = Vt[arm.m_b :].T @ rng.normal(size=arm.n - arm.m_b)
        result = decompose_rate(H, qdot)
        assert np.allclose(result.coefficients @ vectors, qdot, atol=1e-9)
        assert result.primitive_speed >= np.linalg.norm(qdot) - 1e-12
        assert result.residual <= 1e-9 and result.projection_residual <= 1e-12
        # a single primitive's own direction costs exactly its length
        single = decompose_rate(H, vectors[0])
        assert single.primitive_speed == pytest.approx(np.linalg.norm(vectors[0]), rel=1e-7)
    # planar (m_b = 1): n_a on joints (i, j) is (H_j, -H_i)
    assert np.allclose(primitive_null_vectors(np.array([[1.0, 2.0, 3.0]])), [[2, -1, 0], [3, 0, -1], [0, 3, -2]])


def test_primitive_arc_is_the_l1_minimum_by_enumeration(problems):
    """The LP's value equals the best exact combination of n - m_b primitives (a basic solution), by brute force."""
    arm = problems["ur5_satellite"].arm
    data, rng = arm.create_data(), np.random.default_rng(11)
    for _ in range(3):
        _, H = compute_base_and_coupling_inertia(arm, data, arm.configuration(_random_joints(arm, rng)))
        _, _, Vt = np.linalg.svd(H)
        qdot = Vt[3:].T @ rng.normal(size=3)
        vectors = primitive_null_vectors(H)
        units = vectors / np.linalg.norm(vectors, axis=1)[:, None]
        best = math.inf
        for subset in itertools.combinations(range(len(units)), arm.n - 3):
            basis = units[list(subset)].T
            b, *_ = np.linalg.lstsq(basis, qdot, rcond=None)
            if np.linalg.norm(basis @ b - qdot) <= 1e-9 and np.linalg.cond(basis) < 1e8:
                best = min(best, float(np.abs(b).sum()))
        assert decompose_rate(H, qdot).primitive_speed == pytest.approx(best, rel=1e-7)
