"""The ``hdc-pin`` command line (documented in docs/formats.md).

Exit codes: 0 done; 1 ran but the goal was not reached (``plan``) or a
``verify`` threshold was exceeded; 2 bad input, with one line on stderr
that names the problem and no output file created or overwritten.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__
from .exceptions import HdcPinError, ScenarioError


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parse_target(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ScenarioError("--target", f"expected X,Y,Z in metres, got {text!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ScenarioError("--target", f"expected three finite numbers X,Y,Z, got {text!r}")
    return values  # type: ignore[return-value]


def _build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(prog="hdc-pin", description="Reactionless path planning by holonomic distribution control.")
    parser.add_argument("--version", action="version", version=f"hdc-pin {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_ArgumentParser)

    p = sub.add_parser("plan", help="plan a reactionless path and write the plan file")
    p.add_argument("scenario", type=Path)
    p.add_argument("--out", required=True, type=Path, help="plan file to write (JSON)")
    p.add_argument("--target", help="X,Y,Z: replaces the scenario's goal [m]")
    p.add_argument("--seed", type=int, help="planner seed (default: the scenario's)")
    p.add_argument("--max-evaluations", type=int, help="evaluation budget (default: the scenario's)")
    p.add_argument(
        "--mode",
        choices=("auto", "slots", "long"),
        help="planner: slots (MADS over planner.segments slots), long (long-horizon steering), "
        "auto (slots, then steering when they stall); default: the scenario's planner.mode",
    )
    p.add_argument("--max-time", type=float, help="wall-time limit of the planner [s] (default: the scenario's planner.max_time)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")

    p = sub.add_parser("simulate", help="roll out a given primitive sequence and write a plan file")
    p.add_argument("scenario", type=Path)
    p.add_argument("--segments", required=True, help='signed primitive:duration, e.g. "1:17.5,2:12.4,-3:1.1,0:7"')
    p.add_argument("--out", required=True, type=Path, help="plan file to write (JSON)")
    p.add_argument("--target", help="X,Y,Z: replaces the scenario's goal [m]")

    p = sub.add_parser("primitives", help="list the primitives of a scenario's arm")
    p.add_argument("scenario", type=Path)
    p.add_argument("--json", action="store_true", help="print JSON rows")

    p = sub.add_parser("verify", help="replay a plan through the full momentum equations")
    p.add_argument("plan", type=Path)
    p.add_argument("--substeps", type=int, default=1, help="Magnus steps per sample interval (default 1)")
    p.add_argument("--max-attitude-deviation", type=float, help="exit 1 if the attitude deviation exceeds this [rad]")
    p.add_argument("--max-position-error", type=float, help="exit 1 if the end effector misses the goal by more [m]")
    p.add_argument(
        "--min-clearance",
        type=float,
        help="exit 1 if two checked collision bodies come closer than this [m] (at most the 0.05 m resolution)",
    )
    p.add_argument(
        "--check-rate-limits",
        action="store_true",
        help="exit 1 if a joint velocity exceeds the URDF's limit, also for a plan not timed under limits "
        "(a timed plan is always checked)",
    )

    p = sub.add_parser("replay", help="meshcat replay: live in the browser, or a self-contained HTML file")
    p.add_argument("plan", type=Path)
    p.add_argument("--html", type=Path, help="write one HTML file that plays offline instead of serving")
    p.add_argument("--open", action="store_true", help="open the live viewer in a browser")
    p.add_argument(
        "--speed",
        type=float,
        help="plan seconds per second of playback (default: real time, or faster so that a plan longer than 30 s plays in 30 s)",
    )

    p = sub.add_parser("figures", help="PNG figures of a plan (the paper's Figs. 1-3 and the attitude deviation)")
    p.add_argument("plan", type=Path)
    p.add_argument("--out-dir", required=True, type=Path)

    p = sub.add_parser("retime", help="time a plan rest to rest, time-optimally under joint velocity and acceleration limits")
    p.add_argument("plan", type=Path)
    p.add_argument("--out", required=True, type=Path, help="timed plan file to write (JSON)")
    p.add_argument(
        "--max-acceleration",
        help="A or A1,...,An: joint acceleration limits [rad/s^2] (default: the plan's robot.acceleration_limits, else 1.0)",
    )

    p = sub.add_parser("export", help="export a timed plan: CSV, ROS 2 JointTrajectory YAML (+ base track), or JSON")
    p.add_argument("plan", type=Path)
    p.add_argument("--format", required=True, help="csv, ros2 or json")
    p.add_argument("--out", required=True, type=Path, help="file to write (ros2: also <stem>.base.yaml next to it)")

    from .reach_command import add_bench_reach_parser, add_reach_parser

    add_reach_parser(sub)

    p = sub.add_parser("bench", help="benchmarks")
    bench = p.add_subparsers(dest="bench", required=True, parser_class=_ArgumentParser)
    add_bench_reach_parser(bench)
    b = bench.add_parser("rollout", help="cost of a rate evaluation and of one evaluate, against the bare centroidal map")
    b.add_argument("--json", action="store_true")
    b.add_argument("--repeat", type=int, default=5, help="timing repeats; the best is kept")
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
    return parser


def _positive(name: str, value: int | None, minimum: int, maximum: int | None = None) -> None:
    if value is not None and value < minimum:
        raise ScenarioError(name, f"must be >= {minimum}, got {value}")
    if value is not None and maximum is not None and value > maximum:
        raise ScenarioError(name, f"must be <= {maximum}, got {value}")


def _threshold(name: str, value: float | None) -> None:
    """A verify threshold: finite and >= 0 (a NaN would turn its check off)."""
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise ScenarioError(name, f"must be a finite number >= 0, got {value}")


def _figure(value: float | None) -> str:
    """A measured figure for a status line (``None``: the replay did not give a finite value)."""
    return "not finite" if value is None else f"{value:.3g}"


#: Largest ``verify --substeps``: the replay's cost grows with it, its accuracy no longer does.
MAX_SUBSTEPS = 1000


def _cmd_plan(args: argparse.Namespace) -> int:
    from .plan_output import check_plan_outputs
    from .planner import explain, plan, terminal_progress
    from .problem import Problem

    _positive("--seed", args.seed, 0)
    _positive("--max-evaluations", args.max_evaluations, 1)
    target = _parse_target(args.target) if args.target else None
    problem = Problem.from_scenario(args.scenario, target=target)
    options = problem.task.planner
    if args.mode is not None:
        options = options.replace(mode=args.mode)
    if args.max_time is not None:
        options = options.replace(max_time=args.max_time)  # checked: OptionError names planner.max_time
    check_plan_outputs(problem, args.out)  # before planning: a bad --out costs nothing
    show = not args.quiet
    progress = terminal_progress() if show and sys.stderr.isatty() else None
    result = plan(problem, seed=args.seed, max_evaluations=args.max_evaluations, options=options, progress=progress)
    why = explain(result, problem)
    doc, _ = problem.write_plan(
        args.out,
        result.primitives,
        result.durations,
        result={
            "evaluations": result.evaluations,
            "wall_time": result.wall_time,
            "seed": result.seed,
            "stop": result.stop,
            "planner_error": result.error,
            "counts": result.counts,
            "mode": result.mode,
            "arc": result.arc,
            "segment_count": result.segment_count,
            **({"compression": result.compression} if result.compression else {}),
            **({"fidelity_gap": result.fidelity_gap} if result.fidelity_gap is not None else {}),
            **({"blocked": result.blocked} if result.blocked else {}),
            **({"reason": why} if why else {}),
        },
    )
    status = doc["result"]["status"]
    if show:
        active = [(p, t) for p, t in zip(result.primitives, result.durations) if p != 0 and t > 0]
        print(
            f"{status}: end-effector error {doc['result']['position_error']:.3g} m "
            f"(tolerance {problem.tolerance:g} m), attitude deviation (replay) "
            f"{_figure(doc['result']['attitude_deviation_max'])} rad, {result.evaluations} evaluations, "
            f"{result.wall_time:.2f} s (stop: {result.stop})"
        )
        print(f"{result.mode} plan: {result.segment_count} segments, joint arc {result.arc:.2f} rad", end="")
        if result.compression:
            c = result.compression
            print(f" (before shortening: {c['segments_before']} segments, {c['arc_before']:.2f} rad)", end="")
        print()
        if result.stop == "unreachable":
            print("the goal is farther from the system's fixed centre of mass than the arm can reach")
        elif status != "reached":
            print(
                "not every nearby point is reachable without reaction within these limits, this budget and "
                "time (README: 'Beyond a few primitives')"
            )
        if why:
            print(f"why: {why}")
        if len(active) <= 40:
            print("P:T = " + ",".join(f"{p}:{t:.4f}" for p, t in active))
        print(f"wrote {args.out}")
    return 0 if status == "reached" else 1


def _cmd_replay(args: argparse.Namespace) -> int:
    from .viz import replay

    out = replay(args.plan, args.html, open_browser=args.open, speed=args.speed)
    if out is not None:
        print(f"wrote {out}")
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from .figures import write_figures

    for path in write_figures(args.plan, args.out_dir):
        print(f"wrote {path}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .plan_output import check_plan_outputs
    from .problem import Problem, parse_segments

    target = _parse_target(args.target) if args.target else None
    problem = Problem.from_scenario(args.scenario, target=target)
    segments = parse_segments(args.segments)
    # any primitive of the model, whatever the planner settings allow; a bounded trajectory
    problem.check_sequence([s.primitive for s in segments], [s.duration for s in segments], key="--segments")
    check_plan_outputs(problem, args.out)
    doc, report = problem.write_plan(
        args.out,
        [s.primitive for s in segments],
        [s.duration for s in segments],
        result={"source": "simulate"},
    )
    result = doc["result"]
    print(
        f"wrote {args.out}: {result['status']}, end-effector error {result['position_error']:.3g} m, "
        f"joint-limit violation {result['joint_limit_violation']:.3g} rad, "
        f"attitude deviation (replay) {_figure(result['attitude_deviation_max'])} rad"
    )
    return 0


def _cmd_primitives(args: argparse.Namespace) -> int:
    from .problem import Problem

    problem = Problem.from_scenario(args.scenario)
    rows = [{"number": p.number, "joints": list(p.names)} for p in problem.primitives]
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{len(rows)} primitives ({problem.arm.m_b + 1} joints each, controlled axes {problem.arm.controlled_axes!r}):")
        for row in rows:
            print(f"  {row['number']:3d}  {', '.join(row['joints'])}")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from .planfile import load_plan
    from .verify import replay_plan

    _positive("--substeps", args.substeps, 1, MAX_SUBSTEPS)
    _threshold("--max-attitude-deviation", args.max_attitude_deviation)
    _threshold("--max-position-error", args.max_position_error)
    from .verify import COLLISION_RESOLUTION

    if args.min_clearance is not None and not (math.isfinite(args.min_clearance) and args.min_clearance <= COLLISION_RESOLUTION):
        raise ScenarioError("--min-clearance", f"must be finite and <= {COLLISION_RESOLUTION} m, got {args.min_clearance}")
    plan = load_plan(args.plan)
    report = replay_plan(plan, substeps=args.substeps).report
    print(json.dumps(report, indent=2, allow_nan=False))  # non-finite figures are null (listed in non_finite)

    def exceeds(value: float | None, limit: float | None) -> bool:
        """A check passes only on a finite value within its limit (None: not finite)."""
        return limit is not None and not (value is not None and value <= limit)

    closest = report["collision_distance_min"]
    failed = (
        bool(report["non_finite"])
        or bool(report["record_mismatches"])
        or exceeds(report["attitude_deviation_max"], args.max_attitude_deviation)
        or exceeds(report["end_effector_error_to_goal"], args.max_position_error)
        or (args.min_clearance is not None and closest is not None and not closest >= args.min_clearance)
        or (not report["rate_limits_held"] and (report["rate_limits_claimed"] or args.check_rate_limits))
    )
    return 1 if failed else 0


def _parse_accelerations(text: str) -> float | tuple[float, ...]:
    """``--max-acceleration A`` or ``A1,...,An`` [rad/s^2] (checked: finite, > 0)."""
    from .rate_limits import check_max_acceleration

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ScenarioError("--max-acceleration", f"expected A or A1,...,An in rad/s^2, got {text!r}") from None
    return check_max_acceleration("--max-acceleration", values[0] if len(values) == 1 else list(values))


def _cmd_retime(args: argparse.Namespace) -> int:
    from .retime import retime_plan

    accelerations = _parse_accelerations(args.max_acceleration) if args.max_acceleration is not None else None
    doc, report = retime_plan(args.plan, args.out, accelerations)
    timing = doc["timing"]
    print(
        f"wrote {args.out}: {timing['duration']:.4g} s (unit rate: {timing['unit_duration']:.4g} s), "
        f"largest velocity {report['joint_velocity_limit_ratio']:.4g} and acceleration "
        f"{_figure(report['joint_acceleration_limit_ratio'])} of their limits, attitude deviation (replay) "
        f"{_figure(report['attitude_deviation_max'])} rad"
    )
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from .export import export_plan

    for path in export_plan(args.plan, args.format, args.out):
        print(f"wrote {path}")
    return 0


def _parse_distances(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ScenarioError("--distances", f"expected comma-separated distances in metres, got {text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise ScenarioError("--distances", f"expected finite distances > 0, got {text!r}")
    return values


def _cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    if args.bench == "reach":
        from .reach_command import run_bench_reach

        return run_bench_reach(args)
    if args.bench == "rollout":
        _positive("--repeat", args.repeat, 1)
        rows = bench.bench_rollout(repeat=args.repeat)
        print(json.dumps(rows, indent=2) if args.json else bench.format_rollout_table(rows))
        return 0
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    unknown = [m for m in methods if m not in bench.PLANNER_METHODS]
    if unknown or not methods:
        raise ScenarioError("--methods", f"unknown method {unknown[0] if unknown else ''!r}; known: {', '.join(bench.PLANNER_METHODS)}")
    for name in ("seeds", "targets", "budget", "baseline_targets", "baseline_budget"):
        _positive(f"--{name.replace('_', '-')}", getattr(args, name), 1)
    def progress(row: dict) -> None:  # each row as soon as it is done: long runs keep what they have
        print(f"  done: {json.dumps(row)}", file=sys.stderr, flush=True)

    scenarios = list(args.scenario or [])
    if args.spatial or (args.sweep and not scenarios):
        scenarios += list(bench.SPATIAL_SCENARIOS)
    if args.sweep:
        distances = _parse_distances(args.distances)
        rows = []
        for scenario in scenarios:
            rows += bench.bench_sweep(scenario, distances=distances, budget=args.budget, progress=progress)
        summary = bench.summarize_sweep(rows)
        print(json.dumps({"goals": rows, "summary": summary}, indent=2) if args.json else bench.format_sweep_table(summary))
        return 0
    rows = []
    for scenario in scenarios or [None]:
        rows += bench.bench_planner(
            scenario,
            seeds=args.seeds,
            targets=args.targets,
            budget=args.budget,
            baseline_targets=args.baseline_targets,
            baseline_budget=args.baseline_budget,
            methods=methods,
            progress=progress,
        )
    print(json.dumps(rows, indent=2) if args.json else bench.format_planner_table(rows))
    return 0


def _cmd_reach(args: argparse.Namespace) -> int:
    from .reach_command import run_reach

    return run_reach(args)


_COMMANDS = {
    "plan": _cmd_plan,
    "replay": _cmd_replay,
    "figures": _cmd_figures,
    "simulate": _cmd_simulate,
    "primitives": _cmd_primitives,
    "verify": _cmd_verify,
    "bench": _cmd_bench,
    "retime": _cmd_retime,
    "export": _cmd_export,
    "reach": _cmd_reach,
}


def _join_negative_values(argv: Sequence[str]) -> list[str]:
    """``--segments -3:1.1,...`` -> ``--segments=-3:1.1,...`` (argparse would take it for an option)."""
    out: list[str] = []
    it = iter(argv)
    for arg in it:
        if arg in ("--segments", "--target"):
            value = next(it, None)
            out.append(arg if value is None else f"{arg}={value}")
        else:
            out.append(arg)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = _build_parser()
    try:
        args = parser.parse_args(_join_negative_values(sys.argv[1:] if argv is None else argv))
    except SystemExit as e:  # --help, --version, usage errors
        return int(e.code or 0)
    try:
        return _COMMANDS[args.command](args)
    except HdcPinError as e:
        message = " ".join(str(e).split())  # one line, whatever the cause
        print(f"hdc-pin: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hdc-pin: interrupted", file=sys.stderr)
        return 130


def main_entry() -> None:
    """Console-script entry point: ``sys.exit(main())``."""
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:  # e.g. piped into `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 0
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    main_entry()
