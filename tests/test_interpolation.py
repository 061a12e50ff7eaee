"""Issue 22, item 2: what a joint_trajectory_controller's splines do to the base attitude.

The replay of a two-point linear segment is checked against a direct,
independent computation: on the planar arm the base turns about z only, so
its angle is ``theta = int_0^1 w_z(q_a + s (q_b - q_a)) ds``, with ``w_z``
from Pinocchio's centroidal momentum (``computeCentroidalMomentum``, not the
centroidal map verify uses) set to zero, integrated by adaptive quadrature.
The splines' formulas are checked on polynomials they must reproduce, the
point selection on its switches, and the commands' inputs and exit codes.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import PAPER_START, exit_2, exit_2_each
from scipy.integrate import quad

from hdc_pin.cli import main
from hdc_pin.planfile import load_plan
from hdc_pin.timing.interpolation import INTERPOLATIONS, point_indices, replay_controller, spline_states


def _base_angular_velocity_z(arm, q_joints: np.ndarray, qdot: np.ndarray) -> float:
    """w_z [rad/s] of the base for joint rates ``qdot`` at ``q_joints``, zero momentum, built column by column."""
    model, data = arm.model, arm.model.createData()
    q = arm.configuration(q_joints)

    def momentum(v: np.ndarray) -> np.ndarray:
        return np.array(pin.computeCentroidalMomentum(model, data, q, v).vector)

    columns = []
    for i in range(6):
        v = np.zeros(model.nv)
        v[i] = 1.0
        columns.append(momentum(v))
    v = np.zeros(model.nv)
    v[list(arm.v_index)] = qdot
    xi = np.linalg.solve(np.column_stack(columns), -momentum(v))
    assert abs(xi[3]) < 1e-12 and abs(xi[4]) < 1e-12  # the planar arm turns its base about z only
    return float(xi[5])


@pytest.mark.parametrize("rate", [50.0, 100.0])
def test_linear_segment_turns_the_base_as_integrated_directly(planar_arm, rate):
    q_a = PAPER_START
    q_b = PAPER_START + np.array([0.7, -0.5, 0.9])
    delta = q_b - q_a
    T = 2.0  # T * rate is a whole number of ticks
    rng = np.random.default_rng(3)
    V, A = rng.normal(size=(2, 3)), rng.normal(size=(2, 3))  # linear reads positions only: these must not matter
    # 8 Magnus substeps per tick: the last tick commands rest (the end of the trajectory), and the
    # Gauss points of 1 substep integrate that interval's rate drop to ~1e-8 rad only
    replay = replay_controller(planar_arm, np.array([0.0, T]), np.array([q_a, q_b]), V, A, "linear", rate, substeps=8)
    assert replay.time.size == int(T * rate) + 1

    def theta(s_end: float) -> float:
        value, _ = quad(lambda s: _base_angular_velocity_z(planar_arm, q_a + s * delta, delta), 0.0, s_end, epsabs=1e-15, epsrel=1e-13, limit=200)
        return value

    final = theta(1.0)
    assert abs(final) > 1e-3  # a straight chord of joint space is no primitive curve: the base turns
    assert replay.attitude_log[-1, 2] == pytest.approx(final, rel=1e-9, abs=1e-14)
    assert np.allclose(replay.attitude_log[:, :2], 0.0, atol=1e-14)
    for j in (13, 50, 77):  # along the way, at ticks j / rate (s = t / T)
        assert replay.attitude_log[j, 2] == pytest.approx(theta(replay.time[j] / T), rel=1e-9, abs=1e-14)
    grid = np.linspace(0, 1, 41)
    expected_max = max(abs(theta(s)) for s in grid[1:])
    assert replay.attitude_deviation_max == pytest.approx(expected_max, rel=1e-3)  # the max over ticks against a grid
    # the same chord with cubic splines and zero velocities at the ends stays on the chord: the same angle
    cubic = replay_controller(planar_arm, np.array([0.0, T]), np.array([q_a, q_b]), np.zeros((2, 3)), np.zeros((2, 3)), "cubic", rate, 8)
    assert cubic.attitude_log[-1, 2] == pytest.approx(final, rel=1e-9)


def test_splines_reproduce_their_polynomials():
    """Each spline reproduces a polynomial of its degree exactly from its points (position and velocity)."""
    rng = np.random.default_rng(7)
    knots = np.cumsum(rng.uniform(0.2, 1.0, size=6))
    t = np.linspace(knots[0] - 0.1, knots[-1] + 0.1, 301)
    for kind, degree in (("linear", 1), ("cubic", 3), ("quintic", 5)):
        coeffs = rng.normal(size=(degree + 1, 2))  # two joints
        poly = [np.polynomial.Polynomial(coeffs[:, j]) for j in range(2)]

        def at(x, order=0):
            return np.column_stack([p.deriv(order)(x) if order else p(x) for p in poly])

        pos, vel = spline_states(knots, at(knots), at(knots, 1), at(knots, 2), kind, t)
        inside = (t > knots[0]) & (t < knots[-1])
        assert np.allclose(pos[inside], at(t[inside]), rtol=0, atol=1e-10), kind
        assert np.allclose(vel[inside], at(t[inside], 1), rtol=0, atol=1e-9), kind
        assert np.array_equal(pos[t >= knots[-1]], np.repeat(at(knots[-1:]), np.sum(t >= knots[-1]), axis=0))
        assert np.array_equal(pos[t <= knots[0]], np.repeat(at(knots[:1]), np.sum(t <= knots[0]), axis=0))
    # a cubic spline cannot reproduce a quintic: the formulas are not all the same
    q5 = np.polynomial.Polynomial([0, 0, 0, 0, 0, 1.0])
    P, V, A = (np.column_stack([q5.deriv(o)(knots) if o else q5(knots)]) for o in range(3))
    cubic, _ = spline_states(knots, P, V, A, "cubic", t[inside])
    quintic, _ = spline_states(knots, P, V, A, "quintic", t[inside])
    assert np.allclose(quintic[:, 0], q5(t[inside]), atol=1e-9) and not np.allclose(cubic[:, 0], q5(t[inside]), atol=1e-4)


@pytest.fixture(scope="module")
def timed(tmp_path_factory) -> object:
    from conftest import PAPER_SCENARIO, PLANAR_SEGMENTS, simulate_plan

    folder = tmp_path_factory.mktemp("interp")
    unit = simulate_plan(PAPER_SCENARIO, PLANAR_SEGMENTS, folder / "unit.json")
    out = folder / "timed.json"
    assert main(["retime", str(unit), "--out", str(out)]) == 0
    return out


def test_points_keep_every_switch(timed):
    plan = load_plan(timed)
    switches = set((np.flatnonzero(np.diff(plan.segment_index)) + 1).tolist())
    assert len(switches) == len(plan.segments) - 1
    every = point_indices(plan.time, plan.segment_index, None, plan.joint_velocities)
    assert np.array_equal(every, np.arange(plan.time.size))
    previous = plan.time.size + 1
    for spacing in (0.05, 0.2, 0.5, 2.0, 100.0):
        chosen = point_indices(plan.time, plan.segment_index, spacing, plan.joint_velocities)
        assert switches | {0, plan.time.size - 1} <= set(chosen.tolist())
        assert np.all(np.diff(chosen) > 0) and chosen.size <= previous
        gaps = np.diff(plan.time[chosen])
        sample_gap = np.max(np.diff(plan.time))
        assert np.max(gaps) <= spacing + 2 * sample_gap  # nearest samples to evenly spread times
        previous = chosen.size
    assert point_indices(plan.time, plan.segment_index, 100.0, plan.joint_velocities).size == len(plan.segments) + 1


def test_verify_reports_the_controller(timed, capfd):
    base = ["verify", str(timed)]
    capfd.readouterr()
    assert main(base) == 0
    plain = json.loads(capfd.readouterr().out)
    figures = {}
    for kind in INTERPOLATIONS:
        assert main(base + ["--interpolation", kind, "--rate", "200", "--point-spacing", "0.5"]) == 0
        report = json.loads(capfd.readouterr().out)
        assert set(plain) <= set(report) and report["attitude_deviation_max"] == plain["attitude_deviation_max"]
        assert report["controller_interpolation"] == kind and report["controller_rate"] == 200.0
        assert report["controller_points"] < report["samples"] and report["non_finite"] == []
        figures[kind] = report["controller_attitude_deviation_max"]
    # chords leave the curves most; cubic and quintic depend on the recorded accelerations (one-sided at
    # the switches, docs/timing.md), so they are not ordered here
    assert figures["linear"] > 5 * max(figures["cubic"], figures["quintic"])
    assert min(figures.values()) > 100 * plain["attitude_deviation_max"]
    assert main(base + ["--interpolation", "quintic"]) == 0  # every sample, 100 Hz
    dense = json.loads(capfd.readouterr().out)
    assert dense["controller_points"] == dense["samples"] and dense["controller_attitude_deviation_max"] < figures["quintic"]
    bound = str(figures["linear"] * 0.9)
    assert main(base + ["--interpolation", "linear", "--rate", "200", "--point-spacing", "0.5", "--max-attitude-deviation", bound]) == 1
    assert main(base + ["--max-attitude-deviation", bound]) == 0  # the plan itself holds it


def test_export_chooses_the_sparsest_spacing_that_holds_the_bound(timed, tmp_path, capfd):
    counts = []
    for bound in (1e-4, 1e-5):
        out = tmp_path / f"t{bound:g}.csv"
        capfd.readouterr()
        argv = ["export", str(timed), "--format", "csv", "--out", str(out), "--interpolation", "cubic", "--max-attitude-deviation", str(bound)]
        assert main(argv) == 0
        err = capfd.readouterr().err
        assert "cubic controller at 100 Hz" in err and f"(bound {bound:g} rad)" in err
        spacing = float(err.split("point spacing ")[1].split(" s")[0])
        rows = out.read_text().count("\n") - 1
        counts.append(rows)
        assert main(["verify", str(timed), "--interpolation", "cubic", "--point-spacing", repr(spacing), "--max-attitude-deviation", str(bound)]) == 0
        report = json.loads(capfd.readouterr().out)
        assert report["controller_points"] == rows and report["controller_attitude_deviation_max"] <= bound
        assert f"attitude deviation {report['controller_attitude_deviation_max']:.3g} rad" in err
    assert counts[0] < counts[1] < load_plan(timed).time.size


def test_verify_bad_controller_options(timed, planar_plan, capfd):
    exit_2_each(capfd, ["verify", timed], [
        (["--interpolation", "spline"], "--interpolation: unknown interpolation 'spline'; known: linear, cubic, quintic"),
        (["--interpolation", "linear", "--rate", "0"], "--rate: must be a finite number > 0"),
        (["--interpolation", "linear", "--rate", "nan"], "--rate: must be a finite number > 0"),
        (["--interpolation", "linear", "--rate", "-inf"], "--rate: must be a finite number > 0"),
        (["--interpolation", "linear", "--rate", "1e12"], "controller ticks"),
        (["--interpolation", "linear", "--point-spacing", "nan"], "--point-spacing: must be a finite number > 0"),
        (["--rate", "100"], "--rate: needs --interpolation"),
        (["--point-spacing", "1"], "--point-spacing: needs --interpolation"),
    ])
    exit_2(capfd, ["verify", planar_plan, "--interpolation", "cubic"], "not timed under joint limits; run 'hdc-pin retime'")
    capfd.readouterr()
    assert main(["verify", str(planar_plan), "--interpolation", "cubic"]) == 2
    assert capfd.readouterr().out == ""  # no report printed
