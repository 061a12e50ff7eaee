"""``hdc-pin bench planner --configs N``: random-configuration targets on the scenario arms and on arms no scenario names.

A target is the end effector of a random joint configuration within
``+-spread`` rad of the start (inside the joint limits by ``2 * limit_margin``
and clear of collisions by the collision margin): the physics can reach it,
so a miss is the planner's. Every plan is written and replayed
independently (:func:`hdc_pin.verify.replay_plan`). One row per target:
reached, mode, arc, segments, evaluations, the planner's wall time and its
split by stage, verify's attitude deviation and closest approach, and the
arc of the trajectory optimiser's continuous path to the same goal (the
optimal stage's, or the optimiser alone where the stage did not run; it
ignores collisions, so it is a lower bound only where that path is clear).

The extra arms (:data:`EXTRA_ARMS`) are example-robot-data arms that load
and that no scenario uses, each on a 400 kg, 1 m bus mounted on its top
face (the Talos arm on a 0.3 m post), all three attitude axes held.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..planfile.write import write_plan
from ..planner import plan
from ..problem import Problem
from ..robot import Bus, RobotSpec
from ..scenario import load_task
from ..search.pose import pose_jacobian
from ..task import Goal, PlanningTask
from . import SCENARIOS
from .sweep import continuous_arc, fmt, summary_columns, verified_row

#: The scenario arms of the benchmark (every spatial scenario).
SCENARIO_ARMS = tuple(SCENARIOS / f"{name}_satellite.toml" for name in ("ur5", "panda", "kinova"))
#: The bus of the extra arms: 400 kg, a 1 m cube.
EXTRA_BUS_MASS, EXTRA_BUS_SIZE = 400.0, (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class ExtraArm:
    """An example-robot-data arm no scenario uses: its name, end-effector frame, start [rad], planned
    joints (None: all) and the height of its mount above the bus centre [m] (0.5: on the top face)."""

    name: str
    end_effector: str
    start: tuple[float, ...]
    joints: tuple[str, ...] | None = None
    mount_z: float = 0.5

    def task(self) -> PlanningTask:
        bus = Bus(mass=EXTRA_BUS_MASS, size=EXTRA_BUS_SIZE, mount_xyz=(0.0, 0.0, self.mount_z))
        robot = RobotSpec(arm=self.name, end_effector=self.end_effector, base=bus, controlled_axes="xyz", joints=self.joints)
        return PlanningTask(robot=robot, goal=Goal(offset=(0.0, 0.0, 0.0)), start=self.start)


#: Arms no scenario names (documented in docs/benchmarks.md). Each start is the best of 400
#: random collision-free configurations 0.6 rad inside the limits by the smallest singular
#: value of ``J* N`` (the end-effector Jacobian on the reactionless null space): where it is
#: near zero the end effector has a direction that only bracket motion reaches. The Bravo's is
#: the best of those also 2 cm clear on every pair whose distance changes with the joints (its
#: first pick had link5 0.6 mm outside the collision margin of the bus: most motions collided).
EXTRA_ARMS = (
    ExtraArm("ur10", "tool0", (0.86, -0.89, 1.93, -1.88, -2.16, -0.53)),
    ExtraArm("xarm7", "link_eef", (-1.06, 0.58, 0.93, 0.46, -0.9, 2.02, 0.78)),
    ExtraArm("z1", "gripperStator", (1.59, 0.88, -2.22, -0.6, -0.03, -1.14), joints=("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")),
    ExtraArm("bravo7_no_ee", "end_effector_ball", (2.44, 1.97, 2.0, 2.42, 0.96, 2.03)),
    ExtraArm("talos_arm", "gripper_left_motor_single_link", (0.82, 1.66, -1.29, 1.17, -0.53, -0.09),
             joints=("arm_left_2_joint", "arm_left_3_joint", "arm_left_4_joint", "arm_left_5_joint", "arm_left_6_joint", "arm_left_7_joint"),
             mount_z=0.8),  # its shoulder link hangs below the mount: on a 0.3 m post
)  # fmt: skip


def random_configurations(problem: Problem, count: int, spread: float = 0.5, seed: int = 0, tries: int = 10000) -> list[np.ndarray]:
    """``count`` random joint configurations (n,) [rad] within ``+-spread`` rad of the start.

    Each configuration is kept when it lies ``2 * planner.limit_margin``
    inside the joint limits and its bodies are clear by the collision margin
    (:meth:`~hdc_pin.problem.Problem.collides`).
    """
    rng = np.random.default_rng(seed)
    arm, margin = problem.arm, 2 * problem.task.planner.limit_margin
    found: list[np.ndarray] = []
    for _ in range(tries):
        if len(found) == count:
            break
        phi = problem.start + rng.uniform(-spread, spread, size=arm.n)
        if np.any(arm.limit_margin(phi) < margin) or problem.collides(phi):
            continue
        found.append(phi)
    return found


def random_configuration_targets(problem: Problem, count: int, spread: float = 0.5, seed: int = 0, tries: int = 10000) -> list[np.ndarray]:
    """End effectors (world frame [m]) of :func:`random_configurations`."""
    return [problem.rollout.ee_and_base_in_world(phi)[0] for phi in random_configurations(problem, count, spread, seed, tries)]


#: The goal kinds of ``bench planner --configs --goal-kind``: the configuration's end-effector point,
#: the configuration itself, or its end-effector pose (point and frame orientation).
GOAL_KINDS = ("position", "joints", "pose")


def extra_arm_problems() -> list[tuple[str, Problem]]:
    """``(name, problem)`` of :data:`EXTRA_ARMS`."""
    return [(extra.name, Problem(extra.task())) for extra in EXTRA_ARMS]


def arm_problems(scenarios: Sequence[str | Path] = SCENARIO_ARMS, include_extra: bool = True) -> list[tuple[str, Problem]]:
    """``(name, problem)`` of the benchmark arms: the scenarios' (by file stem), then :data:`EXTRA_ARMS`."""
    out = [(Path(path).stem, Problem(load_task(path))) for path in scenarios]
    return out + (extra_arm_problems() if include_extra else [])


def bench_configs(
    count: int,
    *,
    spread: float = 0.5,
    budget: int | None = None,
    seed: int = 0,
    arms: list[tuple[str, Problem]] | None = None,
    progress: Callable[[dict], None] | None = None,
    changes: dict | None = None,
    goal_kind: str = "position",
) -> list[dict]:
    """Plan ``count`` random-configuration targets per arm with each arm's planner options (``budget``
    and ``changes`` replacing fields), verify each plan. ``goal_kind = "joints"``: the configurations
    themselves are the goals (joint goals, ``goal.joint_tolerance`` of the arm's task), a row then also
    has ``joint_error`` (verify's, [rad]); ``"pose"``: their end-effector poses (``goal.orientation_tolerance``),
    a row then also has ``orientation_error`` (verify's, [rad])."""
    if goal_kind not in GOAL_KINDS:
        raise ValueError(f"goal_kind must be one of {GOAL_KINDS}, got {goal_kind!r}")
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name, problem in arms if arms is not None else arm_problems():
            options = problem.task.planner.replace(**(changes or {}))
            if budget is not None:
                options = options.replace(max_evaluations=budget)
            for k, phi in enumerate(random_configurations(problem, count, spread, seed)):
                target = problem.rollout.ee_and_base_in_world(phi)[0]
                if goal_kind == "joints":
                    goal = problem.with_joint_goal(phi.tolist())
                elif goal_kind == "pose":
                    goal = problem.with_goal(target, orientation_xyzw=_frame_quaternion(problem, phi))
                else:
                    goal = problem.with_goal(target)
                result = plan(goal, seed=seed, options=options)
                _, report = write_plan(goal, Path(folder) / f"{name}_{k}.json", result.primitives, result.durations, continuous=result.continuous)
                row = {
                    "arm": name,
                    "target": k,
                    "distance": float(np.linalg.norm(target - problem.rollout.ee_start_world)),
                    **verified_row(result, report, goal),
                    "continuous_arc": continuous_arc(result, goal, options),
                    "stages": dict(result.stages),
                    **({"joint_error": report.get("joint_error_to_goal")} if goal_kind == "joints" else {}),
                    **({"orientation_error": report.get("orientation_error_to_goal")} if goal_kind == "pose" else {}),
                }
                if not math.isfinite(row["error"]):
                    row["error"] = None
                rows.append(row)
                if progress:
                    progress(row)
    return rows


def _frame_quaternion(problem: Problem, phi: np.ndarray) -> tuple[float, float, float, float]:
    """The end-effector frame's orientation at ``phi`` (the attitude held: the base frame's), unit quaternion xyzw."""
    return tuple(float(v) for v in pin.Quaternion(pose_jacobian(problem, phi)[1]).coeffs())


def summarize_configs(rows: list[dict]) -> list[dict]:
    """Per arm: the target count and :func:`~hdc_pin.bench.sweep.summary_columns`."""
    out = []
    for arm in dict.fromkeys(r["arm"] for r in rows):
        group = [r for r in rows if r["arm"] == arm]
        out.append({"arm": arm, "targets": len(group), **summary_columns(group)})
    return out


def format_configs_table(summary: list[dict]) -> str:
    """A plain-text table of :func:`summarize_configs` rows."""
    header = (
        f"{'arm':18s} {'reached':>8s} {'arc rad':>8s} {'x opt':>6s} {'max x':>6s} {'segs':>5s} {'time s':>7s} "
        f"{'attitude':>9s} {'clear m':>8s}  stages (median s)"
    )
    lines = [header, "-" * len(header)]
    for r in summary:
        stages = ", ".join(f"{k} {v:.2f}" for k, v in r["median_stage_time"].items())
        lines.append(
            f"{r['arm']:18s} {r['reached']:>4d}/{r['targets']:<3d} {fmt(r['median_arc'], '8.2f')} {fmt(r['median_arc_ratio'], '6.2f')} "
            f"{fmt(r['max_arc_ratio'], '6.2f')} {fmt(r['median_segments'], '5.0f')} {r['median_wall_time']:7.2f} "
            f"{fmt(r['max_attitude_deviation'], '9.1e')} {fmt(r['min_clearance'], '8.4f')}  {stages}"
        )
    lines.append(
        "reached: targets reached within tolerance (plan and verify); arc: median joint arc of the reached plans; x opt, max x: "
        "median and largest arc against the continuous optimum of the same goal (the trajectory optimiser's, where it ran); "
        "segs: median segments; time: median planner wall time; attitude: largest verify attitude deviation; clear: closest "
        "approach of two checked bodies (verify)."
    )
    return "\n".join(lines)
