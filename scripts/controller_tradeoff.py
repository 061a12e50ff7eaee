"""The trade-off in docs/timing.md: exported points per second against the attitude deviation a controller causes.

For each scenario's timed plan (``hdc-pin plan`` then ``hdc-pin retime``,
made here unless ``--plans DIR`` holds ``<scenario>_timed.json``) and each
interpolation of a ROS 2 ``joint_trajectory_controller`` (linear, cubic,
quintic), the points ``export --point-spacing S`` writes are replayed as the
controller interpolates them at ``--rate`` Hz
(:func:`hdc_pin.timing.interpolation.replay_controller`), for every sample and
the spacings ``--spacings``; it prints the points per second of motion and the
largest attitude deviation [rad]. Then, per interpolation, the sparsest
spacing that holds ``--bound`` (``export --max-attitude-deviation``,
:func:`hdc_pin.timing.interpolation.choose_spacing`).

Run: .venv/bin/python scripts/controller_tradeoff.py [--plans DIR] [--rate 100] [--bound 1e-6]
(plans every scenario first when needed: a minute or two; the replays a few minutes).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from hdc_pin.cli import main
from hdc_pin.planfile import load_plan
from hdc_pin.planfile.read import arm_of_plan
from hdc_pin.timing.interpolation import INTERPOLATIONS, choose_spacing, evaluate_spacing

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("paper_planar3", "paper_planar3_xi", "ur5_satellite", "panda_satellite", "kinova_satellite")


def timed_plan(name: str, folder: Path) -> Path:
    """``<folder>/<name>_timed.json``, planned and retimed (default limits) if it is not there."""
    timed = folder / f"{name}_timed.json"
    if not timed.is_file():
        unit = folder / f"{name}.json"
        assert main(["plan", str(ROOT / "scenarios" / f"{name}.toml"), "--out", str(unit), "--quiet"]) in (0, 1)
        assert main(["retime", str(unit), "--out", str(timed)]) == 0
    return timed


def main_script() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", type=Path, help="folder of <scenario>_timed.json (made if missing)")
    parser.add_argument("--rate", type=float, default=100.0, help="controller rate [Hz]")
    parser.add_argument("--bound", type=float, default=1e-6, help="attitude deviation bound [rad]")
    parser.add_argument("--spacings", default="0.05,0.1,0.2,0.5,1", help="point spacings [s]")
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    args = parser.parse_args()
    folder = args.plans or Path(tempfile.mkdtemp(prefix="hdc-pin-tradeoff-"))
    folder.mkdir(parents=True, exist_ok=True)
    spacings = [None] + [float(s) for s in args.spacings.split(",")]
    for name in args.scenarios.split(","):
        plan = load_plan(timed_plan(name, folder))
        arm = arm_of_plan(plan)
        arrays = (plan.time, plan.joints_path, plan.joint_velocities, plan.joint_accelerations, plan.segment_index)
        duration = float(plan.time[-1] - plan.time[0])
        print(f"\n{name}: {duration:.2f} s, {plan.time.size} samples, {len(plan.segments)} segments, {args.rate:g} Hz")
        print("| point spacing | points | points/s | " + " | ".join(f"{k} [rad]" for k in INTERPOLATIONS) + " |")
        for spacing in spacings:
            row = [evaluate_spacing(arm, *arrays, spacing, kind, args.rate) for kind in INTERPOLATIONS]
            n = row[0].points.size
            label = "every sample" if spacing is None else f"{spacing:g} s"
            print(f"| {label} | {n} | {n / duration:.1f} | " + " | ".join(f"{c.deviation:.2g}" for c in row) + " |")
        for kind in INTERPOLATIONS:
            start = time.perf_counter()
            choice = choose_spacing(arm, *arrays, kind, args.rate, args.bound)
            spent = time.perf_counter() - start
            if choice is None:
                print(f"{kind}: no spacing holds {args.bound:g} rad (every sample exceeds it) [{spent:.1f} s]")
                continue
            n = choice.points.size
            spacing = "every sample" if choice.spacing is None else f"{choice.spacing:.4g} s"
            print(
                f"{kind}: sparsest for {args.bound:g} rad: spacing {spacing}, {n} points ({n / duration:.1f}/s, "
                f"{100 * n / plan.time.size:.0f} % of the samples), deviation {choice.deviation:.2g} rad [{spent:.1f} s]"
            )


if __name__ == "__main__":
    main_script()
