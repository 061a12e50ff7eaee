"""Reactionless point-to-point trajectory optimisation by direct collocation (CasADi + IPOPT).

The joint path is a polynomial of degree ``d`` on each of ``N`` intervals of
length ``h = T / N`` (Legendre collocation): on interval ``k``

    phi(t_k + tau h) = sum_{j=0..d} L_j(tau) X_kj,   X_k0 = phi_k,   phi_{k+1} = phi(t_k + h)

with ``L_j`` the Lagrange basis on ``tau_0 = 0`` and the ``d`` Gauss-Legendre
points ``tau_1..tau_d`` (``d = 1``: straight lines, collocated at the
midpoint). The reactionless condition is imposed at every collocation point:

    H_held(X_kj) phidot(t_k + tau_j h) = 0                      j = 1..d
    c_0 + r(phi_N) = p_goal         (r = p_ee - c, c_0 the start CoM) [m]
    lower + margin <= X_kj <= upper - margin                          [rad]

with ``phi_0`` the start. Two objectives (Gauss quadrature, weights ``B_j``):

    "energy":  J = sum_kj B_j h |phidot_kj|^2  = integral |qdot|^2 dt   (smooth)
    "arc":     J = sum_kj B_j h sqrt(|phidot_kj|^2 + eps^2)  ~ joint arc [rad]

For a fixed duration ``T`` Cauchy-Schwarz gives ``J_energy >= arc^2 / T``
with equality at constant speed, so minimising the energy minimises the arc
and spreads the motion evenly in time; the arc objective leaves the time
parametrisation free (a flat direction of the problem). Measured on the UR5
at 12 cm (N = 32): "energy" converges in 10-140 IPOPT iterations (0.4-4 s
per goal); "arc" stops at the iteration limit or reports an infeasible
restoration on 2 of 3 goals and takes 30-70 s. "energy" is the default.

The discretisation matters. The path is reactionless only at the
collocation points, and the optimum exploits the gaps between them (bracket
motion for free): on the UR5 +x 12 cm goal the degree-1 arc is 8.9 / 10.2 /
12.6 rad at N = 16 / 32 / 64 while the attitude the straight pieces cause
falls from 6e-3 to 7e-4 rad (second order); the exactly reactionless path
closed from it (:mod:`.realise`) has arc 24.0 rad from N = 32 but 14.1 rad
from N = 64. ``d = 3`` is worse, not better: shorter arcs (4.5-6.4 rad) with
the same ~5e-3 rad drift. Hence ``d = 1`` and, for long paths, N = 64.

The NLP is built once per arm and settings, with the start and the goal as
parameters, and solved by IPOPT from several initial guesses: ``"rest"``
(every knot at the start), ``"line"`` (a straight joint-space line to a
damped least-squares IK solution of the goal), ``"ik:<seed>"`` and any given
joint paths. IPOPT uses the exact Hessian of the expanded SX graph (L-BFGS
measured: 3-10x more iterations, "solved to acceptable level" only, slower).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..exceptions import OptionError
from ..model import FloatingArm
from .basis import LagrangeBasis, gauss_legendre
from .ik import solve_ik
from .symbolic import SymbolicArm, symbolic_arm

OBJECTIVES = ("energy", "arc")
HESSIANS = ("exact", "limited-memory")
#: Smoothing of ``|d_k|`` in the arc objective [rad].
ARC_EPS = 1e-4
#: A solution counts only if its end effector is this close to the goal [m].
GOAL_TOL = 1e-6


@dataclass(frozen=True)
class Attempt:
    """One IPOPT run from one initial guess.

    Attributes:
        guess: ``"rest"``, ``"line"``, ``"ik:<seed>"`` or ``"path<i>"`` (the i-th given path).
        status: IPOPT's return status.
        success: Converged with the goal reached and within the bounds.
        arc: Joint arc of the result [rad].
        solve_time: Wall time of the run [s].
        iterations: IPOPT iterations.
    """

    guess: str
    status: str
    success: bool
    arc: float
    solve_time: float
    iterations: int


@dataclass(frozen=True, eq=False)
class OptimalPath:
    """The best result over the initial guesses (the shortest successful one, else the closest).

    Attributes:
        success: A run converged with the goal reached (``<= GOAL_TOL``) within the bounds.
        joints: (N+1, n) joint knots [rad or m]; ``joints[0]`` is the start.
        times: (N+1,) knot times [s].
        interior: (N, d, n) the collocation states ``X_kj`` (j = 1..d) [rad].
        tau: (d,) the collocation points in (0, 1).
        arc: Joint arc ``sum |phi(s_i+1) - phi(s_i)|`` over a dense resampling
            (:meth:`sample`, 16 per interval) [rad].
        energy: ``integral |qdot|^2 dt`` [rad^2/s].
        goal_error: End-effector distance to the goal, attitude held [m].
        reactionless_residual: ``max_k |H_held(mid_k) qdot_k|`` [kg m^2/s].
        max_violation: Largest violation of any constraint as posed to IPOPT (scaled
            reactionless rows, goal rows [m], bounds [rad]).
        status: IPOPT status of the chosen run.
        guess: Its initial guess.
        build_time: Wall time of building the NLP (shared by all solves) [s].
        solve_time: Wall time of all runs of this solve, IK guesses included [s].
        attempts: Every run.
    """

    success: bool
    joints: np.ndarray
    times: np.ndarray
    interior: np.ndarray
    tau: np.ndarray
    arc: float
    energy: float
    goal_error: float
    reactionless_residual: float
    max_violation: float
    status: str
    guess: str
    build_time: float
    solve_time: float
    attempts: tuple[Attempt, ...]

    def sample(self, per_interval: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dense ``(times (M,), joints (M, n), rates (M, n))`` of the polynomial path, knots included."""
        basis = LagrangeBasis(self.tau)
        s = np.linspace(0.0, 1.0, per_interval + 1)[:-1]
        values, slopes = basis.values(s), basis.slopes(s)  # (len(s), d+1)
        times, joints, rates = [], [], []
        for k in range(len(self.joints) - 1):
            h = self.times[k + 1] - self.times[k]
            X = np.vstack([self.joints[k][None], self.interior[k]])  # (d+1, n)
            times.append(self.times[k] + s * h)
            joints.append(values @ X)
            rates.append(slopes @ X / h)
        X = np.vstack([self.joints[-2][None], self.interior[-1]])
        times.append(self.times[-1:])
        joints.append(self.joints[-1:])
        rates.append(basis.slopes(np.array([1.0])) @ X / (self.times[-1] - self.times[-2]))
        return np.concatenate(times), np.vstack(joints), np.vstack(rates)


def _is_seed(kind: str) -> bool:
    head, _, tail = kind.partition(":")
    return head == "ik" and tail.isdigit()


def resample_path(joints: np.ndarray, count: int) -> np.ndarray:
    """``count`` points evenly spaced in joint arc along the polyline ``joints`` (K, n)."""
    joints = np.asarray(joints, dtype=float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(joints, axis=0), axis=1))])
    if s[-1] <= 0.0:
        return np.repeat(joints[:1], count, axis=0)
    u = np.linspace(0.0, s[-1], count)
    return np.stack([np.interp(u, s, joints[:, i]) for i in range(joints.shape[1])], axis=1)


class ReactionlessOptimizer:
    """The collocation NLP of one arm, built once and solved for any start and goal.

    Args:
        arm: The floating arm.
        intervals: Number ``N`` of collocation intervals.
        degree: Polynomial degree ``d`` per interval (``d`` Gauss-Legendre points).
        objective: ``"energy"`` (default) or ``"arc"`` (see the module docstring).
        duration: Total time ``T`` [s] (scales the rates only).
        limit_margin: The path stays this far inside the joint limits [rad or m].
        hessian: ``"exact"`` (SX, expanded) or ``"limited-memory"`` (L-BFGS).
        tol: IPOPT's tolerance (also its constraint-violation tolerance).
        max_iter: IPOPT iteration limit per run.
        chain: A symbolic arm to reuse (built from ``arm`` by default).

    Raises:
        OptionError: A bad setting.
    """

    def __init__(
        self,
        arm: FloatingArm,
        intervals: int = 32,
        degree: int = 1,
        objective: str = "energy",
        duration: float = 1.0,
        limit_margin: float = 0.02,
        hessian: str = "exact",
        tol: float = 1e-10,
        max_iter: int = 1000,
        chain: SymbolicArm | None = None,
    ) -> None:
        if objective not in OBJECTIVES:
            raise OptionError("optimal.objective", f"must be one of {OBJECTIVES}, got {objective!r}")
        if hessian not in HESSIANS:
            raise OptionError("optimal.hessian", f"must be one of {HESSIANS}, got {hessian!r}")
        if not isinstance(intervals, int) or intervals < 2 or not isinstance(degree, int) or not 1 <= degree <= 6:
            raise OptionError("optimal.intervals", f"need intervals >= 2 and 1 <= degree <= 6, got {intervals!r}, {degree!r}")
        if not duration > 0.0 or not limit_margin >= 0.0:
            raise OptionError("optimal.duration", "duration must be > 0 and limit_margin >= 0")
        t0 = time.perf_counter()
        self.arm = arm
        self.chain = chain if chain is not None else symbolic_arm(arm)
        self.intervals, self.degree, self.objective = intervals, degree, objective
        self.duration, self.hessian = float(duration), hessian
        n, N, d = arm.n, intervals, degree
        self.lower = np.where(np.isfinite(arm.lower), arm.lower + limit_margin, -np.inf)
        self.upper = np.where(np.isfinite(arm.upper), arm.upper - limit_margin, np.inf)
        if np.any(self.lower >= self.upper):
            raise OptionError("optimal.limit_margin", f"{limit_margin} leaves no room between the joint limits")
        self._f_c = ca.Function("c", [self.chain.phi], [self.chain.com])
        f_H = ca.Function("H_held", [self.chain.phi], [self.chain.H_held])
        self.h_scale = self._coupling_scale()
        self.tau, weights = gauss_legendre(d)
        basis = LagrangeBasis(self.tau)
        C = basis.slopes(self.tau)  # (d, d+1): slope at tau_j of L_r
        D = basis.values(np.array([1.0]))[0]  # (d+1,): L_r(1)

        W = ca.SX.sym("W", n, N * (d + 1))  # per interval: X_k1 .. X_kd, phi_{k+1}
        P = ca.SX.sym("P", n + 3)  # start, target r*
        h = self.duration / N
        g, energy, arc = [], 0, 0
        phi_k = P[:n]
        for k in range(N):
            X = [phi_k] + [W[:, k * (d + 1) + j] for j in range(d)]
            for j in range(d):
                slope = sum(C[j, r] * X[r] for r in range(d + 1)) / h
                g.append(ca.mtimes(f_H(X[j + 1]), slope) * (h / self.h_scale))
                energy += weights[j] * h * ca.sumsqr(slope)
                arc += weights[j] * h * ca.sqrt(ca.sumsqr(slope) + (ARC_EPS / h) ** 2)
            phi_next = W[:, k * (d + 1) + d]
            g.append(sum(D[r] * X[r] for r in range(d + 1)) - phi_next)
            phi_k = phi_next
        g.append(self.chain.f_r(phi_k) - P[n:])
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": tol,
            "ipopt.constr_viol_tol": tol,
            "ipopt.max_iter": max_iter,
        }
        if hessian == "limited-memory":
            opts["ipopt.hessian_approximation"] = "limited-memory"
        nlp = {"x": ca.vec(W), "p": P, "f": energy if objective == "energy" else arc, "g": ca.vertcat(*g)}
        self.solver = ca.nlpsol("reactionless", "ipopt", nlp, opts)
        self.build_time = time.perf_counter() - t0

    def _coupling_scale(self, samples: int = 16) -> float:
        """Typical ``|H_held|`` (Frobenius) over random joints [kg m^2]: the reactionless rows' scale."""
        rng = np.random.default_rng(0)
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        return float(np.median([np.linalg.norm(self.chain.coupling(rng.uniform(lo, hi))) for _ in range(samples)]))

    def start_com(self, start: np.ndarray) -> np.ndarray:
        """System CoM ``c_0`` (3,) at the start, world frame [m] (the base frame at the start)."""
        return np.asarray(self._f_c(start)).ravel()

    def _guess(self, kind: str | np.ndarray, start: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Knots (N+1, n) of an initial guess."""
        N = self.intervals
        if isinstance(kind, str) and kind == "rest":
            return np.repeat(start[None], N + 1, axis=0)
        if isinstance(kind, str) and kind == "line":
            end, _ = solve_ik(self.chain, target, start, self.lower, self.upper)
            return start + np.linspace(0.0, 1.0, N + 1)[:, None] * (end - start)
        if isinstance(kind, str):  # "ik:<seed>": line to an IK solution from a random seed within the limits
            rng = np.random.default_rng(int(kind.split(":", 1)[1]))
            lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
            hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
            end, _ = solve_ik(self.chain, target, rng.uniform(lo, hi), self.lower, self.upper)
            return start + np.linspace(0.0, 1.0, N + 1)[:, None] * (end - start)
        path = np.asarray(kind, dtype=float)
        if path.ndim != 2 or path.shape[1] != self.arm.n or len(path) < 2:
            raise OptionError("optimal.guesses", f"a joint path must be (K >= 2, {self.arm.n}), got {path.shape}")
        return resample_path(path, N + 1)

    def _initial(self, knots: np.ndarray) -> np.ndarray:
        """The NLP vector of a knot path (interior points on the straight lines between knots)."""
        cols = []
        for k in range(self.intervals):
            cols += [knots[k] + t * (knots[k + 1] - knots[k]) for t in self.tau] + [knots[k + 1]]
        return np.clip(np.array(cols), self.lower, self.upper).ravel()  # column-major W = rows of cols

    def solve(
        self,
        start: np.ndarray,
        goal: np.ndarray,
        guesses: Sequence[str | np.ndarray] = ("rest", "line"),
    ) -> OptimalPath:
        """Optimise a reactionless path from ``start`` to the world point ``goal``.

        Args:
            start: (n,) start joints [rad or m] (base at the origin, identity attitude).
            goal: (3,) end-effector goal in the world frame [m].
            guesses: Initial guesses, each ``"rest"``, ``"line"`` (to an IK solution
                from the start), ``"ik:<seed>"`` (to an IK solution from a random
                seed within the limits; needed when the start's IK branch hits a
                limit, as on the paper's planar arm) or a joint path (K, n)
                (resampled evenly in arc to the N+1 knots).

        Raises:
            OptionError: Bad shapes, an unknown guess, a start outside the (margined) limits.
        """
        n, N, d = self.arm.n, self.intervals, self.degree
        start = np.asarray(start, dtype=float).ravel()
        goal = np.asarray(goal, dtype=float).ravel()
        if start.shape != (n,) or goal.shape != (3,):
            raise OptionError("optimal.start", f"start must be ({n},) and goal (3,), got {start.shape}, {goal.shape}")
        if np.any(start < self.lower - 1e-12) or np.any(start > self.upper + 1e-12):
            raise OptionError("optimal.start", "the start lies outside the joint limits minus the margin")
        for kind in guesses:
            if isinstance(kind, str) and kind not in ("rest", "line") and not _is_seed(kind):
                raise OptionError("optimal.guesses", f"unknown guess {kind!r} (use 'rest', 'line', 'ik:<seed>' or a joint path)")
        t0 = time.perf_counter()
        c0 = self.start_com(start)
        p = np.concatenate([start, goal - c0])
        lbx, ubx = np.tile(self.lower, N * (d + 1)), np.tile(self.upper, N * (d + 1))
        attempts, results = [], []
        for i, kind in enumerate(guesses):
            name = kind if isinstance(kind, str) else f"path{i}"
            x0 = self._initial(self._guess(kind, start, goal - c0))
            t1 = time.perf_counter()
            sol = self.solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
            stats = self.solver.stats()
            W = np.asarray(sol["x"]).reshape(N, d + 1, n)
            path = self._path(start, W, np.asarray(sol["g"]).ravel(), c0, goal, stats["return_status"], name)
            results.append(path)
            attempts.append(
                Attempt(name, path.status, path.success, path.arc, time.perf_counter() - t1, int(stats["iter_count"]))
            )
        ok = [r for r in results if r.success]
        best = min(ok, key=lambda r: r.arc) if ok else min(results, key=lambda r: r.goal_error)
        return dataclasses.replace(best, solve_time=time.perf_counter() - t0, attempts=tuple(attempts))

    def _path(self, start: np.ndarray, W: np.ndarray, g: np.ndarray, c0: np.ndarray, goal: np.ndarray, status: str, name: str) -> OptimalPath:
        """The measured result of one run (``W`` (N, d+1, n) as laid out in the NLP)."""
        joints = np.vstack([start, W[:, -1]])
        interior = W[:, :-1].copy()
        path = OptimalPath(
            success=False, joints=joints, times=np.linspace(0.0, self.duration, self.intervals + 1), interior=interior,
            tau=self.tau.copy(), arc=0.0, energy=0.0, goal_error=0.0, reactionless_residual=0.0, max_violation=0.0,
            status=status, guess=name, build_time=self.build_time, solve_time=0.0, attempts=(),
        )
        _, dense, _ = path.sample(16)
        goal_error = float(np.linalg.norm(c0 + self.chain.r_value(joints[-1]) - goal))
        h = self.duration / self.intervals
        basis = LagrangeBasis(self.tau)
        C = basis.slopes(self.tau)
        residual = 0.0
        for k in range(self.intervals):
            X = np.vstack([joints[k][None], interior[k]])
            for j in range(self.degree):
                residual = max(residual, float(np.abs(self.chain.coupling(X[j + 1]) @ (C[j] @ X / h)).max()))
        every = np.vstack([joints, interior.reshape(-1, self.arm.n)])
        bounds = float(max(np.max(self.lower - every, initial=0.0), np.max(every - self.upper, initial=0.0)))
        _, weights = gauss_legendre(self.degree)
        energy = 0.0
        for k in range(self.intervals):
            X = np.vstack([joints[k][None], interior[k]])
            energy += float(sum(weights[j] * h * np.sum((C[j] @ X / h) ** 2) for j in range(self.degree)))
        return dataclasses.replace(
            path,
            success=status == "Solve_Succeeded" and goal_error <= GOAL_TOL and bounds <= 1e-9,
            arc=float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum()),
            energy=energy,
            goal_error=goal_error,
            reactionless_residual=residual,
            max_violation=max(float(np.abs(g).max()), bounds),
        )
