"""Every registered rollout backend against an independent reference (scipy's DOP853 on the numpy rates)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, PAPER_START
from scipy.integrate import solve_ivp

from hdc_pin.exceptions import OptionError, SingularPrimitive
from hdc_pin.options import RolloutOptions
from hdc_pin.planner import plan
from hdc_pin.primitives import primitive_rate
from hdc_pin.problem import Problem
from hdc_pin.rollout import CompiledIntegrator, Segment, available_backends, compiled_available, make_rollout, resolve_backend

needs_compiled = pytest.mark.skipif(not compiled_available(), reason="the compiled backend was not built")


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
    with pytest.raises(OptionError, match="planner.backend: unknown rollout backend 'nope'; known: auto, rk4, compiled"):
        make_rollout(planar_arm, PAPER_START, RolloutOptions(backend="nope"))


# -- the compiled backend -----------------------------------------------------------------

SCENARIOS = sorted((Path(__file__).resolve().parent.parent / "scenarios").glob("*.toml"))


def test_compiled_backend_is_built():
    """The package's build step built the extension (set HDC_PIN_ALLOW_NO_EXTENSION=1 where no compiler is)."""
    if os.environ.get("HDC_PIN_ALLOW_NO_EXTENSION"):
        pytest.skip("HDC_PIN_ALLOW_NO_EXTENSION is set")
    assert compiled_available() and "compiled" in available_backends()
    assert resolve_backend("auto") == "compiled"


def _random_sequences(problem, count, rng, longest):
    codes = [c for c in problem.allowed_primitives if c != 0]
    for _ in range(count):
        k = int(rng.integers(1, 8))
        yield [Segment(int(rng.choice(codes)), float(rng.uniform(0.0, longest))) for _ in range(k)]


@needs_compiled
@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda p: p.stem)
def test_compiled_gives_the_numbers_of_rk4(scenario):
    """Same end points, limit figures, singular stops and rate-evaluation counts as the Python backend,
    at both fidelities, on every scenario's arm; and the same scans and dense samples."""
    problem = Problem.from_scenario(scenario)
    rng = np.random.default_rng(7)
    for fidelity in ("fine", "fast"):
        options = problem.rollout_for(fidelity).options
        rk4 = make_rollout(problem.arm, problem.start, options.replace(backend="rk4"), fidelity=fidelity)
        compiled = make_rollout(problem.arm, problem.start, options.replace(backend="compiled"), fidelity=fidelity)
        assert isinstance(compiled, CompiledIntegrator) and not isinstance(rk4, CompiledIntegrator)
        for segments in _random_sequences(problem, 25, rng, 3.0):
            a, b = rk4.end_state(segments), compiled.end_state(segments)
            np.testing.assert_allclose(b.joints, a.joints, rtol=0, atol=1e-12)
            assert b.singular == a.singular
            if a.singular is None:  # (rk4 does not count the evaluations of the segment that became singular)
                assert b.rate_evaluations == a.rate_evaluations
            assert b.margin == pytest.approx(a.margin, abs=1e-12)
        segments = next(_random_sequences(problem, 1, rng, 1.0))
        scan_a, scan_b = rk4.scan(problem.start, segments[0].primitive, 1.0), compiled.scan(problem.start, segments[0].primitive, 1.0)
        assert scan_a.stop == scan_b.stop
        np.testing.assert_allclose(scan_b.joints, scan_a.joints, rtol=0, atol=1e-12)
        try:
            dense_a = rk4.trajectory(segments)
        except SingularPrimitive:
            with pytest.raises(SingularPrimitive):
                compiled.trajectory(segments)
        else:
            np.testing.assert_allclose(compiled.trajectory(segments).joints, dense_a.joints, rtol=0, atol=1e-12)


@needs_compiled
def test_compiled_stops_where_rk4_stops_at_a_singular_configuration():
    """Long random sequences on the Kinova arm until some meet a singular configuration (bounded)."""
    problem = Problem.from_scenario(next(p for p in SCENARIOS if p.stem == "kinova_satellite"))
    options = problem.task.rollout
    rk4 = make_rollout(problem.arm, problem.start, options.replace(backend="rk4"))
    compiled = make_rollout(problem.arm, problem.start, options.replace(backend="compiled"))
    rng = np.random.default_rng(3)
    singular = 0
    for segments in _random_sequences(problem, 200, rng, 6.0):
        a, b = rk4.end_state(segments), compiled.end_state(segments)
        assert b.singular == a.singular
        np.testing.assert_allclose(b.joints, a.joints, rtol=0, atol=1e-12)
        singular += a.singular is not None
        if singular >= 3:
            break
    assert singular >= 3


@needs_compiled
def test_compiled_plans_the_paper_study_as_rk4():
    results = []
    for backend in ("rk4", "compiled"):
        task = Problem.from_scenario(PAPER_SCENARIO).task
        task = dataclasses.replace(task, rollout=task.rollout.replace(backend=backend))
        results.append(plan(Problem(task)))
    a, b = results
    assert (a.primitives, a.evaluations, a.reached) == (b.primitives, b.evaluations, b.reached)
    np.testing.assert_allclose(a.durations, b.durations, rtol=0, atol=1e-12)


@needs_compiled
def test_compiled_refuses_a_joint_type_it_does_not_copy(planar_arm, monkeypatch):
    from hdc_pin.rollout import compiled

    monkeypatch.setattr(compiled, "JOINT_TYPES", {k: v for k, v in compiled.JOINT_TYPES.items() if k != "JointModelRZ"})
    with pytest.raises(OptionError, match=r"planner.backend: the compiled backend does not support joint '\w+' \(JointModelRZ\)"):
        make_rollout(planar_arm, PAPER_START, RolloutOptions(backend="compiled"))
