"""``hdc-pin bench planner``: success, evaluations and time of hdc-pin against NOMAD, RNS control and random search."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..problem import Problem
from . import SCENARIOS, baselines
from .baselines import nomad_available

PLANNER_METHODS = ("hdc", "nomad", "rns", "random")
SPATIAL_SCENARIOS = tuple(SCENARIOS / f"{name}_satellite.toml" for name in ("ur5", "panda", "kinova"))


def random_reachable_targets(problem, count: int, seed: int = 0, max_active: int = 5) -> list[np.ndarray]:
    """End points of random primitive sequences from the start: reachable by construction.

    Sequences of 2..``max_active`` random allowed primitives with durations in
    [0.2, 2.0] s; kept only when they stay 0.01 rad inside the joint limits,
    meet no singular primitive and pass the planner's collision check
    (:meth:`~hdc_pin.problem.Problem.first_collision`).
    """
    rng = np.random.default_rng(seed)
    moving = [c for c in problem.allowed_primitives if c != 0]
    h = problem.slots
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
    when it fails; docs/benchmarks.md), so they run on the first ``baseline_targets``
    targets with ``baseline_budget`` evaluations; a run that does not reach
    the goal counts its whole budget. ``budget`` None: the scenario's
    ``planner.max_evaluations``.
    """
    scenario = Path(scenario) if scenario is not None else SCENARIOS / "paper_planar3.toml"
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
