"""The planning blackbox of the paper's section IV: ``(P, T)`` -> error and violation.

:class:`Problem` joins a scenario, its model and an integrator:

    evaluate(P, T) -> error     = |p_ee,world(end) - p_goal|       [m]
                      violation = max joint-limit excess along the path  [rad]

``P`` holds ``h`` signed primitive numbers (``0`` = stay, ``+-i`` = primitive
``i`` in either direction), ``T`` the ``h`` durations [s].
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .collision import Clearance, CollisionChecker, read_disabled_pairs
from .compose import example_robot_srdf, example_robot_urdf, mount_arm_on_box
from .exceptions import ModelError, ScenarioError
from .model import FloatingArm, load_floating_arm
from .momentum import check_free_axes_stay_still
from .primitives import Primitive, rate_bound
from .rollout import PathIntegrator, RolloutOptions, Segment, Trajectory
from .scenario import Scenario, load_scenario
from .planfile import build_plan, parse_plan, write_atomically, write_plan
from .verify import replay_plan


@dataclass(frozen=True, eq=False)
class Evaluation:
    """One blackbox evaluation.

    Attributes:
        error: End-effector distance to the goal at the end [m] (inf if singular).
        violation: Joint-limit violation along the path [rad] (0 within limits).
        margin: Smallest distance to a joint limit along the path [rad].
        end_effector: (3,) final end-effector position, world frame [m].
        joints: (n,) final joint values [rad].
        singular: The primitive that became singular on the way, else None.
        collision: ``(time [s], closest pair)`` where the path first comes
            closer than the collision margin, if it was checked
            (:meth:`Problem.first_collision`) and found; else None.
    """

    error: float
    violation: float
    margin: float
    end_effector: np.ndarray
    joints: np.ndarray
    singular: int | None
    collision: tuple[float, Clearance] | None = None

    @property
    def feasible(self) -> bool:
        """Within joint limits all along, no singular primitive, no collision found."""
        return self.violation == 0.0 and self.singular is None and self.collision is None


def parse_segments(text: str) -> list[Segment]:
    """Parse the paper's notation ``"1:17.5,2:12.4,-3:1.1,0:7"`` (signed primitive : duration).

    Raises:
        ScenarioError: Bad syntax or a negative or non-finite duration.
    """
    segments = []
    if not text.strip():
        raise ScenarioError("--segments", "is empty; expected e.g. '1:17.5,2:12.4,-3:1.1,0:7'")
    for k, item in enumerate(text.split(","), start=1):
        parts = item.strip().split(":")
        if len(parts) != 2:
            raise ScenarioError("--segments", f"item {k} {item.strip()!r} is not PRIMITIVE:DURATION")
        try:
            primitive = int(parts[0])
            duration = float(parts[1])
        except ValueError:
            raise ScenarioError("--segments", f"item {k} {item.strip()!r} is not PRIMITIVE:DURATION") from None
        if not math.isfinite(duration) or duration < 0:
            raise ScenarioError("--segments", f"item {k}: duration must be finite and >= 0, got {parts[1]}")
        segments.append(Segment(primitive, duration))
    return segments


class Problem:
    """A reactionless planning problem built from a scenario.

    Attributes:
        scenario: The parsed scenario.
        arm: The floating arm.
        integrator: Rolls out sequences from the start.
        start: (n,) start joints [rad].
        goal: (3,) goal position, world frame [m].
        tolerance: Goal tolerance [m].
        segments: h, the number of slots.
        primitive_count: z, the number of primitives of the arm.
        allowed_primitives: Signed codes the planner may use (0 included).
        max_duration: Upper bound of each duration [s].
        urdf_path: The URDF the model was built from.
    """

    def __init__(self, scenario: Scenario, arm: FloatingArm) -> None:
        self.scenario = scenario
        self.arm = arm
        settings = scenario.planner
        n = arm.n
        start = np.zeros(n) if scenario.start is None else np.asarray(scenario.start, dtype=float)
        key = scenario.start_key
        if start.shape != (n,):
            raise ScenarioError(key, f"has {start.size} values, the arm has {n} joints ({', '.join(arm.joint_names)})")
        margin = arm.limit_margin(start)
        if np.any(margin < 0):
            j = int(np.argmin(margin))
            raise ScenarioError(
                key,
                f"joint {arm.joint_names[j]!r} starts at {start[j]:.4f} rad ({math.degrees(start[j]):.3f} deg), outside its "
                f"limits [{arm.lower[j]:.4f}, {arm.upper[j]:.4f}] rad ([{math.degrees(arm.lower[j]):.3f}, "
                f"{math.degrees(arm.upper[j]):.3f}] deg)",
            )
        if settings.rate_mode == "paper" and (settings.xi is None or len(settings.xi) != arm.m_b + 1):
            raise ScenarioError("planner.xi", f"paper rate mode needs xi with {arm.m_b + 1} entries")
        options = RolloutOptions(
            max_step=settings.step,
            tolerance=settings.step_tolerance,
            rate_mode=settings.rate_mode,
            xi=settings.xi,
            time_scaling=settings.time_scaling,
        )
        check_free_axes_stay_still(arm)
        srdf = scenario.srdf_path or (example_robot_srdf(scenario.arm) if scenario.arm else None)
        self.disabled_collision_pairs = read_disabled_pairs(srdf) if srdf is not None else ()
        checker = CollisionChecker(arm, self.disabled_collision_pairs)
        self.collision = checker if checker.pair_names else None
        if self.collision is not None:
            q_start = arm.configuration(start)
            if scenario.base is not None:  # a mount inside the bus shows at the start
                bus = checker.clearance(q_start, body_joint=1, below=0.0)
                if bus is not None:
                    raise ScenarioError(
                        "robot.base.mount_xyz",
                        f"the arm is inside the satellite bus at the start ({bus.pair[0]} and {bus.pair[1]} "
                        f"overlap by {-bus.distance:.3f} m)",
                    )
            hit = checker.clearance(q_start, below=0.0)
            if hit is not None:
                raise ScenarioError(
                    scenario.start_key,
                    f"the robot collides with itself at the start ({hit.pair[0]} and {hit.pair[1]} overlap by {-hit.distance:.3f} m)",
                )
            margin = settings.collision_margin
            close = checker.clearance(q_start, below=margin) if settings.avoid_collisions else None
            if close is not None:  # no path could keep the margin
                raise ScenarioError(
                    "planner.collision_margin",
                    f"{margin} m is more than the start keeps ({close.pair[0]} and {close.pair[1]} are "
                    f"{close.distance:.4f} m apart); lower it or move the start",
                )
        self.start = start
        self.integrator = PathIntegrator(arm, start, options)
        self._coarse: PathIntegrator | None = None  # the collision check's coarse pass
        if scenario.goal_position is not None:
            self.goal = np.asarray(scenario.goal_position, dtype=float)
        else:
            self.goal = self.integrator.ee_start_world + np.asarray(scenario.goal_offset, dtype=float)
        self.tolerance = scenario.tolerance
        self.segments = settings.segments
        self.primitive_count = len(self.integrator.primitives)
        z = self.primitive_count
        chosen = settings.primitives or tuple(range(1, z + 1))
        bad = [i for i in chosen if i > z]
        if bad:
            raise ScenarioError("planner.primitives", f"primitive {bad[0]} out of range 1..{z}")
        signs = (1, -1) if settings.directions == "both" else (1,)
        self.allowed_primitives = (0,) + tuple(s * i for i in chosen for s in signs)
        self.max_duration = (
            settings.max_duration
            if settings.max_duration is not None
            else 2 * math.pi / rate_bound(settings.rate_mode, settings.xi)
        )
        self.urdf_path = arm.urdf_path
        self.initial_primitives, self.initial_durations = self._initial_guess()

    @classmethod
    def from_scenario(cls, path: str | Path, target: Sequence[float] | None = None) -> Problem:
        """Load a scenario file (optionally replacing its goal) and build the problem."""
        scenario = load_scenario(path)
        if target is not None:
            scenario = scenario.with_target(tuple(target))
        arm = load_floating_arm(
            compose_scenario_urdf(scenario),
            scenario.end_effector,
            scenario.controlled_axes,
            joints=scenario.joints,
            joint_limits=scenario.joint_limits,
        )
        return cls(scenario, arm)

    @property
    def primitives(self) -> tuple[Primitive, ...]:
        """The arm's primitives, numbered from 1."""
        return self.integrator.primitives

    def _initial_guess(self) -> tuple[tuple[int, ...], tuple[float, ...]]:
        settings = self.scenario.planner
        h = self.segments
        P = settings.initial_primitives or (0,) * h
        T = settings.initial_durations or (min(8.0, self.max_duration),) * h
        for key, value in (("planner.initial_primitives", P), ("planner.initial_durations", T)):
            if len(value) != h:
                raise ScenarioError(key, f"must have {h} entries (planner.segments), got {len(value)}")
        for p in P:
            if p not in self.allowed_primitives:
                raise ScenarioError("planner.initial_primitives", f"{p} is not an allowed primitive {self.allowed_primitives}")
        if max(T) > self.max_duration:
            raise ScenarioError("planner.initial_durations", f"exceeds planner.max_duration = {self.max_duration}")
        return tuple(P), tuple(T)

    def to_segments(self, primitives: Sequence[int], durations: Sequence[float]) -> list[Segment]:
        """Pair ``P`` and ``T`` into segments, checking lengths."""
        if len(primitives) != len(durations):
            raise ScenarioError("segments", f"{len(primitives)} primitives but {len(durations)} durations")
        return [Segment(int(p), float(t)) for p, t in zip(primitives, durations)]

    def evaluate(self, primitives: Sequence[int], durations: Sequence[float]) -> Evaluation:
        """The blackbox: roll out ``(P, T)``, return the goal error and the limit violation."""
        end = self.integrator.end_state(self.to_segments(primitives, durations))
        error = math.inf if end.singular is not None else float(np.linalg.norm(end.ee_world - self.goal))
        return Evaluation(
            error=error,
            violation=end.violation,
            margin=end.margin,
            end_effector=end.ee_world,
            joints=end.joints,
            singular=end.singular,
        )

    def first_collision(self, primitives: Sequence[int], durations: Sequence[float]) -> tuple[float, Clearance] | None:
        """The first dense sample of ``(P, T)`` where two checked bodies are too close, or None.

        Checks every sample of :meth:`trajectory` (at most ``sample_spacing``
        of joint motion apart) with :meth:`CollisionChecker.collides` at the
        scenario's ``planner.collision_margin``. Returns ``(time [s], closest
        pair)`` there; None when the path is clear, or when the model has no
        collision pairs or ``planner.avoid_collisions`` is false.
        """
        if not self.avoids_collisions:
            return None
        if self._coarse is None:
            self._coarse = PathIntegrator(self.arm, self.start, replace(self.integrator.options, sample_spacing=0.05))
        segments = self.to_segments(primitives, durations)
        q = self.arm.q_reference.copy()
        margin = self.scenario.planner.collision_margin
        # A coarse pass first (most colliding paths show there, at a fifth of the cost),
        # then the dense one, which alone decides that a path is clear.
        for integrator in (self._coarse, self.integrator):
            path = integrator.trajectory(segments)
            for k in range(path.time.size):
                self.arm.configuration(path.joints[k], out=q)
                if self.collision.collides(q, margin):
                    return float(path.time[k]), self.collision.clearance(q, below=margin)
        return None

    @property
    def avoids_collisions(self) -> bool:
        """The planner checks collisions: the model has checked pairs and ``planner.avoid_collisions``."""
        return self.collision is not None and self.scenario.planner.avoid_collisions

    def collides(self, joints: np.ndarray) -> bool:
        """True if joint values ``joints`` (n,) bring two checked bodies closer than the margin."""
        if not self.avoids_collisions:
            return False
        return self.collision.collides(self.arm.configuration(joints), self.scenario.planner.collision_margin)

    def trajectory(self, primitives: Sequence[int], durations: Sequence[float]) -> Trajectory:
        """Dense samples of ``(P, T)`` for the plan file."""
        return self.integrator.trajectory(self.to_segments(primitives, durations))

    def plan_document(
        self, out: str | Path, primitives: Sequence[int], durations: Sequence[float], urdf_path: Path | None = None
    ) -> tuple[dict, Trajectory]:
        """The plan document of ``(P, T)`` for a plan file at ``out`` (its ``result`` still empty).

        ``urdf_path`` is the URDF the plan points at (default: the one the model was built from).
        """
        segments = self.to_segments(primitives, durations)
        trajectory = self.integrator.trajectory(segments)
        opts = self.integrator.options
        doc = build_plan(
            plan_path=Path(out),
            urdf_path=urdf_path or self.urdf_path,
            end_effector=self.arm.end_effector,
            joints=self.arm.joint_names,
            controlled_axes=self.arm.controlled_axes,
            locked_joints=self.arm.locked_joints,
            joint_limits=np.column_stack([self.arm.lower, self.arm.upper]),
            disabled_collision_pairs=self.disabled_collision_pairs,
            start=self.start,
            goal=self.goal,
            tolerance=self.tolerance,
            segments=segments,
            primitive_joints={p.number: p.names for p in self.primitives},
            trajectory=trajectory,
            rollout={
                "rate_mode": opts.rate_mode,
                "xi": None if opts.xi is None else list(opts.xi),
                "time_scaling": opts.time_scaling,
                "step": opts.max_step,
                "step_tolerance": opts.tolerance,
                "sample_spacing": opts.sample_spacing,
            },
            result={},
        )
        return doc, trajectory

    def write_plan(
        self, out: str | Path, primitives: Sequence[int], durations: Sequence[float], result: dict | None = None
    ) -> tuple[dict, dict]:
        """Roll out ``(P, T)`` densely, replay it independently and write the plan file.

        The ``result`` block gets the status (goal within tolerance or not),
        the end-effector error [m], the joint-limit violation and margin [rad]
        of the dense samples and the attitude deviation measured by
        :func:`hdc_pin.verify.replay_plan` [rad], then the entries of ``result``.

        Returns:
            The document written and the replay report.
        """
        out = Path(out)
        urdf = self.urdf_path
        if self.scenario.base is not None:  # a composed model travels with its plan
            urdf = out.with_suffix(".urdf")
        doc, trajectory = self.plan_document(out, primitives, durations, urdf_path=urdf)
        if urdf != self.urdf_path:
            write_atomically(urdf, self.urdf_path.read_text())
        report = replay_plan(parse_plan(doc, out)).report
        error = float(np.linalg.norm(trajectory.end_effector[-1] - self.goal))
        doc["result"] = {
            "status": "reached" if error <= self.tolerance and trajectory.violation == 0.0 else "not_reached",
            "position_error": error,
            "joint_limit_violation": trajectory.violation,
            "joint_limit_margin": trajectory.margin,
            "attitude_deviation_max": report["attitude_deviation_max"],
            "end_effector": trajectory.end_effector[-1].tolist(),
            **(result or {}),
        }
        write_plan(out, doc)
        return doc, report



def compose_scenario_urdf(scenario: Scenario) -> Path:
    """The URDF of a scenario's robot: its file, or the arm composed onto ``[robot.base]``.

    A composed URDF is written once to the temporary folder, named by a hash
    of its inputs (it is copied next to each plan written from the problem).
    """
    if scenario.base is None:
        return scenario.urdf_path
    arm_urdf = scenario.urdf_path if scenario.urdf_path is not None else example_robot_urdf(scenario.arm)
    base = scenario.base
    if not arm_urdf.is_file():
        raise ModelError(str(arm_urdf), "URDF file not found")
    digest = hashlib.sha1(repr((arm_urdf.read_bytes(), base)).encode()).hexdigest()[:16]
    target = Path(tempfile.gettempdir()) / "hdc-pin-composed" / f"{scenario.path.stem}-{digest}.urdf"
    if target.is_file():
        return target
    return mount_arm_on_box(
        arm_urdf,
        target,
        mass=base.mass,
        size=base.size,
        mount_xyz=base.mount_xyz,
        mount_rpy=base.mount_rpy,
        inertia=base.inertia,
    )
