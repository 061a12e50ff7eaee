"""``hdc-pin bench rollout``: the cost of a rate evaluation and of one evaluate.

Timings on shared machines are noisy, so every figure is also given as a
ratio to a bare ``pin.computeCentroidalMap`` loop timed in the same run
(the floor of one rate evaluation), and each timing keeps the best of
``repeat`` runs.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..compose import example_robot_urdf, mount_arm_on_box
from ..model import FloatingArm, load_floating_arm
from ..options import RolloutOptions
from ..rollout import PathIntegrator, Segment, available_backends, make_rollout
from ..rollout.fidelity import fast_options
from . import MODELS

#: UR5 on a 500 kg, 1.2 m cube satellite, mounted on its top face.
UR5_BASE = {"mass": 500.0, "size": (1.2, 1.2, 1.2), "mount_xyz": (0.0, 0.0, 0.6)}
UR5_START = (0.3, -1.0, 1.2, -0.5, 0.8, 0.3)


def _best_time(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Best mean wall time of ``number`` calls over ``repeat`` runs [s]."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def planar_arm() -> tuple[FloatingArm, np.ndarray]:
    """The paper's planar arm and its start configuration."""
    arm = load_floating_arm(MODELS / "planar3_satellite.urdf", "ee", "z")
    return arm, np.radians([15.0, 15.0, -25.0])


def ur5_satellite(folder: Path) -> tuple[FloatingArm, np.ndarray]:
    """UR5 (example-robot-data) on a heavy box satellite, all three axes held."""
    urdf = mount_arm_on_box(example_robot_urdf("ur5"), folder / "ur5_satellite.urdf", **UR5_BASE)
    return load_floating_arm(urdf, "tool0", "xyz"), np.array(UR5_START)


def _sequence(count: int, arc: float) -> list[Segment]:
    """10 segments cycling through the primitives with alternating signs, ``arc`` rad in all."""
    return [Segment((1 + k % count) * (-1) ** k, arc / 10) for k in range(10)]


def bench_arm(name: str, arm: FloatingArm, start: np.ndarray, repeat: int = 5, tolerance: float = 1e-3) -> list[dict]:
    """Rate-evaluation and evaluate costs of one arm per backend and fidelity, and the integration error.

    One row per available backend (``rk4``, ``compiled``) and fidelity: ``fine``
    (the default options) and ``fast`` (:func:`~hdc_pin.rollout.fidelity.fast_options`
    for a goal ``tolerance`` [m]). Errors are against the fine options at a 20x
    finer step.
    """
    data = arm.create_data()
    q = arm.configuration(start)
    model = arm.model
    bare = _best_time(lambda: pin.computeCentroidalMap(model, data, q), 20000, repeat)

    python = PathIntegrator(arm, start, RolloutOptions(backend="rk4"))
    rate = python.rate_function(1)
    y = [float(start[j]) for j in python.primitive(1).joints]
    per_rate = _best_time(lambda: rate(y, y, 0.0), 20000, repeat)

    segments = _sequence(len(python.primitives), 8.0)
    arc = sum(s.duration for s in segments)
    reference = PathIntegrator(arm, start, RolloutOptions(step=RolloutOptions().step / 20)).end_state(segments)
    fidelities = {
        "fine": RolloutOptions(),
        "fast": fast_options(RolloutOptions(), tolerance, arm),
    }
    rows = []
    for backend in (b for b in available_backends() if b != "auto"):
        for fidelity, options in fidelities.items():
            rollout = make_rollout(arm, start, options.replace(backend=backend), fidelity=fidelity)
            end = rollout.end_state(segments)
            per_evaluate = _best_time(lambda: rollout.end_state(segments), 200, repeat)
            rows.append(
                {
                    "model": name,
                    "backend": backend,
                    "fidelity": fidelity,
                    "joints": arm.n,
                    "primitives": len(python.primitives),
                    "bare_centroidal_map_us": bare * 1e6,
                    "rate_evaluation_us": per_rate * 1e6 if backend == "rk4" else None,
                    "rate_evaluation_ratio": per_rate / bare if backend == "rk4" else None,
                    "evaluate_segments": len(segments),
                    "evaluate_arc_rad": arc,
                    "evaluate_rate_evaluations": end.rate_evaluations,
                    "evaluate_ms": per_evaluate * 1e3,
                    "evaluate_in_bare_calls": per_evaluate / bare,
                    "evaluate_per_rate_evaluation_ratio": per_evaluate / end.rate_evaluations / bare,
                    "evaluate_share_in_centroidal_map": end.rate_evaluations * bare / per_evaluate,
                    "step_rad": options.step,
                    "step_tolerance_rad": options.step_tolerance,
                    "end_error_per_rad": float(np.abs(end.joints - reference.joints).max()) / arc,
                    "end_effector_error_m": float(np.linalg.norm(end.ee_world - reference.ee_world)),
                    "singular": end.singular,
                }
            )
    return rows


def bench_rollout(repeat: int = 5) -> list[dict]:
    """``hdc-pin bench rollout``: the planar arm and UR5 on a satellite, every backend and fidelity."""
    rows = bench_arm("planar3 (paper)", *planar_arm(), repeat=repeat)
    with tempfile.TemporaryDirectory() as folder:
        rows += bench_arm("ur5 on satellite", *ur5_satellite(Path(folder)), repeat=repeat)
    return rows


def format_rollout_table(rows: list[dict]) -> str:
    """A plain-text table of :func:`bench_rollout` rows."""
    header = (
        f"{'model':18s} {'backend':8s} {'fidel.':6s} {'bare us':>8s} {'rate us':>8s} {'ratio':>6s} "
        f"{'eval ms':>8s} {'bare calls':>10s} {'rates':>6s} {'in ccm':>7s} {'err/rad':>9s} {'ee err m':>9s}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        rate = "-" if r["rate_evaluation_us"] is None else f"{r['rate_evaluation_us']:8.3f}"
        ratio = "-" if r["rate_evaluation_ratio"] is None else f"{r['rate_evaluation_ratio']:6.2f}"
        lines.append(
            f"{r['model']:18s} {r['backend']:8s} {r['fidelity']:6s} {r['bare_centroidal_map_us']:8.3f} {rate:>8s} "
            f"{ratio:>6s} {r['evaluate_ms']:8.3f} {r['evaluate_in_bare_calls']:10.0f} "
            f"{r['evaluate_rate_evaluations']:6d} {100 * r['evaluate_share_in_centroidal_map']:6.1f}% "
            f"{r['end_error_per_rad']:9.2e} {r['end_effector_error_m']:9.2e}"
        )
    lines.append(
        "ratio: one Python rate evaluation / one bare pin.computeCentroidalMap; bare calls: one evaluate of a "
        "10-segment, 8-rad sequence in units of the bare call; in ccm: share of that evaluate spent in the "
        "centroidal map; err/rad, ee err: end-point joint error per rad of arc and end-effector error against "
        "the fine options at a 20x finer step; fast: the search fidelity for a 1 mm goal tolerance."
    )
    return "\n".join(lines)
