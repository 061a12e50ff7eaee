"""``hdc-pin bench planner --goal-kind base``: attitude manoeuvres by arm motion, every plan verified.

For each arm and each base axis it can turn, a manoeuvre of each angle
(default 5, 15 and 30 deg) with the arm back at its start
(:mod:`hdc_pin.search.manoeuvre`). One row per manoeuvre: reached (verify's
final base orientation within ``goal.base_tolerance`` of the commanded one,
the joints back within ``goal.joint_tolerance``, no pair closer than the
collision margin), the joint arc, the arc per degree, the isoperimetric
estimate ``2 sqrt(pi theta / sigma_1)`` of the shortest small loop (the
curvature's top singular value ``sigma_1`` at the start) and the arc against
it, verify's rotation error, the attitude's deviation from the plan's, the
closest approach, and the planner's time by stage.
"""

from __future__ import annotations

import math
import statistics
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

from ..planfile.write import write_plan
from ..planner import plan
from ..problem import Problem
from ..scenario import load_task
from . import SCENARIOS
from .sweep import fmt

#: The arms of the manoeuvre rows: the paper's planar arm and the UR5 and the Panda on their 500 kg buses.
MANOEUVRE_SCENARIOS = tuple(SCENARIOS / f"{name}.toml" for name in ("paper_planar3", "ur5_satellite", "panda_satellite"))
#: Commanded angles [deg].
MANOEUVRE_ANGLES = (5.0, 15.0, 30.0)


def bench_manoeuvres(
    arms: Sequence[tuple[str, Problem]] | None = None,
    angles_deg: Sequence[float] = MANOEUVRE_ANGLES,
    progress: Callable[[dict], None] | None = None,
    changes: dict | None = None,
) -> list[dict]:
    """Plan and verify a manoeuvre per arm, turnable axis and angle (module docstring)."""
    if arms is None:
        arms = [(Path(path).stem, Problem(load_task(path))) for path in MANOEUVRE_SCENARIOS]
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name, problem in arms:
            options = problem.task.planner.replace(**(changes or {}))
            for axis in problem.arm.controlled_axes:
                for degrees in angles_deg:
                    rpy = [math.radians(degrees) if a == axis else 0.0 for a in "xyz"]
                    goal = problem.with_base_goal(rpy)
                    result = plan(goal, options=options)
                    out = Path(folder) / f"{name}_{axis}_{degrees:g}.json"
                    doc, report = write_plan(goal, out, result.primitives, result.durations, result=result.result_block(), continuous=result.continuous)
                    estimate = result.closure.get("isoperimetric_arc")
                    clear = report["collision_free"] is not False
                    reached = doc["result"]["status"] == "reached" and clear and result.reached
                    row = {
                        "arm": name,
                        "axis": axis,
                        "degrees": float(degrees),
                        "reached": bool(reached),
                        "arc": result.arc if reached else None,
                        "arc_per_degree": result.arc / degrees if reached else None,
                        "isoperimetric_arc": estimate,
                        "arc_ratio": result.arc / estimate if reached and estimate else None,
                        "rotation_error": report.get("base_rotation_error"),
                        "joint_error": report.get("joint_error_to_goal"),
                        "attitude_deviation": report["attitude_deviation_max"],
                        "collision_distance_min": report["collision_distance_min"],
                        "wall_time": result.wall_time,
                        "stages": dict(result.stages),
                        "reason": result.optimal_reason if not reached else None,
                    }
                    rows.append(row)
                    if progress:
                        progress(row)
    return rows


def format_manoeuvre_table(rows: list[dict]) -> str:
    """A plain-text table: one line per manoeuvre."""
    header = (f"{'arm':16s} {'axis':>4s} {'deg':>5s} {'reached':>7s} {'arc rad':>8s} {'rad/deg':>7s} {'iso rad':>8s} {'x iso':>6s} "
              f"{'rot err':>8s} {'follow':>8s} {'clear m':>8s} {'time s':>7s}")
    lines = [header, "-" * len(header)]
    for r in rows:
        lines.append(
            f"{r['arm']:16s} {r['axis']:>4s} {r['degrees']:5.0f} {'yes' if r['reached'] else 'no':>7s} {fmt(r['arc'], '8.2f')} "
            f"{fmt(r['arc_per_degree'], '7.2f')} {fmt(r['isoperimetric_arc'], '8.2f')} {fmt(r['arc_ratio'], '6.2f')} "
            f"{fmt(r['rotation_error'], '8.1e')} {fmt(r['attitude_deviation'], '8.1e')} {fmt(r['collision_distance_min'], '8.4f')} "
            f"{r['wall_time']:7.1f}"
        )
    reached = [r for r in rows if r["reached"]]
    times = [r["wall_time"] for r in rows]
    lines.append(f"{len(reached)} of {len(rows)} reached; median time {statistics.median(times) if times else float('nan'):.1f} s")
    lines.append(
        "arc: joint arc of the loop; rad/deg: arc per degree turned; iso: the isoperimetric estimate 2 sqrt(pi theta / sigma_1) "
        "of the shortest small loop; x iso: arc against it; rot err: verify's final base orientation error [rad]; follow: "
        "verify's largest attitude deviation from the plan's [rad]; clear: closest approach of two checked bodies (verify)."
    )
    return "\n".join(lines)
