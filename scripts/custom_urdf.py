"""Your own URDF on a satellite: a 6-joint arm written here, mounted on a bus, all in Python.

The arm has what real URDFs have: a `world` root link with a fixed joint, a
continuous joint (nq = 2 in Pinocchio), a fixed tool frame. The script
writes the URDF, builds the planning task in Python (no scenario file),
lists the primitives, rolls out a sequence, verifies it, and plans to 10 cm
and 15 cm offsets.

Run: .venv/bin/python scripts/custom_urdf.py [OUT_DIR]
"""

from __future__ import annotations

import sys
from pathlib import Path

import hdc_pin

ROOT = Path(__file__).resolve().parent.parent


def link(name: str, mass: float, length: float) -> str:
    i = mass * length**2 / 12
    return f"""  <link name="{name}">
    <inertial><origin xyz="0 0 {length / 2}"/><mass value="{mass}"/>
      <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{mass * 0.002}"/></inertial>
    <visual><origin xyz="0 0 {length / 2}"/><geometry><cylinder radius="0.04" length="{length}"/></geometry></visual>
    <collision><origin xyz="0 0 {length / 2}"/><geometry><cylinder radius="0.04" length="{length}"/></geometry></collision>
  </link>
"""


def joint(name: str, kind: str, parent: str, child: str, z: float, axis: str) -> str:
    limit = '<limit lower="-2.8" upper="2.8" effort="50" velocity="2"/>' if kind == "revolute" else ""
    return f"""  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>
    <origin xyz="0 0 {z}"/><axis xyz="{axis}"/>{limit}</joint>
"""


def write_arm(path: Path) -> None:
    lengths = [0.15, 0.35, 0.30, 0.12, 0.10, 0.08]
    axes = ["0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "0 0 1"]
    parts = ['<?xml version="1.0"?>\n<robot name="my_arm">\n  <link name="world"/>\n',
             joint("world_to_base", "fixed", "world", "arm_base", 0.0, "0 0 1"), link("arm_base", 2.0, 0.05)]
    parent, z = "arm_base", 0.05
    for k, (length, axis) in enumerate(zip(lengths, axes), start=1):
        kind = "continuous" if k == 6 else "revolute"  # the wrist roll turns freely
        parts.append(joint(f"j{k}", kind, parent, f"l{k}", z, axis))
        parts.append(link(f"l{k}", 3.0 / k, length))
        parent, z = f"l{k}", length
    parts.append(joint("tool_mount", "fixed", parent, "tool", z, "0 0 1") + '  <link name="tool"/>\n</robot>\n')
    path.write_text("".join(parts))


def main(out_dir: Path) -> int:
    out_dir.mkdir(parents=True, exist_ok=True)
    write_arm(out_dir / "my_arm.urdf")
    task = hdc_pin.PlanningTask(
        robot=hdc_pin.RobotSpec(
            urdf=out_dir / "my_arm.urdf",
            end_effector="tool",
            controlled_axes="xyz",
            base=hdc_pin.Bus(mass=300.0, size=(1.0, 1.0, 1.0), mount_xyz=(0.0, 0.0, 0.5)),
        ),
        start=(0.3, 0.6, -1.2, 0.4, 0.9, 0.0),
        goal=hdc_pin.Goal(offset=(0.10, 0.0, 0.0)),
        planner=hdc_pin.PlannerOptions(max_evaluations=5000),
    )
    problem = hdc_pin.Problem(task)
    print(f"{problem.arm.n} joints ({', '.join(problem.arm.joint_names)}), {problem.primitive_count} primitives")
    sim = out_dir / "simulated.json"
    hdc_pin.write_plan(problem, sim, [1, -7, 12, 0], [0.3, 0.4, 0.3, 1.0])
    report = hdc_pin.replay_plan(hdc_pin.load_plan(sim)).report
    print(f"simulated 3 segments: attitude deviation {max(report['attitude_deviation_max_per_axis']):.2e} rad (max over x, y, z)")
    reached = True
    for name, offset in (("plan.json", (0.10, 0.0, 0.0)), ("plan_15cm.json", (0.15, 0.0, 0.0))):
        goal = problem.with_goal(problem.rollout.ee_start_world + offset)  # same model, another goal
        result = hdc_pin.plan(goal)
        print(
            f"plan to a {100 * offset[0]:.0f} cm offset: {result.status}, error {result.error:.2e} m, "
            f"{result.evaluations} evaluations, {result.wall_time:.1f} s"
        )
        summary = {"evaluations": result.evaluations, "wall_time": result.wall_time, "seed": result.seed}
        hdc_pin.write_plan(goal, out_dir / name, result.primitives, result.durations, summary)
        reached = reached and result.reached
    return 0 if reached else 1


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "custom_urdf"))
