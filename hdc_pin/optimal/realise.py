"""An exactly reactionless joint path from an optimised one, and its attitude drift measured independently.

The collocation path (:mod:`.collocation`) is reactionless only at its
collocation points. :func:`realise` turns it into a path that is
reactionless at every instant: on each interval the joints follow the
projected flow

    qdot = P(phi) v_k,   P = I - H^T (H H^T)^-1 H,  H = H_held(phi)

(RK4 at small steps, so ``H_held qdot = 0`` at every stage), and a
multiple-shooting Gauss-Newton adjusts the knots and the rates ``v_k`` until
the pieces join and the end effector sits on the goal (see :class:`Realiser`).

:func:`attitude_deviation` is the independent check: it interpolates the
samples by cubic Hermite pieces (positions and rates), evaluates the base
angular velocity from *all six* momentum rows with Pinocchio,

    [v_b, w_b] = -A_g[:, :6]^-1 A_g[:, arm] qdot       (solve_base_twist)

at two Gauss points per sub-step and integrates ``R' = R [w_b]_x`` on SO(3)
(``R <- R exp(h (w_1 + w_2) / 2)``, error ``O(|w| h^3)`` per step); the
deviation is ``|log R(t)|`` [rad].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..exceptions import OptionError
from ..model import FloatingArm, ee_and_com_in_base
from ..momentum import compute_base_and_coupling_inertia, solve_base_twist
from .collocation import OptimalPath
from .flow import ProjectedFlow
from .hermite import HermitePath
from .symbolic import SymbolicArm, symbolic_arm

#: The closing goes on over the chained flow (``max_step``) only from a path it closed to this
#: over one part [rad or m], for at most this many more steps (each costs ``m`` flows): a path it
#: could not close at one part is not closed by a finer flow, and chaining it there is slow.
CHAINED_FROM, CHAINED_ITERATIONS = 1e-6, 10


@dataclass(frozen=True, eq=False)
class Piece:
    """A smooth stretch of a path: samples with their rates (the rate may jump between pieces).

    Attributes:
        times: (K,) [s]. joints: (K, n) [rad]. rates: (K, n) [rad/s].
    """

    times: np.ndarray
    joints: np.ndarray
    rates: np.ndarray


@dataclass(frozen=True, eq=False)
class Realisation:
    """The exactly reactionless path and what it cost.

    Attributes:
        pieces: The smooth pieces, one per optimiser interval, then one per correction.
        ee_error_before: End-effector distance to the goal of the optimiser's knots [m].
        ee_error: Of the realised path [m].
        iterations: Gauss-Newton steps made.
        max_gap: Largest jump ``|Phi_k - phi_{k+1}|`` left between pieces [rad].
        knot_deviation: ``max_k |phi_k - phi_k(optimiser)|`` (largest entry) [rad].
        reactionless_residual: ``max |H_held qdot|`` over the samples [kg m^2/s].
    """

    pieces: tuple[Piece, ...]
    ee_error_before: float
    ee_error: float
    iterations: int
    max_gap: float
    knot_deviation: float
    reactionless_residual: float

    @property
    def joints(self) -> np.ndarray:
        """(M, n) every sample, piece boundaries once."""
        return np.vstack([self.pieces[0].joints] + [p.joints[1:] for p in self.pieces[1:]])

    @property
    def times(self) -> np.ndarray:
        """(M,) the sample times [s]."""
        return np.concatenate([self.pieces[0].times] + [p.times[1:] for p in self.pieces[1:]])

    @property
    def rates(self) -> np.ndarray:
        """(M, n) rates at the samples [rad/s] (at a piece boundary, the earlier piece's end)."""
        return np.vstack([self.pieces[0].rates] + [p.rates[1:] for p in self.pieces[1:]])

    @property
    def arc(self) -> float:
        """Joint arc of the samples [rad]."""
        return float(np.linalg.norm(np.diff(self.joints, axis=0), axis=1).sum())

    def joined_pieces(self, duration: float) -> tuple[Piece, ...]:
        """The pieces as one path of ``duration`` [s] (times scaled to it, rates by the inverse),
        each piece ending exactly where the next starts: its last sample moved onto the next
        piece's knot (it ends within ``max_gap`` of it) and stamped with that piece's start time
        (rounding may put the RK4 end past it). What a plan holds, and what its attitude check measures."""
        scale = duration / float(self.pieces[-1].times[-1] - self.pieces[0].times[0])
        t0 = float(self.pieces[0].times[0])
        out = []
        for k, piece in enumerate(self.pieces):
            ends, stamps = piece.joints.copy(), piece.times.copy()
            if k + 1 < len(self.pieces):
                ends[-1], stamps[-1] = self.pieces[k + 1].joints[0], self.pieces[k + 1].times[0]
            out.append(Piece((stamps - t0) * scale, ends, piece.rates / scale))
        return tuple(out)


def joint_path_of(pieces: Sequence[Piece]) -> JointPath:
    """Joined pieces (:meth:`Realisation.joined_pieces`) as one sample path: each boundary stored
    twice, at the same time and joints, once with the rate that ends the earlier piece and once
    with the one that starts the next (the rate jumps there)."""
    return JointPath(
        np.concatenate([p.times for p in pieces]), np.vstack([p.joints for p in pieces]), np.vstack([p.rates for p in pieces])
    )


@dataclass(frozen=True, eq=False)
class JointPath:
    """A continuous joint path as samples with their rates (what a continuous plan file stores).

    Attributes:
        time: (M,) [s], not decreasing (equal at a doubled sample where the rate jumps).
        joints: (M, n) [rad].
        rates: (M, n) [rad/s].
        orientations: (M, 4) base quaternions (xyzw) of a manoeuvre's path (the base turns), or
            None: the attitude is held.
    """

    time: np.ndarray
    joints: np.ndarray
    rates: np.ndarray
    orientations: np.ndarray | None = None


class _Field:
    """Pinocchio evaluations of ``H_held``, the projection and the end effector (one data object)."""

    def __init__(self, arm: FloatingArm) -> None:
        self.arm, self.data = arm, arm.create_data()
        self.rows = [r - 3 for r in arm.controlled_rows]
        self.q = arm.q_reference.copy()

    def coupling(self, phi: np.ndarray) -> np.ndarray:
        _, H = compute_base_and_coupling_inertia(self.arm, self.data, self.arm.configuration(phi, out=self.q))
        return H[self.rows]

    def project(self, phi: np.ndarray, v: np.ndarray) -> np.ndarray:
        H = self.coupling(phi)
        return v - H.T @ np.linalg.solve(H @ H.T, H @ v)

    def projector(self, phi: np.ndarray) -> np.ndarray:
        H = self.coupling(phi)
        return np.eye(len(phi)) - H.T @ np.linalg.solve(H @ H.T, H)

    def end_effector(self, phi: np.ndarray, c0: np.ndarray) -> np.ndarray:
        ee, c = ee_and_com_in_base(self.arm, self.data, self.arm.configuration(phi, out=self.q))
        return c0 + ee - c


def _rk4_piece(field: _Field, phi: np.ndarray, t0: float, duration: float, steps: int, rate: Callable) -> Piece:
    """Integrate ``qdot = rate(t, phi)`` over ``[t0, t0 + duration]`` in ``steps`` RK4 steps."""
    h = duration / steps
    times, joints, rates = [t0], [phi.copy()], [rate(t0, phi)]
    for i in range(steps):
        t = t0 + i * h
        k1 = rates[-1]
        k2 = rate(t + h / 2, phi + h / 2 * k1)
        k3 = rate(t + h / 2, phi + h / 2 * k2)
        k4 = rate(t + h, phi + h * k3)
        phi = phi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        times.append(t + h)
        joints.append(phi.copy())
        rates.append(rate(t + h, phi))
    return Piece(np.array(times), np.array(joints), np.array(rates))


def _segment(field: _Field, phi: np.ndarray, v: np.ndarray, t0: float, dt: float, steps: int) -> Piece:
    """The projected flow ``qdot = P(phi) v`` from ``phi`` over ``[t0, t0 + dt]`` (RK4, ``steps`` steps)."""
    return _rk4_piece(field, phi, t0, dt, steps, lambda t, x: field.project(x, v))


class Realiser:
    """Multiple-shooting Gauss-Newton that closes an optimised path into an exactly reactionless one.

    Unknowns: knots ``phi_1 .. phi_N`` and constant ambient rates ``v_k``; on
    interval ``k`` the path is the projected flow ``Phi_k`` of ``P(phi) v_k``
    from ``phi_k`` (:class:`.flow.ProjectedFlow`, reactionless at every
    instant). Residuals: the gaps ``Phi_k(phi_k, v_k) - phi_{k+1}`` and the
    end-effector error ``c_0 + r(phi_N) - p_goal``. Each step is the
    least-norm solution ``A^T (A A^T)^-1 (-res)`` of the linearised residuals
    (Jacobian ``A`` by AD of a coarser RK4, ``h dv`` weighted like ``dphi``),
    halved until the residual norm drops; when no halving does, the
    Levenberg-Marquardt steps ``A^T (A A^T + mu I)^-1 (-res)`` with growing
    ``mu`` are tried. The rates start at the chords ``(phi_{k+1} - phi_k) / h`` (the
    optimiser's rates for degree 1). The result is closed when ``max_gap``
    and ``ee_error`` are small; otherwise it is the best path found (each
    piece reactionless, the gaps jumps).

    Chaining the flow from the start instead (open loop) does not work: the
    projected flow amplifies deviations by up to ~1.6 per 0.04 rad of UR5 joint
    motion (``H_held`` has a small singular value, ~0.03 of the largest, so its
    null space turns fast), and the chained path drifts by 0.3 rad in 1.3 rad.

    Args:
        arm: The floating arm.
        chain: Its symbolic arm (built from ``arm`` by default).
        steps: RK4 steps per interval of the realised path (and the residuals).
        jacobian_steps: RK4 steps per interval of the Jacobian's integrator.

    Raises:
        OptionError: Bad step counts.
    """

    def __init__(self, arm: FloatingArm, chain: SymbolicArm | None = None, steps: int = 32, jacobian_steps: int = 8) -> None:
        if steps < 1 or jacobian_steps < 1:
            raise OptionError("optimal.realise", "step counts must be >= 1")
        self.arm = arm
        self.chain = chain if chain is not None else symbolic_arm(arm)
        self.steps = steps
        self.fine = ProjectedFlow(self.chain, steps)
        self.coarse = self.fine if jacobian_steps == steps else ProjectedFlow(self.chain, jacobian_steps)
        self.field = _Field(arm)

    def __call__(
        self,
        path: OptimalPath | HermitePath,
        goal: np.ndarray,
        tol: float = 1e-10,
        max_iterations: int = 30,
        spacing: float | None = None,
        max_step: float | None = None,
        goal_joints: np.ndarray | None = None,
        max_chord: float | None = None,
    ) -> Realisation:
        """Close ``path`` (the optimiser's knots and times) on the world goal ``goal`` (3,) [m], or on
        the joint goal ``goal_joints`` (n,) [rad]: then the last knot is fixed there and the residuals
        are the gaps alone (the last one ends the flow on the goal joints).

        Args:
            path: The optimiser's result (its ``joints`` and ``times``).
            goal: End-effector goal, world frame [m].
            tol: Stop when every gap [rad] and the end-effector error [m] are below it.
            max_iterations: Most Gauss-Newton steps.
            spacing: The realised pieces are sampled so that no joint moves more than about
                this between samples [rad] (at least ``steps`` RK4 steps per piece); None: ``steps``.
            max_step: The residual flow's RK4 steps move no joint more than about this [rad]: each
                interval's flow is chained over ``m`` equal parts (``m`` from the longest chord, the
                same for all), and the pieces are sampled at least as finely, so the gaps the pieces
                leave are the Gauss-Newton's, not the integrator's (the RK4 error falls as the step
                to the fourth: on a 6 rad UR5 path at 16 intervals, 8 steps per interval left gaps
                of 5e-5 rad, 16 steps 3.5e-6, 32 steps 2.1e-7). None: ``m = 1``.
            max_chord: A Hermite path whose knots are farther apart (any joint, [rad]) is closed on
                its cubic's samples instead, each interval split in as many equal ones as it takes:
                one constant ambient rate cannot follow a cubic that bends over a long interval
                (a joint goal's looping path: 0.84 rad per interval on the UR5). None: the knots.
        """
        field, arm = self.field, self.arm
        goal = np.asarray(goal, dtype=float)
        knots, times = path.joints.copy(), path.times
        if max_chord is not None and isinstance(path, HermitePath):
            split = math.ceil(float(np.abs(np.diff(knots, axis=0)).max()) / max_chord)
            if split > 1:
                knots = path.dense(split)
                times = np.linspace(0.0, 1.0, len(knots))
        reference = knots.copy()
        N, n = len(knots) - 1, arm.n
        fixed_end = goal_joints is not None
        if fixed_end:
            knots[-1] = np.asarray(goal_joints, dtype=float)
        dts = np.diff(times)
        rates = np.diff(knots, axis=0) / dts[:, None]
        c0 = ee_and_com_in_base(arm, field.data, arm.configuration(knots[0]))[1]  # start CoM (world = start base)
        longest = 1.5 * float(np.abs(np.diff(knots, axis=0)).max())  # the chord bounds a piece's motion; 1.5 its bend
        parts = 1 if max_step is None else max(1, math.ceil(longest / (self.steps * max_step)))

        def residual(phis: np.ndarray, vs: np.ndarray, parts: int) -> np.ndarray:
            ends = phis[:-1]
            for _ in range(parts):
                ends = self.fine.ends(ends, vs, dts / parts)
            end = np.zeros(0) if fixed_end else field.end_effector(phis[-1], c0) - goal
            return np.concatenate([(ends - phis[1:]).ravel(), end])

        def newton(knots: np.ndarray, rates: np.ndarray, parts: int, most: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
            res, iterations = residual(knots, rates, parts), 0
            while np.abs(res).max() > tol and iterations < most:
                iterations += 1
                A_phi, A_v = self.coarse.jacobians(knots[:-1], rates, dts)
                A = np.zeros((N * n + 3, 2 * N * n))  # columns: dphi_1..N, h dv_0..N-1
                for k in range(N):
                    rows = slice(k * n, (k + 1) * n)
                    if k > 0:
                        A[rows, (k - 1) * n : k * n] = A_phi[k]
                    A[rows, k * n : (k + 1) * n] -= np.eye(n)
                    A[rows, N * n + k * n : N * n + (k + 1) * n] = A_v[k] / dts[k]
                A[N * n :, (N - 1) * n : N * n] = self.chain.jacobian(knots[-1])
                if fixed_end:  # no end-effector rows, no last-knot columns
                    A = np.delete(A[: N * n], np.s_[(N - 1) * n : N * n], axis=1)
                AAt = A @ A.T
                scale = float(np.trace(AAt)) / len(AAt)
                accepted = False
                # the Gauss-Newton step, halved until the residual drops; if none does, Levenberg-Marquardt
                trials = [(0.0, 0.5**i) for i in range(10)] + [(10.0**e, 1.0) for e in range(-8, 3)]
                for mu, step in trials:
                    try:
                        delta = A.T @ np.linalg.solve(AAt + mu * scale * np.eye(len(AAt)), -res)
                    except np.linalg.LinAlgError:
                        delta = np.linalg.lstsq(A, -res, rcond=None)[0]
                    if fixed_end:
                        delta = np.insert(delta, (N - 1) * n, np.zeros(n))
                    trial_knots = knots.copy()
                    trial_knots[1:] += step * delta[: N * n].reshape(N, n)
                    trial_rates = rates + step * delta[N * n :].reshape(N, n) / dts[:, None]
                    trial = residual(trial_knots, trial_rates, parts)
                    if np.linalg.norm(trial) < np.linalg.norm(res):
                        knots, rates, res, accepted = trial_knots, trial_rates, trial, True
                        break
                if not accepted:
                    break
            return knots, rates, res, iterations

        before = float(np.linalg.norm(field.end_effector(knots[-1], c0) - goal))
        knots, rates, res, iterations = newton(knots, rates, 1, max_iterations)
        if parts > 1 and np.abs(res).max() <= CHAINED_FROM:  # closed at one part: finish on the chained flow
            knots, rates, res, more = newton(knots, rates, parts, CHAINED_ITERATIONS)
            iterations += more
        steps = [self.steps * parts] * N
        if spacing is not None:  # the chord bounds a piece's motion to first order; 1.5 covers its bend
            chords = np.abs(np.diff(knots, axis=0)).max(axis=1)
            steps = [max(self.steps * parts, math.ceil(1.5 * c / spacing)) for c in chords]
        pieces = tuple(_segment(field, knots[k], rates[k], times[k], dts[k], steps[k]) for k in range(N))
        gaps = np.array([pieces[k].joints[-1] - knots[k + 1] for k in range(N)])
        reactionless = max(float(np.abs(field.coupling(x) @ r).max()) for p in pieces for x, r in zip(p.joints, p.rates))
        return Realisation(
            pieces=pieces,
            ee_error_before=before,
            ee_error=float(np.linalg.norm(field.end_effector(pieces[-1].joints[-1], c0) - goal)),
            iterations=iterations,
            max_gap=float(np.abs(gaps).max()),
            knot_deviation=float(np.abs(knots - reference).max()),
            reactionless_residual=reactionless,
        )


def realise(arm: FloatingArm, path: OptimalPath, goal: np.ndarray, chain: SymbolicArm | None = None, **options) -> Realisation:
    """A one-off :class:`Realiser` (options ``steps``, ``jacobian_steps``) applied to ``path`` (``tol``, ``max_iterations``)."""
    build = {key: options.pop(key) for key in ("steps", "jacobian_steps") if key in options}
    return Realiser(arm, chain, **build)(path, goal, **options)


@dataclass(frozen=True)
class AttitudeCheck:
    """Base attitude along a path, integrated from the six momentum rows.

    Attributes:
        max_deviation: ``max_t |log R(t)|`` [rad].
        final_deviation: ``|log R(t_end)|`` [rad].
        final_rotation: (3,) ``log R(t_end)`` in the base frame [rad].
        evaluations: Number of base-twist solves.
    """

    max_deviation: float
    final_deviation: float
    final_rotation: np.ndarray
    evaluations: int


def attitude_deviation(arm: FloatingArm, pieces: Sequence[Piece], substeps: int = 1) -> AttitudeCheck:
    """Integrate the base attitude along cubic-Hermite pieces (see the module docstring).

    Args:
        arm: The floating arm.
        pieces: Smooth pieces of samples and rates (a :class:`Realisation`'s, or
            :func:`linear_pieces` of an optimiser path).
        substeps: Sub-steps per sample interval (2 Gauss points each).
    """
    data, q = arm.create_data(), arm.q_reference.copy()
    gauss = (0.5 - math.sqrt(3) / 6, 0.5 + math.sqrt(3) / 6)
    R, worst, count = np.eye(3), 0.0, 0
    for piece in pieces:
        for i in range(len(piece.times) - 1):
            dt = piece.times[i + 1] - piece.times[i]
            p0, p1 = piece.joints[i], piece.joints[i + 1]
            m0, m1 = piece.rates[i] * dt, piece.rates[i + 1] * dt
            for j in range(substeps):
                omega = np.zeros(3)
                for g in gauss:
                    s = (j + g) / substeps
                    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
                    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
                    phi = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
                    qdot = (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / dt
                    omega += solve_base_twist(arm, data, arm.configuration(phi, out=q), qdot)[3:]
                    count += 1
                R = R @ pin.exp3(omega * dt / substeps / 2)
                worst = max(worst, float(np.linalg.norm(pin.log3(R))))
    final = np.asarray(pin.log3(R)).copy()
    return AttitudeCheck(worst, float(np.linalg.norm(final)), final, count)


def path_pieces(path: OptimalPath, per_interval: int = 32) -> tuple[Piece, ...]:
    """The optimiser's polynomial intervals as pieces (samples and rates), for :func:`attitude_deviation`."""
    times, joints, rates = path.sample(per_interval)
    m = per_interval
    return tuple(
        Piece(times[k * m : (k + 1) * m + 1], joints[k * m : (k + 1) * m + 1], rates[k * m : (k + 1) * m + 1])
        for k in range(len(path.joints) - 1)
    )
