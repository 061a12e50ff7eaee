"""Realisation by primitives (hdc_pin.search.track) and the planner's optimal stage (hdc_pin.search.optimal)."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, ROOT

import hdc_pin
from hdc_pin.planner import explain
from hdc_pin.problem import Problem
from hdc_pin.search.track import polish_sequence, primitive_fields, split_step, symmetric_steps, track_path
from hdc_pin.verify import replay_plan

UR5_SCENARIO = ROOT / "scenarios" / "ur5_satellite.toml"


@pytest.fixture(scope="module")
def ur5() -> Problem:
    return Problem.from_scenario(UR5_SCENARIO)


def reactionless_path(problem: Problem, codes: list[int], length: float, step: float = 0.01) -> np.ndarray:
    """Knots of the flow of the normalised sum of some primitives' fields (reactionless: a sum of null vectors), RK4."""
    rollout = problem.rollout

    def rate(phi):
        v = sum(rollout.joint_rate(phi, c) for c in codes)
        return v / np.linalg.norm(v)

    phi, knots = problem.start.copy(), [problem.start.copy()]
    for _ in range(round(length / step)):
        k1 = rate(phi)
        k2 = rate(phi + step / 2 * k1)
        k3 = rate(phi + step / 2 * k2)
        k4 = rate(phi + step * k3)
        phi = phi + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        knots.append(phi.copy())
    return np.array(knots)


def test_split_reproduces_a_reactionless_step_with_the_least_arc(ur5):
    """A sum of two primitive fields splits back into (at most) the null space's dimension of primitives,
    with no more arc than the two it was made of."""
    codes = [c for c in ur5.allowed_primitives if c != 0]
    kept, fields = primitive_fields(ur5, ur5.start, codes)
    step = 0.03 * fields[kept.index(2)] + 0.05 * fields[kept.index(-7)]
    t = split_step(fields, step)
    assert np.linalg.norm(t @ fields - step) < 1e-5 * np.linalg.norm(step)  # the arc row (weight 1 against 1e6) biases by ~arc / 1e6
    assert np.sum(t * np.linalg.norm(fields, axis=1)) <= 0.08 + 1e-6
    assert np.count_nonzero(t) <= ur5.arm.n - ur5.arm.m_b
    assert np.all(t >= 0)


def test_symmetric_composition_is_a_palindrome():
    steps = symmetric_steps([3, -1, 5], np.array([0.2, 0.5, 0.1]))
    assert [s.primitive for s in steps] == [5, 3, -1, 3, 5]
    assert [s.duration for s in steps] == pytest.approx([0.05, 0.1, 0.5, 0.1, 0.05])
    assert symmetric_steps([1, 2], np.zeros(2)) == []


@pytest.mark.parametrize("scenario, codes, length", [(PAPER_SCENARIO, [1, 2], 1.5), (UR5_SCENARIO, [1, 2, 3], 1.0)])
def test_tracking_follows_a_reactionless_path_and_the_polish_reaches_its_end(scenario, codes, length, tmp_path):
    base = Problem.from_scenario(scenario)
    knots = reactionless_path(base, codes, length)
    problem = base.with_goal(base.rollout.ee_and_base_in_world(knots[-1])[0])
    tracked = track_path(problem, knots[::10])
    assert tracked.deviation < 0.01  # rad: the symmetric steps' splitting error is halved below TUBE = 0.01
    target = 0.5 * problem.tolerance
    polished = polish_sequence(problem, tracked.segments, target=target, limit_margin=0.005)
    assert np.linalg.norm(polished.end.ee_world - problem.goal) <= target
    arc = sum(s.duration for s in polished.segments)
    assert arc <= 1.5 * length  # the primitive arc of a three-field path: measured 1.13-1.39 x its length
    doc, report = hdc_pin.write_plan(problem, tmp_path / "plan.json", [s.primitive for s in polished.segments], [s.duration for s in polished.segments])
    assert doc["result"]["status"] == "reached"
    assert report["attitude_deviation_max"] <= 1e-8  # each segment is a primitive: reactionless by construction


def test_optimal_mode_reaches_a_nearby_goal_and_records_its_stages(ur5, tmp_path):
    """+z 12 cm on the UR5: the optimiser's path is clear of the bus; the realised plan verifies."""
    goal = ur5.with_goal(ur5.rollout.ee_start_world + [0.0, 0.0, 0.12])
    result = hdc_pin.plan(goal, options=ur5.task.planner.replace(mode="optimal"))
    assert result.reached and result.mode == "optimal", explain(result, goal)
    assert set(result.stages) == {"optimiser", "realisation", "polish"}
    assert result.continuous_arc is not None and result.arc <= 1.5 * result.continuous_arc
    doc, report = hdc_pin.write_plan(goal, tmp_path / "p.json", result.primitives, result.durations, result.result_block())
    assert doc["result"]["status"] == "reached" and doc["result"]["continuous_arc"] == result.continuous_arc
    assert report["attitude_deviation_max"] <= 1e-8
    assert replay_plan(hdc_pin.load_plan(tmp_path / "p.json")).report["record_mismatches"] == []


def test_optimal_mode_says_why_it_misses(ur5):
    """+x 12 cm without clearance rows: the least-energy path is not one the primitives can realise
    (the wrist sweeps through the bus, or the realisation runs into a limit); the stage names the
    collision pair or the joint, both of this model."""
    goal = ur5.with_goal(ur5.rollout.ee_start_world + [0.12, 0.0, 0.0])
    options = ur5.task.planner.replace(mode="optimal", optimal_refinements=0, optimal_clearance=False)
    result = hdc_pin.plan(goal, options=options)
    assert not result.reached and result.mode == "optimal"
    why = explain(result, goal)
    pair = re.fullmatch(r"optimal stage: the optimised path comes closer than the collision margin between (\S+) and (\S+)", why)
    limit = re.fullmatch(r"optimal stage: the realised path comes within \d\.\d{4} rad of a limit of (\S+)", why)
    assert pair or limit, why
    if pair:
        names = {g.name for g in goal.collision_checker.geometry.geometryObjects}
        assert set(pair.groups()) <= names, why
    else:
        assert limit.group(1) in goal.arm.joint_names, why


def test_bench_configs_plans_and_verifies_random_configuration_targets(capsys):
    """``bench planner --configs``: one target of the paper's arm, the optimal mode, every column there."""
    import json

    from hdc_pin.cli import main

    argv = ["bench", "planner", "--configs", "1", "--scenario", str(PAPER_SCENARIO), "--mode", "optimal", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    (goal,) = out["goals"]
    assert goal["arm"] == "paper_planar3" and goal["mode"] == "optimal"
    assert {"reached", "arc", "continuous_arc", "segments", "stages", "attitude_deviation", "reason"} <= set(goal)
    if goal["reached"]:
        assert goal["attitude_deviation"] <= 1e-8
    assert out["summary"][0]["targets"] == 1


@pytest.mark.parametrize("flags, message", [(["--configs", "0"], "--configs: must be >= 1"), (["--configs", "2", "--spread", "-1"], "--spread: must be a finite number > 0")])
def test_bench_configs_bad_flags_exit_2(flags, message, capfd):
    from conftest import exit_2

    exit_2(capfd, ["bench", "planner", *flags], message)


def test_tracking_follows_the_path_increments_not_its_knots(ur5):
    """The optimiser's path is reactionless only at its collocation points: aiming at its knots, a
    tracking's leftover (the part no primitive moves along) grew step by step (measured on this goal:
    2.9 rad off the path, 23.5 rad of arc for a 1.36 rad path). Following the path's increments from
    where the tracking is, with the reachable part of the offset corrected, it stays close."""
    from hdc_pin.bench.configs import random_configuration_targets
    from hdc_pin.search.optimal import optimizer_for, solve_clear

    goal = ur5.with_goal(random_configuration_targets(ur5, 4, spread=0.5, seed=0)[3])
    path, _, close = solve_clear(goal, optimizer_for(goal, goal.task.planner, 16))
    assert path.success and not close
    tracked = track_path(goal, path.dense(2))
    assert tracked.deviation < 0.1
    assert sum(s.duration for s in tracked.segments) <= 1.5 * path.arc
    assert np.linalg.norm(tracked.end.ee_world - goal.goal) < 0.01  # the polish closes the rest


def test_receding_realisation_ends_near_the_goal_where_one_tracking_strays(ur5):
    """UR5 random target 1: one tracking of the optimised path strays 2 rad and ends 0.42 m off (it gives
    up); followed in 4 stretches, re-optimised from where the primitives got, it ends within 3 cm
    (measured 2.5 cm; the polish closes the rest)."""
    from hdc_pin.bench.configs import random_configuration_targets
    from hdc_pin.search.optimal import optimizer_for, solve_clear
    from hdc_pin.search.replan import follow_replanning

    goal = ur5.with_goal(random_configuration_targets(ur5, 4, spread=0.5, seed=0)[1])
    optimizer = optimizer_for(goal, goal.task.planner, 16)
    path, held, _ = solve_clear(goal, optimizer)
    assert path.success
    max_arc = 3 * path.arc + 1
    once = track_path(goal, path.dense(2), max_arc=max_arc)

    def resolve(phi, guess):
        renewed = solve_clear(goal, optimizer, start=phi, guess=guess, held=held)[0]
        assert renewed.success
        np.testing.assert_allclose(renewed.joints[0], phi)
        return renewed.dense(2)

    receding = follow_replanning(goal, path.dense(2), resolve, stretches=4, max_arc=max_arc)
    missed_once = np.linalg.norm(once.end.ee_world - goal.goal)
    missed = np.linalg.norm(receding.end.ee_world - goal.goal)
    assert not receding.gave_up and missed < 0.03 and missed < 0.2 * missed_once, (missed, missed_once)
    assert replay_plan_of(goal, receding.segments) <= 1e-8


def replay_plan_of(problem, segments) -> float:
    """verify's attitude deviation of a sequence written as a plan file [rad]."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        _, report = hdc_pin.write_plan(problem, Path(tmp) / "p.json", [s.primitive for s in segments], [s.duration for s in segments])
    return report["attitude_deviation_max"]


def test_sensitivity_columns_from_a_first_segment(ur5):
    """The polish's window: the columns from ``first`` on are the full Jacobian's, the earlier ones zero."""
    from hdc_pin.rollout import Segment
    from hdc_pin.search.track import _Sensitivity

    codes, x = [1, -4, 7, 2, -9, 3], np.array([0.2, 0.1, 0.3, 0.15, 0.1, 0.2])
    sensitivity = _Sensitivity(ur5, 1e-7)
    full, tail = sensitivity(codes, x), sensitivity(codes, x, first=3)
    np.testing.assert_array_equal(tail[:, 3:], full[:, 3:])
    assert not tail[:, :3].any() and np.abs(full[:, :3]).max() > 1e-3
    moved = ur5.rollout.end_state([Segment(c, t + (1e-6 if k == 4 else 0.0)) for k, (c, t) in enumerate(zip(codes, x))]).ee_world
    np.testing.assert_allclose((moved - ur5.rollout.end_state([Segment(c, t) for c, t in zip(codes, x)]).ee_world) / 1e-6, full[:, 4], atol=1e-4)


def test_an_elastic_re_solve_leaves_the_collisions_a_hard_one_cannot(ur5):
    """A UR5 goal 5 cm away whose least-energy path sweeps the arm through the bus and itself (13
    pairs): with their clearance rows held, IPOPT cannot leave the collisions from that path
    (measured: Infeasible_Problem_Detected after 320 iterations); elastic, the same re-solve starts
    feasible, pushes the slack to 0 and ends clear on the real geometry."""
    from hdc_pin.search.optimal import colliding_pairs, optimizer_for

    rng = np.random.default_rng(7)
    u = rng.normal(size=3)
    goal = ur5.with_goal(ur5.rollout.ee_start_world + 0.05 * u / np.linalg.norm(u))
    optimizer = optimizer_for(goal, goal.task.planner, 16)
    free = optimizer.solve(goal.start, goal.goal, active_pairs=())
    close = colliding_pairs(goal, free.dense(8))
    assert free.success and len(close) >= 5
    hard = optimizer.solve(goal.start, goal.goal, guess=free, active_pairs=close)
    assert not hard.success and hard.violation > 1e-3, hard.failure()
    elastic = optimizer.solve(goal.start, goal.goal, guess=free, active_pairs=close, elastic=True)
    assert elastic.success and elastic.violation <= 1e-8, elastic.failure()
    assert elastic.goal_error <= 1e-6 and not colliding_pairs(goal, elastic.dense(8))


def test_an_elastic_solve_short_of_its_clearance_says_by_how_much():
    """HermitePath.failure: IPOPT converged but the elastic slack is left (the held clearance rows short)
    reads as that, not as IPOPT's status alone; any other miss keeps the status and the violation."""
    from hdc_pin.optimal.hermite import HermitePath

    joints = rates = np.zeros((3, 6))
    short = HermitePath(False, joints, rates, 1.0, "Solve_Succeeded", 40, 0.2, goal_error=0.0, violation=0.013, slack=0.013)
    assert "held clearance rows 0.013 m short" in short.failure() and "elastic" in short.failure()
    infeasible = HermitePath(False, joints, rates, 1.0, "Infeasible_Problem_Detected", 40, 0.2, goal_error=0.0, violation=0.59)
    assert infeasible.failure().startswith("Infeasible_Problem_Detected; largest constraint violation 0.59")


def test_the_damped_polish_alone_closes_a_sequence_that_ends_short(ur5):
    """With no Gauss-Newton step (``iterations=0``), the damped steps on a Broyden-updated Jacobian
    (``damped=True``) bring a tracked UR5 sequence whose goal is 5 mm beyond its end onto the goal,
    within the limits' margin, and every segment stays a primitive's (verify: reactionless)."""
    knots = reactionless_path(ur5, [1, 2, 3], 1.0)
    end = ur5.rollout.ee_and_base_in_world(knots[-1])[0]
    tracked = track_path(ur5.with_goal(end), knots[::10])
    problem = ur5.with_goal(tracked.end.ee_world + np.array([0.003, -0.003, 0.0025]))
    target = 0.5 * problem.tolerance
    stalled = polish_sequence(problem, tracked.segments, target=target, limit_margin=0.005, iterations=0)
    assert np.linalg.norm(stalled.end.ee_world - problem.goal) > 4e-3  # nothing moved without the damped steps
    polished = polish_sequence(problem, tracked.segments, target=target, limit_margin=0.005, iterations=0, damped=True)
    assert np.linalg.norm(polished.end.ee_world - problem.goal) <= target
    assert polished.end.margin >= 0.005
    assert polished.damped_steps > 0 and replay_plan_of(problem, polished.segments) <= 1e-8


def test_the_polish_moves_a_sequence_to_a_joint_goal(ur5):
    """A joint goal: Gauss-Newton on the joints' residual (n,) in the durations (the terminal
    sensitivity the identity) brings a 12-segment UR5 sequence onto joints it misses by up to
    0.03 rad, which need bracket motion (3 of the 6 directions are not reactionless there); every
    segment stays a primitive's (verify: reactionless)."""
    from hdc_pin.rollout import Segment
    from hdc_pin.search.track import PolishGoal

    codes = [1, -4, 7, 2, -9, 3, 5, -2, 8, -6, 4, 11]
    x = np.array([0.2, 0.1, 0.3, 0.15, 0.1, 0.2, 0.12, 0.18, 0.1, 0.25, 0.14, 0.2])
    moved = x + 0.03 * np.sin(np.arange(12.0))
    goal_joints = ur5.rollout.end_state([Segment(c, t) for c, t in zip(codes, moved)]).joints
    problem = ur5.with_joint_goal(goal_joints.tolist())
    segments = [Segment(c, t) for c, t in zip(codes, x)]
    before = PolishGoal.of(problem).error(ur5.rollout.end_state(segments))
    assert before > 0.01
    target = 1e-5  # rad
    polished = polish_sequence(problem, segments, target=target, limit_margin=0.005)
    assert np.max(np.abs(polished.end.joints - goal_joints)) <= target
    assert replay_plan_of(problem, polished.segments) <= 1e-8
    late = polish_sequence(problem, segments, target=target, limit_margin=0.005, damped=True, deadline=time.perf_counter() - 1.0)
    assert [s.duration for s in late.segments] == list(x) and late.damped_steps == 0  # past the deadline: no step taken


def test_a_point_solve_falls_back_to_the_penalty_from_rest_where_the_line_fails():
    """solve_point: the line's path where it converges; else the penalised solves of growing weight from
    rest, each from the last, then the goal fixed from the last of them; the line's miss if that fails too."""
    from types import SimpleNamespace

    from hdc_pin.search.optimal import POINT_PENALTIES, solve_point

    class Recording:
        def __init__(self, line_converges: bool, fixed_converges: bool = True):
            self.calls, self.line, self.fixed = [], line_converges, fixed_converges

        def solve(self, start, goal, guess=None, active_pairs=None, penalty=0.0, deadline=None):
            self.calls.append((guess, penalty, active_pairs))
            converged = self.line if len(self.calls) == 1 else (penalty == 0 and self.fixed)
            return SimpleNamespace(success=converged, name=len(self.calls))

    start, goal = np.zeros(6), np.ones(3)
    assert solve_point(easy := Recording(True), start, goal, held={3}).name == 1 and len(easy.calls) == 1
    hard = Recording(False)
    path = solve_point(hard, start, goal, held={3})
    assert [c[1] for c in hard.calls] == [0.0, *POINT_PENALTIES, 0.0] and path.success
    assert hard.calls[1][0] is None and all(hard.calls[k + 1][0].name == k + 1 for k in range(1, len(hard.calls) - 1))
    assert all(c[2] == {3} for c in hard.calls)
    assert solve_point(Recording(False, fixed_converges=False), start, goal).name == 1  # the line's miss, with its evidence


def test_a_joint_goal_that_cannot_leave_a_collision_is_pulled_from_rest_again_with_the_pairs_held(monkeypatch):
    """solve_clear on a joint goal: the penalised solves from rest, the knot fixed; the pairs found too close
    held from that path, then elastic from it; where both fail, the penalised solves from rest again with the
    pairs held (rest is clear where the start is) and the knot fixed from them, never the straight line."""
    from types import SimpleNamespace

    from hdc_pin.search import optimal

    class Recording:
        has_clearance = True

        def __init__(self):
            self.calls = []

        def solve(self, start, goal, guess=None, active_pairs=None, goal_joints=None, penalty=0.0, elastic=False, deadline=None):
            self.calls.append(SimpleNamespace(guess=guess, penalty=penalty, pairs=set(active_pairs), elastic=elastic))
            held_from_colliding = bool(active_pairs) and guess is not None and guess.name == 3
            status = "Infeasible_Problem_Detected" if held_from_colliding else "Solve_Succeeded"
            return SimpleNamespace(success=not held_from_colliding, status=status, name=len(self.calls), dense=lambda k, n=len(self.calls): n)

    monkeypatch.setattr(optimal, "colliding_pairs", lambda problem, path: {2} if path == 3 else set())
    problem = SimpleNamespace(start=np.zeros(6), goal=np.ones(3), goal_joints=np.full(6, 0.3))
    recording = Recording()
    path, held, close = optimal.solve_clear(problem, recording)
    calls = recording.calls
    assert [c.penalty for c in calls] == [*optimal.JOINT_PENALTIES, 0.0, 0.0, 0.0, *optimal.JOINT_PENALTIES, 0.0]
    assert [c.elastic for c in calls] == [False, False, False, False, True, False, False, False]
    assert calls[5].guess is None and calls[5].pairs == {2} and calls[7].guess.name == 7
    assert path.success and path.name == 8 and held == {2} and close == set()


def test_a_miss_names_the_least_reactionless_direction_when_the_error_lies_along_it():
    """bracket_evidence: J N's least singular direction at the last knot, named only when it is near singular
    and most of the error left lies along it."""
    from types import SimpleNamespace

    from hdc_pin.search.optimal import bracket_evidence

    # 4 joints, the held row moves only joint 4: the reactionless rates are joints 1-3, which move the end
    # effector along x, y and (1e-4 m/rad only) z
    chain = SimpleNamespace(
        r_value=lambda phi: np.zeros(3),
        coupling=lambda phi: np.array([[0.0, 0.0, 0.0, 2.0]]),
        jacobian=lambda phi: np.array([[1.0, 0, 0, 0.3], [0, 0.8, 0, 0], [0, 0, 1e-4, 1.0]]),
    )
    optimizer = SimpleNamespace(chain=chain, com=lambda phi: np.zeros(3))
    path = SimpleNamespace(joints=np.zeros((3, 4)), violation=0.0)

    def evidence(goal, goal_joints=None):
        problem = SimpleNamespace(goal=np.asarray(goal, float), start=np.zeros(4), goal_joints=goal_joints)
        return bracket_evidence(problem, optimizer, path)

    text = evidence([0.01, 0.0, 0.05])
    assert "98% of the error left" in text and "singular value 0.0001 m/rad against 1" in text and "bracket motion" in text
    assert evidence([0.01, 0.0, 0.05], goal_joints=np.ones(4)) == ""  # a joint goal's last knot is its goal
    assert evidence([0.05, 0.0, 0.01]) == ""  # mostly along x, which the reactionless rates reach
    assert evidence([0.0, 0.0, 0.0]) == ""
    path.violation = 0.5  # the largest violation is another row's: the goal's error is not the miss
    assert evidence([0.01, 0.0, 0.05]) == ""
    path.violation = 0.06
    assert evidence([0.01, 0.0, 0.05]) == text
    chain.jacobian = lambda phi: np.array([[1.0, 0, 0, 0], [0, 0.8, 0, 0], [0, 0, 0.5, 0]])
    assert evidence([0.0, 0.0, 0.05]) == ""  # z reachable at first order: no evidence
