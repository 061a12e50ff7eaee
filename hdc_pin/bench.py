"""Benchmarks: ``hdc-pin bench rollout``.

Timings on shared machines are noisy, so every figure is also given as a
ratio to a bare ``pin.computeCentroidalMap`` loop timed in the same run
(the floor of one rate evaluation), and each timing keeps the best of
``repeat`` runs.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from .compose import example_robot_urdf, mount_arm_on_box
from .model import FloatingArm, load_floating_arm
from .options import RolloutOptions
from .rollout import PathIntegrator, Segment, available_backends, make_rollout
from .rollout.fidelity import fast_options

_MODELS = Path(__file__).resolve().parent.parent / "models"

#: UR5 on a 500 kg, 1.2 m cube satellite, mounted on its top face.
UR5_BASE = {"mass": 500.0, "size": (1.2, 1.2, 1.2), "mount_xyz": (0.0, 0.0, 0.6)}
UR5_START = (0.3, -1.0, 1.2, -0.5, 0.8, 0.3)


def _best_time(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best mean wall time of ``number`` calls over ``repeat`` runs [s]."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def planar_arm() -> tuple[FloatingArm, np.ndarray]:
    """The paper's planar arm and its start configuration."""
    arm = load_floating_arm(_MODELS / "planar3_satellite.urdf", "ee", "z")
    return arm, np.radians([15.0, 15.0, -25.0])


def ur5_satellite(folder: Path) -> tuple[FloatingArm, np.ndarray]:
    """UR5 (example-robot-data) on a heavy box satellite, all three axes held."""
    urdf = mount_arm_on_box(example_robot_urdf("ur5"), folder / "ur5_satellite.urdf", **UR5_BASE)
    return load_floating_arm(urdf, "tool0", "xyz"), np.array(UR5_START)


def _sequence(count: int, arc: float) -> list[Segment]:
    """10 segments cycling through the primitives with alternating signs, ``arc`` rad in all."""
    return [Segment((1 + k % count) * (-1) ** k, arc / 10) for k in range(10)]


def bench_arm(name: str, arm: FloatingArm, start: np.ndarray, repeat: int = 5, tolerance: float = 1e-3) -> list[dict]:
    """Rate-evaluation and evaluate costs of one arm per backend and fidelity, and the integration error.

    One row per available backend (``rk4``, ``compiled``) and fidelity: ``fine``
    (the default options) and ``fast`` (:func:`~hdc_pin.rollout.fidelity.fast_options`
    for a goal ``tolerance`` [m]). Errors are against the fine options at a 20x
    finer step.
    """
    data = arm.create_data()
    q = arm.configuration(start)
    model = arm.model
    bare = _best_time(lambda: pin.computeCentroidalMap(model, data, q), 20000, repeat)

    python = PathIntegrator(arm, start, RolloutOptions(backend="rk4"))
    rate = python.rate_function(1)
    y = [float(start[j]) for j in python.primitive(1).joints]
    per_rate = _best_time(lambda: rate(y, y, 0.0), 20000, repeat)

    segments = _sequence(len(python.primitives), 8.0)
    arc = sum(s.duration for s in segments)
    reference = PathIntegrator(arm, start, RolloutOptions(step=RolloutOptions().step / 20)).end_state(segments)
    fidelities = {
        "fine": RolloutOptions(),
        "fast": fast_options(RolloutOptions(), tolerance, arm),
    }
    rows = []
    for backend in (b for b in available_backends() if b != "auto"):
        for fidelity, options in fidelities.items():
            rollout = make_rollout(arm, start, options.replace(backend=backend), fidelity=fidelity)
            end = rollout.end_state(segments)
            per_evaluate = _best_time(lambda: rollout.end_state(segments), 200, repeat)
            rows.append(
                {
                    "model": name,
                    "backend": backend,
                    "fidelity": fidelity,
                    "joints": arm.n,
                    "primitives": len(python.primitives),
                    "bare_centroidal_map_us": bare * 1e6,
                    "rate_evaluation_us": per_rate * 1e6 if backend == "rk4" else None,
                    "rate_evaluation_ratio": per_rate / bare if backend == "rk4" else None,
                    "evaluate_segments": len(segments),
                    "evaluate_arc_rad": arc,
                    "evaluate_rate_evaluations": end.rate_evaluations,
                    "evaluate_ms": per_evaluate * 1e3,
                    "evaluate_in_bare_calls": per_evaluate / bare,
                    "evaluate_per_rate_evaluation_ratio": per_evaluate / end.rate_evaluations / bare,
                    "evaluate_share_in_centroidal_map": end.rate_evaluations * bare / per_evaluate,
                    "step_rad": options.step,
                    "step_tolerance_rad": options.step_tolerance,
                    "end_error_per_rad": float(np.abs(end.joints - reference.joints).max()) / arc,
                    "end_effector_error_m": float(np.linalg.norm(end.ee_world - reference.ee_world)),
                    "singular": end.singular,
                }
            )
    return rows


def bench_rollout(repeat: int = 5) -> list[dict]:
    """``hdc-pin bench rollout``: the planar arm and UR5 on a satellite, every backend and fidelity."""
    rows = bench_arm("planar3 (paper)", *planar_arm(), repeat=repeat)
    with tempfile.TemporaryDirectory() as folder:
        rows += bench_arm("ur5 on satellite", *ur5_satellite(Path(folder)), repeat=repeat)
    return rows


def format_rollout_table(rows: list[dict]) -> str:
    """A plain-text table of :func:`bench_rollout` rows."""
    header = (
        f"{'model':18s} {'backend':8s} {'fidel.':6s} {'bare us':>8s} {'rate us':>8s} {'ratio':>6s} "
        f"{'eval ms':>8s} {'bare calls':>10s} {'rates':>6s} {'in ccm':>7s} {'err/rad':>9s} {'ee err m':>9s}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        rate = "-" if r["rate_evaluation_us"] is None else f"{r['rate_evaluation_us']:8.3f}"
        ratio = "-" if r["rate_evaluation_ratio"] is None else f"{r['rate_evaluation_ratio']:6.2f}"
        lines.append(
            f"{r['model']:18s} {r['backend']:8s} {r['fidelity']:6s} {r['bare_centroidal_map_us']:8.3f} {rate:>8s} "
            f"{ratio:>6s} {r['evaluate_ms']:8.3f} {r['evaluate_in_bare_calls']:10.0f} "
            f"{r['evaluate_rate_evaluations']:6d} {100 * r['evaluate_share_in_centroidal_map']:6.1f}% "
            f"{r['end_error_per_rad']:9.2e} {r['end_effector_error_m']:9.2e}"
        )
    lines.append(
        "ratio: one Python rate evaluation / one bare pin.computeCentroidalMap; bare calls: one evaluate of a "
        "10-segment, 8-rad sequence in units of the bare call; in ccm: share of that evaluate spent in the "
        "centroidal map; err/rad, ee err: end-point joint error per rad of arc and end-effector error against "
        "the fine options at a 20x finer step; fast: the search fidelity for a 1 mm goal tolerance."
    )
    return "\n".join(lines)


# -- hdc-pin bench planner ------------------------------------------------------------

PLANNER_METHODS = ("hdc", "nomad", "rns", "random")
SPATIAL_SCENARIOS = tuple(_MODELS.parent / "scenarios" / f"{name}_satellite.toml" for name in ("ur5", "panda", "kinova"))


def random_reachable_targets(problem, count: int, seed: int = 0, max_active: int = 5) -> list[np.ndarray]:
    """End points of random primitive sequences from the start: reachable by construction.

    Sequences of 2..``max_active`` random allowed primitives with durations in
    [0.2, 2.0] s; kept only when they stay 0.01 rad inside the joint limits,
    meet no singular primitive and pass the planner's collision check
    (:meth:`~hdc_pin.problem.Problem.first_collision`).
    """
    rng = np.random.default_rng(seed)
    moving = [c for c in problem.allowed_primitives if c != 0]
    h = problem.segments
    targets: list[np.ndarray] = []
    while len(targets) < count:
        k = int(rng.integers(2, min(max_active, h) + 1))
        primitives = [int(c) for c in rng.choice(moving, size=k)] + [0] * (h - k)
        durations = list(rng.uniform(0.2, 2.0, size=k)) + [0.0] * (h - k)
        e = problem.evaluate(primitives, durations)
        if e.singular is None and e.margin > 0.01 and problem.first_collision(primitives, durations) is None:
            targets.append(e.end_effector)
    return targets


def _runner(method: str):
    from . import baselines

    return {
        "hdc": baselines.run_hdc,
        "nomad": baselines.run_nomad,
        "rns": baselines.run_rns_control,
        "random": baselines.run_random_search,
    }[method]


def _summary(case: str, method: str, outcomes: list, budget: int) -> dict:
    reached = [o for o in outcomes if o.reached]
    return {
        "case": case,
        "method": method,
        "runs": len(outcomes),
        "budget": budget,
        "success_rate": len(reached) / len(outcomes),
        "median_evaluations_to_tolerance": float(np.median([o.evaluations for o in reached])) if reached else None,
        "median_wall_time": float(np.median([o.wall_time for o in outcomes])),
        "median_final_error": float(np.median([o.error for o in outcomes])),
        "max_final_error": float(np.max([o.error for o in outcomes])),
        "max_fidelity_gap": max((o.fidelity_gap for o in outcomes if o.fidelity_gap is not None), default=None),
    }


def bench_planner(
    scenario: str | Path | None = None,
    *,
    seeds: int = 5,
    targets: int = 50,
    budget: int | None = None,
    baseline_targets: int = 10,
    baseline_budget: int = 2000,
    methods: tuple[str, ...] = PLANNER_METHODS,
    progress=None,
) -> list[dict]:
    """Success, evaluations and time of the planner and its baselines.

    Rows: the scenario itself over ``seeds`` seeds, and ``targets`` random
    reachable targets (seed 0 each). NOMAD and random search are slow per
    run (NOMAD's own overhead per evaluation, random search's full budget
    when it fails; README), so they run on the first ``baseline_targets``
    targets with ``baseline_budget`` evaluations; a run that does not reach
    the goal counts its whole budget. ``budget`` None: the scenario's
    ``planner.max_evaluations``.
    """
    from .baselines import nomad_available
    from .problem import Problem

    scenario = Path(scenario) if scenario is not None else _MODELS.parent / "scenarios" / "paper_planar3.toml"
    problem = Problem.from_scenario(scenario)
    budget = problem.task.planner.max_evaluations if budget is None else budget
    chosen = [m for m in methods if m != "nomad" or nomad_available()]
    rows = []
    goals = random_reachable_targets(problem, targets, seed=0)
    for method in chosen:
        slow = method in ("nomad", "random")
        run = _runner(method)
        case_budget = baseline_budget if slow else budget
        outcomes = [run(problem, seed, case_budget) for seed in range(seeds if method != "rns" else 1)]
        label = "(paper)" if scenario.stem.startswith("paper") else "(scenario goal)"
        rows.append(_summary(f"{scenario.stem} {label}", method, outcomes, case_budget))
        if progress:
            progress(rows[-1])
        count = min(baseline_targets, targets) if slow else targets
        outcomes = [run(problem.with_goal(g), 0, case_budget) for g in goals[:count]]
        rows.append(_summary(f"{scenario.stem} random targets", method, outcomes, case_budget))
        if progress:
            progress(rows[-1])
    return rows


def format_planner_table(rows: list[dict]) -> str:
    """A plain-text table of :func:`bench_planner` rows."""
    header = f"{'case':38s} {'method':12s} {'runs':>4s} {'budget':>6s} {'success':>7s} {'evals':>8s} {'time s':>8s} {'error m':>9s}"
    lines = [header, "-" * len(header)]
    for r in rows:
        evals = "-" if r["median_evaluations_to_tolerance"] is None else f"{r['median_evaluations_to_tolerance']:.0f}"
        lines.append(
            f"{r['case']:38s} {r['method']:12s} {r['runs']:4d} {r['budget']:6d} {100 * r['success_rate']:6.0f}% "
            f"{evals:>8s} {r['median_wall_time']:8.3f} {r['median_final_error']:9.2e}"
        )
    lines.append(
        "evals: median evaluations to the goal tolerance over the successful runs (rns: controller steps); "
        "time: median wall time of all runs; error: median final error. hdc-pin counts every rollout and curve scan."
    )
    return "\n".join(lines)


# -- hdc-pin bench planner --sweep -----------------------------------------------------

#: The README's ten goal directions around the start end effector (normalised when used).
SWEEP_DIRECTIONS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (1, 1, 1), (-1, -1, 1), (1, -1, 0), (-1, 1, 0))
SWEEP_DISTANCES = (0.12, 0.20)


def sweep_directions(problem) -> list[np.ndarray]:
    """Unit goal directions: :data:`SWEEP_DIRECTIONS`, or ten directions in the x-y plane for an arm that holds only z."""
    if problem.arm.controlled_axes == "xyz":
        return [np.asarray(d, dtype=float) / np.linalg.norm(d) for d in SWEEP_DIRECTIONS]
    angles = np.linspace(0.0, 2 * np.pi, len(SWEEP_DIRECTIONS), endpoint=False)
    return [np.array([np.cos(a), np.sin(a), 0.0]) for a in angles]


def bench_sweep(
    scenario: str | Path,
    *,
    distances: tuple[float, ...] = SWEEP_DISTANCES,
    budget: int | None = None,
    seed: int = 0,
    progress=None,
) -> list[dict]:
    """Plan to every sweep direction at each distance [m] from the start end effector, and verify each plan.

    Each goal is planned with the scenario's planner options (``budget``
    replaces ``planner.max_evaluations``), written to a temporary plan file
    and replayed independently (:func:`hdc_pin.verify.replay_plan`). One row
    per goal: reached, mode, error [m], segments, arc [rad], evaluations,
    wall time [s], the verify report's attitude deviation [rad], closest
    approach [m] and joint-limit margin [rad], and the reason when not reached.
    """
    from .planner import explain, plan
    from .problem import Problem

    scenario = Path(scenario)
    problem = Problem.from_scenario(scenario)
    options = problem.task.planner if budget is None else problem.task.planner.replace(max_evaluations=budget)
    start = problem.integrator.ee_start_world
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for distance in distances:
            for k, direction in enumerate(sweep_directions(problem)):
                goal = problem.with_goal(start + distance * direction)
                result = plan(goal, seed=seed, options=options)
                _, report = goal.write_plan(Path(folder) / f"plan_{k}.json", result.primitives, result.durations)
                row = {
                    "scenario": scenario.stem,
                    "distance": distance,
                    "direction": [round(float(v), 4) for v in direction],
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
                rows.append(row)
                if progress:
                    progress(row)
    return rows


def summarize_sweep(rows: list[dict]) -> list[dict]:
    """Per scenario and distance: successes, medians of segments, arc and time over the reached goals, worst verify figures."""
    out = []
    for key in dict.fromkeys((r["scenario"], r["distance"]) for r in rows):
        group = [r for r in rows if (r["scenario"], r["distance"]) == key]
        reached = [r for r in group if r["reached"]]
        clear = [r["collision_distance_min"] for r in reached if r["collision_distance_min"] is not None]
        out.append(
            {
                "scenario": key[0],
                "distance": key[1],
                "goals": len(group),
                "reached": len(reached),
                "long_plans": sum(r["mode"] == "long" for r in reached),
                "median_segments": float(np.median([r["segments"] for r in reached])) if reached else None,
                "median_arc": float(np.median([r["arc"] for r in reached])) if reached else None,
                "median_wall_time": float(np.median([r["wall_time"] for r in group])),
                "max_wall_time": float(np.max([r["wall_time"] for r in group])),
                "max_attitude_deviation": max((r["attitude_deviation"] or math.inf) for r in reached) if reached else None,
                "min_clearance": min(clear) if clear else None,
                "min_joint_limit_margin": min(r["joint_limit_margin"] for r in reached) if reached else None,
            }
        )
    return out


def format_sweep_table(summary: list[dict]) -> str:
    """A plain-text table of :func:`summarize_sweep` rows."""
    header = (
        f"{'scenario':20s} {'dist m':>6s} {'reached':>8s} {'long':>5s} {'segs':>6s} {'arc rad':>8s} "
        f"{'time s':>7s} {'max s':>7s} {'attitude':>9s} {'clear m':>8s}"
    )
    lines = [header, "-" * len(header)]
    for r in summary:
        def fmt(value, spec):
            return "-" if value is None else format(value, spec)

        lines.append(
            f"{r['scenario']:20s} {r['distance']:6.2f} {r['reached']:>4d}/{r['goals']:<3d} {r['long_plans']:5d} "
            f"{fmt(r['median_segments'], '6.0f')} {fmt(r['median_arc'], '8.1f')} {r['median_wall_time']:7.1f} "
            f"{r['max_wall_time']:7.1f} {fmt(r['max_attitude_deviation'], '9.1e')} {fmt(r['min_clearance'], '8.4f')}"
        )
    lines.append(
        "reached: goals reached within tolerance (plan and verify); long: of them, long-mode plans; segs, arc: medians "
        "over the reached goals; time: median and largest wall time of all goals; attitude: largest verify attitude "
        "deviation; clear: closest approach of two checked bodies (verify, exact below 0.05 m)."
    )
    return "\n".join(lines)


# -- hdc-pin bench reach -----------------------------------------------------------------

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
    (:func:`~hdc_pin.reach_goals.sphere_goals`), each planned with ``mode`` and
    ``max_evaluations``. Every runner is started and has its model loaded
    before the clock starts (start-up is not per-goal work). Overhead per goal:
    ``workers x elapsed / goals`` minus the mean planner wall time; of it, the
    plan file (dense trajectory and replay, in the worker) and the dispatch
    (the rest: transport, scheduling, idle workers at the end of the map).
    """
    from .problem import Problem
    from .reach_cluster import ExternalCluster, local_cluster
    from .reach_exec import DaskRunner, LocalRunner
    from .reach_goals import is_planar_arm, sphere_goals
    from .reach_map import make_jobs
    from .reach_worker import load_model

    scenario = Path(scenario) if scenario is not None else _MODELS.parent / "scenarios" / "paper_planar3.toml"
    base = Problem.from_scenario(scenario)
    task = base.task.replace(planner=base.task.planner.replace(mode=mode, max_evaluations=max_evaluations))
    problem = Problem(task)
    goal_set = sphere_goals(problem.integrator.ee_start_world, [radius], goals, is_planar_arm(problem))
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
