"""Independent replay of a plan: is it really reactionless?

The planner never integrates the base: it assumes the attitude is held and
places the base through the fixed CoM. This module assumes nothing of the
kind. From the plan's samples alone (joints, joint velocities, times) it

1. interpolates the joints between samples with cubic Hermite polynomials
   (values and stored velocities at both ends, so the replayed joint motion
   matches the plan to O(dt^4) and its velocity to O(dt^3)),
2. at each Gauss point solves the full base twist ``xi = [v_b, w_b]`` from
   all six zero-momentum equations ``A_g[:, :6] xi = -A_g[:, arm] qdot``
   (:func:`hdc_pin.momentum.solve_base_twist`), not only the held rows,
3. integrates the base pose on SE(3) with the fourth-order Magnus step

       Omega = dt/2 (xi_1 + xi_2) + sqrt(3)/12 dt^2 [xi_1, xi_2],
       q_base <- pin.integrate(q_base, Omega)

   (two-point Gauss-Legendre; ``[., .]`` is the se(3) bracket),
4. measures the base attitude deviation ``|log3 R(t)|`` [rad] (and per axis),
   the end effector from forward kinematics of the integrated pose against
   the plan's samples and the goal, the CoM drift, the joint-limit margin and
   the smallest distance between non-adjacent collision bodies (coal),
5. measures the largest joint velocity and acceleration against the limits
   (:func:`rate_limit_report`),
6. cross-checks the plan's own records against the replay and the model
   (``record_mismatches``): its segments (primitive numbers, the joints that
   move and the time each segment spans), its recorded end effector, base
   positions and result figures.

A figure that is not finite (a plan whose samples make the replay diverge)
is reported as ``null`` and its key listed in ``non_finite``, so the report
is strict JSON and no check can pass on it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .collision import CollisionChecker
from .exceptions import HdcPinError, PlanFileError
from .goal_measures import goal_measures
from .model import FloatingArm
from .momentum import solve_base_twist
from .options import MAX_TRAJECTORY_SAMPLES
from .planfile.format import Plan
from .planfile.read import arm_of_plan, as_plan, plan_segment_taus, recorded_acceleration_limits, rollout_options_of_plan
from .primitives import enumerate_primitives
from .rollout import make_rollout
from .timing.limits import RATE_LIMIT_TOLERANCE, limit_ratio, sample_accelerations, urdf_velocity_limits, within
from .timing.retime import samples_bound

_GAUSS = (0.5 - math.sqrt(3) / 6, 0.5 + math.sqrt(3) / 6)
_MAGNUS = math.sqrt(3) / 12


@dataclass(frozen=True, eq=False)
class Replay:
    """Result of :func:`replay_plan`.

    Attributes:
        time: (N,) sample times [s].
        attitude_deviation: (N,) ``|log3 R|`` of the base at each sample [rad].
        attitude_log: (N, 3) ``log3 R`` components, world axes [rad].
        base_position: (N, 3) integrated base position [m].
        end_effector: (N, 3) end effector from the integrated pose [m].
        com_drift: (N,) distance of the CoM from its start [m].
        base_angular_velocity_max: Largest ``|w_b|`` at the Gauss points [rad/s].
        report: The scalar figures (see :func:`replay_plan`).
    """

    time: np.ndarray
    attitude_deviation: np.ndarray
    attitude_log: np.ndarray
    base_position: np.ndarray
    end_effector: np.ndarray
    com_drift: np.ndarray
    base_angular_velocity_max: float
    report: dict


def _hermite(p0: np.ndarray, p1: np.ndarray, v0: np.ndarray, v1: np.ndarray, dt: float, s: float):
    """Cubic Hermite value and derivative at fraction ``s`` of an interval of length ``dt``."""
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    value = h00 * p0 + h10 * dt * v0 + h01 * p1 + h11 * dt * v1
    rate = (d00 * p0 + d01 * p1) / dt + d10 * v0 + d11 * v1
    return value, rate


COLLISION_RESOLUTION = 0.05
"""[m] Distances are resolved exactly below this; above it verify only says "farther"."""

RECORD_TOLERANCE_FRACTION = 0.1
"""A recorded position (end effector, base) that differs from the replay's by more than
this fraction of the plan's ``goal.tolerance`` is a record mismatch."""

_STILL = 1e-12
"""[rad or m] A joint that moves less than this between two samples does not move."""


def _clearance_along(arm: FloatingArm, plan: Plan, max_checks: int | None) -> dict:
    """Smallest collision distance over the plan's samples (all, or ``max_checks`` evenly spread).

    Each sample is screened with coal's boolean query at a margin of
    ``min(COLLISION_RESOLUTION, closest so far)``; exact distances are computed
    only for the pairs that pass the screen, so the minimum is exact whenever
    it is below the resolution.
    """
    checker = CollisionChecker(arm, plan.disabled_collision_pairs)
    pairs = len(checker.pair_names)
    empty = {
        "collision_distance_min": None,
        "collision_pair": None,
        "collision_free": None,
        "collision_resolution": COLLISION_RESOLUTION,
        "collision_pairs_checked": pairs,
        "collision_samples": 0,
    }
    if pairs == 0 or max_checks == 0:
        return empty
    N = plan.time.size
    count = N if max_checks is None else min(N, max_checks)
    indices = np.unique(np.linspace(0, N - 1, count).round().astype(int))
    best = None
    q = arm.q_reference.copy()
    for i in indices:  # relative poses of the bodies depend on the joints only
        arm.configuration(plan.joints_path[i], out=q)
        found = checker.clearance(q, below=COLLISION_RESOLUTION if best is None else min(best.distance, COLLISION_RESOLUTION))
        if found is not None and (best is None or found.distance < best.distance):
            best = found
    return {
        **empty,
        "collision_distance_min": None if best is None else best.distance,
        "collision_pair": None if best is None else list(best.pair),
        "collision_free": best is None or best.distance > 0.0,
        "collision_samples": int(indices.size),
    }


@dataclass(frozen=True, eq=False)
class BaseMotion:
    """Result of :func:`integrate_base`.

    Attributes:
        base_q: (N, 7) base pose at each sample, ``[x, y, z, qx, qy, qz, qw]`` in the world
            frame [m] (NaN from the first sample where the integration stopped being finite).
        finite_samples: Number of leading samples whose pose is finite (N when all are).
        base_angular_velocity_max: Largest ``|w_b|`` at the Gauss points [rad/s] (NaN if not finite).
    """

    base_q: np.ndarray
    finite_samples: int
    base_angular_velocity_max: float

    def attitude_log(self) -> np.ndarray:
        """(N, 3) ``log3 R`` of the base at each sample, world axes [rad] (NaN where not finite)."""
        out = np.full((self.base_q.shape[0], 3), np.nan)
        for i in range(self.finite_samples):
            out[i] = pin.log3(pin.XYZQUATToSE3(self.base_q[i]).rotation)
        return out


def integrate_base(arm: FloatingArm, t: np.ndarray, phi: np.ndarray, dphi: np.ndarray, substeps: int = 1) -> BaseMotion:
    """The base pose along joint samples, from zero momentum (steps 1-3 of the module docstring).

    Between samples ``k`` and ``k + 1`` the joints follow the cubic Hermite polynomial of
    ``phi`` [rad] and ``dphi`` [rad/s] at both ends; at the two Gauss points of each of
    ``substeps`` substeps the base twist ``xi`` solves all six momentum rows
    (:func:`~hdc_pin.momentum.solve_base_twist`), and the pose takes the fourth-order Magnus
    step ``Omega = dt/2 (xi_1 + xi_2) + sqrt(3)/12 dt^2 [xi_1, xi_2]``. The base starts at
    the world origin with identity attitude; an interval of length 0 is skipped.

    Args:
        arm: The floating arm.
        t: (N,) sample times [s], non-decreasing.
        phi, dphi: (N, n) joint positions [rad] and velocities [rad/s].
        substeps: Magnus steps per sample interval (>= 1).
    """
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    model, data = arm.model, arm.create_data()
    N = t.size
    q = arm.configuration(phi[0])
    v = np.zeros(model.nv)
    base_q = np.full((N, 7), np.nan)
    base_q[0] = q[:7]
    w_max = 0.0

    def step(k: int, j: int, dt_total: float) -> bool:
        """One Magnus substep of interval ``k``; False when the replay stops being finite."""
        nonlocal w_max
        dt = dt_total / substeps
        twists = []
        for g in _GAUSS:
            s = (j + g) / substeps
            value, rate = _hermite(phi[k], phi[k + 1], dphi[k], dphi[k + 1], dt_total, s)
            if not (np.all(np.isfinite(value)) and np.all(np.isfinite(rate))):
                return False
            arm.configuration(value, out=q)
            xi = solve_base_twist(arm, data, q, rate)
            if not np.all(np.isfinite(xi)):
                return False
            w_max = max(w_max, float(np.linalg.norm(xi[3:])))
            twists.append(pin.Motion(xi))
        bracket = twists[0].cross(twists[1]).vector
        v[:6] = 0.5 * dt * (twists[0].vector + twists[1].vector) + _MAGNUS * dt * dt * bracket
        if not np.all(np.isfinite(v)):
            return False
        q[:] = pin.integrate(model, q, v)  # moves the base only: v's arm part is zero
        return bool(np.all(np.isfinite(q[:7])))

    finite_samples = N
    with np.errstate(all="ignore"):  # a diverging replay is reported by the caller, not warned about
        for k in range(N - 1):
            dt_total = t[k + 1] - t[k]
            finite = True
            if dt_total > 0:
                for j in range(substeps):
                    finite = step(k, j, dt_total)
                    if not finite:
                        break
            if not finite:  # the base pose is lost from here on
                finite_samples, w_max = k + 1, math.nan
                break
            base_q[k + 1] = q[:7]
    return BaseMotion(base_q=base_q, finite_samples=finite_samples, base_angular_velocity_max=w_max)


def _deviation_from_plan(plan: Plan, motion: BaseMotion) -> np.ndarray:
    """(N, 3) ``log3(R_plan^T R)`` of a manoeuvre: the replayed base against the plan's ``trajectory.base_orientation_xyzw``."""
    out = np.full((plan.time.size, 3), np.nan)
    for i in range(motion.finite_samples):
        R_plan = pin.Quaternion(plan.base_orientation_xyzw[i]).matrix()
        out[i] = pin.log3(R_plan.T @ pin.XYZQUATToSE3(motion.base_q[i]).rotation)
    return out


def replay_plan(plan: Plan, substeps: int = 1, collision_checks: int | None = None) -> Replay:
    """Replay a plan through the full momentum equations; see the module docstring.

    Args:
        plan: A loaded plan.
        substeps: Magnus steps per sample interval.
        collision_checks: Largest number of samples whose collision clearance is
            measured (evenly spread; None: every sample; 0 turns it off).

    Returns:
        The replay, whose ``report`` holds ``attitude_deviation_max`` [rad],
        ``attitude_deviation_max_per_axis`` (3,) [rad], ``base_angular_velocity_max``
        [rad/s], ``end_effector_error_to_goal`` [m], ``end_effector_error_to_plan_end``
        [m], ``end_effector_error_along_path_max`` [m], ``base_position_error_max`` [m],
        ``com_drift_max`` [m], ``joint_limit_margin`` [rad] and ``joint_limit_violation``
        [rad], ``goal_reached`` (error to goal <= tolerance),
        ``goal_kind`` (``"position"`` or ``"joints"``; for a joint goal also ``joint_error_to_goal``,
        the largest joint error at the end [rad], and ``joint_tolerance``, and ``goal_reached`` needs
        both), ``collision_distance_min`` [m] with its ``collision_pair`` over the pairs of
        :class:`~hdc_pin.collision.CollisionChecker` (None without collision geometry),
        the joint rate figures of :func:`hdc_pin.verify.rate_limit_report`
        (``rate_limits_held`` among them), ``record_mismatches`` (:func:`record_mismatches`) and ``non_finite`` (the keys
        whose figures were not finite and are None in the report).
    """
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    arm = arm_of_plan(plan)
    model, data = arm.model, arm.create_data()
    t, phi = plan.time, plan.joints_path
    N = t.size
    motion = integrate_base(arm, t, phi, plan.joint_velocities, substeps)
    q = arm.configuration(phi[0])  # base at the world origin, identity attitude
    com0 = pin.centerOfMass(model, data, q).copy()
    attitude_log = motion.attitude_log()
    if plan.base_rpy is not None:  # a manoeuvre: the attitude is to follow the plan's, so deviations are from it
        attitude_log = _deviation_from_plan(plan, motion)
    base_position = np.full((N, 3), np.nan)
    ee = np.full((N, 3), np.nan)
    com_drift = np.full(N, np.nan)
    w_max = motion.base_angular_velocity_max

    with np.errstate(all="ignore"):  # a diverging replay is reported (non_finite), not warned about
        for i in range(motion.finite_samples):
            arm.configuration(phi[i], out=q)
            q[:7] = motion.base_q[i]
            base_position[i] = q[:3]
            com_drift[i] = np.linalg.norm(pin.centerOfMass(model, data, q) - com0)
            ee[i] = pin.updateFramePlacement(model, data, arm.ee_frame_id).translation
        finite = motion.finite_samples == N
        ee_rotation = data.oMf[arm.ee_frame_id].rotation.copy() if finite else None

        clearance = _clearance_along(arm, plan, max_checks=collision_checks)
        deviation = np.linalg.norm(attitude_log, axis=1)
        margin = float(np.min(arm.limit_margin(phi)))
        error_to_goal = float(np.linalg.norm(ee[-1] - plan.goal))
        report = {
            "plan": str(plan.path),
            "samples": int(N),
            "substeps": substeps,
            "duration": float(t[-1] - t[0]),
            "attitude_deviation_max": float(deviation.max()),
            "attitude_deviation_max_per_axis": np.abs(attitude_log).max(axis=0).tolist(),
            "attitude_deviation_final": float(deviation[-1]),
            "base_angular_velocity_max": w_max,
            "end_effector_final": ee[-1].tolist(),
            "end_effector_error_to_goal": error_to_goal,
            "end_effector_error_to_plan_end": float(np.linalg.norm(ee[-1] - plan.end_effector_path[-1])),
            "end_effector_error_along_path_max": float(np.linalg.norm(ee - plan.end_effector_path, axis=1).max()),
            "base_position_error_max": float(np.linalg.norm(base_position - plan.base_position, axis=1).max()),
            "com_drift_max": float(com_drift.max()),
            "joint_limit_margin": margin,
            "joint_limit_violation": max(0.0, -margin),
            "tolerance": plan.tolerance,
            "goal_reached": error_to_goal <= plan.tolerance,
            "goal_kind": plan.goal_kind,
        }
        measures, within = goal_measures(plan, phi[-1], pin.XYZQUATToSE3(motion.base_q[-1]).rotation if finite else None, ee_rotation)
        report.update(measures)  # the joints, base or pose the goal asks for too (hdc_pin.goal_measures)
        report["goal_reached"] = report["goal_reached"] and within
    report.update(clearance)
    report.update(rate_limit_report(plan, arm))
    report["record_mismatches"] = record_mismatches(plan, arm, report)
    report["non_finite"] = null_non_finite(report)
    return Replay(
        time=t.copy(),
        attitude_deviation=deviation,
        attitude_log=attitude_log,
        base_position=base_position,
        end_effector=ee,
        com_drift=com_drift,
        base_angular_velocity_max=w_max,
        report=report,
    )


def null_non_finite(report: dict) -> list[str]:
    """Replace every non-finite number of ``report`` by None (in lists too); return their keys."""
    keys = []
    for key, value in report.items():
        if isinstance(value, float) and not math.isfinite(value):
            report[key] = None
            keys.append(key)
        elif isinstance(value, list) and any(isinstance(x, float) and not math.isfinite(x) for x in value):
            report[key] = [None if isinstance(x, float) and not math.isfinite(x) else x for x in value]
            keys.append(key)
    return keys


def record_mismatches(plan: Plan, arm: FloatingArm, report: dict) -> list[str]:
    """Where the plan's own records disagree with the model or with the replay ``report``.

    Checked: each ``segments[]`` row's primitive is one of the model's (and
    its ``joints``, if given, are that primitive's); the durations add up to
    the trajectory's span; with ``trajectory.segment``, only the row's
    primitive's joints move in the samples of the row (none for a stay), and
    those samples span the row's duration; ``trajectory.end_effector`` and
    ``trajectory.base_position`` stay within :data:`RECORD_TOLERANCE_FRACTION`
    of the goal tolerance of the replay, and so do ``result.end_effector`` and
    ``result.position_error``; ``result.joint_limit_violation`` is the
    replay's; ``result.status`` is ``"reached"`` only if the replay ends
    within the tolerance and the limits. A non-finite figure never agrees.

    Returns:
        One line per mismatch (empty if the records agree).
    """
    out = segment_mismatches(plan, arm)
    tol = RECORD_TOLERANCE_FRACTION * plan.tolerance
    out += _record_figure_mismatches(plan, report, tol)
    return out


def segment_mismatches(plan: Plan, arm: FloatingArm) -> list[str]:
    """The segment records against the model and the samples, without a replay (see :func:`record_mismatches`).

    ``hdc-pin retime`` refuses a plan with any of them: it rolls the segments
    out again, so records that disagree with the samples would silently give
    another motion.
    """
    out: list[str] = []
    primitives = enumerate_primitives(arm)
    z = len(primitives)
    rows = plan.data.get("segments", [])
    for k, seg in enumerate(plan.segments):
        p = abs(seg.primitive)
        if p > z:
            out.append(f"segments[{k}].primitive is {p}; the model has primitives 1..{z}")
            continue
        names = list(primitives[p - 1].names) if p else []
        recorded = rows[k].get("joints") if isinstance(rows[k], dict) else None
        if recorded is not None and recorded != names:
            out.append(f"segments[{k}].joints is {recorded}; primitive {p} is {names}")
    moves = np.abs(np.diff(plan.joints_path, axis=0)) > _STILL  # (N - 1, n): which joint moves in each interval
    owner = plan.segment_index[:-1]  # an interval belongs to the row of its first sample
    dt = np.diff(plan.time)
    total = math.fsum(seg.duration for seg in plan.segments)
    span = float(plan.time[-1] - plan.time[0])
    if plan.segments and not abs(span - total) <= 1e-9 * max(1.0, total):
        out.append(f"the segments last {total:.6g} s; the trajectory spans {span:.6g} s")
    indexed = "segment" in plan.data["trajectory"]  # without the column, samples cannot be told apart
    for k, seg in enumerate(plan.segments if indexed else ()):
        p = abs(seg.primitive)
        mask = owner == k
        span = float(dt[mask].sum())
        if not abs(span - seg.duration) <= 1e-9 * max(1.0, seg.duration):
            out.append(f"segments[{k}].duration is {seg.duration:.6g} s; its samples span {span:.6g} s")
        if p > z:
            continue
        allowed = set(primitives[p - 1].joints) if p else set()
        moved = [arm.joint_names[j] for j in np.flatnonzero(moves[mask].any(axis=0)) if j not in allowed]
        if moved:
            what = f"primitive {p} ({', '.join(primitives[p - 1].names)})" if p else "a stay (primitive 0)"
            out.append(f"segments[{k}] is {what}, but joint {moved[0]!r} moves in its samples")
    if not plan.segments and plan.kind != "continuous" and moves.any():
        out.append("the plan has no segments, but its joints move")
    return out + tau_mismatches(plan, arm)


TAU_TOLERANCE = 1e-7
"""[rad] A segment's ``tau`` rolled out from its first sample ends within this of its last sample."""


def strict_plan(plan: Plan | str | os.PathLike[str], what: str = "") -> tuple[Plan, FloatingArm]:
    """The one strict plan loader of the commands that use a plan's records (retime, export,
    figures, replay): the plan (:func:`~hdc_pin.planfile.read.as_plan`), its arm, and its
    segment records agreeing with its samples (:func:`segment_mismatches`: e.g. no
    primitive 999, no tampered ``tau``). ``verify`` reports the same mismatches instead.

    Raises:
        PlanFileError: Naming the plan and the first mismatch (``what`` is added to the message).
    """
    plan = as_plan(plan)
    arm = arm_of_plan(plan)
    refuse_mismatches(plan, arm, what)
    return plan, arm


def refuse_mismatches(plan: Plan, arm: FloatingArm, what: str = "") -> None:
    """Raise :class:`PlanFileError` naming the plan and its first :func:`segment_mismatches` (if any)."""
    mismatches = segment_mismatches(plan, arm)
    if mismatches:
        more = f" (and {len(mismatches) - 1} more)" if len(mismatches) > 1 else ""
        raise PlanFileError(plan.path, f"its records disagree with its samples: {mismatches[0]}{more}{what}; 'hdc-pin verify' lists them")


def tau_mismatches(plan: Plan, arm: FloatingArm) -> list[str]:
    """Each moving segment's ``tau`` (its path-parameter span) against its samples.

    The samples of a segment lie on its primitive's curve from the segment's
    first sample, and the curve's point at ``tau`` is the segment's last
    sample: the planner and ``hdc-pin retime`` write them so (the same rollout,
    with the plan's ``rollout`` options). A ``tau`` that was changed makes the
    rollout end elsewhere, by more than :data:`TAU_TOLERANCE`; a stay's ``tau``
    is its duration. Needs ``trajectory.segment`` (older plans are not checked).

    Returns:
        One line per segment whose ``tau`` disagrees (empty if all agree).
    """
    if "segment" not in plan.data["trajectory"] or not plan.segments:
        return []
    try:
        taus = plan_segment_taus(plan)
        rollout = make_rollout(arm, plan.start, rollout_options_of_plan(plan))
    except HdcPinError as e:
        return [getattr(e, "reason", str(e))]
    z = len(enumerate_primitives(arm))
    owner = plan.segment_index[:-1]
    out = []
    for k, (seg, tau) in enumerate(zip(plan.segments, taus)):
        if seg.primitive == 0:
            if not abs(tau.duration - seg.duration) <= 1e-9 * max(1.0, seg.duration):
                out.append(f"segments[{k}].tau is {tau.duration!r}; a stay's tau is its duration ({seg.duration!r} s)")
            continue
        intervals = np.flatnonzero(owner == k)
        if abs(seg.primitive) > z or intervals.size == 0:
            continue  # reported by segment_mismatches (a primitive or a span that is not there)
        first, last = plan.joints_path[intervals[0]], plan.joints_path[intervals[-1] + 1]
        if samples_bound(rollout, [tau]) > MAX_TRAJECTORY_SAMPLES:  # bounded work: no rollout that long
            out.append(f"segments[{k}].tau is {tau.duration!r}: longer than any plan's segment (over {MAX_TRAJECTORY_SAMPLES} samples)")
            continue
        try:
            end = rollout.curve_samples(first, seg.primitive, np.array([0.0, tau.duration]))[0][-1]
            miss = float(np.max(np.abs(end - last)))
        except Exception as e:  # a singular primitive, a diverging rollout: the record cannot be right
            out.append(f"segments[{k}].tau is {tau.duration!r}: its primitive cannot be rolled out that far ({type(e).__name__})")
            continue
        if not miss <= TAU_TOLERANCE:
            out.append(
                f"segments[{k}].tau is {tau.duration!r}: primitive {seg.primitive} rolled out for it from the segment's first "
                f"sample ends {miss:.3g} rad from its last sample"
            )
    return out


def _record_figure_mismatches(plan: Plan, report: dict, tol: float) -> list[str]:
    """The recorded positions and result figures against the replay ``report`` (see :func:`record_mismatches`)."""
    out: list[str] = []
    for key, label in (("end_effector_error_along_path_max", "trajectory.end_effector"), ("base_position_error_max", "trajectory.base_position")):
        d = report[key]
        if not d <= tol:
            out.append(f"{label} is up to {d:.3g} m from the replay's (more than {tol:.3g} m)")
    result = plan.result if isinstance(plan.result, dict) else {}
    if "end_effector" in result:
        try:
            recorded = np.asarray(result["end_effector"], dtype=float).reshape(3)
        except (TypeError, ValueError):
            recorded = np.full(3, np.nan)
        d = float(np.linalg.norm(recorded - np.asarray(report["end_effector_final"], dtype=float)))
        if not d <= tol:
            out.append(f"result.end_effector is {d:.3g} m from the replayed end_effector_final (more than {tol:.3g} m)")
    checked = [("position_error", report["end_effector_error_to_goal"], tol), ("joint_limit_violation", report["joint_limit_violation"], 1e-9)]
    if "joint_error_to_goal" in report:
        checked.append(("joint_error", report["joint_error_to_goal"], 1e-9))
    if "orientation_error_to_goal" in report:
        checked.append(("orientation_error", report["orientation_error_to_goal"], 1e-9))
    if "base_rotation_error" in report:  # a manoeuvre: its recorded orientation error, and reached only within the tolerance
        checked.append(("rotation_error", report["base_rotation_error"], 1e-9))
        if result.get("status") == "reached" and not report["base_rotation_error"] <= plan.base_tolerance:
            out.append(f"result.status is 'reached', but the replayed base ends {report['base_rotation_error']:.3g} rad from the commanded orientation")
    for key, replayed, limit in checked:
        if key in result:
            value = result[key]
            d = abs(value - replayed) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
            if not d <= limit:
                out.append(f"result.{key} is {value!r}; the replay gives {replayed:.6g}")
    if "status" in result:
        status = result["status"]
        if status not in ("reached", "not_reached"):
            out.append(f"result.status is {status!r}, neither 'reached' nor 'not_reached'")
        elif status == "reached" and not (
            report["end_effector_error_to_goal"] <= plan.tolerance + tol and report["joint_limit_violation"] == 0.0
        ):
            out.append(
                f"result.status is 'reached', but the replay ends {report['end_effector_error_to_goal']:.3g} m from the "
                f"goal (tolerance {plan.tolerance:g} m) with a joint-limit violation of {report['joint_limit_violation']:.3g} rad"
            )
    return out


def rate_limit_report(plan: Plan, arm: FloatingArm) -> dict:
    """The verify report's joint velocity and acceleration figures of a plan's samples.

    Velocities are the recorded ``trajectory.joint_velocities``; accelerations
    the recorded ``trajectory.joint_accelerations`` (if any) together with the
    finite differences of the velocities between samples
    (:func:`sample_accelerations`), so a recorded value cannot hide what the
    velocities do. Velocity limits are the plan URDF's, acceleration limits the
    plan's ``robot.acceleration_limits``.

    Returns:
        ``joint_velocity_max`` and ``joint_acceleration_max`` (n,) [rad/s, rad/s^2],
        ``joint_velocity_limits`` (n,) (None where the URDF gives none),
        ``joint_velocity_limit_ratio_from_positions`` (the same ratio of the positions'
        mean velocity over each sample interval, so the velocity column cannot hide it),
        ``joint_acceleration_limits`` (n,) or None, the largest ratios
        ``joint_velocity_limit_ratio`` / ``joint_acceleration_limit_ratio``
        (None without limits), ``joint_velocity_jumps`` (zero-time velocity
        changes: an unbounded acceleration), ``rate_limit_tolerance``,
        ``rate_limits_held``: every ratio within ``1 + RATE_LIMIT_TOLERANCE`` and,
        with acceleration limits, no velocity jump; and ``rate_limits_claimed``:
        the plan is timed under limits (it records ``robot.acceleration_limits``),
        so ``verify`` fails it when they are not held.
    """
    v_lim = urdf_velocity_limits(arm)
    a_lim = recorded_acceleration_limits(plan)
    differences, jumps = sample_accelerations(plan.time, plan.joint_velocities)
    accelerations = differences if plan.joint_accelerations is None else np.vstack([differences, plan.joint_accelerations])
    a_max = np.abs(accelerations).max(axis=0) if accelerations.size else np.zeros(len(plan.joints))
    # the positions' own mean velocity over each interval of positive length: by the mean value
    # theorem the joint moves that fast at some instant, whatever the velocity column says
    dt = np.diff(plan.time)
    positive = dt > 0
    mean_velocities = np.diff(plan.joints_path, axis=0)[positive] / dt[positive, None]
    v_ratio = limit_ratio(plan.joint_velocities, v_lim)
    v_mean_ratio = limit_ratio(mean_velocities, v_lim)
    a_ratio = None if a_lim is None else limit_ratio(a_max, a_lim)
    held = within(v_ratio) and within(v_mean_ratio) and (a_lim is None or (within(a_ratio) and jumps == 0))
    return {
        "joint_velocity_max": np.abs(plan.joint_velocities).max(axis=0).tolist(),
        "joint_velocity_limits": [None if not math.isfinite(v) else float(v) for v in v_lim],
        "joint_velocity_limit_ratio": v_ratio,
        "joint_velocity_limit_ratio_from_positions": v_mean_ratio,
        "joint_acceleration_max": a_max.tolist(),
        "joint_acceleration_limits": None if a_lim is None else a_lim.tolist(),
        "joint_acceleration_limit_ratio": a_ratio,
        "joint_velocity_jumps": jumps,
        "rate_limit_tolerance": RATE_LIMIT_TOLERANCE,
        "rate_limits_held": held,
        "rate_limits_claimed": a_lim is not None,
    }
