"""The planning blackbox of the paper's section IV: ``(P, T)`` -> error and violation.

:class:`Problem` builds a task's model, rollout and collision checker once and
answers the planner's questions about it:

    evaluate(P, T) -> error     = |p_ee,world(end) - p_goal|       [m]
                      violation = max joint-limit excess along the path  [rad]
    first_collision(P, T) -> where the path comes closer than the margin, or None

``P`` holds ``h`` signed primitive numbers (``0`` = stay, ``+-i`` = primitive
``i`` in either direction), ``T`` the ``h`` durations [s]. A problem pickles
as its task (:attr:`Problem.task`) and is rebuilt from it on the other side;
:meth:`Problem.with_goal` gives the problem of another goal sharing the
loaded model, geometry and rollout.
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .collision import Clearance, CollisionChecker, read_disabled_pairs
from .exceptions import ScenarioError
from .model import FloatingArm
from .momentum import check_free_axes_stay_still
from .options import MAX_TRAJECTORY_SAMPLES
from .primitives import Primitive, rate_bound
from .robot import load_robot
from .rollout import RolloutBackend, Segment, Trajectory, make_rollout
from .rollout.base import SMOOTH_PEAK_RATE
from .rollout.fidelity import fast_options
from .scenario import load_task
from .task import PlanningTask, rpy_quaternion
from .timing.limits import acceleration_limits, require_velocity_limits

#: Largest joint motion one segment may make [rad]: ``planner.max_duration`` times the
#: rollout's joint speed. It bounds the nodes of one curve scan (``arc / planner.step``).
MAX_SEGMENT_ARC = 100.0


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
        first_collision: ``(time [s], closest pair)`` where the path first comes
            closer than the collision margin, if it was checked
            (:meth:`Problem.first_collision`) and found; else None.
    """

    error: float
    violation: float
    margin: float
    end_effector: np.ndarray
    joints: np.ndarray
    singular: int | None
    first_collision: tuple[float, Clearance] | None = None

    @property
    def feasible(self) -> bool:
        """Within joint limits all along, no singular primitive, no collision found."""
        return self.violation == 0.0 and self.singular is None and self.first_collision is None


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


def _check_start(task: PlanningTask, arm: FloatingArm) -> np.ndarray:
    """The start joints (n,) [rad], checked against the model's joints and limits."""
    n, key = arm.n, task.start_key
    start = np.zeros(n) if task.start is None else np.asarray(task.start, dtype=float)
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
    return start


def _collision_checker(task: PlanningTask, arm: FloatingArm, start: np.ndarray) -> tuple[CollisionChecker | None, tuple]:
    """The collision checker (None without checked pairs) and the SRDF's disabled pairs; checks the start.

    Raises:
        ScenarioError: The arm is inside the bus, collides with itself at the
            start, or the start is already closer than the collision margin.
    """
    srdf = task.robot.srdf_path
    disabled = read_disabled_pairs(srdf) if srdf is not None else ()
    checker = CollisionChecker(arm, disabled)
    if not checker.pair_names:
        return None, disabled
    q_start = arm.configuration(start)
    if task.robot.base is not None:  # a mount inside the bus shows at the start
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
            task.start_key,
            f"the robot collides with itself at the start ({hit.pair[0]} and {hit.pair[1]} overlap by {-hit.distance:.3f} m)",
        )
    margin = task.collision.collision_margin
    close = checker.clearance(q_start, below=margin) if task.collision.avoid_collisions else None
    if close is not None:  # no path could keep the margin
        raise ScenarioError(
            "planner.collision_margin",
            f"{margin} m is more than the start keeps ({close.pair[0]} and {close.pair[1]} are "
            f"{close.distance:.4f} m apart); lower it or move the start",
        )
    return checker, disabled


#: Methods of earlier versions that moved out of :class:`Problem`, and where to.
_MOVED = {
    "write_plan": "hdc_pin.write_plan(problem, out, primitives, durations, result)",
    "plan_document": "hdc_pin.planfile.write.plan_document(problem, out, primitives, durations)",
}


class Problem:
    """A reactionless planning problem: a task with its model, rollout and collision checker built.

    Args:
        task: The planning task.
        arm: Its floating arm, if already loaded (default: built from ``task.robot``).

    Attributes:
        task: The task (plain data; pickles).
        arm: The floating arm.
        rollout: The rollout backend (``task.rollout.backend``) from the start, at the task's
            own fidelity (:meth:`rollout_for` gives the fast one).
        collision_checker: The collision checker, or None if the model has no checked pair.
        disabled_collision_pairs: Link pairs never checked (the SRDF's).
        start: (n,) start joints [rad].
        goal: (3,) goal position, world frame [m] (of a joint goal: where its joints put the end effector).
        goal_joints: (n,) a joint-configuration goal [rad], or None (an end-effector goal); of a
            manoeuvre, the arm's end configuration (the start unless ``goal.joints`` gives one).
        base_rotation: (3, 3) of a manoeuvre (``goal.base_rpy``): the commanded base orientation
            relative to the start, else None.
        tolerance: Goal tolerance [m].
        slots: h, the number of slots of the search space ``(P, T)``.
        primitive_count: z, the number of primitives of the arm.
        allowed_primitives: Signed codes the planner may use (0 included).
        max_duration: Upper bound of each duration [s].
        initial_primitives, initial_durations: The initial guess ``(P, T)``.
        urdf_path: The URDF file the model was built from, or None if composed.
        rate_limits: ``(velocity [rad/s], acceleration [rad/s^2])`` limits (n,) each, the
            plan file's samples are timed under (``planner.time_scaling = "limits"``), else None.

    Raises:
        HdcPinError: A task the model does not fit (joints, frames, limits,
            start, collisions, search space).
    """

    def __init__(self, task: PlanningTask, arm: FloatingArm | None = None) -> None:
        self.task = task
        self.arm = arm = load_robot(task.robot) if arm is None else arm
        rollout, space = task.rollout, task.space
        self.start = _check_start(task, arm)
        if rollout.rate_mode == "paper" and len(rollout.xi) != arm.m_b + 1:
            raise ScenarioError("planner.xi", f"paper rate mode needs xi with {arm.m_b + 1} entries")
        check_free_axes_stay_still(arm)
        self.collision_checker, self.disabled_collision_pairs = _collision_checker(task, arm, self.start)
        self.rollout: RolloutBackend = make_rollout(arm, self.start, rollout)
        self._fast_rollouts: dict[float, RolloutBackend] = {}  # by goal tolerance; shared by with_goal copies
        self._set_goal(task)
        self.slots = space.segments
        self.primitive_count = z = len(self.rollout.primitives)
        chosen = space.primitives or tuple(range(1, z + 1))
        bad = [i for i in chosen if i > z]
        if bad:
            raise ScenarioError("planner.primitives", f"primitive {bad[0]} out of range 1..{z}")
        signs = (1, -1) if space.directions == "both" else (1,)
        self.allowed_primitives = (0,) + tuple(s * i for i in chosen for s in signs)
        speed = rate_bound(rollout.rate_mode, rollout.xi)
        self.max_duration = space.max_duration if space.max_duration is not None else 2 * math.pi / speed
        self._check_cost(speed)
        self.urdf_path = arm.urdf_path
        self.rate_limits = self._rate_limits(task, arm)
        #: The scenario's ``[robot] max_acceleration`` per planned joint [rad/s^2] (None if it gives
        #: none): recorded in every plan file as ``robot.max_acceleration``, for ``hdc-pin retime``.
        self.declared_acceleration_limits = (
            None
            if task.robot.max_acceleration is None
            else acceleration_limits(task.robot.max_acceleration, arm.joint_names, "robot.max_acceleration")
        )
        self.initial_primitives, self.initial_durations = self._initial_guess()

    @staticmethod
    def _rate_limits(task: PlanningTask, arm: FloatingArm) -> tuple[np.ndarray, np.ndarray] | None:
        """The joint rate limits of ``time_scaling = "limits"`` (checked always, needed then)."""
        accelerations = acceleration_limits(task.robot.max_acceleration, arm.joint_names, "robot.max_acceleration")
        if task.rollout.time_scaling != "limits":
            return None
        return require_velocity_limits(arm, str(task.robot.urdf or task.robot.arm or "the URDF")), accelerations

    @classmethod
    def from_scenario(cls, path: str | Path, target: Sequence[float] | None = None, target_joints: Sequence[float] | None = None,
                      base_rpy: Sequence[float] | None = None, target_rpy: Sequence[float] | None = None) -> Problem:
        """Load a scenario file (optionally replacing its goal by ``target`` [m], by the joint goal
        ``target_joints`` [rad], or by the manoeuvre ``base_rpy`` [rad], ending at ``target_joints``
        if given) and build the problem. ``target_rpy`` [rad] makes the goal a pose: the end-effector
        frame's orientation at ``target`` (or at the scenario's point)."""
        task = load_task(path)
        if target_rpy is not None:  # the scenario's point, resolved by its own problem (the model is shared)
            problem = cls(task if target is None else task.with_goal(target))
            return problem.with_goal(problem.goal, orientation_xyzw=rpy_quaternion(target_rpy, "--target-rpy"))
        if base_rpy is not None:
            return cls(task.with_base_goal(base_rpy, target_joints))
        if target_joints is not None:
            return cls(task.with_joint_goal(target_joints))
        return cls(task if target is None else task.with_goal(target))

    def with_goal(self, goal: Sequence[float], orientation_xyzw: Sequence[float] | None = None) -> Problem:
        """The problem of another goal position (world frame [m]), with ``orientation_xyzw`` a pose goal,
        sharing model, geometry and rollout."""
        other = copy.copy(self)
        other._set_goal(self.task.with_goal(goal, key="goal", orientation_xyzw=orientation_xyzw))
        return other

    def with_joint_goal(self, joints: Sequence[float], key: str = "goal.joints") -> Problem:
        """The problem of a joint goal (rad, the planned joints' order), sharing model, geometry and
        rollout; checked as :attr:`goal_joints` (``key`` names it in the error)."""
        other = copy.copy(self)
        other._set_goal(self.task.with_joint_goal(joints, key=key))
        return other

    def with_base_goal(self, rpy: Sequence[float]) -> Problem:
        """The problem of a manoeuvre to the base orientation ``rpy`` [rad] (the arm back at its start),
        sharing model, geometry and rollout; checked as :attr:`base_rotation`."""
        other = copy.copy(self)
        other._set_goal(self.task.with_base_goal(rpy))
        return other

    def _set_goal(self, task: PlanningTask) -> None:
        """Take ``task`` and what its goal gives, checked: :attr:`base_rotation`, :attr:`goal_rotation`,
        :attr:`goal_joints`, :attr:`goal` and :attr:`tolerance`."""
        self.task = task
        self.base_rotation = self._base_rotation(task, self.arm)
        #: Of a pose goal: the end-effector frame's goal orientation (3, 3), world frame; else None.
        self.goal_rotation = None if task.goal.orientation_xyzw is None else pin.Quaternion(np.array(task.goal.orientation_xyzw)).matrix()
        self.goal_joints = self._goal_joints(task)
        self.goal = self._goal_position(task)
        self.tolerance = task.goal.tolerance

    def __copy__(self) -> Problem:
        other = object.__new__(Problem)
        other.__dict__.update(self.__dict__)
        return other

    def __reduce__(self):
        """A problem pickles as its task and is rebuilt from it (models and data do not travel)."""
        return (Problem, (self.task,))

    def _goal_joints(self, task: PlanningTask) -> np.ndarray | None:
        """The joints of a joint goal (n,) [rad], checked: one per planned joint, within the limits less
        ``planner.limit_margin``, a continuous joint within a turn of its start, clear of collisions by
        the margin; None for an end-effector goal."""
        if task.goal.joints is None:
            if task.goal.base_rpy is not None:  # a manoeuvre ends where it started
                return self.start.copy()
            return None
        arm, margin = self.arm, task.planner.limit_margin
        goal = np.asarray(task.goal.joints, dtype=float)
        if goal.shape != (arm.n,):
            raise ScenarioError(task.goal_key, f"has {goal.size} values, the arm has {arm.n} joints ({', '.join(arm.joint_names)})")
        room = arm.limit_margin(goal)
        if np.any(room < margin):
            j = int(np.argmin(room))
            where = "outside its limits" if room[j] < 0 else f"within planner.limit_margin = {margin:g} rad of its limits"
            raise ScenarioError(
                task.goal_key,
                f"joint {arm.joint_names[j]!r} is to end at {goal[j]:.4f} rad ({math.degrees(goal[j]):.3f} deg), {where} "
                f"[{arm.lower[j]:.4f}, {arm.upper[j]:.4f}] rad",
            )
        turns = np.isinf(arm.lower) & np.isinf(arm.upper) & (np.abs(goal - self.start) > 2 * math.pi)
        if np.any(turns):  # an unbounded joint: a goal more than a turn away is a typo or 1e300, not a plan
            j = int(np.argmax(turns))
            raise ScenarioError(
                task.goal_key,
                f"joint {arm.joint_names[j]!r} (continuous) is to end {goal[j] - self.start[j]:.6g} rad from its start, more than "
                "a turn (2 pi): give the angle within a turn of the start",
            )
        if self.collides(goal):
            raise ScenarioError(task.goal_key, f"the goal configuration brings two bodies closer than the collision margin ({task.collision.collision_margin:g} m)")
        return goal

    @property
    def joint_goal(self) -> bool:
        """The goal is a joint configuration (:attr:`goal_joints`), not an end-effector point."""
        return self.goal_joints is not None

    @staticmethod
    def _base_rotation(task: PlanningTask, arm: FloatingArm) -> np.ndarray | None:
        """The commanded base orientation of a manoeuvre (3, 3), checked: only about axes the arm turns."""
        if task.goal.base_rpy is None:
            return None
        rotation = pin.rpy.rpyToMatrix(*task.goal.base_rpy)
        turn = pin.log3(rotation)
        held = [r - 3 for r in arm.controlled_rows]
        free = [i for i in range(3) if i not in held and abs(turn[i]) > 1e-12]
        if free:
            axis = "xyz"[free[0]]
            raise ScenarioError("goal.base_rpy", f"turns the base {turn[free[0]]:.6g} rad about {axis}, an axis this arm cannot turn "
                                                 f"(robot.controlled_axes = {arm.controlled_axes!r})")
        if np.linalg.norm(turn) > math.pi - 1e-6:
            raise ScenarioError("goal.base_rpy", "is a half turn: the shorter way round is not defined; command less than 180 deg")
        return rotation

    def _goal_position(self, task: PlanningTask) -> np.ndarray:
        if self.base_rotation is not None:  # where the end configuration puts the end effector, the base turned
            c0 = self.rollout.com_world
            return c0 + self.base_rotation @ (self.rollout.ee_and_base_in_world(self.goal_joints)[0] - c0)
        if self.goal_joints is not None:  # where the goal joints put the end effector, the CoM fixed
            return np.asarray(self.rollout.ee_and_base_in_world(self.goal_joints)[0], dtype=float)
        if task.goal.position is not None:
            return np.asarray(task.goal.position, dtype=float)
        return self.rollout.ee_start_world + np.asarray(task.goal.offset, dtype=float)

    def rollout_for(self, fidelity: str = "fine") -> RolloutBackend:
        """The rollout of a fidelity: ``"fine"`` is :attr:`rollout` (the task's options);
        ``"fast"`` integrates with :func:`~hdc_pin.rollout.fidelity.fast_options` for this goal
        tolerance and interpolates its dense samples (built once, shared with :meth:`with_goal`)."""
        if fidelity == "fine":
            return self.rollout
        if fidelity != "fast":
            raise ValueError(f"fidelity must be 'fine' or 'fast', got {fidelity!r}")
        fast = self._fast_rollouts.get(self.tolerance)
        if fast is None:
            options = fast_options(self.task.rollout, self.tolerance, self.arm)
            fast = self._fast_rollouts[self.tolerance] = make_rollout(self.arm, self.start, options, fidelity="fast")
        return fast

    @property
    def primitives(self) -> tuple[Primitive, ...]:
        """The arm's primitives, numbered from 1."""
        return self.rollout.primitives

    # -- names of earlier versions ---------------------------------------------------------

    @property
    def integrator(self) -> RolloutBackend:
        """Deprecated name of :attr:`rollout`."""
        warnings.warn("Problem.integrator is now Problem.rollout", DeprecationWarning, stacklevel=2)
        return self.rollout

    @property
    def segments(self) -> int:
        """Deprecated name of :attr:`slots` (h, a number, unlike :meth:`to_segments`)."""
        warnings.warn("Problem.segments is now Problem.slots", DeprecationWarning, stacklevel=2)
        return self.slots

    @property
    def collision(self) -> CollisionChecker | None:
        """Deprecated name of :attr:`collision_checker`."""
        warnings.warn("Problem.collision is now Problem.collision_checker", DeprecationWarning, stacklevel=2)
        return self.collision_checker

    def __getattr__(self, name: str):
        if name in _MOVED:
            raise AttributeError(f"Problem.{name} moved: use {_MOVED[name]} (a problem writes no files)")
        raise AttributeError(f"'Problem' object has no attribute {name!r}")

    def _check_cost(self, speed: float) -> None:
        """Refuse a search space whose longest paths would exceed the documented bounds.

        Raises:
            ScenarioError: One segment could move a joint more than
                :data:`MAX_SEGMENT_ARC`, or ``h`` segments of ``max_duration``
                would make more than :data:`MAX_TRAJECTORY_SAMPLES` dense samples.
        """
        arc = self.max_duration * speed
        if not arc <= MAX_SEGMENT_ARC:
            raise ScenarioError(
                "planner.max_duration",
                f"{self.max_duration:g} s lets one segment move a joint {arc:g} rad, more than {MAX_SEGMENT_ARC:g} rad",
            )
        samples = self.dense_samples_bound([self.max_duration] * self.slots)
        if samples > MAX_TRAJECTORY_SAMPLES:
            raise ScenarioError(
                "planner.segments",
                f"{self.slots} segments of up to {self.max_duration:g} s at planner.sample_spacing = "
                f"{self.task.rollout.sample_spacing:g} rad could make more than {MAX_TRAJECTORY_SAMPLES} trajectory "
                "samples; lower planner.segments or planner.max_duration, or raise planner.sample_spacing",
            )

    def dense_samples_bound(self, durations: Sequence[float]) -> int:
        """An upper bound of the dense samples of segments of these durations [s] (:meth:`trajectory`)."""
        rollout = self.task.rollout
        rate = rate_bound(rollout.rate_mode, rollout.xi) * (SMOOTH_PEAK_RATE if rollout.time_scaling == "smooth" else 1.0)
        total = 2
        for t in durations:
            intervals = t * rate / rollout.sample_spacing
            if not intervals <= MAX_TRAJECTORY_SAMPLES:  # also inf: no need to count further
                return MAX_TRAJECTORY_SAMPLES + 1
            total += math.ceil(intervals) + 1
        return total

    def check_sequence(self, primitives: Sequence[int], durations: Sequence[float], key: str = "segments") -> None:
        """Check a given sequence ``(P, T)`` before rolling it out (any primitive of the model).

        Raises:
            ScenarioError: ``key``: a primitive out of ``-z..z``, a negative or
                non-finite duration, or more than :data:`MAX_TRAJECTORY_SAMPLES`
                dense samples.
        """
        z = self.primitive_count
        for k, (p, t) in enumerate(zip(primitives, durations), start=1):
            if not -z <= p <= z:
                raise ScenarioError(key, f"item {k}: primitive {p} out of range -{z}..{z}")
            if not (math.isfinite(t) and t >= 0):
                raise ScenarioError(key, f"item {k}: duration must be finite and >= 0, got {t}")
        samples = self.dense_samples_bound(durations)
        if samples > MAX_TRAJECTORY_SAMPLES:
            raise ScenarioError(
                key,
                f"the durations (sum {math.fsum(durations):g} s) make more than {MAX_TRAJECTORY_SAMPLES} trajectory samples at "
                f"planner.sample_spacing = {self.task.rollout.sample_spacing:g} rad",
            )

    def _initial_guess(self) -> tuple[tuple[int, ...], tuple[float, ...]]:
        space = self.task.space
        h = self.slots
        P = space.initial_primitives or (0,) * h
        T = space.initial_durations or (min(8.0, self.max_duration),) * h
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

    def evaluate(self, primitives: Sequence[int], durations: Sequence[float], fidelity: str = "fine") -> Evaluation:
        """The blackbox: roll out ``(P, T)`` at a fidelity (:meth:`rollout_for`), return the goal error
        and the limit violation."""
        end = self.rollout_for(fidelity).end_state(self.to_segments(primitives, durations))
        error = math.inf if end.singular is not None else float(np.linalg.norm(end.ee_world - self.goal))
        return Evaluation(
            error=error,
            violation=end.violation,
            margin=end.margin,
            end_effector=end.ee_world,
            joints=end.joints,
            singular=end.singular,
        )

    @property
    def avoids_collisions(self) -> bool:
        """The planner checks collisions: the model has checked pairs and ``planner.avoid_collisions``."""
        return self.collision_checker is not None and self.task.collision.avoid_collisions

    def first_collision(
        self, primitives: Sequence[int], durations: Sequence[float], fidelity: str = "fine"
    ) -> tuple[float, Clearance] | None:
        """A dense sample of ``(P, T)`` where two checked bodies are too close, or None.

        Checks every sample of :meth:`trajectory` (at most ``sample_spacing``
        of joint motion apart) with :meth:`CollisionChecker.collides` at the
        task's ``collision_margin``, every fifth sample first
        (:meth:`CollisionChecker.first_colliding_sample`: most colliding paths
        show there, at a fifth of the cost).
        Returns ``(time [s], closest pair)`` there; None when the path is clear,
        or when the model has no collision pairs or ``avoid_collisions`` is false.
        ``fidelity``: the rollout that samples the path (:meth:`rollout_for`).
        """
        if not self.avoids_collisions:
            return None
        segments = self.to_segments(primitives, durations)
        margin = self.task.collision.collision_margin
        times, joints = self.rollout_for(fidelity).joint_path(segments)
        k = self.collision_checker.first_colliding_sample(joints, margin)
        if k is None:
            return None
        return float(times[k]), self.collision_checker.clearance(self.arm.configuration(joints[k]), below=margin)

    def collides(self, joints: np.ndarray) -> bool:
        """True if joint values ``joints`` (n,) bring two checked bodies closer than the margin."""
        if not self.avoids_collisions:
            return False
        return self.collision_checker.collides(self.arm.configuration(joints), self.task.collision.collision_margin)

    def trajectory(self, primitives: Sequence[int], durations: Sequence[float]) -> Trajectory:
        """Dense samples of ``(P, T)`` for the plan file."""
        return self.rollout.trajectory(self.to_segments(primitives, durations))
