"""``hdc-pin bench planner --sweep``: goals in 10 directions at given distances from the start end effector,
each plan written and verified independently.

The columns of a verified goal and their summary are shared with ``--configs``
(:mod:`hdc_pin.bench.configs`): :func:`verified_row`, :func:`continuous_arc`,
:func:`summary_columns`.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from ..options import PlannerOptions
from ..planfile.write import write_plan
from ..planner import explain, plan
from ..problem import Problem
from ..search.optimal import optimizer_for, solve_clear, solve_point

#: The ten goal directions (docs/benchmarks.md) around the start end effector (normalised when used).
SWEEP_DIRECTIONS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (1, 1, 1), (-1, -1, 1), (1, -1, 0), (-1, 1, 0))
SWEEP_DISTANCES = (0.12, 0.20)


def sweep_directions(problem) -> list[np.ndarray]:
    """Unit goal directions: :data:`SWEEP_DIRECTIONS`, or ten directions in the x-y plane for an arm that holds only z."""
    if problem.arm.controlled_axes == "xyz":
        return [np.asarray(d, dtype=float) / np.linalg.norm(d) for d in SWEEP_DIRECTIONS]
    angles = np.linspace(0.0, 2 * np.pi, len(SWEEP_DIRECTIONS), endpoint=False)
    return [np.array([np.cos(a), np.sin(a), 0.0]) for a in angles]


def verified_row(result, report: dict, goal: Problem) -> dict:
    """The columns of one planned and verified goal: reached (plan and verify), mode, error [m], segments,
    arc [rad], evaluations, wall time [s], verify's attitude deviation [rad], closest approach [m] and
    joint-limit margin [rad], and the reason of a miss."""
    return {
        "reached": bool(result.reached and report["goal_reached"]),
        "mode": result.mode,
        "error": result.error,
        "segments": result.segment_count,
        "arc": result.arc,
        "evaluations": result.evaluations,
        "wall_time": result.wall_time,
        "attitude_deviation": report["attitude_deviation_max"],
        "collision_distance_min": report["collision_distance_min"],
        "joint_limit_margin": report["joint_limit_margin"],
        "reason": explain(result, goal),
    }


def continuous_arc(result, goal: Problem, options: PlannerOptions) -> float | None:
    """The joint arc [rad] of the trajectory optimiser's continuous path to the goal: the optimal
    stage's where it ran, else the optimiser alone (None where it does not converge)."""
    if result.continuous_arc is not None:
        return result.continuous_arc
    optimizer = optimizer_for(goal, options, options.optimal_intervals)
    # a joint goal's solve starts at rest, pulled by a penalty (solve_clear); a point's is the optimiser alone, every pair held
    path = solve_clear(goal, optimizer)[0] if goal.joint_goal else solve_point(optimizer, goal.start, goal.goal, held=None)
    return path.arc if path.success else None


def summary_columns(group: list[dict]) -> dict:
    """The summary of a group of :func:`verified_row` rows (with ``continuous_arc`` and ``stages``):
    reached count, medians of arc, of arc against the continuous optimum, segments and time (and per
    stage), the worst attitude deviation and the closest approach."""
    reached = [r for r in group if r["reached"]]
    ratios = [r["arc"] / r["continuous_arc"] for r in reached if r["continuous_arc"]]
    stages = sorted({s for r in group for s in r["stages"]})
    clear = [r["collision_distance_min"] for r in reached if r["collision_distance_min"] is not None]
    return {
        "reached": len(reached),
        "median_arc": float(np.median([r["arc"] for r in reached])) if reached else None,
        "median_arc_ratio": float(np.median(ratios)) if ratios else None,
        "max_arc_ratio": float(np.max(ratios)) if ratios else None,
        "median_segments": float(np.median([r["segments"] for r in reached])) if reached else None,
        "median_wall_time": float(np.median([r["wall_time"] for r in group])),
        "max_wall_time": float(np.max([r["wall_time"] for r in group])),
        "median_stage_time": {s: float(np.median([r["stages"].get(s, 0.0) for r in group])) for s in stages},
        "max_attitude_deviation": max((r["attitude_deviation"] or math.inf) for r in reached) if reached else None,
        "min_clearance": min(clear) if clear else None,
        "min_joint_limit_margin": min(r["joint_limit_margin"] for r in reached) if reached else None,
    }


def fmt(value, spec: str) -> str:
    """``value`` formatted, or ``-`` for None."""
    return "-" if value is None else format(value, spec)


def bench_sweep(
    scenario: str | Path,
    *,
    distances: tuple[float, ...] = SWEEP_DISTANCES,
    budget: int | None = None,
    seed: int = 0,
    progress=None,
    changes: dict | None = None,
) -> list[dict]:
    """Plan to every sweep direction at each distance [m] from the start end effector, and verify each plan.

    Each goal is planned with the scenario's planner options (``budget``
    replaces ``planner.max_evaluations``), written to a temporary plan file
    and replayed independently (:func:`hdc_pin.verify.replay_plan`). One row
    per goal: reached, mode, error [m], segments, arc [rad], evaluations,
    wall time [s], the verify report's attitude deviation [rad], closest
    approach [m] and joint-limit margin [rad], and the reason when not reached.
    """
    scenario = Path(scenario)
    problem = Problem.from_scenario(scenario)
    options = problem.task.planner.replace(**(changes or {}))
    if budget is not None:
        options = options.replace(max_evaluations=budget)
    start = problem.rollout.ee_start_world
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for distance in distances:
            for k, direction in enumerate(sweep_directions(problem)):
                goal = problem.with_goal(start + distance * direction)
                result = plan(goal, seed=seed, options=options)
                _, report = write_plan(goal, Path(folder) / f"plan_{k}.json", result.primitives, result.durations, continuous=result.continuous)
                row = {
                    "scenario": scenario.stem,
                    "distance": distance,
                    "direction": [round(float(v), 4) for v in direction],
                    **verified_row(result, report, goal),
                    "continuous_arc": continuous_arc(result, goal, options),
                    "stages": dict(result.stages),
                }
                rows.append(row)
                if progress:
                    progress(row)
    return rows


def summarize_sweep(rows: list[dict]) -> list[dict]:
    """Per scenario and distance: :func:`summary_columns`, and how many reached goals are long plans."""
    out = []
    for key in dict.fromkeys((r["scenario"], r["distance"]) for r in rows):
        group = [r for r in rows if (r["scenario"], r["distance"]) == key]
        long_plans = sum(r["mode"] == "long" for r in group if r["reached"])
        out.append({"scenario": key[0], "distance": key[1], "goals": len(group), "long_plans": long_plans, **summary_columns(group)})
    return out


def format_sweep_table(summary: list[dict]) -> str:
    """A plain-text table of :func:`summarize_sweep` rows."""
    header = (
        f"{'scenario':20s} {'dist m':>6s} {'reached':>8s} {'long':>5s} {'segs':>6s} {'arc rad':>8s} {'x opt':>6s} "
        f"{'max x':>6s} {'time s':>7s} {'max s':>7s} {'attitude':>9s} {'clear m':>8s}  stages (median s)"
    )
    lines = [header, "-" * len(header)]
    for r in summary:
        stages = ", ".join(f"{k} {v:.2f}" for k, v in r["median_stage_time"].items())
        lines.append(
            f"{r['scenario']:20s} {r['distance']:6.2f} {r['reached']:>4d}/{r['goals']:<3d} {r['long_plans']:5d} "
            f"{fmt(r['median_segments'], '6.0f')} {fmt(r['median_arc'], '8.1f')} {fmt(r['median_arc_ratio'], '6.2f')} "
            f"{fmt(r['max_arc_ratio'], '6.2f')} {r['median_wall_time']:7.1f} {r['max_wall_time']:7.1f} "
            f"{fmt(r['max_attitude_deviation'], '9.1e')} {fmt(r['min_clearance'], '8.4f')}  {stages}"
        )
    lines.append(
        "reached: goals reached within tolerance (plan and verify); long: of them, long-mode plans; segs, arc: medians "
        "over the reached goals; x opt, max x: median and largest arc against the continuous optimum of the same goal "
        "(the trajectory optimiser's); time: median and largest wall time of all goals; attitude: largest verify attitude "
        "deviation; clear: closest approach of two checked bodies (verify, exact below 0.05 m); stages: median planner "
        "time per stage."
    )
    return "\n".join(lines)
