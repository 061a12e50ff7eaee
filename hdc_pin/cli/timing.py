"""``hdc-pin retime`` and ``export``: a plan timed under joint limits, and the files robot stacks load."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .args import add_compact_flag, figure, parse_numbers


def add_parsers(sub) -> None:
    """The ``retime`` and ``export`` subcommands."""
    p = sub.add_parser("retime", help="time a plan rest to rest, time-optimally under joint velocity and acceleration limits")
    p.add_argument("plan", type=Path)
    p.add_argument("--out", required=True, type=Path, help="timed plan file to write (JSON)")
    p.add_argument(
        "--max-acceleration",
        help="A or A1,...,An: joint acceleration limits [rad/s^2] (default: the plan's robot.acceleration_limits, else 1.0)",
    )
    add_compact_flag(p)
    p.set_defaults(run=run_retime)

    p = sub.add_parser("export", help="export a timed plan: CSV, ROS 2 JointTrajectory YAML (+ base track), JSON, or a ROS 2 bag (MCAP)")
    p.add_argument("plan", type=Path)
    p.add_argument("--format", required=True, help="csv, ros2, json or rosbag2")
    p.add_argument("--out", required=True, type=Path, help="file to write (ros2: also <stem>.base.yaml next to it; rosbag2: a new folder)")
    p.add_argument("--point-spacing", type=float, help="export points at most about this far apart [s] (default: every sample)")
    p.add_argument(
        "--max-attitude-deviation",
        type=float,
        help="bound on the attitude deviation the controller's interpolation of the points causes [rad] (default 1e-6); "
        "without --point-spacing: export the sparsest points that hold it",
    )
    add_controller_arguments(p, "the controller the points are checked for")
    p.set_defaults(run=run_export)


def add_controller_arguments(p, what: str, interpolation_default: str | None = "quintic") -> None:
    """``--interpolation`` and ``--rate``: the joint_trajectory_controller that interpolates the points."""
    shown = f" (default {interpolation_default})" if interpolation_default else ""
    p.add_argument("--interpolation", default=interpolation_default, help=f"linear, cubic or quintic: {what}'s splines{shown}")
    p.add_argument("--rate", type=float, help=f"{what}'s update rate [Hz] (default 100)")


def parse_accelerations(text: str) -> float | tuple[float, ...]:
    """``--max-acceleration A`` or ``A1,...,An`` [rad/s^2] (checked: finite, > 0)."""
    from ..options import check_max_acceleration

    values = parse_numbers("--max-acceleration", text, "A or A1,...,An in rad/s^2", finite=False)
    return check_max_acceleration("--max-acceleration", values[0] if len(values) == 1 else list(values))


def run_retime(args: argparse.Namespace) -> int:
    """``hdc-pin retime``: write the plan timed under limits, print its duration and limit ratios."""
    from ..planfile.retimed import retime_plan

    accelerations = parse_accelerations(args.max_acceleration) if args.max_acceleration is not None else None
    doc, report = retime_plan(args.plan, args.out, accelerations, compact=args.compact)
    timing = doc["timing"]
    print(
        f"wrote {args.out}: {timing['duration']:.4g} s (unit rate: {timing['unit_duration']:.4g} s), "
        f"largest velocity {report['joint_velocity_limit_ratio']:.4g} and acceleration "
        f"{figure(report['joint_acceleration_limit_ratio'])} of their limits, attitude deviation (replay) "
        f"{figure(report['attitude_deviation_max'])} rad"
    )
    limits = doc["robot"]["acceleration_limits"]
    shown = f"{limits[0]:g}" if len(set(limits)) == 1 else ", ".join(f"{a:g}" for a in limits)
    print(f"acceleration limits {shown} rad/s^2, from {timing['acceleration_limits_source']}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    """``hdc-pin export``: the files of a timed plan; the points' spacing and controller deviation on stderr."""
    from ..timing.export import Density, export_trajectory
    from ..timing.interpolation import DEFAULT_RATE

    rate = DEFAULT_RATE if args.rate is None else args.rate
    density = Density(args.point_spacing, args.max_attitude_deviation, args.interpolation, rate)
    done = export_trajectory(args.plan, args.format, args.out, density)
    for path in done.files:
        print(f"wrote {path}")
    choice = done.choice
    asked = "every sample" if choice.spacing is None else f"point spacing {choice.spacing:.6g} s"
    print(
        f"export: {choice.points.size} points ({asked}, largest gap {choice.gap:.6g} s); {density.interpolation} "
        f"controller at {rate:g} Hz: attitude deviation {choice.deviation:.3g} rad (bound {done.bound:g} rad)",
        file=sys.stderr,
    )
    return 0
