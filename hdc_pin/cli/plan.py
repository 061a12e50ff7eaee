"""``hdc-pin plan``, ``simulate`` and ``primitives``: from a scenario to a plan file."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..exceptions import ScenarioError
from .args import add_compact_flag, check_count, figure, parse_numbers, parse_target


def add_parsers(sub) -> None:
    """The ``plan``, ``simulate`` and ``primitives`` subcommands."""
    p = sub.add_parser("plan", help="plan a reactionless path and write the plan file")
    p.add_argument("scenario", type=Path)
    p.add_argument("--out", required=True, type=Path, help="plan file to write (JSON)")
    p.add_argument("--target", help="X,Y,Z: replaces the scenario's goal [m]")
    p.add_argument(
        "--target-joints",
        help="Q1,Q2,...: a joint-configuration goal instead (rad, in the order of the plan's joints; --target-joints=-0.5,... "
        "when the first is negative)",
    )
    p.add_argument(
        "--target-rpy",
        help="R,P,Y: a pose goal: the end-effector frame's orientation in the world frame at the goal point (--target or "
        "the scenario's), roll-pitch-yaw [rad], R = Rz(Y) Ry(P) Rx(R)",
    )
    p.add_argument(
        "--base-rpy",
        help="R,P,Y: an attitude manoeuvre instead: turn the base to this orientation relative to its start (rad, "
        "R = Rz(Y) Ry(P) Rx(R)) by arm motion alone, the arm back at its start (or at --target-joints)",
    )
    p.add_argument("--seed", type=int, help="planner seed (default: the scenario's)")
    p.add_argument("--max-evaluations", type=int, help="evaluation budget (default: the scenario's)")
    p.add_argument(
        "--mode",
        choices=("auto", "slots", "long", "optimal"),
        help="planner: slots (MADS over planner.segments slots), long (long-horizon steering), optimal (trajectory "
        "optimiser, realised with primitives), auto (slots, then the optimiser, then steering); default: the scenario's planner.mode",
    )
    p.add_argument(
        "--kind",
        choices=("primitives", "continuous"),
        help="primitives (the paper's: a sequence of primitives), continuous (the optimised path, every joint moving "
        "at once in the reaction null space; goes beyond the paper); default: the scenario's planner.kind",
    )
    p.add_argument("--max-time", type=float, help="wall-time limit of the planner [s] (default: the scenario's planner.max_time)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_compact_flag(p)
    p.set_defaults(run=run_plan)

    p = sub.add_parser("simulate", help="roll out a given primitive sequence and write a plan file")
    p.add_argument("scenario", type=Path)
    p.add_argument("--segments", required=True, help='signed primitive:duration, e.g. "1:17.5,2:12.4,-3:1.1,0:7"')
    p.add_argument("--out", required=True, type=Path, help="plan file to write (JSON)")
    p.add_argument("--target", help="X,Y,Z: replaces the scenario's goal [m]")
    add_compact_flag(p)
    p.set_defaults(run=run_simulate)

    p = sub.add_parser("primitives", help="list the primitives of a scenario's arm")
    p.add_argument("scenario", type=Path)
    p.add_argument("--json", action="store_true", help="print JSON rows")
    p.set_defaults(run=run_primitives)


def run_plan(args: argparse.Namespace) -> int:
    """``hdc-pin plan``: exit 0 reached, 1 not reached (the plan is still written)."""
    from ..planfile.write import check_plan_outputs, write_plan
    from ..planner import explain, plan, terminal_progress
    from ..problem import Problem

    check_count("--seed", args.seed, 0)
    check_count("--max-evaluations", args.max_evaluations, 1)
    if args.target and args.target_joints:
        raise ScenarioError("--target-joints", "give --target (an end-effector point) or --target-joints, not both")
    if args.target and args.base_rpy:
        raise ScenarioError("--base-rpy", "a manoeuvre with an end-effector goal is not supported: give --base-rpy alone or with --target-joints")
    target = parse_target(args.target) if args.target else None
    joints = parse_numbers("--target-joints", args.target_joints, "Q1,Q2,... in radians") if args.target_joints else None
    base_rpy = parse_numbers("--base-rpy", args.base_rpy, "R,P,Y in radians", counts=(3,)) if args.base_rpy else None
    target_rpy = parse_numbers("--target-rpy", args.target_rpy, "R,P,Y in radians", counts=(3,)) if args.target_rpy else None
    if target_rpy is not None and (joints is not None or base_rpy is not None):
        raise ScenarioError("--target-rpy", "a pose goal is a point and an orientation: not with --target-joints or --base-rpy")
    problem = Problem.from_scenario(args.scenario, target=target, target_joints=joints, base_rpy=base_rpy, target_rpy=target_rpy)
    options = problem.task.planner
    if args.mode is not None:
        options = options.replace(mode=args.mode)
    if args.kind is not None:
        options = options.replace(kind=args.kind)
    if args.max_time is not None:
        options = options.replace(max_time=args.max_time)  # checked: OptionError names planner.max_time
    check_plan_outputs(problem, args.out)  # before planning: a bad --out costs nothing
    show = not args.quiet
    progress = terminal_progress() if show and sys.stderr.isatty() else None
    result = plan(problem, seed=args.seed, max_evaluations=args.max_evaluations, options=options, progress=progress)
    why = explain(result, problem)
    doc, _ = write_plan(
        problem,
        args.out,
        result.primitives,
        result.durations,
        result=result.result_block(reason=why),
        compact=args.compact,
        continuous=result.continuous,
    )
    status = doc["result"]["status"]
    if show:
        active = [(p, t) for p, t in zip(result.primitives, result.durations) if p != 0 and t > 0]
        print(
            f"{status}: end-effector error {doc['result']['position_error']:.3g} m "
            f"(tolerance {problem.tolerance:g} m), attitude deviation (replay) "
            f"{figure(doc['result']['attitude_deviation_max'])} rad, {result.evaluations} evaluations, "
            f"{result.wall_time:.2f} s (stop: {result.stop})"
        )
        if "orientation_error" in doc["result"]:
            print(f"pose goal: orientation error (replay) {figure(doc['result']['orientation_error'])} rad "
                  f"(tolerance {problem.task.goal.orientation_tolerance:g} rad)")
        if "rotation_error" in doc["result"]:
            print(f"manoeuvre: base orientation error (replay) {figure(doc['result']['rotation_error'])} rad "
                  f"(tolerance {problem.task.goal.base_tolerance:g} rad), the arm ends {doc['result']['joint_error']:.3g} rad from its end configuration")
        elif "joint_error" in doc["result"]:
            print(f"joint goal: largest joint error {doc['result']['joint_error']:.3g} rad (tolerance {problem.task.goal.joint_tolerance:g} rad)")
        if result.mode in ("continuous", "manoeuvre"):
            samples = 0 if result.continuous is None else len(result.continuous.time)
            print(f"{result.mode} plan: {samples} samples, joint arc {result.arc:.2f} rad", end="")
            if result.closure.get("isoperimetric_arc"):
                print(f" (isoperimetric estimate {result.closure['isoperimetric_arc']:.2f} rad)", end="")
        else:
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
                "time (docs/method.md: 'Long-horizon steering')"
            )
        if why:
            print(f"why: {why}")
        if active and len(active) <= 40:
            print("P:T = " + ",".join(f"{p}:{t:.4f}" for p, t in active))
        print(f"wrote {args.out}")
    return 0 if status == "reached" else 1


def run_simulate(args: argparse.Namespace) -> int:
    """``hdc-pin simulate``: roll out a given sequence into a plan file."""
    from ..planfile.write import check_plan_outputs, write_plan
    from ..problem import Problem, parse_segments

    target = parse_target(args.target) if args.target else None
    problem = Problem.from_scenario(args.scenario, target=target)
    segments = parse_segments(args.segments)
    primitives, durations = [s.primitive for s in segments], [s.duration for s in segments]
    # any primitive of the model, whatever the planner settings allow; a bounded trajectory
    problem.check_sequence(primitives, durations, key="--segments")
    check_plan_outputs(problem, args.out)
    doc, _ = write_plan(problem, args.out, primitives, durations, result={"source": "simulate"}, compact=args.compact)
    result = doc["result"]
    print(
        f"wrote {args.out}: {result['status']}, end-effector error {result['position_error']:.3g} m, "
        f"joint-limit violation {result['joint_limit_violation']:.3g} rad, "
        f"attitude deviation (replay) {figure(result['attitude_deviation_max'])} rad"
    )
    return 0


def run_primitives(args: argparse.Namespace) -> int:
    """``hdc-pin primitives``: the arm's primitives, as a list or JSON rows."""
    from ..problem import Problem

    problem = Problem.from_scenario(args.scenario)
    rows = [{"number": p.number, "joints": list(p.names)} for p in problem.primitives]
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"{len(rows)} primitives ({problem.arm.m_b + 1} joints each, controlled axes {problem.arm.controlled_axes!r}):")
        for row in rows:
            print(f"  {row['number']:3d}  {', '.join(row['joints'])}")
    return 0
