"""Reactionless point-to-point paths by Hermite-Simpson collocation (CasADi + IPOPT).

The midpoint rule holds ``H_held(phi) qdot = 0`` at one point of each
straight chord between knots. A straight chord is never reactionless, and
the optimum exploits that: with few intervals it is shorter than any truly
reactionless path, and a path that follows the primitives' fields cannot
follow it. Here the path between knots is the cubic Hermite polynomial of
the knots ``phi_k`` and their rates ``v_k`` (both variables), and the
reactionless condition holds at the knots and at every interval's middle:

    H_held(phi_k) v_k = 0                         k = 0 .. N
    H_held(phi_m) v_m = 0                         (the middle of interval k)
    phi_m = (phi_k + phi_k+1) / 2 + h (v_k - v_k+1) / 8
    v_m   = 3 (phi_k+1 - phi_k) / (2 h) - (v_k + v_k+1) / 4

so the base angular velocity ``-H_b^-1 H_bm qdot`` of the cubic vanishes at
three points of every interval, and its integral, the attitude change, is
zero to Simpson's rule (error of the order of ``h^5`` per interval). Then

    c_0 + r(phi_N) = p_goal,     lower + margin <= phi_k <= upper - margin,

and the objective is the energy ``integral |qdot|^2 dt`` of the cubics, by
the 3-point Gauss-Legendre rule (exact for them; for a fixed duration, the
energy's minimum is the arc's at constant speed). No joint moves more than
:data:`MAX_CHORD` between knots, nor faster than that per interval at one:
between its collocation points nothing holds the cubic to the constraint,
and unbounded it swings there.
"""

from __future__ import annotations

import time
from collections.abc import Collection
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..exceptions import OptionError
from ..model import FloatingArm, joint_error
from .clearance import ClearanceRows
from .collocation import resample_path
from .ik import solve_ik_starts
from .stop import DeadlineStop
from .symbolic import SymbolicArm, symbolic_arm

#: A solution counts only if its end effector is this close to the goal [m].
GOAL_TOL = 1e-6
#: Largest motion of a joint between two knots, and (times N) largest knot rate [rad]: keeps
#: the cubic from swinging between its collocation points, where nothing is checked.
MAX_CHORD = 1.0
#: IPOPT stops a solve after this long [s] (a solve that has not converged by then rarely does).
MAX_WALL_TIME = 20.0
#: Cost per unit slack of an elastic solve's clearance rows (:meth:`HermiteOptimizer.solve`), and the
#: slack's start beyond what the guess needs [row units: the super-ellipsoid's 1, or m^2].
ELASTIC_WEIGHT, ELASTIC_START = 1e4, 1e-3
#: Gauss-Legendre 3-point rule on [0, 1]: (node, weight).
GAUSS_3 = ((0.5 - 0.1 * 15**0.5, 5 / 18), (0.5, 8 / 18), (0.5 + 0.1 * 15**0.5, 5 / 18))


def _hermite_rate(p0, p1, v0, v1, h: float, s: float):
    """Rate of the cubic Hermite interpolant at ``s`` in [0, 1] of an interval of length ``h``."""
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    return (d00 * p0 + d01 * p1) / h + d10 * v0 + d11 * v1


@dataclass(frozen=True, eq=False)
class HermitePath:
    """A Hermite-Simpson optimum.

    Attributes:
        success: IPOPT converged, the goal reached (``<= GOAL_TOL``), within the bounds.
        joints: (N+1, n) knots [rad]; ``joints[0]`` is the start.
        rates: (N+1, n) knot rates [rad per unit time] (the duration is 1).
        arc: Joint arc of the cubic path over a dense resampling [rad].
        status: IPOPT's return status.
        iterations: IPOPT iterations.
        solve_time: Wall time of the solve [s].
        goal_error: End-effector distance to the goal at the last knot, attitude held [m].
        violation: Largest violation of the NLP's constraints at the returned point (scaled
            reactionless rows, goal rows [m], chord and clearance rows) [mixed units].
        slack: An elastic solve's clearance slack ``sigma`` [m]: how far the held clearance rows
            fall short (0 but in ``solve(elastic=True)``).
    """

    success: bool
    joints: np.ndarray
    rates: np.ndarray
    arc: float
    status: str
    iterations: int
    solve_time: float
    goal_error: float = 0.0
    violation: float = 0.0
    slack: float = 0.0

    def failure(self) -> str:
        """IPOPT's status with the evidence of a miss: the constraint violation and the goal distance (an
        elastic solve that converged with the held clearance short: by how much)."""
        if self.status == "Solve_Succeeded" and self.slack > GOAL_TOL:
            return (
                f"IPOPT converged only with the held clearance rows {self.slack:.2g} m short, an elastic solve; "
                f"end effector {self.goal_error:.3g} m from the goal"
            )
        return f"{self.status}; largest constraint violation {self.violation:.2g}, end effector {self.goal_error:.3g} m from the goal"

    def dense(self, per_interval: int = 4) -> np.ndarray:
        """The cubic path at ``per_interval`` points per interval ((N per_interval + 1, n))."""
        return hermite_dense(self.joints, self.rates, per_interval)

    @property
    def times(self) -> np.ndarray:
        """(N+1,) the knot times of the unit duration [s]."""
        return np.linspace(0.0, 1.0, len(self.joints))


def hermite_dense(joints: np.ndarray, rates: np.ndarray, per_interval: int) -> np.ndarray:
    """Cubic Hermite samples of knots (N+1, n) with rates (N+1, n), ``h = 1/N``."""
    N = len(joints) - 1
    h = 1.0 / N
    s = np.linspace(0.0, 1.0, per_interval + 1)[:-1]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    out = []
    for k in range(N):
        p0, p1, v0, v1 = joints[k], joints[k + 1], rates[k], rates[k + 1]
        out.append(h00[:, None] * p0 + h10[:, None] * h * v0 + h01[:, None] * p1 + h11[:, None] * h * v1)
    out.append(joints[-1][None])
    return np.vstack(out)


class HermiteOptimizer:
    """The Hermite-Simpson NLP of one arm, built once and solved for any start and goal.

    Args:
        arm: The floating arm.
        intervals: Number ``N`` of intervals.
        limit_margin: Knots stay this far inside the joint limits [rad].
        tol: IPOPT's tolerance.
        max_iter: IPOPT's iteration limit.
        max_wall_time: IPOPT's time limit per solve [s].
        hessian: ``"exact"`` or ``"limited-memory"``.
        chain: A symbolic arm to reuse.
        max_chord: Largest joint motion between knots [rad] (:data:`MAX_CHORD`).
        clearance: The clearance rows (``>= 0`` when clear;
            :func:`hdc_pin.optimal.clearance.clearance_constraints`), held at the
            knots for the pairs a solve activates (a row the start already misses
            may not get worse there); None: collisions are not constraints.
    """

    def __init__(
        self,
        arm: FloatingArm,
        intervals: int = 12,
        limit_margin: float = 0.02,
        tol: float = 1e-9,
        max_iter: int = 500,
        hessian: str = "exact",
        chain: SymbolicArm | None = None,
        max_chord: float = MAX_CHORD,
        clearance: ClearanceRows | None = None,
        max_wall_time: float = MAX_WALL_TIME,
    ) -> None:
        if not isinstance(intervals, int) or intervals < 1:
            raise OptionError("optimal.intervals", f"must be an integer >= 1, got {intervals!r}")
        t0 = time.perf_counter()
        self.arm, self.intervals, self.max_chord = arm, intervals, float(max_chord)
        self.chain = chain if chain is not None else symbolic_arm(arm)
        n, N = arm.n, intervals
        self.lower = np.where(np.isfinite(arm.lower), arm.lower + limit_margin, -np.inf)
        self.upper = np.where(np.isfinite(arm.upper), arm.upper - limit_margin, np.inf)
        f_H = ca.Function("H_held", [self.chain.phi], [self.chain.H_held])
        self._f_c = ca.Function("c", [self.chain.phi], [self.chain.com])
        rng = np.random.default_rng(0)
        lo, hi = np.where(np.isfinite(self.lower), self.lower, -np.pi), np.where(np.isfinite(self.upper), self.upper, np.pi)
        scale = float(np.median([np.linalg.norm(self.chain.coupling(rng.uniform(lo, hi))) for _ in range(16)]))
        X = ca.SX.sym("X", n, N)  # phi_1 .. phi_N
        V = ca.SX.sym("V", n, N + 1)  # v_0 .. v_N
        P = ca.SX.sym("P", 2 * n + 6)  # start, target r*, a joint goal, its penalty weight, the slack's weight, the point's penalty
        slack = ca.SX.sym("slack")  # elastic clearance: every held row may fall short by it (0 but in solve(elastic=True))
        knots = ca.horzcat(P[:n], X)
        h = 1.0 / N
        g, energy, chords, middles = [], 0, [], []
        for k in range(N + 1):
            g.append(ca.mtimes(f_H(knots[:, k]), V[:, k]) / scale)
        for k in range(N):
            p0, p1, v0, v1 = knots[:, k], knots[:, k + 1], V[:, k], V[:, k + 1]
            pm = 0.5 * (p0 + p1) + h * (v0 - v1) / 8
            vm = 1.5 * (p1 - p0) / h - 0.25 * (v0 + v1)
            g.append(ca.mtimes(f_H(pm), vm) / scale)
            middles.append(pm)
            for s_k, w_k in GAUSS_3:  # |v|^2 of the cubic is a quartic: the 3-point rule is exact
                v = _hermite_rate(p0, p1, v0, v1, h, s_k)
                energy += h * w_k * ca.sumsqr(v)
            chords.append(p1 - p0)
        reach = self.chain.f_r(knots[:, N]) - P[n : n + 3]
        g.append(reach)
        energy += P[2 * n + 5] * ca.sumsqr(reach)  # 0 but in a point goal's penalised solve
        energy += P[2 * n + 3] * ca.sumsqr(knots[:, N] - P[n + 3 : 2 * n + 3])  # 0 but in a joint goal's first solve
        energy += P[2 * n + 4] * slack
        self._equalities = sum(int(e.numel()) for e in g)
        g += chords + middles  # the middles' rows bound the cubic within the limits (a joint goal's solves hold them)
        self._clearances, self._clearance = 0, clearance
        if clearance is not None:  # at the knots
            for k in range(1, N + 1):
                rows = clearance(knots[:, k])
                self._clearances += int(rows.numel())
                g.append(rows + slack)
        x = ca.vertcat(ca.vec(X), ca.vec(V), slack)
        g = ca.vertcat(*g)
        self._stop = DeadlineStop(x.numel(), g.numel(), P.numel())  # kept: the solver holds only a reference
        opts = {"iteration_callback": self._stop, "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": tol,
                "ipopt.constr_viol_tol": tol, "ipopt.max_iter": max_iter, "ipopt.max_wall_time": float(max_wall_time)}  # fmt: skip
        if hessian == "limited-memory":
            opts["ipopt.hessian_approximation"] = "limited-memory"
        nlp = {"x": x, "p": P, "f": energy, "g": g}
        self.solver = ca.nlpsol("hermite", "ipopt", nlp, opts)
        self.build_time = time.perf_counter() - t0

    def com(self, phi: np.ndarray) -> np.ndarray:
        """The centre of mass in the base frame at joints ``phi`` (n,) [m] (the goal a solve from
        ``phi`` takes is in the base frame there: with the attitude held, the world goal shifted by
        ``com(phi) - com(start)``)."""
        return np.asarray(self._f_c(np.asarray(phi, dtype=float))).ravel()

    @property
    def has_clearance(self) -> bool:
        """The NLP carries clearance rows (:meth:`solve`'s ``active_pairs`` choose which hold)."""
        return self._clearance is not None

    def solve(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        guess: np.ndarray | HermitePath | None = None,
        active_pairs: Collection[int] | None = None,
        goal_joints: np.ndarray | None = None,
        penalty: float = 0.0,
        elastic: bool = False,
        deadline: float | None = None,
    ) -> HermitePath:
        """Optimise from ``start`` (n,) to the world point ``goal`` (3,), or to the joints ``goal_joints``.

        Args:
            goal_joints: (n,) a joint goal [rad]: the last knot is fixed there (its bounds) and the
                end-effector rows are free (``goal`` is then where these joints put the end effector).
            penalty: With ``goal_joints``: the last knot is free instead, and ``penalty |phi_N -
                goal_joints|^2`` [1/rad^2] is added to the energy (a first solve that starts feasible).
                Without: the end-effector rows are free, and ``penalty |c_0 + r(phi_N) - goal|^2``
                [1/m^2] is added (the same, for a point goal; ``guess`` None then starts at rest).
            guess: A joint path (K, n) to start from, a previous solution (its knots and rates
                as they are), or None (a straight line to an IK solution).
            active_pairs: The collision pairs (indices in the checker's ``collisionPairs``) whose
                clearance rows hold; None: every pair's. Without clearance rows: ignored.
            elastic: The held clearance rows may fall short by a slack ``sigma >= 0`` that costs
                :data:`ELASTIC_WEIGHT` ``sigma`` (an exact penalty): a guess that collides is then a
                feasible start, which the restoration phase of IPOPT often is not; the path counts
                only with ``sigma`` at 0 (``<= GOAL_TOL``).
            deadline: IPOPT stops at this ``time.perf_counter()`` (status ``User_Requested_Stop``;
                :class:`~hdc_pin.optimal.stop.DeadlineStop`), or after ``max_wall_time``; None: the latter.
        """
        n, N = self.arm.n, self.intervals
        start = np.asarray(start, dtype=float)
        goal_joints = None if goal_joints is None else np.asarray(goal_joints, dtype=float)
        c0 = self.com(start)
        target = np.asarray(goal, dtype=float) - c0
        if isinstance(guess, HermitePath) and guess.joints.shape == (N + 1, n):  # a previous solution, as it was
            path, rates = np.clip(guess.joints, self.lower, self.upper), np.clip(guess.rates, -N * self.max_chord, N * self.max_chord)
            path[0] = start
        else:
            if guess is None:
                if goal_joints is None:
                    end = start if penalty else solve_ik_starts(self.chain, target, start, self.lower, self.upper)[0]
                else:  # penalised: at rest (feasible, the penalty pulls); else the straight line to the goal
                    end = start if penalty else goal_joints
                path = start + np.linspace(0.0, 1.0, N + 1)[:, None] * (end - start)
            else:
                path = resample_path(np.asarray(guess.dense(1) if isinstance(guess, HermitePath) else guess, dtype=float), N + 1)
            path = np.clip(path, self.lower, self.upper)
            path[0] = start
            rates = np.gradient(path, 1.0 / N, axis=0)
        v_max = self.max_chord / (1.0 / N)  # a knot rate moves no joint more than a chord in one interval
        lbx = np.concatenate([np.tile(self.lower, N), np.full(n * (N + 1), -v_max), [0.0]])
        ubx = np.concatenate([np.tile(self.upper, N), np.full(n * (N + 1), v_max), [np.inf if elastic else 0.0]])
        t0 = time.perf_counter()
        # a clearance the start already misses (the sphere cover is coarser than the geometry) may not get worse
        relaxed = np.zeros(0) if self._clearance is None else np.minimum(0.0, np.asarray(self._clearance(start)).ravel())
        if self._clearance is not None and active_pairs is not None:
            relaxed = np.where(np.isin(self._clearance.pairs, list(active_pairs)), relaxed, -np.inf)
        sigma = 0.0
        if elastic and relaxed.size:  # the slack starts where the guess's knots hold every held row
            rows = np.stack([np.asarray(self._clearance(phi)).ravel() for phi in path[1:]])
            sigma = float(max(0.0, np.max(relaxed - rows))) + ELASTIC_START
        x0 = np.concatenate([path[1:].ravel(), rates.ravel(), [sigma]])
        # the middles free (-inf, inf) but for a joint goal, whose loops swing to the limits between knots
        low, high = (self.lower, self.upper) if goal_joints is not None else (np.full(n, -np.inf), np.full(n, np.inf))
        lbg = np.concatenate([np.zeros(self._equalities), np.full(n * N, -self.max_chord), np.tile(low, N), np.tile(relaxed, N)])
        ubg = np.concatenate([np.zeros(self._equalities), np.full(n * N, self.max_chord), np.tile(high, N), np.full(self._clearances, np.inf)])
        if goal_joints is not None or penalty:  # the end-effector rows (the last equalities) free
            lbg[self._equalities - 3 : self._equalities], ubg[self._equalities - 3 : self._equalities] = -np.inf, np.inf
        if goal_joints is not None:  # the last knot fixed at the goal
            if not penalty:
                last = slice(n * (N - 1), n * N)
                lbx[last] = ubx[last] = x0[last] = goal_joints
        goal_q = np.zeros(n) if goal_joints is None else goal_joints
        weight = ELASTIC_WEIGHT if elastic else 0.0
        joint_weight, point_weight = (penalty, 0.0) if goal_joints is not None else (0.0, penalty)
        p = np.concatenate([start, target, goal_q, [joint_weight, weight, point_weight]])
        self._stop.deadline = deadline
        sol = self.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        joints = np.vstack([start, x[: n * N].reshape(N, n)])
        rates, sigma = x[n * N : -1].reshape(N + 1, n), float(x[-1])
        error = float(np.linalg.norm(c0 + self.chain.r_value(joints[-1]) - goal))
        dense = hermite_dense(joints, rates, 8)
        arc = float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum())
        # a joint goal: the joints' error decides (the end effector's goal is theirs)
        missed = error if goal_joints is None else joint_error(joints[-1], goal_joints)
        g = np.asarray(sol["g"]).ravel()
        violation = float(max(0.0, sigma, np.max(lbg - g, initial=0.0), np.max(g - ubg, initial=0.0)))
        success = stats["return_status"] == "Solve_Succeeded" and missed <= GOAL_TOL and sigma <= GOAL_TOL
        return HermitePath(
            success, joints, rates, arc, stats["return_status"], int(stats["iter_count"]), time.perf_counter() - t0, error, violation, sigma
        )
