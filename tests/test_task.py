"""The planning task: plain data that pickles, built from a file or in Python; one option path."""

from __future__ import annotations

import multiprocessing
import pickle
import re
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, PLANAR_URDF, ROOT, scenario_variant

import hdc_pin
from hdc_pin.cli import main
from hdc_pin.options import PLANNER_TABLE, CollisionOptions, PlannerOptions, RolloutOptions, SearchSpace
from hdc_pin.planner import plan, plan_task
from hdc_pin.problem import Problem
from hdc_pin.scenario import load_task
from hdc_pin.task import Goal, PlanningTask

GOALS = [(1.2, 0.6, 0.0), (0.8, 1.3, 0.0)]


def test_task_pickles_and_rebuilds_the_same_problem():
    task = load_task(PAPER_SCENARIO)
    again = pickle.loads(pickle.dumps(task))
    assert again == task
    problem = Problem(again)
    assert problem.task == task
    rebuilt = pickle.loads(pickle.dumps(problem))  # a problem travels as its task
    assert isinstance(rebuilt, Problem) and rebuilt.task == task and rebuilt.arm is not problem.arm
    np.testing.assert_array_equal(rebuilt.goal, problem.goal)


def _plan_goal(task: PlanningTask, goal) -> tuple:
    result = plan_task(task.with_goal(goal))
    return result.reached, result.primitives, result.durations, result.evaluations


def test_worker_processes_plan_like_the_parent():
    """Two goals planned in spawned worker processes from the pickled task: the same plans as in-process."""
    task = load_task(PAPER_SCENARIO)
    here = [_plan_goal(task, goal) for goal in GOALS]
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        there = list(pool.map(_plan_goal, [task] * len(GOALS), GOALS))
    assert there == here
    assert all(reached for reached, *_ in here)


def test_with_goal_shares_the_model_and_plans_like_a_new_problem():
    problem = Problem.from_scenario(PAPER_SCENARIO)
    other = problem.with_goal(GOALS[0])
    assert other.arm is problem.arm and other.rollout is problem.rollout and other.collision_checker is problem.collision_checker
    np.testing.assert_array_equal(other.goal, GOALS[0])
    np.testing.assert_array_equal(problem.goal, [1.0, 1.0, 0.0])  # the original keeps its goal
    fresh = Problem.from_scenario(PAPER_SCENARIO, target=GOALS[0])
    a, b = plan(other), plan(fresh)
    assert (a.primitives, a.durations, a.evaluations) == (b.primitives, b.durations, b.evaluations)


def test_task_in_python_without_any_file_matches_the_scenario():
    """The paper study as a task made in Python, its URDF as text: the same problem as the scenario's."""
    from_file = load_task(PAPER_SCENARIO)
    robot = hdc_pin.RobotSpec(
        urdf_text=PLANAR_URDF.read_text(),
        end_effector="ee",
        controlled_axes="z",
        joint_limits=((np.radians(-150), np.radians(150)),),
    )
    task = PlanningTask(
        robot=robot,
        goal=Goal(position=(1.0, 1.0, 0.0)),
        start=tuple(np.radians([15.0, 15.0, -25.0])),
        space=SearchSpace(primitives=(1, 2, 3), max_duration=6.0, initial_primitives=(0,) * 10, initial_durations=(6.0,) * 10),
    )
    assert task.space == from_file.space and task.rollout == from_file.rollout and task.planner == from_file.planner
    a, b = plan(Problem(task)), plan(Problem(from_file))
    assert a.reached and (a.primitives, a.durations) == (b.primitives, b.durations)


def test_explicit_options_win_and_keyword_values_replace_fields():
    problem = Problem.from_scenario(ROOT / "scenarios" / "ur5_satellite.toml")
    assert problem.task.planner.max_evaluations == 20000  # the scenario's
    far = problem.with_goal(problem.rollout.ee_start_world + [0.0, 0.0, -0.5])
    result = plan(far, options=PlannerOptions(seed=5, max_evaluations=40))
    assert result.seed == 5 and result.evaluations <= 40
    result = plan(far, max_evaluations=30)  # the scenario's options, one field replaced
    assert result.seed == problem.task.planner.seed and result.evaluations <= 30


@pytest.mark.parametrize(
    "make, key",
    [
        (lambda: RolloutOptions(step=-1.0), "planner.step"),
        (lambda: RolloutOptions(rate_mode="fast"), "planner.rate_mode"),
        (lambda: RolloutOptions(rate_mode="paper"), "planner.xi"),
        (lambda: SearchSpace(segments=0), "planner.segments"),
        (lambda: CollisionOptions(collision_margin=float("nan")), "planner.collision_margin"),
        (lambda: PlannerOptions(restart_share=1.5), "planner.restart_share"),
        (lambda: PlannerOptions(max_evaluations=True), "planner.max_evaluations"),
    ],
)
def test_a_bad_option_names_its_key(make, key):
    with pytest.raises(hdc_pin.OptionError, match=re.escape(key) + ":"):
        make()


def test_scenario_keys_reach_the_plan_file_under_the_same_name(tmp_path):
    """planner.step in the scenario is rollout.step in the plan file (one name from TOML to plan file)."""
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{'rate_mode = "unit"': 'rate_mode = "unit"\nstep = 0.05'})
    out = tmp_path / "plan.json"
    assert main(["plan", str(scenario), "--out", str(out), "--quiet"]) == 0
    rollout = hdc_pin.load_plan(out).data["rollout"]
    assert rollout["step"] == 0.05 and set(RolloutOptions().to_dict()) <= set(rollout)


def test_every_option_is_documented():
    """docs/formats.md lists every [planner] key with its default."""
    text = (ROOT / "docs" / "formats.md").read_text()
    for cls in PLANNER_TABLE:
        defaults = cls()
        for name, key in cls.keys().items():
            row = next((line for line in text.splitlines() if line.startswith(f"| `{key.split('.')[-1]}` ")), None)
            assert row is not None, key
            default = getattr(defaults, name)
            shown = "none" if default is None else str(default).lower()
            assert shown in row.lower(), (key, default, row)
