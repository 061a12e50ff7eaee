"""The reference rollout backend: classical RK4 with an embedded error estimate.

Each segment is integrated with classical RK4, steps of at most
``options.step`` [rad of joint motion], shortened where the curve bends
sharply (near a singular configuration of the primitive) by an error
estimate that costs no extra evaluation: the FSAL third-order companion of
RK4,

    y3 = y + h/6 (k1 + 2 k2 + 2 k3 + k5),   k5 = f(y4) (the next step's k1)
    err = |y4 - y3|_inf = h/6 |k4 - k5|_inf,

is accepted when ``err <= step_tolerance``; the next step is
``h * max(0.2, 0.9 (tolerance/err)^(1/4))`` (doubled when ``err < tolerance/16``),
at most ``step``. Since RK4's own local error is one order higher than
``err``, the actual error stays well below the tolerance. The conventions
(fixed CoM, end effector and base placed through it, time scalings) are
those of :mod:`hdc_pin.rollout.base`.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from math import sqrt
from operator import mul, sub

import numpy as np
import pinocchio as pin

from ..exceptions import ScenarioError, SingularPrimitive
from ..model import FloatingArm, ee_and_com_in_base
from ..options import RolloutOptions
from ..primitives import Primitive, RateFunction, enumerate_primitives, make_rate_function, rate_bound
from .base import (
    FIDELITIES,
    SMOOTH_PEAK_RATE,
    CurveScan,
    RolloutEnd,
    Segment,
    Trajectory,
    smooth_profile,
    trajectory_from_samples,
)


@dataclass(eq=False)
class PathIntegrator:
    """Integrates primitive sequences of one arm from one start configuration.

    Args:
        arm: The floating arm.
        start: (n,) start joint values [rad].
        options: Integration options.
        fidelity: ``"fine"``: dense samples are integrated (one RK4 step from
            the node before each); ``"fast"``: they are interpolated between
            the integration nodes (cubic Hermite on the node values and rates,
            no rate evaluation), for the search's collision checks.
    """

    arm: FloatingArm
    start: np.ndarray
    options: RolloutOptions = field(default_factory=RolloutOptions)
    fidelity: str = "fine"

    def __post_init__(self) -> None:
        if self.fidelity not in FIDELITIES:
            raise ValueError(f"fidelity must be one of {FIDELITIES}, got {self.fidelity!r}")
        self.start = np.asarray(self.start, dtype=float).copy()
        self.data = self.arm.create_data()
        self.q_work = self.arm.configuration(self.start)
        self._q_start = self.q_work.copy()  # the reference of every rate function's singularity test
        self.primitives: tuple[Primitive, ...] = enumerate_primitives(self.arm)
        ee, com = ee_and_com_in_base(self.arm, self.data, self.q_work)
        self.com_world = com  #: c_0: the base starts at the world origin
        self.ee_start_world = ee
        self._rates: dict[int, RateFunction] = {}
        self._lower = self.arm.lower.tolist()
        self._upper = self.arm.upper.tolist()
        self._speed = rate_bound(self.options.rate_mode, self.options.xi)

    # -- building blocks ---------------------------------------------------------

    def rate_function(self, signed_primitive: int) -> RateFunction:
        """The fast rate function of a signed primitive (cached)."""
        fn = self._rates.get(signed_primitive)
        if fn is None:
            primitive = self.primitive(signed_primitive)
            fn = make_rate_function(
                self.arm,
                self.data,
                self.q_work,
                primitive,
                1 if signed_primitive > 0 else -1,
                self.options.rate_mode,
                self.options.xi,
                reference=self._q_start,
            )
            self._rates[signed_primitive] = fn
        return fn

    def primitive(self, signed_primitive: int) -> Primitive:
        """The primitive of a signed number ``+-i`` (i >= 1)."""
        i = abs(int(signed_primitive))
        if not 1 <= i <= len(self.primitives):
            raise ScenarioError("segments", f"primitive {signed_primitive} out of range -{len(self.primitives)}..{len(self.primitives)}")
        return self.primitives[i - 1]

    def ee_and_base_in_world(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End effector and base position in the world frame [m] at joints ``phi``."""
        q = self.arm.configuration(phi, out=self.q_work)
        ee, com = ee_and_com_in_base(self.arm, self.data, q)
        return self.com_world + ee - com, self.com_world - com

    def joint_rate(self, phi: np.ndarray, signed_primitive: int) -> np.ndarray:
        """(n,) joint rates of a signed primitive at ``phi`` (locked joints 0).

        Raises:
            SingularPrimitive: The primitive is singular at ``phi``.
        """
        joints = list(self.primitive(signed_primitive).joints)
        self.arm.configuration(phi, out=self.q_work)  # locked joints at phi
        y = [float(phi[j]) for j in joints]
        rates = np.zeros(self.arm.n)
        rates[joints] = self.rate_function(signed_primitive)(y, y, 0.0)
        return rates

    def ee_jacobian(self, phi: np.ndarray) -> np.ndarray:
        """``J* = J_ee - J_com`` (3, n): end-effector velocity, world frame, per joint rate.

        With the CoM fixed and the attitude held, ``p_ee,world = c_0 + (p_ee - c)(phi)``,
        so this is the Jacobian of the end effector under reactionless motion.
        """
        arm, data = self.arm, self.data
        q = arm.configuration(phi, out=self.q_work)
        cols = list(arm.v_index)
        pin.computeJointJacobians(arm.model, data, q)
        pin.updateFramePlacements(arm.model, data)
        J_ee = pin.getFrameJacobian(arm.model, data, arm.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3, cols]
        J_com = pin.jacobianCenterOfMass(arm.model, data, q, False)[:, cols]
        return J_ee - J_com

    def _check(self, segments: Sequence[Segment]) -> None:
        for k, seg in enumerate(segments):
            if not math.isfinite(seg.duration) or seg.duration < 0:
                raise ScenarioError("segments", f"segment {k + 1}: duration must be finite and >= 0, got {seg.duration}")
            if seg.primitive != 0:
                self.primitive(seg.primitive)

    def _advance(
        self,
        signed_primitive: int,
        y: list[float],
        k1: tuple[float, ...] | None,
        length: float,
        h_max: float,
        track=None,
        nodes: list | None = None,
    ) -> tuple[list[float], tuple[float, ...], int]:
        """Integrate one primitive over ``length`` of its parameter with adaptive RK4.

        Args:
            signed_primitive: The signed primitive.
            y: Actuated joint values at the start (``q_work`` must hold the others).
            k1: The rate at ``y`` if known (saves an evaluation), else None.
            length: Parameter span to cover [rad or s].
            h_max: Largest step [same unit].
            track: Optional ``[mins, maxs]`` of the actuated values, updated in place
                at every accepted node.
            nodes: Optional list to which ``(t, y, k1)`` of every accepted node is appended.

        Returns:
            Values at the end, the rate there, and the number of rate evaluations.

        Raises:
            SingularPrimitive: The curve ends at a singular configuration: the step
                fell below ``1e-9 h_max``, or (unit mode) the direction reversed within
                a step because ``n`` passed through zero. Its ``joints`` are the
                actuated values reached.
        """
        rate = self.rate_function(signed_primitive)
        tol = self.options.step_tolerance
        evaluations = 0
        if k1 is None:
            k1 = rate(y, y, 0.0)
            evaluations += 1
        t, h = 0.0, h_max
        h_min = 1e-9 * h_max
        unit = self.options.rate_mode == "unit"
        while t < length:
            last = h >= length - t
            if last:
                h = length - t
            half = 0.5 * h
            k2 = rate(y, k1, half)
            k3 = rate(y, k2, half)
            k4 = rate(y, k3, h)
            sixth = h / 6.0
            y4 = [a + sixth * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
            k5 = rate(y4, y4, 0.0)
            evaluations += 4
            err = sixth * max(map(abs, map(sub, k4, k5)))
            if err <= tol:
                if unit and (sum(map(mul, k1, k2)) < 0.0 or sum(map(mul, k1, k5)) < 0.0):
                    # +n/|n| reversed within the step: n passed through zero, the
                    # oriented curve ends at a singular configuration (it would chatter).
                    raise SingularPrimitive(abs(signed_primitive), np.asarray(y))
                t = length if last else t + h
                y, k1 = y4, k5
                if nodes is not None:
                    nodes.append((t, y, k1))
                if track is not None:
                    track[0] = list(map(min, track[0], y))
                    track[1] = list(map(max, track[1], y))
                if err < 0.0625 * tol:  # (1/16)^(1/4) = 1/2: the step may double
                    h = min(h_max, 2.0 * h)
                    continue
            elif h <= h_min:
                raise SingularPrimitive(abs(signed_primitive), np.asarray(y))
            h = min(h_max, h * max(0.2, 0.9 * sqrt(sqrt(tol / err))))
        return y, k1, evaluations

    # -- fast rollout for the planner ---------------------------------------------

    def end_state(self, segments: Sequence[Segment], start: np.ndarray | None = None) -> RolloutEnd:
        """Integrate ``segments`` from the start (or from joints ``start``); end point and joint-limit figures.

        Limits are checked at every RK4 node of the whole path (the first
        node included). A singular primitive ends the path where it became singular.
        """
        self._check(segments)
        arm = self.arm
        phi = (self.start if start is None else np.asarray(start, dtype=float)).tolist()
        lo_seen = list(phi)
        hi_seen = list(phi)
        evaluations = 0
        singular = None
        step_limit = self.options.step / self._speed
        for seg in segments:
            if seg.primitive == 0 or seg.duration == 0.0:
                continue
            joints = self.primitive(seg.primitive).joints
            arm.configuration(phi, out=self.q_work)  # locked joints at their current value
            y = [phi[j] for j in joints]
            extremes = [[lo_seen[j] for j in joints], [hi_seen[j] for j in joints]]
            try:
                y, _, count = self._advance(seg.primitive, y, None, seg.duration, step_limit, extremes)
                evaluations += count
            except SingularPrimitive as e:
                singular = seg.primitive
                y = e.joints.tolist() if e.joints.size == len(joints) else y
            for i, j in enumerate(joints):
                phi[j] = y[i]
                lo_seen[j] = extremes[0][i]
                hi_seen[j] = extremes[1][i]
            if singular is not None:
                break
        return self._rollout_end(np.array(phi), lo_seen, hi_seen, singular, evaluations)

    def _rollout_end(self, phi_end: np.ndarray, lo_seen, hi_seen, singular: int | None, evaluations: int) -> RolloutEnd:
        """The :class:`RolloutEnd` of joints ``phi_end`` (n,) whose path ranged over ``[lo_seen, hi_seen]`` (n,) [rad]."""
        ee, _ = self.ee_and_base_in_world(phi_end)
        lower, upper = self._lower, self._upper
        margin = float(min(min(a - lo for a, lo in zip(lo_seen, lower)), min(hi - b for b, hi in zip(hi_seen, upper))))
        return RolloutEnd(
            joints=phi_end,
            ee_world=ee,
            violation=max(0.0, -margin),
            margin=margin,
            singular=singular,
            rate_evaluations=evaluations,
        )

    # -- scanning one curve (the planner's search) -----------------------------------

    def scan(self, phi: np.ndarray, signed_primitive: int, length: float, spacing: float | None = None) -> CurveScan:
        """Nodes along one primitive's curve from ``phi``, every ``spacing`` [rad] (default ``options.step``).

        The scan stops before the first node outside the joint limits, or where
        the primitive becomes singular, and at ``length`` at the latest. At the
        ``fast`` fidelity the curve is integrated with the fidelity's own steps
        and the nodes are interpolated between them (:func:`hermite_samples`).
        """
        joints = list(self.primitive(signed_primitive).joints)
        h = (self.options.step if spacing is None else spacing) / self._speed
        count = max(1, math.ceil(length / h - 1e-9))
        h = length / count
        phi = np.asarray(phi, dtype=float)
        lower, upper = self.arm.lower[joints], self.arm.upper[joints]
        y, k1, stop = [phi[j] for j in joints], None, "length"
        self.arm.configuration(phi, out=self.q_work)
        if self.fidelity == "fast":
            values = self._interpolated_scan(signed_primitive, y, length, count)
            stop = "singular" if len(values) < count else stop
        else:
            values = []
            bounds = list(zip(lower.tolist(), upper.tolist()))
            for _ in range(count):
                try:
                    y, k1, _ = self._advance(signed_primitive, y, k1, h, h)
                except SingularPrimitive:
                    stop = "singular"
                    break
                values.append(y)
                if any(v < lo or v > hi for v, (lo, hi) in zip(y, bounds)):
                    break  # the node outside: cut below
        actuated = np.asarray(values, dtype=float).reshape(-1, len(joints))
        outside = np.flatnonzero(np.any((actuated < lower) | (actuated > upper), axis=1))
        if outside.size:
            actuated, stop = actuated[: outside[0]], "limit"
        nodes = np.repeat(phi[None, :], len(actuated) + 1, axis=0)
        nodes[1:, joints] = actuated
        ees = np.array([self.ee_and_base_in_world(node)[0] for node in nodes])  # rewrites q_work: consistent
        return CurveScan(tau=h * np.arange(len(nodes)), joints=nodes, ee_world=ees, stop=stop)

    def _curve_nodes(self, signed_primitive: int, y: list[float], length: float, nodes: list) -> None:
        """Append ``(tau, y, dy/dtau)`` of the start and of every planning step over ``length`` to ``nodes``
        (``q_work`` must hold the locked joints); the nodes reached stand if it raises.

        Raises:
            SingularPrimitive: The primitive is or becomes singular before ``length``.
        """
        nodes.append((0.0, y, self.rate_function(signed_primitive)(y, y, 0.0)))
        self._advance(signed_primitive, y, nodes[0][2], length, self.options.step / self._speed, nodes=nodes)

    def _interpolated_scan(self, signed_primitive: int, y: list[float], length: float, count: int) -> np.ndarray:
        """Actuated values at ``length * i / count``, i = 1..count, interpolated between integration
        nodes (``q_work`` must hold the locked joints), (K, m_b + 1); fewer rows where the primitive
        becomes singular."""
        nodes: list = []
        try:
            self._curve_nodes(signed_primitive, y, length, nodes)
        except SingularPrimitive:
            if not nodes:
                return np.empty((0, len(y)))  # singular at the start
        targets = length * np.arange(1, count + 1) / count
        targets[-1] = length
        targets = targets[targets <= nodes[-1][0]]
        return hermite_samples(nodes, targets)[0] if targets.size else np.empty((0, len(y)))

    # -- dense rollout for the plan file ------------------------------------------

    def trajectory(
        self, segments: Sequence[Segment], sample_spacing: float | None = None, start: np.ndarray | None = None
    ) -> Trajectory:
        """Dense samples of the whole motion (see :class:`Trajectory`).

        Each segment is integrated with one RK4 step between consecutive
        samples (at most ``sample_spacing`` of joint motion, default
        ``options.sample_spacing``, finer than the planning step), so this is
        also the accurate reference rollout. ``start``: joints to start from
        instead of the backend's start (time then starts at 0 there too).

        Raises:
            SingularPrimitive: A primitive becomes singular along the path.
        """
        return trajectory_from_samples(self, *self._samples(segments, sample_spacing, start))

    def joint_path(
        self, segments: Sequence[Segment], sample_spacing: float | None = None, start: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Time (N,) [s] and joints (N, n) [rad] of the samples of :meth:`trajectory`, without the
        end effector and base (what a collision check needs)."""
        times, joints, _, _ = self._samples(segments, sample_spacing, start)
        return times, joints

    def _samples(
        self, segments: Sequence[Segment], sample_spacing: float | None, start: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Time, joints, joint velocities and owning segment of every dense sample (:meth:`trajectory`)."""
        self._check(segments)
        spacing = self.options.sample_spacing if sample_spacing is None else sample_spacing
        n = self.arm.n
        phi = (self.start if start is None else np.asarray(start, dtype=float)).copy()
        t0 = 0.0
        times: list[float] = [0.0]
        joints: list[np.ndarray] = [phi.copy()]
        rates: list[np.ndarray] = [np.zeros(n)]
        owner: list[int] = [0]
        for k, seg in enumerate(segments):
            if seg.duration == 0.0:
                continue
            if seg.primitive == 0:
                t_seg, phi_seg, v_seg = np.array([0.0, seg.duration]), np.array([phi, phi]), np.zeros((2, n))
            else:
                t_seg, phi_seg, v_seg = self._dense_segment(seg, phi, spacing)
            # Join at the boundary: keep both samples only if the velocity jumps.
            if np.array_equal(v_seg[0], rates[-1]):
                owner[-1] = k
                t_seg, phi_seg, v_seg = t_seg[1:], phi_seg[1:], v_seg[1:]
            times.extend((t0 + t_seg).tolist())
            joints.extend(phi_seg)
            rates.extend(v_seg)
            owner.extend([k] * len(t_seg))
            t0 += seg.duration
            phi = phi_seg[-1].copy() if len(phi_seg) else phi
        if len(times) == 1:  # a motion with no segment: start = end
            times.append(0.0)
            joints.append(phi.copy())
            rates.append(np.zeros(n))
            owner.append(0)
        return np.array(times), np.array(joints), np.array(rates), np.array(owner, dtype=int)

    def _dense_segment(self, seg: Segment, phi: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples (time, joints, joint velocities) of one moving segment, from its start.

        The segment is integrated with the planning steps (the nodes of
        :meth:`end_state`, bit for bit), and each sample is one more RK4 step
        from the node before it, so the samples follow the planning rollout
        (a long sequence of them does not drift away from it) and its last
        sample is the planning end point.
        """
        opts = self.options
        smooth = opts.time_scaling == "smooth"
        peak = SMOOTH_PEAK_RATE if smooth else 1.0
        T = seg.duration
        # |d phi_i / d t| <= speed * peak, so this many intervals keep each under sample_spacing.
        count = max(1, math.ceil(T * self._speed * peak / spacing - 1e-9))
        u = np.linspace(0.0, 1.0, count + 1)
        if smooth:
            sigma, dsigma = smooth_profile(u)
            tau = T * sigma
        else:
            tau, dsigma = T * u, np.ones_like(u)
        tau[-1] = T
        out_phi, rates = self.curve_samples(phi, seg.primitive, tau)
        return T * u, out_phi, rates * dsigma[:, None]

    def curve_samples(self, phi: np.ndarray, signed_primitive: int, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joints and rates at parameter values ``tau`` along one primitive's curve from ``phi``.

        The curve is integrated with the planning steps up to ``tau[-1]`` (the
        nodes of :meth:`end_state`, bit for bit), and each sample is one more
        RK4 step from the node before it, so the last sample is the planning
        end point of a segment of length ``tau[-1]``. At the ``fast`` fidelity
        the samples are interpolated between the nodes (:func:`hermite_samples`).

        Args:
            phi: (n,) joints at ``tau = 0`` [rad].
            signed_primitive: The signed primitive (not 0).
            tau: (K,) non-decreasing parameter values in ``[0, tau[-1]]`` [rad or s].

        Returns:
            ``(K, n)`` joints [rad] and ``(K, n)`` rates ``d phi / d tau`` (locked joints 0).

        Raises:
            SingularPrimitive: The primitive becomes singular before ``tau[-1]``.
        """
        joints = list(self.primitive(signed_primitive).joints)
        phi = np.asarray(phi, dtype=float)
        tau = np.asarray(tau, dtype=float)
        self.arm.configuration(phi, out=self.q_work)
        nodes: list = []
        self._curve_nodes(signed_primitive, [phi[j] for j in joints], float(tau[-1]), nodes)
        out_phi = np.repeat(phi[None, :], tau.size, axis=0)
        out_v = np.zeros((tau.size, self.arm.n))
        if self.fidelity == "fast":  # interpolated between the nodes: no rate evaluation
            out_phi[:, joints], out_v[:, joints] = hermite_samples(nodes, tau)
            return out_phi, out_v
        node_times = [t for t, _, _ in nodes]
        for i, target in enumerate(tau):
            k = min(bisect.bisect_right(node_times, float(target)) - 1, len(nodes) - 1)
            t_node, y, k1 = nodes[k]
            gap = float(target) - t_node
            if gap > 0.0:
                y, k1, _ = self._advance(signed_primitive, y, k1, gap, gap)
            out_phi[i, joints] = y
            out_v[i, joints] = k1
        return out_phi, out_v


def hermite_samples(nodes: Sequence[tuple], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic Hermite interpolation of integration nodes ``(t_k, y_k, dy/dt_k)`` at times ``t`` (K,).

    On the interval ``[t_a, t_b]`` holding ``t``, with ``h = t_b - t_a`` and ``s = (t - t_a) / h``:

        y(t)  = (2s^3 - 3s^2 + 1) y_a + (s^3 - 2s^2 + s) h k_a + (3s^2 - 2s^3) y_b + (s^3 - s^2) h k_b
        y'(t) = 6 (s^2 - s) (y_a - y_b) / h + (3s^2 - 4s + 1) k_a + (3s^2 - 2s) k_b

    Its error is O(h^4), below that of the steps that made the nodes. Returns
    ``y`` and ``y'`` (K, m); ``t`` must lie within the nodes' span.
    """
    times = np.array([node[0] for node in nodes])
    Y = np.array([node[1] for node in nodes], dtype=float)
    K = np.array([node[2] for node in nodes], dtype=float)
    t = np.asarray(t, dtype=float)
    if len(nodes) == 1:
        return np.repeat(Y, t.size, axis=0), np.repeat(K, t.size, axis=0)
    a = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(nodes) - 2)
    h = (times[a + 1] - times[a])[:, None]
    s = ((t - times[a]) / h[:, 0])[:, None]
    s2, s3 = s * s, s * s * s
    ya, yb, ka, kb = Y[a], Y[a + 1], K[a], K[a + 1]
    y = (2 * s3 - 3 * s2 + 1) * ya + (s3 - 2 * s2 + s) * h * ka + (3 * s2 - 2 * s3) * yb + (s3 - s2) * h * kb
    v = 6 * (s2 - s) * (ya - yb) / h + (3 * s2 - 4 * s + 1) * ka + (3 * s2 - 2 * s) * kb
    return y, v
