"""``hdc-pin verify``, ``replay`` and ``figures``: what a plan file shows and proves."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from ..exceptions import ScenarioError
from .args import check_count, check_threshold

#: Largest ``verify --substeps``: the replay's cost grows with it, its accuracy no longer does.
MAX_SUBSTEPS = 1000
#: ``replay --max-frames``: the default (meshcat's keyframes, :data:`hdc_pin.present.scene.MAX_FRAMES`) and the largest.
MAX_FRAMES = 3000
MAX_FRAMES_LIMIT = 100000


def add_parsers(sub) -> None:
    """The ``verify``, ``replay`` and ``figures`` subcommands."""
    p = sub.add_parser("verify", help="replay a plan through the full momentum equations")
    p.add_argument("plan", type=Path)
    p.add_argument("--substeps", type=int, default=1, help="Magnus steps per sample interval (default 1)")
    p.add_argument("--max-attitude-deviation", type=float, help="exit 1 if the attitude deviation exceeds this [rad]")
    p.add_argument("--max-position-error", type=float, help="exit 1 if the end effector misses the goal by more [m]")
    p.add_argument("--max-joint-error", type=float, help="of a joint goal: exit 1 if any joint ends farther from it [rad]")
    p.add_argument("--max-orientation-error", type=float, help="of a pose goal: exit 1 if the end-effector frame ends farther from its orientation [rad]")
    p.add_argument("--max-rotation-error", type=float, help="of a manoeuvre: exit 1 if the base ends farther from the commanded orientation [rad]")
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
    p.add_argument(
        "--interpolation",
        help="linear, cubic or quintic: also replay the timed plan's points as a ROS 2 joint_trajectory_controller "
        "interpolates them (controller_* keys; --max-attitude-deviation applies to them too)",
    )
    p.add_argument("--rate", type=float, help="the controller's update rate [Hz] (default 100; with --interpolation)")
    p.add_argument("--point-spacing", type=float, help="replay the points 'export --point-spacing' writes [s] (default: every sample)")
    p.set_defaults(run=run_verify)

    p = sub.add_parser("replay", help="meshcat replay: live in the browser, or a self-contained HTML file")
    p.add_argument("plan", type=Path)
    p.add_argument("--html", type=Path, help="write one HTML file that plays offline instead of serving")
    p.add_argument("--open", action="store_true", help="open the live viewer in a browser")
    p.add_argument(
        "--speed",
        type=float,
        help="plan seconds per second of playback (default: real time, or faster so that a plan longer than 30 s plays in 30 s)",
    )
    p.add_argument(
        "--max-frames",
        type=int,
        default=MAX_FRAMES,
        help=f"most animation keyframes, 2..{MAX_FRAMES_LIMIT} (default {MAX_FRAMES}: 30 per second of playback up to it)",
    )
    p.add_argument(
        "--no-thinning",
        action="store_true",
        help="keep every keyframe and path point (default: drop those the viewer's interpolation reproduces to 1e-4 of the scene)",
    )
    p.set_defaults(run=run_replay)

    p = sub.add_parser("figures", help="PNG figures of a plan (the paper's Figs. 1-3 and the attitude deviation)")
    p.add_argument("plan", type=Path)
    p.add_argument("--out-dir", required=True, type=Path)
    p.set_defaults(run=run_figures)


def run_verify(args: argparse.Namespace) -> int:
    """``hdc-pin verify``: print the replay report (JSON); exit 1 when a check fails."""
    from ..planfile.format import load_plan
    from ..verify import COLLISION_RESOLUTION, null_non_finite, replay_plan

    check_count("--substeps", args.substeps, 1, MAX_SUBSTEPS)
    check_threshold("--max-attitude-deviation", args.max_attitude_deviation)
    check_threshold("--max-position-error", args.max_position_error)
    check_threshold("--max-joint-error", args.max_joint_error)
    check_threshold("--max-rotation-error", args.max_rotation_error)
    check_threshold("--max-orientation-error", args.max_orientation_error)
    if args.min_clearance is not None and not (math.isfinite(args.min_clearance) and args.min_clearance <= COLLISION_RESOLUTION):
        raise ScenarioError("--min-clearance", f"must be finite and <= {COLLISION_RESOLUTION} m, got {args.min_clearance}")
    if args.interpolation is None and (args.rate is not None or args.point_spacing is not None):
        raise ScenarioError("--rate" if args.rate is not None else "--point-spacing", "needs --interpolation linear, cubic or quintic")
    plan = load_plan(args.plan)
    if args.max_joint_error is not None and plan.goal_joints is None:
        raise ScenarioError("--max-joint-error", f"the plan's goal is an end-effector point, not joints ({args.plan})")
    if args.max_orientation_error is not None and plan.goal_orientation_xyzw is None:
        raise ScenarioError("--max-orientation-error", f"the plan's goal is not a pose (goal.kind is {plan.goal_kind!r}, {args.plan})")
    if args.max_rotation_error is not None and plan.base_rpy is None:
        raise ScenarioError("--max-rotation-error", f"the plan is not a manoeuvre (goal.kind is {plan.goal_kind!r}, {args.plan})")
    controller = None
    if args.interpolation is not None:
        from ..timing.interpolation import DEFAULT_RATE, check_plan_under_controller

        rate = DEFAULT_RATE if args.rate is None else args.rate
        controller = check_plan_under_controller(plan, args.interpolation, rate, args.point_spacing, args.substeps)
    report = replay_plan(plan, substeps=args.substeps).report
    if controller is not None:
        report.update(controller)
        report["non_finite"] += null_non_finite(controller)  # the others are None already
        report.update(controller)
    print(json.dumps(report, indent=2, allow_nan=False))  # non-finite figures are null (listed in non_finite)

    def exceeds(value: float | None, limit: float | None) -> bool:
        """A check passes only on a finite value within its limit (None: not finite)."""
        return limit is not None and not (value is not None and value <= limit)

    closest = report["collision_distance_min"]
    failed = (
        bool(report["non_finite"])
        or bool(report["record_mismatches"])
        or exceeds(report["attitude_deviation_max"], args.max_attitude_deviation)
        or (controller is not None and exceeds(report["controller_attitude_deviation_max"], args.max_attitude_deviation))
        or exceeds(report["end_effector_error_to_goal"], args.max_position_error)
        or exceeds(report.get("joint_error_to_goal"), args.max_joint_error)
        or exceeds(report.get("base_rotation_error"), args.max_rotation_error)
        or exceeds(report.get("orientation_error_to_goal"), args.max_orientation_error)
        or (args.min_clearance is not None and closest is not None and not closest >= args.min_clearance)
        or (not report["rate_limits_held"] and (report["rate_limits_claimed"] or args.check_rate_limits))
    )
    return 1 if failed else 0


def run_replay(args: argparse.Namespace) -> int:
    """``hdc-pin replay``: the HTML file, or the live viewer until Ctrl-C."""
    from ..present.viewer import replay

    check_count("--max-frames", args.max_frames, 2, MAX_FRAMES_LIMIT)
    out = replay(args.plan, args.html, open_browser=args.open, speed=args.speed, max_frames=args.max_frames, thin=not args.no_thinning)
    if out is not None:
        print(f"wrote {out}")
    return 0


def run_figures(args: argparse.Namespace) -> int:
    """``hdc-pin figures``: the PNG figures of a plan."""
    from ..present.figures import write_figures

    for path in write_figures(args.plan, args.out_dir):
        print(f"wrote {path}")
    return 0
