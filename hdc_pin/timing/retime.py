"""Time-optimal timing of a plan under joint velocity and acceleration limits, rest to rest per segment.

Why rest to rest, and why only the time law changes
---------------------------------------------------
Segment ``j`` of a plan follows one primitive's curve ``phi(tau)``,
``d phi / d tau = f(phi)`` (:mod:`hdc_pin.rollout.base`; in ``unit`` rate
mode ``tau`` is the joint arc [rad]). The momentum constraint
``H_b w_b + H_bm qdot = 0`` is linear in the joint rates with no drift, so
*any* monotone time law ``tau(t)`` keeps the base attitude fixed, as long as
the samples lie on the curve. A switch of primitive is a corner of the
joint path, so a finite acceleration needs the arm at rest there: every
moving segment is timed from rest to rest, and the boundary sample is shared
by the two segments (zero velocity on both sides: no velocity jump, no
doubled sample, times strictly increasing).

The time law
------------
With ``s = tau`` the path parameter, ``sdot = ds/dt`` and ``sddot``:

    qdot   = f(phi) sdot
    qddot  = (Df f)(phi) sdot^2 + f(phi) sddot

and the limits ``|qdot_i| <= v_i`` (URDF ``velocity``), ``|qddot_i| <= a_i``
(``[robot] max_acceleration``) are linear in ``x = sdot^2`` and
``u = sddot``. The time-optimal ``x(s)`` under them, with ``x = 0`` at both
ends, is computed by TOPP-RA (the ``toppra`` library, reachability analysis,
its ``seidel`` LP solver) on a grid ``s_0 = 0 < ... < s_K = T`` of the
segment (``K = ceil(T |f|_max / sample_spacing)``, at least
:data:`MIN_GRID_INTERVALS`), with the *interpolation* discretization: the
constraints of interval ``k`` hold at both its ends with its constant
``u_k``. Between grid points ``u`` is constant and ``x`` linear in ``s``:

    dt_k = 2 (s_{k+1} - s_k) / (sdot_k + sdot_{k+1})

The geometry is the project's own: the samples are the rollout's curve at
the grid points (:meth:`RolloutBackend.curve_samples`, one RK4 step from
the planning nodes), ``f`` is the rollout's rate there and ``Df f`` the
central difference ``(f(phi + e f) - f(phi - e f)) / 2e`` with
``e =`` :data:`DERIVATIVE_STEP` (the derivative of ``f`` along the curve;
truncation ``O(e^2)``, rounding ``O(1e-16 / e)``, both below 1e-9). The
library's spline is never used.

Samples, and what is checked
----------------------------
A retimed trajectory has one sample per grid point; the recorded
acceleration of a sample is the one of the interval that starts there
(the last sample of a segment: the interval that ends there), since
``sddot`` is piecewise constant. TOPP-RA gets the limits scaled by
``1 - SOLVER_MARGIN``; the law is checked at every sample with both
neighbouring intervals' ``u`` (what TOPP-RA enforces), and at the midpoint
of every interval (where TOPP-RA enforces nothing): an interval whose
midpoint exceeds a limit is split and the law solved again (reported as
``*_between_samples``). A stay (primitive 0) keeps its duration at rest.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..exceptions import RetimeError
from ..options import MAX_TRAJECTORY_SAMPLES
from ..primitives import rate_bound
from ..rollout import RolloutBackend, Segment, Trajectory
from ..rollout.base import trajectory_from_samples
from .limits import limit_ratio

#: Name of the time-law library, recorded in a retimed plan.
LIBRARY = "toppra"
#: Fewest grid intervals of a moving segment (a rest-to-rest law needs a few).
MIN_GRID_INTERVALS = 8
#: Largest number of grid refinements of one segment (:func:`segment_law`).
MAX_REFINEMENTS = 12
#: TOPP-RA is given the limits scaled by ``1 - SOLVER_MARGIN``: its solution sits on them (to about
#: 1e-8) at the grid points, and between them where the curve bends fast it may exceed them by
#: O(ds^2); the margin leaves room for that, and the grid is refined where the true limit is exceeded.
SOLVER_MARGIN = 1e-5
#: Step of the central difference ``Df f`` along the curve [rad of tau].
DERIVATIVE_STEP = 1e-5


@dataclass(frozen=True, eq=False)
class SegmentLaw:
    """The time law of one moving segment on its grid.

    Attributes:
        tau: (K+1,) grid of the path parameter [rad or s].
        joints: (K+1, n) the curve at the grid [rad].
        rate: (K+1, n) ``f = d phi / d tau`` at the grid.
        curvature: (K+1, n) ``Df f = d^2 phi / d tau^2`` at the grid.
        sdot: (K+1,) ``d tau / d t`` [1/s] (0 at both ends).
        sddot: (K,) ``d^2 tau / d t^2`` of each interval [1/s^2].
        time: (K+1,) time from the segment's start [s].
    """

    tau: np.ndarray
    joints: np.ndarray
    rate: np.ndarray
    curvature: np.ndarray
    sdot: np.ndarray
    sddot: np.ndarray
    time: np.ndarray

    @property
    def velocities(self) -> np.ndarray:
        """(K+1, n) joint velocities ``f sdot`` [rad/s]."""
        return self.rate * self.sdot[:, None]

    def accelerations(self, side: str = "record") -> np.ndarray:
        """(K+1, n) joint accelerations ``Df f sdot^2 + f sddot`` [rad/s^2].

        ``side``: ``"after"`` (the interval starting at the sample; the last
        sample uses the one ending there), ``"before"`` (the interval ending
        there; the first uses the one starting there), ``"record"`` = ``"after"``.
        """
        u = np.concatenate([self.sddot, self.sddot[-1:]]) if side in ("after", "record") else np.concatenate([self.sddot[:1], self.sddot])
        return self.curvature * (self.sdot**2)[:, None] + self.rate * u[:, None]


@dataclass(frozen=True, eq=False)
class Retimed:
    """A plan's trajectory timed under the limits.

    Attributes:
        trajectory: The samples, with ``joint_accelerations``.
        durations: (h,) the time of each segment [s] (a stay keeps its own).
        taus: (h,) the path-parameter span of each segment (the unit-rate durations).
        stats: Figures of the timing (plain JSON data, see :func:`retime_segments`).
    """

    trajectory: Trajectory
    durations: np.ndarray
    taus: np.ndarray
    stats: dict


def curvature_along(rollout: RolloutBackend, joints: np.ndarray, rate: np.ndarray, signed_primitive: int) -> np.ndarray:
    """``Df f`` (K, n) at the curve points ``joints`` (K, n) with rates ``rate`` (K, n): central difference along ``f``."""
    e = DERIVATIVE_STEP
    out = np.empty_like(rate)
    for k, (p, f) in enumerate(zip(joints, rate)):
        out[k] = (rollout.joint_rate(p + e * f, signed_primitive) - rollout.joint_rate(p - e * f, signed_primitive)) / (2 * e)
    return out


def grid_intervals(rate_bound: float, length: float, spacing: float) -> int:
    """Grid intervals of a segment: no joint moves more than ``spacing`` between grid points."""
    return max(MIN_GRID_INTERVALS, math.ceil(length * rate_bound / spacing - 1e-9))


def samples_bound(rollout: RolloutBackend, segments: Sequence[Segment], spacing: float | None = None) -> int:
    """An upper bound of the samples a retiming of ``segments`` starts with (before any grid refinement).

    Each moving segment gets a grid of at least ``tau * max(1, |f|_max) / spacing``
    intervals (:func:`segment_law`), ``|f|_max`` the rollout's rate bound.
    """
    spacing = rollout.options.sample_spacing if spacing is None else spacing
    rate = max(1.0, rate_bound(rollout.options.rate_mode, rollout.options.xi))
    total = 2
    for seg in segments:
        if seg.primitive == 0 or seg.duration == 0.0:
            total += 1
            continue
        intervals = seg.duration * rate / spacing
        if not intervals <= MAX_TRAJECTORY_SAMPLES:  # inf or huge: no need to count further
            return MAX_TRAJECTORY_SAMPLES + 1
        total += max(MIN_GRID_INTERVALS, math.ceil(intervals)) + 1
    return total


class CurvePath:
    """A toppra geometric path (``__call__(s, order)``, ``dof``, ``path_interval``) over the actuated joints.

    It answers at the grid points from the precomputed curve, and anywhere
    else by evaluating the rollout's curve there (toppra only asks at the grid).
    """

    def __init__(self, rollout: RolloutBackend, phi0: np.ndarray, signed_primitive: int, tau, joints, rate, curvature, active):
        self.rollout, self.phi0, self.p, self.active = rollout, phi0, signed_primitive, active
        self.tau, self.values = tau, (joints[:, active], rate[:, active], curvature[:, active])

    @property
    def dof(self) -> int:
        return len(self.active)

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.tau[0], self.tau[-1]])

    def __call__(self, ss, order: int = 0) -> np.ndarray:
        ss = np.asarray(ss, dtype=float)
        flat = np.atleast_1d(ss)
        index = np.searchsorted(self.tau, flat)
        if np.all(index < self.tau.size) and np.array_equal(self.tau[np.minimum(index, self.tau.size - 1)], flat):
            out = self.values[order][index]
        else:  # off the grid: evaluate the curve there
            order_ = np.argsort(flat)
            joints, rate = self.rollout.curve_samples(self.phi0, self.p, np.concatenate([[0.0], flat[order_]]))
            joints, rate = joints[1:], rate[1:]
            value = (joints, rate, curvature_along(self.rollout, joints, rate, self.p))[order]
            out = np.empty((flat.size, self.rollout.arm.n))
            out[order_] = value
            out = out[:, self.active]
        return out[0] if ss.ndim == 0 else out


def _limits_text(values: np.ndarray) -> str:
    """Limits in words: one value, or the list."""
    values = np.asarray(values, dtype=float) / (1.0 - SOLVER_MARGIN)  # the limits as given
    return f"{values[0]:.6g}" if np.all(values == values[0]) else "[" + ", ".join(f"{x:.6g}" for x in values) + "]"


def _solve_law(rollout: RolloutBackend, phi0: np.ndarray, segment: Segment, tau: np.ndarray, v: np.ndarray, a: np.ndarray, index: int) -> SegmentLaw:
    """The TOPP-RA law on the grid ``tau`` (``v``, ``a``: the limits of the actuated joints)."""
    import logging

    import toppra
    import toppra.algorithm
    import toppra.constraint

    logging.getLogger("toppra").setLevel(logging.ERROR)  # its failures become a RetimeError, one line
    active = list(rollout.primitive(segment.primitive).joints)
    joints, rate = rollout.curve_samples(phi0, segment.primitive, tau)
    curvature = curvature_along(rollout, joints, rate, segment.primitive)
    path = CurvePath(rollout, phi0, segment.primitive, tau, joints, rate, curvature, active)
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.column_stack([-v, v])),
        toppra.constraint.JointAccelerationConstraint(
            np.column_stack([-a, a]), discretization_scheme=toppra.constraint.DiscretizationType.Interpolation
        ),
    ]
    solver = toppra.algorithm.TOPPRA(constraints, path, gridpoints=tau, solver_wrapper="seidel")
    sddot, sdot, _ = solver.compute_parameterization(0.0, 0.0)
    if sdot is None or sddot is None or not (np.all(np.isfinite(sdot)) and np.all(np.isfinite(sddot))):
        raise RetimeError(
            index,
            f"{LIBRARY} found no rest-to-rest time law ({solver.problem_data.return_code}) under the acceleration limits "
            f"{_limits_text(a)} rad/s^2 and velocity limits {_limits_text(v)} rad/s of its joints (too small a limit?)",
        )
    sdot = np.maximum(np.asarray(sdot, dtype=float), 0.0)  # toppra's path speeds at the grid points
    sdot[0] = sdot[-1] = 0.0
    # u of each interval from x = sdot^2 linear in s: consistent with dt below
    ds = np.diff(tau)
    sddot = (sdot[1:] ** 2 - sdot[:-1] ** 2) / (2.0 * ds)
    mean = sdot[1:] + sdot[:-1]
    if np.any(mean <= 0):
        k = int(np.argmax(mean <= 0))
        raise RetimeError(index, f"{LIBRARY} gives the path speed 0 inside the segment (grid interval {k})")
    t = np.concatenate([[0.0], np.cumsum(2.0 * ds / mean)])
    return SegmentLaw(tau=tau, joints=joints, rate=rate, curvature=curvature, sdot=sdot, sddot=sddot, time=t)


def midpoint_ratios(
    rollout: RolloutBackend, phi0: np.ndarray, segment: Segment, law: SegmentLaw, velocity_limits: np.ndarray, acceleration_limits: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration ratios to the limits (largest over joints) at the midpoint of each grid interval.

    TOPP-RA enforces the limits at the grid points only; at ``s_m`` (the
    interval's midpoint) ``x = (x_k + x_{k+1}) / 2`` and ``u = u_k`` exactly,
    with the curve, ``f`` and ``Df f`` evaluated there.

    Returns:
        (K,) and (K,): ``max_i |qdot_i| / v_i`` and ``max_i |qddot_i| / a_i`` per interval.
    """
    mid = 0.5 * (law.tau[1:] + law.tau[:-1])
    joints, rate = rollout.curve_samples(phi0, segment.primitive, np.concatenate([mid, law.tau[-1:]]))
    joints, rate = joints[:-1], rate[:-1]
    curvature = curvature_along(rollout, joints, rate, segment.primitive)
    x = 0.5 * (law.sdot[1:] ** 2 + law.sdot[:-1] ** 2)
    velocity = np.abs(rate * np.sqrt(x)[:, None]) / velocity_limits
    acceleration = np.abs(curvature * x[:, None] + rate * law.sddot[:, None]) / acceleration_limits
    return velocity.max(axis=1), acceleration.max(axis=1)


def segment_law(
    rollout: RolloutBackend,
    phi0: np.ndarray,
    segment: Segment,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray,
    spacing: float,
    index: int = 0,
) -> tuple[SegmentLaw, tuple[float, float]]:
    """The time-optimal rest-to-rest law of one moving segment (see the module docstring).

    The grid starts uniform (no joint moves more than ``spacing`` between grid
    points). TOPP-RA gets the limits scaled by ``1 - SOLVER_MARGIN``, and the
    grid is refined where the limits do not hold between grid points: every
    interval whose midpoint exceeds a limit is split there and the law solved
    again, at most :data:`MAX_REFINEMENTS` times (the excess falls as the
    square of the interval).

    Returns:
        The law, and the largest velocity and acceleration ratios to the limits at
        the midpoints of its grid intervals.

    Raises:
        RetimeError: toppra returned no parametrization.
        SingularPrimitive: The primitive becomes singular along the segment.
    """
    T = segment.duration
    active = list(rollout.primitive(segment.primitive).joints)
    v, a = (1.0 - SOLVER_MARGIN) * velocity_limits[active], (1.0 - SOLVER_MARGIN) * acceleration_limits[active]
    _, rate = rollout.curve_samples(phi0, segment.primitive, np.linspace(0.0, T, grid_intervals(1.0, T, spacing) + 1))
    tau = np.linspace(0.0, T, grid_intervals(max(1e-12, float(np.max(np.abs(rate)))), T, spacing) + 1)
    tau[-1] = T
    for refinement in range(MAX_REFINEMENTS + 1):
        law = _solve_law(rollout, phi0, segment, tau, v, a, index)
        v_mid, a_mid = midpoint_ratios(rollout, phi0, segment, law, velocity_limits, acceleration_limits)
        split = (v_mid > 1.0) | (a_mid > 1.0)
        if not split.any() or refinement == MAX_REFINEMENTS:
            break
        tau = np.sort(np.concatenate([tau, 0.5 * (tau[1:] + tau[:-1])[split]]))
    return law, (float(v_mid.max()), float(a_mid.max()))


def retime_segments(
    rollout: RolloutBackend,
    segments: Sequence[Segment],
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray,
    start: np.ndarray | None = None,
    sample_spacing: float | None = None,
) -> Retimed:
    """Time ``segments`` (durations = path-parameter spans) rest to rest under the limits.

    Args:
        rollout: The rollout backend of the arm (from the plan's start).
        segments: The plan's segments, ``duration`` = span of ``tau`` (the unit-rate duration).
        velocity_limits: (n,) [rad/s], finite and > 0.
        acceleration_limits: (n,) [rad/s^2], finite and > 0.
        start: Joints to start from (default: the rollout's start).
        sample_spacing: Largest joint motion between samples [rad] (default ``options.sample_spacing``).

    Raises:
        RetimeError: More than :data:`~hdc_pin.options.MAX_TRAJECTORY_SAMPLES` samples
            (:func:`samples_bound`), or no time law for a segment.

    Returns:
        The timed trajectory; ``stats`` holds ``library``, ``unit_duration`` (sum of
        the spans) and ``duration`` [s], ``samples``, ``velocity_limit_ratio`` and
        ``acceleration_limit_ratio`` (largest ``|value| / limit`` at the samples, both
        sides of each sample for the acceleration), the same ``*_between_samples``
        at the interval midpoints, and ``solve_time`` [s].
    """
    spacing = rollout.options.sample_spacing if sample_spacing is None else sample_spacing
    if samples_bound(rollout, segments, spacing) > MAX_TRAJECTORY_SAMPLES:
        raise RetimeError(
            0, f"the segments would make more than {MAX_TRAJECTORY_SAMPLES} trajectory samples at a sample spacing of {spacing:g} rad"
        )
    v_lim = np.asarray(velocity_limits, dtype=float)
    a_lim = np.asarray(acceleration_limits, dtype=float)
    n = rollout.arm.n
    phi = (rollout.start if start is None else np.asarray(start, dtype=float)).copy()
    times, joints, velocities, accelerations, owner = [0.0], [phi.copy()], [np.zeros(n)], [np.zeros(n)], [0]
    durations, taus = np.zeros(len(segments)), np.zeros(len(segments))
    v_ratio = a_ratio = v_between = a_between = 0.0
    t0, solve = 0.0, 0.0
    for k, seg in enumerate(segments):
        taus[k] = seg.duration
        if seg.duration == 0.0:
            continue
        if seg.primitive == 0:  # a stay: at rest for its duration
            t_seg, q_seg, v_seg, a_seg = np.array([0.0, seg.duration]), np.array([phi, phi]), np.zeros((2, n)), np.zeros((2, n))
        else:
            tic = _time.perf_counter()
            law, (vb, ab) = segment_law(rollout, phi, seg, v_lim, a_lim, spacing, k)
            solve += _time.perf_counter() - tic
            t_seg, q_seg, v_seg, a_seg = law.time, law.joints, law.velocities, law.accelerations()
            v_ratio = max(v_ratio, limit_ratio(v_seg, v_lim) or 0.0)
            a_ratio = max(a_ratio, *(limit_ratio(law.accelerations(side), a_lim) or 0.0 for side in ("after", "before")))
            v_between, a_between = max(v_between, vb), max(a_between, ab)
        # at rest on both sides of the boundary: the previous segment's last sample is this one's first
        owner[-1] = k
        times.extend((t0 + t_seg[1:]).tolist())
        joints.extend(q_seg[1:])
        velocities.extend(v_seg[1:])
        accelerations[-1] = a_seg[0]
        accelerations.extend(a_seg[1:])
        owner.extend([k] * (len(t_seg) - 1))
        durations[k] = times[-1] - t0
        t0 = times[-1]
        phi = q_seg[-1].copy()
    if len(times) == 1:  # no motion: start = end
        times.append(0.0)
        joints.append(phi.copy())
        velocities.append(np.zeros(n))
        accelerations.append(np.zeros(n))
        owner.append(0)
    trajectory = trajectory_from_samples(rollout, times, joints, velocities, owner, accelerations)
    stats = {
        "library": LIBRARY,
        "unit_duration": math.fsum(taus),
        "duration": float(times[-1]),
        "samples": len(times),
        "velocity_limit_ratio": v_ratio,
        "acceleration_limit_ratio": a_ratio,
        "velocity_limit_ratio_between_samples": v_between,
        "acceleration_limit_ratio_between_samples": a_between,
        "solve_time": solve,
    }
    return Retimed(trajectory=trajectory, durations=durations, taus=taus, stats=stats)


def timed_plan_fields(
    segments: Sequence[Segment], retimed: Retimed, velocity_limits: np.ndarray, acceleration_limits: np.ndarray
) -> tuple[list[Segment], dict]:
    """The segments with their timed durations, and the :func:`hdc_pin.planfile.format.build_plan` keywords of a timed plan."""
    timed = [Segment(seg.primitive, float(d)) for seg, d in zip(segments, retimed.durations)]
    limits = {
        "velocity_limits": np.asarray(velocity_limits, dtype=float).tolist(),
        "acceleration_limits": np.asarray(acceleration_limits, dtype=float).tolist(),
    }
    return timed, {"segment_taus": retimed.taus.tolist(), "rate_limits": limits}
