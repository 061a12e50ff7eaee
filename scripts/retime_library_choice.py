"""The measurement behind hdc-pin's choice of time-law library (docs/formats.md, "Timing under limits").

Both candidates time each moving segment of a plan rest to rest along the
segment's own curve ``phi(s)`` (the rollout's samples, ``f = dphi/ds`` and
``Df f`` as in :mod:`hdc_pin.retime`), under the URDF velocity limits and
``a_max`` [rad/s^2] per joint:

- toppra (TOPP-RA): the time-optimal ``sdot(s)`` under the limits at every
  grid point, ``|f_i| sdot <= v_i`` and ``|Df f_i sdot^2 + f_i sddot| <= a_i``
  (what hdc-pin uses, :func:`hdc_pin.timing.retime.segment_law`);
- ruckig: a 1-DOF rest-to-rest profile of ``s`` (its jerk unbounded: an
  acceleration-limited profile) under *constant* bounds ``sdot <= V``,
  ``|sddot| <= A`` that imply the joint limits along the whole segment:
  ``V = min_i min_s min(v_i / |f_i|, sqrt(a_i / (2 |Df f_i|)))`` and
  ``A = min_i min_s (a_i - |Df f_i| V^2) / |f_i|`` (ruckig plans in joint
  space, not along a given curve, so this is the way to keep the curve).

It prints, per scenario, the unit-rate duration, each library's duration,
its solve time, and the largest limit ratios at the samples.

Run: .venv/bin/python scripts/retime_library_choice.py [--max-acceleration 1.0]
(needs ``pip install ruckig``; plans every scenario first, a minute or two).
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

import hdc_pin
from hdc_pin.planfile import load_plan
from hdc_pin.planfile.read import arm_of_plan, rollout_options_of_plan
from hdc_pin.problem import Problem
from hdc_pin.rollout import make_rollout
from hdc_pin.timing.limits import limit_ratio, require_velocity_limits
from hdc_pin.timing.retime import curvature_along, grid_intervals, segment_law

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("paper_planar3", "paper_planar3_xi", "ur5_satellite", "panda_satellite", "kinova_satellite")


def ruckig_segment(rollout, phi, seg, v_lim, a_lim, spacing):
    """Duration [s], solve time [s] and limit ratios of the ruckig law of one segment."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    T = seg.duration
    tau = np.linspace(0.0, T, grid_intervals(1.0, T, spacing) + 1)
    joints, f = rollout.curve_samples(phi, seg.primitive, tau)
    g = curvature_along(rollout, joints, f, seg.primitive)
    tic = time.perf_counter()
    with np.errstate(divide="ignore"):
        V = float(np.min(np.minimum(v_lim / np.abs(f), np.sqrt(a_lim / (2 * np.abs(g))))))
        A = float(np.min((a_lim - np.abs(g) * V**2) / np.abs(f)))
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [T]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [V], [A], [math.inf]
    trajectory = Trajectory(1)
    if Ruckig(1).calculate(inp, trajectory) != Result.Working:
        raise RuntimeError("ruckig found no profile")
    solve = time.perf_counter() - tic
    t = np.linspace(0.0, trajectory.duration, 2000)
    s, sd, sdd = (np.array(v)[:, 0] for v in zip(*(trajectory.at_time(x) for x in t)))
    js, fs = rollout.curve_samples(phi, seg.primitive, np.clip(s, 0.0, T))
    gs = curvature_along(rollout, js, fs, seg.primitive)
    v_ratio = limit_ratio(fs * sd[:, None], v_lim)
    a_ratio = limit_ratio(gs * (sd**2)[:, None] + fs * sdd[:, None], a_lim)
    return trajectory.duration, solve, v_ratio, a_ratio, joints[-1]


def measure(name: str, a_max: float, folder: Path) -> dict:
    problem = Problem.from_scenario(ROOT / "scenarios" / f"{name}.toml")
    from hdc_pin.planner import plan

    result = plan(problem)
    path = folder / f"{name}.json"
    hdc_pin.write_plan(problem, path, result.primitives, result.durations)
    p = load_plan(path)
    arm = arm_of_plan(p)
    rollout = make_rollout(arm, p.start, rollout_options_of_plan(p))
    v_lim = require_velocity_limits(arm, name)
    a_lim = np.full(arm.n, a_max)
    spacing = rollout.options.sample_spacing
    row = {"scenario": name, "unit": 0.0, "toppra": [0.0, 0.0, 0.0, 0.0], "ruckig": [0.0, 0.0, 0.0, 0.0]}
    phi = p.start.copy()
    for seg in p.segments:
        row["unit"] += seg.duration
        if seg.primitive == 0 or seg.duration == 0:
            row["toppra"][0] += seg.duration
            row["ruckig"][0] += seg.duration
            continue
        tic = time.perf_counter()
        law, _ = segment_law(rollout, phi, seg, v_lim, a_lim, spacing)
        solve = time.perf_counter() - tic
        ratios = (limit_ratio(law.velocities, v_lim), max(limit_ratio(law.accelerations(s), a_lim) for s in ("after", "before")))
        for key, (duration, seconds, vr, ar) in (
            ("toppra", (law.time[-1], solve, *ratios)),
            ("ruckig", ruckig_segment(rollout, phi, seg, v_lim, a_lim, spacing)[:4]),
        ):
            acc = row[key]
            acc[0] += duration
            acc[1] += seconds
            acc[2] = max(acc[2], vr)
            acc[3] = max(acc[3], ar)
        phi = law.joints[-1].copy()
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-acceleration", type=float, default=1.0)
    args = parser.parse_args()
    print(f"a_max = {args.max_acceleration} rad/s^2 per joint, URDF velocity limits")
    print(f"{'scenario':18s} {'unit [s]':>9s} | {'toppra [s]':>10s} {'solve [s]':>9s} {'v/vmax':>7s} {'a/amax':>12s} | "
          f"{'ruckig [s]':>10s} {'solve [s]':>9s} {'v/vmax':>7s} {'a/amax':>7s}")
    with tempfile.TemporaryDirectory() as folder:
        for name in SCENARIOS:
            r = measure(name, args.max_acceleration, Path(folder))
            t, k = r["toppra"], r["ruckig"]
            print(f"{name:18s} {r['unit']:9.3f} | {t[0]:10.3f} {t[1]:9.4f} {t[2]:7.3f} {t[3]:12.10f} | "
                  f"{k[0]:10.3f} {k[1]:9.5f} {k[2]:7.3f} {k[3]:7.3f}")


if __name__ == "__main__":
    main()
