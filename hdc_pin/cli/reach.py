"""``hdc-pin reach`` and ``hdc-pin bench reach``: flags, checks and output (docs/formats.md).

Only argparse is imported at module level: the parser is built for every
``hdc-pin`` call, and ``hdc-pin --help`` stays fast. numpy, Pinocchio, dask,
distributed, tqdm and matplotlib are imported when a map runs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from pathlib import Path

from ..exceptions import ScenarioError
from ..options import check_positive
from .args import add_compact_flag, check_count, parse_numbers

#: The environment variable Dask's own tools read for the scheduler address.
SCHEDULER_VARIABLE = "DASK_SCHEDULER_ADDRESS"


def add_reach_parser(sub) -> None:
    """The ``reach`` subcommand."""
    p = sub.add_parser("reach", help="reactionless reachability map: plan many goals in parallel (local processes or Dask)")
    p.add_argument("scenario", type=Path)
    p.add_argument(
        "--out", required=True, type=Path, help="map folder: results.csv, results.parquet, plans/, map.png, map.html (resumed if it holds this map)"
    )
    goals = p.add_argument_group("goals (give one of --grid, --radius, --targets)")
    goals.add_argument("--grid", type=float, metavar="SPACING", help="grid of this spacing [m] around the start end effector")
    goals.add_argument("--extent", metavar="E[,EY[,EZ]]", help="--grid: half-widths of the grid [m] (one for every axis, or per axis)")
    goals.add_argument("--radius", metavar="R[,R2...]", help="goals at this distance [m] from the start end effector")
    goals.add_argument("--directions", type=int, metavar="N", help="--radius: directions on the sphere (on the circle for a planar arm)")
    goals.add_argument("--targets", type=Path, metavar="FILE", help="goal positions [m] from a CSV (x,y,z) or JSON ([[x,y,z], ...]) file")
    p.add_argument(
        "--target-rpy",
        help="R,P,Y: a pose map: every goal with this end-effector frame orientation (world frame, roll-pitch-yaw [rad]; "
        "default: the scenario's goal.rpy or quaternion_xyzw, if it gives one)",
    )
    p.add_argument("--seed", type=int, help="base planner seed (default: the scenario's); each goal's seed is derived from it and the goal")
    p.add_argument("--max-evaluations", type=int, help="evaluation budget per goal (default: the scenario's)")
    p.add_argument("--mode", choices=("auto", "slots", "long", "optimal"), help="planner mode (default: the scenario's planner.mode)")
    p.add_argument("--max-time", type=float, help="wall-time limit per goal [s] (default: the scenario's planner.max_time)")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help=f"plan on this Dask distributed scheduler (tcp://host:port; default: ${SCHEDULER_VARIABLE} if set, else local processes)",
    )
    p.add_argument("--no-pictures", action="store_true", help="do not draw map.png and map.html")
    add_compact_flag(p)
    p.set_defaults(run=run_reach)


def add_bench_reach_parser(bench) -> None:
    """The ``bench reach`` subcommand."""
    b = bench.add_parser("reach", help="goals per second of maps on 1 and 2 local workers and a 2-worker Dask LocalCluster")
    b.add_argument("--json", action="store_true")
    b.add_argument("--scenario", type=Path, help="scenario (default: scenarios/paper_planar3.toml)")
    b.add_argument("--goals", type=int, default=16, help="goals of the map (a circle or sphere of directions)")
    b.add_argument("--radius", type=float, default=0.3, help="their distance from the start end effector [m]")
    b.add_argument("--max-evaluations", type=int, default=400, help="evaluation budget per goal")
    b.add_argument("--mode", choices=("auto", "slots", "long"), default="slots", help="planner mode")
    b.add_argument("--external", action="store_true", help="also run on a `dask scheduler` and `dask worker` started on 127.0.0.1")
    b.set_defaults(run=run_bench_reach)


def _goal_set(problem, args: argparse.Namespace):
    """The goal set the flags ask for."""
    from ..model import is_planar_arm
    from ..reachability.goals import grid_goals, read_targets, sphere_goals

    given = [name for name in ("grid", "radius", "targets") if getattr(args, name) is not None]
    if len(given) != 1:
        raise ScenarioError("goals", "give exactly one of --grid SPACING --extent E, --radius R --directions N, --targets FILE")
    for flag, owner in (("extent", "grid"), ("directions", "radius")):  # a flag of another goal set would be ignored
        if getattr(args, flag) is not None and getattr(args, owner) is None:
            raise ScenarioError(f"--{flag}", f"goes with --{owner} only (the goals here come from --{given[0]})")
    if args.targets is not None:
        return read_targets(args.targets)
    start = problem.rollout.ee_start_world
    planar = is_planar_arm(problem.arm, problem.start)
    if args.grid is not None:
        if args.extent is None:
            raise ScenarioError("--extent", "--grid needs --extent E (half-width of the grid [m]), or EX,EY[,EZ]")
        return grid_goals(start, args.grid, parse_numbers("--extent", args.extent, "numbers in metres", (1, 2, 3), minimum=0), planar)
    if args.directions is None:
        raise ScenarioError("--directions", "--radius needs --directions N")
    radii = parse_numbers("--radius", args.radius, "numbers in metres", tuple(range(1, 101)), minimum=0)
    return sphere_goals(start, radii, args.directions, planar)


class TerminalProgress:
    """A tqdm bar on the terminal (done/total, reached share, ETA), for ``progress`` of :func:`hdc_pin.reachability.map.reach`."""

    def __init__(self, stream=None) -> None:
        self.stream = stream or sys.stdout
        self.bar = None

    def __call__(self, row: dict | None, done: int, total: int, reached: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="goal", file=self.stream, dynamic_ncols=True, smoothing=0.1)
        self.bar.set_postfix_str(f"reached {reached}/{done} ({100 * reached / max(done, 1):.0f} %)", refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _client(args: argparse.Namespace):
    """The Dask client of ``--scheduler`` (or $DASK_SCHEDULER_ADDRESS), or None for local processes."""
    address = args.scheduler if args.scheduler is not None else os.environ.get(SCHEDULER_VARIABLE) or None
    if address is None:
        return None
    if not address.strip():
        raise ScenarioError("--scheduler", "is empty: give the scheduler's address (tcp://host:port), or leave --scheduler out to plan locally")
    if args.workers is not None:
        raise ScenarioError("--workers", "sets local worker processes; with --scheduler the cluster's workers plan")
    from ..reachability.runners import connect

    return connect(address)


#: Signals a map stops on as on Ctrl-C (SIGINT): what ``timeout``, service managers and a closed terminal send.
STOP_SIGNALS = ("SIGTERM", "SIGHUP")


@contextlib.contextmanager
def stop_signals_interrupt():
    """Within the block, SIGTERM and SIGHUP raise ``KeyboardInterrupt`` as SIGINT does, so the
    worker processes are stopped and ``results.csv`` is rebuilt before the exit (130)."""
    previous = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers live in the main thread only
        for name in STOP_SIGNALS:
            number = getattr(signal, name, None)
            if number is not None:
                previous[number] = signal.signal(number, signal.default_int_handler)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def worker_count(requested: int | None) -> int | None:
    """``--workers``, at most one per core (a larger number is lowered, with a line saying so).

    A map's workers are CPU-bound, each holding its own model (a few hundred MB
    at the peak): more processes than cores only share the cores and add memory.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if requested is not None and requested > cores:
        print(f"--workers {requested}: this machine has {cores} cores; running {cores} worker processes")
        return cores
    return requested


def run_reach(args: argparse.Namespace) -> int:
    """``hdc-pin reach``: exit 0 once every goal is finished (reached or not), 1 if the cluster
    cancelled some (rerun to finish), 2 on bad input, 130 on Ctrl-C (or SIGTERM, SIGHUP)."""
    from ..problem import Problem
    from ..reachability.map import reach
    from ..reachability.store import PARQUET, TABLE
    from ..scenario import load_task
    from ..task import rpy_quaternion

    check_count("--seed", args.seed, 0)
    check_count("--max-evaluations", args.max_evaluations, 1)
    check_count("--workers", args.workers, 1, 1024)
    if args.out.exists() and not args.out.is_dir():
        raise ScenarioError("--out", f"{args.out} is a file, not a folder: --out names the map folder")
    task = load_task(args.scenario)
    options = task.planner
    for name in ("seed", "max_evaluations", "mode", "max_time"):
        value = getattr(args, name)
        if value is not None:
            options = options.replace(**{name: value})  # checked: OptionError names the planner key
    task = task.replace(planner=options)
    problem = Problem(task)
    if args.target_rpy is not None:  # a pose map: every goal point with this end-effector frame orientation
        rpy = parse_numbers("--target-rpy", args.target_rpy, "R,P,Y in radians", counts=(3,))
        problem = problem.with_goal(problem.goal, orientation_xyzw=rpy_quaternion(rpy, "--target-rpy"))
    goal_set = _goal_set(problem, args)
    client = _client(args)
    workers = worker_count(args.workers)
    where = f"Dask scheduler {client.scheduler.address}" if client is not None else "local processes"
    bar = TerminalProgress() if sys.stdout.isatty() else None
    try:
        with stop_signals_interrupt():
            table = reach(problem, goal_set, client, out=args.out, workers=workers, progress=bar, pictures=not args.no_pictures, compact=args.compact)
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
    if table.replanned:
        print(
            f"planned {len(table.replanned)} goals again whose row files disagreed with the map "
            f"(first: {table.replanned[0]})"
        )
    if table.classified:
        print(f"classified {table.classified} goals of a map made before the classes or the proofs (kinematic check, proof; not planned again)")
    reached = sum(r["reached"] is True for r in table.rows)
    failed = sum(r["stop"] == "failed" for r in table.rows)
    print(
        f"{len(table)} goals ({table.resumed} done before this run), {reached} reached ({100 * reached / max(len(table), 1):.0f} %), "
        f"{failed} failed, on {where}"
    )
    counts = table.class_counts
    proven = sum(r.get("proven") is True for r in table.rows)
    print(
        "classes: " + ", ".join(f"{n} {name.replace('_', ' ')}" for name, n in counts.items())
        + f"; {proven} of the {counts['kinematically_unreachable']} kinematically unreachable proven so (branch and bound)"
    )
    print(f"wrote {args.out / TABLE} and {args.out / PARQUET}")
    missing = len(goal_set) - len(table)
    if missing:  # a cluster that cancelled goals: they are planned by the next run
        print(f"{missing} of {len(goal_set)} goals were not planned (cancelled by the cluster): rerun the command to finish the map")
        return 1
    return 0


def run_bench_reach(args: argparse.Namespace) -> int:
    """``hdc-pin bench reach``: prints the table (or JSON)."""
    import json

    from ..bench.reach import bench_reach, format_reach_table

    check_count("--goals", args.goals, 2, 10000)
    check_count("--max-evaluations", args.max_evaluations, 1)
    check_positive("--radius", args.radius)
    result = bench_reach(
        args.scenario,
        goals=args.goals,
        radius=args.radius,
        max_evaluations=args.max_evaluations,
        mode=args.mode,
        external=args.external,
    )
    print(json.dumps(result, indent=2) if args.json else format_reach_table(result))
    return 0
