"""``hdc-pin bench reach``: goals per second of reachability maps on local workers and Dask clusters."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ..model import is_planar_arm
from ..problem import Problem
from ..reachability.cluster import ExternalCluster, local_cluster
from ..reachability.goals import sphere_goals
from ..reachability.map import make_jobs
from ..reachability.runners import DaskRunner, LocalRunner
from ..reachability.worker import load_model
from . import SCENARIOS

#: Errors of one goal from two runners must agree to this to count as the same table [m].
REACH_ERROR_AGREEMENT = 1e-9


def _timed_map(runner, jobs: list) -> tuple[float, list]:
    """Run a warmed-up runner over ``jobs``: (elapsed [s], outcomes in goal order)."""
    t0 = time.perf_counter()
    outcomes = list(runner.run(jobs))
    elapsed = time.perf_counter() - t0
    return elapsed, sorted(outcomes, key=lambda o: o.row["index"])


def _reach_row(name: str, workers: int, elapsed: float, outcomes: list) -> dict:
    """Throughput and per-goal overhead of one run: ``workers x elapsed`` of worker capacity against the planner's own time."""
    planner = np.array([o.row["wall_time"] or 0.0 for o in outcomes])
    inside = np.array([o.worker_time for o in outcomes])
    per_goal = workers * elapsed / len(outcomes)
    return {
        "runner": name,
        "workers": workers,
        "goals": len(outcomes),
        "elapsed_s": elapsed,
        "goals_per_s": len(outcomes) / elapsed,
        "planner_time_mean_s": float(planner.mean()),
        "planner_time_min_s": float(planner.min()),
        "planner_time_median_s": float(np.median(planner)),
        "plan_file_time_mean_s": float((inside - planner).mean()),
        "overhead_per_goal_s": per_goal - float(planner.mean()),
        "overhead_share": (per_goal - float(planner.mean())) / float(planner.mean()),
        "dispatch_per_goal_s": per_goal - float(inside.mean()),
        "dispatch_share": (per_goal - float(inside.mean())) / float(planner.mean()),
        "reached": sum(bool(o.row["reached"]) for o in outcomes),
        "worker_cpu_share": float(sum(o.cpu_time for o in outcomes) / max(inside.sum(), 1e-12)),
    }


def _same_reach_table(a: list, b: list) -> tuple[bool, float]:
    """(same reached flags and seeds, largest error difference [m]) of two runs over the same goals."""
    same = [o.row["reached"] for o in a] == [o.row["reached"] for o in b] and [o.row["seed"] for o in a] == [o.row["seed"] for o in b]
    errors = [abs((x.row["error"] or 0.0) - (y.row["error"] or 0.0)) for x, y in zip(a, b)]
    return same, max(errors, default=0.0)


def bench_reach(
    scenario: str | Path | None = None,
    *,
    goals: int = 16,
    radius: float = 0.3,
    max_evaluations: int = 400,
    mode: str = "slots",
    external: bool = False,
) -> dict:
    """Goals per second of one map on 1 and 2 local workers, a 2-worker Dask LocalCluster and (``external``)
    a ``dask scheduler`` + ``dask worker`` on 127.0.0.1, and the per-goal overhead against the planner's time.

    The map: ``goals`` directions at ``radius`` [m] from the start end effector
    (:func:`~hdc_pin.reachability.goals.sphere_goals`), each planned with ``mode`` and
    ``max_evaluations``. Every runner is started and has its model loaded
    before the clock starts (start-up is not per-goal work). Overhead per goal:
    ``workers x elapsed / goals`` minus the mean planner wall time; of it, the
    plan file (dense trajectory and replay, in the worker) and the dispatch
    (the rest: transport, scheduling, idle workers at the end of the map).
    """
    scenario = Path(scenario) if scenario is not None else SCENARIOS / "paper_planar3.toml"
    base = Problem.from_scenario(scenario)
    task = base.task.replace(planner=base.task.planner.replace(mode=mode, max_evaluations=max_evaluations))
    problem = Problem(task)
    goal_set = sphere_goals(problem.rollout.ee_start_world, [radius], goals, is_planar_arm(problem.arm, problem.start))
    load_before = os.getloadavg()
    runs: dict[str, tuple[int, float, list]] = {}
    with tempfile.TemporaryDirectory() as folder:
        urdf = Path(folder) / "robot.urdf"
        if problem.urdf_path is None:
            urdf.write_text(problem.arm.urdf_text, encoding="utf-8")
        else:
            urdf = problem.urdf_path
        jobs = make_jobs(problem, goal_set, Path(folder), urdf)
        for workers in (1, 2):
            runner = LocalRunner(task, workers)
            runner.start()
            runs[f"local pool, {workers} worker{'s' if workers > 1 else ''}"] = (workers, *_timed_map(runner, jobs))
        with local_cluster(2) as client:
            client.run(load_model, task)
            runs["Dask LocalCluster, 2 workers"] = (2, *_timed_map(DaskRunner(task, client), jobs))
        if external:
            with ExternalCluster(2) as cluster:
                client = cluster.client()
                try:
                    client.run(load_model, task)
                    runs["dask scheduler + dask worker, 2 workers"] = (2, *_timed_map(DaskRunner(task, client), jobs))
                finally:
                    client.close()
    rows = [_reach_row(name, workers, elapsed, outcomes) for name, (workers, elapsed, outcomes) in runs.items()]
    reference = next(iter(runs.values()))[2]
    for row, (_, _, outcomes) in zip(rows, runs.values()):
        same, difference = _same_reach_table(reference, outcomes)
        row["same_table_as_1_worker"] = bool(same and difference <= REACH_ERROR_AGREEMENT)
        row["max_error_difference_m"] = difference
    return {
        "scenario": scenario.stem,
        "goals": goals,
        "radius": radius,
        "mode": mode,
        "max_evaluations": max_evaluations,
        "speedup_2_workers": rows[1]["goals_per_s"] / rows[0]["goals_per_s"],
        "load_average_before": list(load_before),
        "load_average_after": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
        "runs": rows,
    }


def format_reach_table(result: dict) -> str:
    """A plain-text table of :func:`bench_reach`."""
    header = f"{'runner':42s} {'goals/s':>8s} {'planner s':>10s} {'overhead':>9s} {'plan file':>9s} {'dispatch':>9s} {'cpu':>5s} {'same':>5s}"
    lines = [
        f"{result['scenario']}: {result['goals']} goals at {result['radius']} m, mode {result['mode']}, "
        f"{result['max_evaluations']} evaluations; load average {result['load_average_before'][0]:.2f} before, "
        f"{result['load_average_after'][0]:.2f} after, {result['cpu_count']} cores",
        header,
        "-" * len(header),
    ]
    for r in result["runs"]:
        lines.append(
            f"{r['runner']:42s} {r['goals_per_s']:8.2f} {r['planner_time_mean_s']:10.3f} {100 * r['overhead_share']:8.1f}% "
            f"{1000 * r['plan_file_time_mean_s']:7.1f}ms {100 * r['dispatch_share']:8.1f}% {100 * r['worker_cpu_share']:4.0f}% "
            f"{'yes' if r['same_table_as_1_worker'] else 'NO':>5s}"
        )
    lines.append(
        f"2 workers / 1 worker: {result['speedup_2_workers']:.2f}x goals per second. planner s: mean planner wall time per goal; "
        "overhead: workers x elapsed / goals beyond it, as a share of it; plan file: of it, the dense trajectory and replay "
        "of a reached goal's plan (mean over all goals); dispatch: the rest (transport, scheduling, idle workers at the end); "
        "cpu: CPU time of the workers over their time on the goals (below 100 %: the cores are shared with other work); same: reached flags, seeds and errors (to 1e-9 m) equal to the 1-worker run."
    )
    return "\n".join(lines)
