"""What a ROS 2 ``joint_trajectory_controller`` does to the path: its splines, replayed through the momentum equations.

The controller does not follow the samples' curve: it interpolates between
the exported points ``(t_k, p_k, v_k, a_k)`` with its own splines, at its
own rate, and any interpolation that leaves a primitive's reactionless curve
turns the satellite. This module replays the points as the controller would
(``ros2_controllers``' ``joint_trajectory_controller``, ``interpolation_method:
splines``; ``trajectory.cpp``, ``interpolate_between_points``). On
``[t_k, t_{k+1}]``, ``T = t_{k+1} - t_k``, ``tau = t - t_k``:

``linear`` (the points give positions only)
    ``p(tau) = p_k + (p_{k+1} - p_k) tau / T``, ``v(tau) = (p_{k+1} - p_k) / T``.
``cubic`` (positions and velocities): the Hermite cubic
    ``p = c0 + c1 tau + c2 tau^2 + c3 tau^3`` with ``c0 = p_k``, ``c1 = v_k``,
    ``c2 = (3 (p_{k+1} - p_k) - (2 v_k + v_{k+1}) T) / T^2``,
    ``c3 = (-2 (p_{k+1} - p_k) + (v_k + v_{k+1}) T) / T^3``.
``quintic`` (positions, velocities and accelerations)
    ``p = sum_{i<=5} c_i tau^i`` with ``c0 = p_k``, ``c1 = v_k``, ``c2 = a_k / 2``,
    ``c3 = (20 D - (12 v_k + 8 v_{k+1}) T - (3 a_k - a_{k+1}) T^2) / (2 T^3)``,
    ``c4 = (-30 D + (16 v_k + 14 v_{k+1}) T + (3 a_k - 2 a_{k+1}) T^2) / (2 T^4)``,
    ``c5 = (12 D - 6 (v_k + v_{k+1}) T - (a_k - a_{k+1}) T^2) / (2 T^5)``, ``D = p_{k+1} - p_k``:
    position, velocity and acceleration of both points held.

The point times are the exported ones, rounded to the nanosecond (as the
controller reads ``time_from_start``); after the last point the controller
holds it. The controller samples its spline every ``1 / rate`` seconds
(ticks ``t_j = j / rate``, ``j = 0 .. ceil(t_end rate)``), and commands the
position and velocity of the tick; between ticks the joints are taken to
follow the cubic Hermite of the two ticks' commands (a servo that tracks
them). :func:`hdc_pin.verify.integrate_base` then integrates the base pose
through all six zero-momentum equations (Magnus, fourth order) over the
ticks, and the attitude deviation is ``|log3 R(t_j)|`` [rad] from the
start attitude. The momentum constraint has no drift, so only the path the
joints take matters, not its timing: the deviation measures how far the
splines leave the primitives' curves (and the rate, how finely the
controller samples them).

The exported points (:func:`point_indices`) are plan samples, never
interpolated ones: every sample, or, for a point spacing ``S`` [s], the first
and last sample of every segment (a switch of primitive is a corner where the
arm is at rest) and, inside a segment of duration ``D``, the samples nearest
to ``m - 1`` evenly spread times, ``m = ceil(D / S)``. :func:`choose_spacing`
finds the largest spacing whose replay stays within a bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..exceptions import ScenarioError
from ..model import FloatingArm
from ..options import MAX_TRAJECTORY_SAMPLES
from ..planfile.format import Plan
from ..planfile.read import arm_of_plan, require_timed
from ..verify import integrate_base
from .rosbag import nanoseconds

INTERPOLATIONS = ("linear", "cubic", "quintic")
#: The interpolation a controller uses on points with positions, velocities and accelerations (as exported).
DEFAULT_INTERPOLATION = "quintic"
#: [Hz] Default controller rate (the usual ``controller_manager`` ``update_rate``).
DEFAULT_RATE = 100.0
#: [rad] Default bound of the controller's attitude deviation (``export --max-attitude-deviation``).
DEFAULT_MAX_DEVIATION = 1e-6
#: Largest number of controller ticks of one replay (``duration * rate``): bounded work.
MAX_TICKS = MAX_TRAJECTORY_SAMPLES
#: Largest number of spacings :func:`choose_spacing` tries after the two ends.
SPACING_STEPS = 14


def check_interpolation(kind: str, rate: float, duration: float, key: str = "--rate") -> None:
    """Refuse an unknown interpolation, a rate that is not a finite number > 0, or too many ticks.

    Raises:
        ScenarioError: ``--interpolation`` or ``key``, naming the value.
    """
    if kind not in INTERPOLATIONS:
        raise ScenarioError("--interpolation", f"unknown interpolation {kind!r}; known: {', '.join(INTERPOLATIONS)}")
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ScenarioError(key, f"must be a finite number > 0 [Hz], got {rate}")
    if duration * rate > MAX_TICKS:
        raise ScenarioError(key, f"{rate:g} Hz over the plan's {duration:.6g} s is over {MAX_TICKS} controller ticks")


def spline_states(knots: np.ndarray, P: np.ndarray, V: np.ndarray, A: np.ndarray, kind: str, t: np.ndarray):
    """The controller's commanded positions and velocities at times ``t`` (see the module docstring).

    Args:
        knots: (M,) point times [s], increasing strictly; ``M >= 1``.
        P, V, A: (M, n) point positions [rad], velocities [rad/s], accelerations [rad/s^2]
            (``linear`` reads only ``P``, ``cubic`` ``P`` and ``V``).
        kind: ``linear``, ``cubic`` or ``quintic``.
        t: (K,) times [s].

    Returns:
        ``(positions, velocities)``, each (K, n). Before the first point: the first point;
        from the last point on: the last point (held), with velocity 0 for ``linear`` (no
        velocity given; so a tick at the end commands rest), its own velocity otherwise.
    """
    t = np.asarray(t, dtype=float)
    M = knots.size
    pos = np.repeat(P[-1:], t.size, axis=0).astype(float)
    vel = np.zeros_like(pos) if kind == "linear" else np.repeat(V[-1:], t.size, axis=0).astype(float)
    before = t < knots[0]
    pos[before] = P[0]
    vel[before] = 0.0 if kind == "linear" else V[0]
    inside = (t >= knots[0]) & (t < knots[-1])
    if M < 2 or not inside.any():
        return pos, vel
    k = np.clip(np.searchsorted(knots, t[inside], side="right") - 1, 0, M - 2)
    T = (knots[k + 1] - knots[k])[:, None]
    tau = t[inside][:, None] - knots[k][:, None]
    p0, D = P[k], P[k + 1] - P[k]
    if kind == "linear":
        pos[inside], vel[inside] = p0 + D * tau / T, D / T
        return pos, vel
    v0, v1 = V[k], V[k + 1]
    if kind == "cubic":
        c = [p0, v0, (3 * D - (2 * v0 + v1) * T) / T**2, (-2 * D + (v0 + v1) * T) / T**3]
    elif kind == "quintic":
        a0, a1 = A[k], A[k + 1]
        c = [
            p0,
            v0,
            0.5 * a0,
            (20 * D - (12 * v0 + 8 * v1) * T - (3 * a0 - a1) * T**2) / (2 * T**3),
            (-30 * D + (16 * v0 + 14 * v1) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4),
            (12 * D - 6 * (v0 + v1) * T - (a0 - a1) * T**2) / (2 * T**5),
        ]
    else:
        raise ValueError(f"unknown interpolation {kind!r}")
    pos[inside] = sum(ci * tau**i for i, ci in enumerate(c))
    vel[inside] = sum(i * ci * tau ** (i - 1) for i, ci in enumerate(c) if i)
    return pos, vel


def tick_times(end: float, rate: float) -> np.ndarray:
    """The controller's ticks ``j / rate`` [s], ``j = 0 .. ceil(end rate)`` (the last one at or after ``end``)."""
    count = max(1, math.ceil(end * rate - 1e-9))
    return np.arange(count + 1) / rate


@dataclass(frozen=True, eq=False)
class ControllerReplay:
    """Result of :func:`replay_controller`.

    Attributes:
        time: (K,) controller ticks [s].
        positions, velocities: (K, n) commanded joint positions [rad] and velocities [rad/s].
        attitude_log: (K, 3) ``log3 R`` of the base at the ticks, world axes [rad] (NaN where not finite).
        base_angular_velocity_max: Largest ``|w_b|`` [rad/s].
    """

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    attitude_log: np.ndarray
    base_angular_velocity_max: float

    @property
    def attitude_deviation(self) -> np.ndarray:
        """(K,) ``|log3 R|`` [rad]."""
        return np.linalg.norm(self.attitude_log, axis=1)

    @property
    def attitude_deviation_max(self) -> float:
        """Largest ``|log3 R|`` [rad] (NaN when the replay is not finite)."""
        return float(np.max(self.attitude_deviation))


def replay_controller(arm: FloatingArm, time, P, V, A, kind: str, rate: float, substeps: int = 1) -> ControllerReplay:
    """Replay points ``(time, P, V, A)`` as the controller interpolates them at ``rate`` [Hz] (module docstring).

    ``time`` [s] is rounded to the nanosecond first, as the exported ``time_from_start``.
    """
    knots = nanoseconds(time) / 1e9
    ticks = tick_times(float(knots[-1]), rate)
    pos, vel = spline_states(knots, np.asarray(P, float), np.asarray(V, float), np.asarray(A, float), kind, ticks)
    motion = integrate_base(arm, ticks, pos, vel, substeps)
    return ControllerReplay(ticks, pos, vel, motion.attitude_log(), motion.base_angular_velocity_max)


def point_indices(time: np.ndarray, segment_index: np.ndarray, spacing: float | None, velocities: np.ndarray | None = None) -> np.ndarray:
    """The samples exported as points for a point ``spacing`` [s] (None: every sample); see the module docstring.

    A segment's ends are its first sample and the next segment's first one. A timed plan
    shares the switch sample, at rest, between the two segments (it is tagged with the
    later one); where the first sample of a segment is not at rest (``velocities`` [rad/s]
    not all zero there, or not given) the last sample of the segment before is kept too.
    """
    N = time.size
    if spacing is None or N <= 2:
        return np.arange(N)
    change = np.flatnonzero(np.diff(segment_index) != 0)
    moving = np.ones(change.size, dtype=bool) if velocities is None else np.any(velocities[change + 1] != 0, axis=1)
    ends = np.unique(np.concatenate([[0, N - 1], change[moving], change + 1]))
    keep = [ends]
    for a, b in zip(ends[:-1], ends[1:]):
        m = math.ceil((time[b] - time[a]) / spacing - 1e-9)
        if m < 2 or b - a < 2:
            continue
        targets = time[a] + (time[b] - time[a]) * np.arange(1, m) / m
        right = np.clip(np.searchsorted(time, targets), a + 1, b)
        nearer_left = targets - time[right - 1] < time[right] - targets
        keep.append(np.where(nearer_left, right - 1, right))
    return np.unique(np.concatenate(keep))


def controller_report(replay: ControllerReplay, plan_time, plan_P, plan_V, points: np.ndarray, kind: str, rate: float) -> dict:
    """The verify report's ``controller_*`` figures of a replay of the points ``points`` (indices of the plan samples).

    ``controller_joint_deviation_max`` [rad] is the largest distance, over the ticks and the
    joints, of the commanded positions from the plan's own path at the same time (the plan's
    samples joined by the cubic Hermite of their positions and velocities, as verify replays
    them): how far the controller's splines leave the planned curves.
    """
    planned, _ = spline_states(np.asarray(plan_time, float), plan_P, plan_V, plan_V, "cubic", replay.time)
    t_points = np.asarray(plan_time, float)[points]
    deviation = replay.attitude_deviation
    return {
        "controller_interpolation": kind,
        "controller_rate": float(rate),
        "controller_points": int(points.size),
        "controller_point_spacing_max": float(np.max(np.diff(t_points))) if points.size > 1 else 0.0,  # [s]
        "controller_ticks": int(replay.time.size),
        "controller_attitude_deviation_max": float(np.max(deviation)),
        "controller_attitude_deviation_max_per_axis": np.abs(replay.attitude_log).max(axis=0).tolist(),
        "controller_attitude_deviation_final": float(deviation[-1]),
        "controller_base_angular_velocity_max": replay.base_angular_velocity_max,
        "controller_joint_deviation_max": float(np.max(np.abs(replay.positions - planned))),
    }


@dataclass(frozen=True)
class SpacingChoice:
    """Result of :func:`choose_spacing`: the points (sample indices), the spacing asked for [s] (None: every
    sample), the largest time between two consecutive points [s] and the attitude deviation [rad]."""

    points: np.ndarray
    spacing: float | None
    gap: float
    deviation: float


def evaluate_spacing(arm: FloatingArm, time, P, V, A, segment_index, spacing: float | None, kind: str, rate: float) -> SpacingChoice:
    """The points of ``spacing`` and the attitude deviation [rad] of their controller replay (NaN: not finite)."""
    points = point_indices(np.asarray(time, float), np.asarray(segment_index), spacing, V)
    replay = replay_controller(arm, time[points], P[points], V[points], A[points], kind, rate)
    gap = float(np.max(np.diff(time[points]))) if points.size > 1 else 0.0
    return SpacingChoice(points, spacing, gap, replay.attitude_deviation_max)


def choose_spacing(arm: FloatingArm, time, P, V, A, segment_index, kind: str, rate: float, bound: float) -> SpacingChoice | None:
    """The largest point spacing [s] whose controller replay turns the base by at most ``bound`` [rad].

    Tried: every sample first (None if even that exceeds the bound), then the longest
    segment (only the segments' ends as points), then a bisection on ``log S`` between
    the two (:data:`SPACING_STEPS` replays). The deviation need not grow monotonically
    with the spacing, so the result is the largest spacing *tried* that holds the
    bound, with its measured deviation.
    """
    time = np.asarray(time, float)
    best = evaluate_spacing(arm, time, P, V, A, segment_index, None, kind, rate)
    if not best.deviation <= bound:
        return None
    lo = float(np.min(np.diff(time))) if time.size > 1 else 0.0
    hi = float(time[-1] - time[0])
    if not (0 < lo < hi):
        return best
    widest = evaluate_spacing(arm, time, P, V, A, segment_index, hi, kind, rate)
    if widest.deviation <= bound:
        return widest
    for _ in range(SPACING_STEPS):
        mid = math.sqrt(lo * hi)
        trial = evaluate_spacing(arm, time, P, V, A, segment_index, mid, kind, rate)
        if trial.deviation <= bound:
            lo, best = mid, trial
        else:
            hi = mid
    return best


def check_plan_under_controller(plan: Plan, kind: str, rate: float, spacing: float | None = None, substeps: int = 1) -> dict:
    """``hdc-pin verify --interpolation KIND --rate HZ``: the ``controller_*`` figures of a timed plan.

    The points are the ones ``export --point-spacing spacing`` writes (every sample for None).

    Raises:
        PlanFileError: The plan is not timed under limits (no accelerations for the splines).
        ScenarioError: A bad interpolation, rate or spacing.
    """
    if spacing is not None and not (math.isfinite(spacing) and spacing > 0):
        raise ScenarioError("--point-spacing", f"must be a finite number > 0 [s], got {spacing}")
    check_interpolation(kind, rate, 0.0)
    require_timed(plan)
    check_interpolation(kind, rate, float(plan.time[-1] - plan.time[0]))
    arm = arm_of_plan(plan)
    t, P, V, A = plan.time, plan.joints_path, plan.joint_velocities, plan.joint_accelerations
    points = point_indices(t, plan.segment_index, spacing, V)
    replay = replay_controller(arm, t[points], P[points], V[points], A[points], kind, rate, substeps)
    return controller_report(replay, t, P, V, points, kind, rate)
