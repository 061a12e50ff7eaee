"""``hdc-pin bench rollout`` and ``bench planner``: the benchmarks' flags and tables (``bench reach``: :mod:`.reach`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..exceptions import ScenarioError
from .args import check_count, parse_numbers


def add_parsers(bench) -> None:
    """The ``bench rollout`` and ``bench planner`` subcommands (``bench`` is the ``bench`` subparsers)."""
    b = bench.add_parser("rollout", help="cost of a rate evaluation and of one evaluate, against the bare centroidal map")
    b.add_argument("--json", action="store_true")
    b.add_argument("--repeat", type=int, default=5, help="timing repeats; the best is kept")
    b.set_defaults(run=run_bench_rollout)
    b = bench.add_parser("planner", help="success, evaluations and time of the planner and its baselines")
    b.add_argument("--json", action="store_true")
    b.add_argument(
        "--scenario",
        type=Path,
        action="append",
        help="a scenario file; repeat for several (default: scenarios/paper_planar3.toml)",
    )
    b.add_argument(
        "--spatial",
        action="store_true",
        help="add the three spatial arms: scenarios/{ur5,panda,kinova}_satellite.toml",
    )
    b.add_argument("--seeds", type=int, default=5)
    b.add_argument("--targets", type=int, default=50, help="random reachable targets")
    b.add_argument("--budget", type=int, help="evaluations per run (hdc-pin, rns; default: each scenario's planner.max_evaluations)")
    b.add_argument("--baseline-targets", type=int, default=10, help="random targets for NOMAD and random search")
    b.add_argument("--baseline-budget", type=int, default=2000, help="evaluations per run for NOMAD and random search")
    b.add_argument("--methods", default="hdc,nomad,rns,random", help="comma-separated subset of hdc,nomad,rns,random")
    b.add_argument(
        "--sweep",
        action="store_true",
        help="direction sweep instead: hdc-pin on 10 goal directions at each --distances from the start end effector, "
        "each plan verified (default scenarios: the three spatial arms)",
    )
    b.add_argument("--distances", default="0.12,0.20", help="--sweep: comma-separated goal distances [m]")
    b.add_argument("--configs", type=int, metavar="N", help="random-configuration targets instead: N per arm, each plan verified")
    b.add_argument("--spread", type=float, default=0.5, help="--configs: configurations within +-SPREAD rad of the start")
    b.add_argument("--extra-arms", action="store_true", help="--configs: add example-robot-data arms no scenario names")
    b.add_argument(
        "--goal-kind",
        choices=("position", "joints", "pose", "base"),
        help="--configs: the configurations' end-effector points (position, the default) or the configurations themselves "
        "(joints) or their end-effector poses (pose) as goals; base (no --configs): attitude manoeuvres of --angles about every axis each arm turns "
        "(default arms: the paper's planar arm, the UR5 and the Panda)",
    )
    b.add_argument("--angles", default="5,15,30", help="--goal-kind base: comma-separated commanded angles [deg]")
    b.add_argument("--mode", choices=("auto", "slots", "long", "optimal"), help="--configs and --sweep: replaces planner.mode")
    b.add_argument("--kind", choices=("primitives", "continuous"), help="--configs and --sweep: replaces planner.kind")
    b.add_argument("--max-time", type=float, help="--configs and --sweep: replaces planner.max_time [s]")
    b.set_defaults(run=run_bench_planner)


def run_bench_rollout(args: argparse.Namespace) -> int:
    """``hdc-pin bench rollout``: prints the table (or JSON)."""
    from ..bench.rollout import bench_rollout, format_rollout_table

    check_count("--repeat", args.repeat, 1)
    rows = bench_rollout(repeat=args.repeat)
    print(json.dumps(rows, indent=2) if args.json else format_rollout_table(rows))
    return 0


def _progress(row: dict) -> None:
    """Each row as soon as it is done: long runs keep what they have."""
    print(f"  done: {json.dumps(row)}", file=sys.stderr, flush=True)


def run_bench_planner(args: argparse.Namespace) -> int:
    """``hdc-pin bench planner`` (and ``--sweep``): prints the table (or JSON)."""
    from ..bench.planner import PLANNER_METHODS, SPATIAL_SCENARIOS, bench_planner, format_planner_table
    from ..bench.sweep import bench_sweep, format_sweep_table, summarize_sweep

    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    unknown = [m for m in methods if m not in PLANNER_METHODS]
    if unknown or not methods:
        raise ScenarioError("--methods", f"unknown method {unknown[0] if unknown else ''!r}; known: {', '.join(PLANNER_METHODS)}")
    for name in ("seeds", "targets", "budget", "baseline_targets", "baseline_budget"):
        check_count(f"--{name.replace('_', '-')}", getattr(args, name), 1)
    scenarios = list(args.scenario or [])
    if args.goal_kind == "base":
        return _run_manoeuvres(args, scenarios)
    if args.goal_kind is not None and args.configs is None:
        raise ScenarioError("--goal-kind", "needs --configs N (random-configuration goals)")
    if args.configs is not None:
        return _run_configs(args, scenarios)
    if args.spatial or (args.sweep and not scenarios):
        scenarios += list(SPATIAL_SCENARIOS)
    if args.sweep:
        distances = parse_numbers("--distances", args.distances, "comma-separated distances in metres", positive=True)
        rows = []
        for scenario in scenarios:
            rows += bench_sweep(scenario, distances=distances, budget=args.budget, progress=_progress, changes=_changes(args))
        summary = summarize_sweep(rows)
        print(json.dumps({"goals": rows, "summary": summary}, indent=2) if args.json else format_sweep_table(summary))
        return 0
    rows = []
    for scenario in scenarios or [None]:
        rows += bench_planner(
            scenario,
            seeds=args.seeds,
            targets=args.targets,
            budget=args.budget,
            baseline_targets=args.baseline_targets,
            baseline_budget=args.baseline_budget,
            methods=methods,
            progress=_progress,
        )
    print(json.dumps(rows, indent=2) if args.json else format_planner_table(rows))
    return 0


def _changes(args: argparse.Namespace) -> dict:
    """The planner options ``--mode``, ``--kind`` and ``--max-time`` replace."""
    return {k: v for k, v in (("mode", args.mode), ("kind", args.kind), ("max_time", args.max_time)) if v is not None}


def _run_configs(args: argparse.Namespace, scenarios: list) -> int:
    """``bench planner --configs N``: random-configuration targets per arm."""
    from ..bench.configs import SCENARIO_ARMS, arm_problems, bench_configs, format_configs_table, summarize_configs
    from ..options import check_positive

    check_count("--configs", args.configs, 1)
    check_positive("--spread", args.spread)
    arms = arm_problems(scenarios or SCENARIO_ARMS, include_extra=args.extra_arms)
    rows = bench_configs(
        args.configs, spread=args.spread, budget=args.budget, arms=arms, progress=_progress, changes=_changes(args),
        goal_kind=args.goal_kind or "position",
    )
    summary = summarize_configs(rows)
    print(json.dumps({"goals": rows, "summary": summary}, indent=2) if args.json else format_configs_table(summary))
    return 0


def _run_manoeuvres(args: argparse.Namespace, scenarios: list) -> int:
    """``bench planner --goal-kind base``: attitude manoeuvres per arm, axis and angle."""
    from ..bench.configs import arm_problems
    from ..bench.manoeuvres import MANOEUVRE_SCENARIOS, bench_manoeuvres, format_manoeuvre_table

    if args.configs is not None:
        raise ScenarioError("--configs", "--goal-kind base runs manoeuvres of --angles, not random configurations")
    angles = parse_numbers("--angles", args.angles, "comma-separated angles in degrees", positive=True)
    if max(angles) >= 180.0:
        raise ScenarioError("--angles", f"must be below 180 deg, got {max(angles):g}")
    arms = arm_problems(scenarios or MANOEUVRE_SCENARIOS, include_extra=args.extra_arms)
    rows = bench_manoeuvres(arms, angles, progress=_progress, changes=_changes(args))
    print(json.dumps(rows, indent=2) if args.json else format_manoeuvre_table(rows))
    return 0
