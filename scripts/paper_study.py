"""The paper's simulation study through the Python API: plan, verify, figures.

Run: .venv/bin/python scripts/paper_study.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import hdc_pin
from hdc_pin.present.figures import write_figures

ROOT = Path(__file__).resolve().parent.parent


def main(out_dir: Path) -> int:
    problem = hdc_pin.Problem.from_scenario(ROOT / "scenarios" / "paper_planar3.toml")
    print(f"{problem.primitive_count} primitives, h = {problem.slots} slots, goal {problem.goal} m")
    result = hdc_pin.plan(problem, seed=0)
    print(f"{result.status}: error {result.error:.2e} m after {result.evaluations} evaluations, {result.wall_time:.3f} s")
    active = [(p, round(t, 4)) for p, t in zip(result.primitives, result.durations) if p]
    print(f"P, T = {active}")

    plan_path = out_dir / "plan.json"
    hdc_pin.write_plan(problem, plan_path, result.primitives, result.durations)
    report = hdc_pin.replay_plan(hdc_pin.load_plan(plan_path)).report  # independent replay
    print(
        f"verify: attitude deviation {report['attitude_deviation_max']:.2e} rad, "
        f"end effector {report['end_effector_error_to_goal']:.2e} m from the goal, "
        f"joint-limit margin {report['joint_limit_margin']:.3f} rad"
    )
    for path in write_figures(plan_path, out_dir / "figures"):
        print(f"wrote {path}")
    return 0 if result.reached else 1


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "paper_study"))
