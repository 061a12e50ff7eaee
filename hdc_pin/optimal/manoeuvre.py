"""Attitude manoeuvres by arm motion: a short joint loop whose zero-momentum holonomy is a commanded base rotation.

With zero momentum the base turns at (base frame, :mod:`hdc_pin.momentum`)

    w = A(phi) phidot,    A = -H_b(phi)^-1 H_bm(phi)                      [rad/s]

so the base attitude follows ``dR/dt = R [w]_x`` and a closed joint loop leaves
the base turned by the loop's holonomy: the falling cat. The joint path is a
truncated Fourier series on ``s`` in [0, 1] between the fixed ends ``phi_0``
(the start) and ``phi_1`` (the end configuration, the start by default),
``delta = phi_1 - phi_0``:

    phi(s) = phi_0 + s delta + sum_{k=1..K} a_k sin(2 pi k s) + b_k (1 - cos(2 pi k s))

(``x = [a_1, b_1, a_2, b_2, ...]``, (2K, n)). Its energy is, exactly,

    E = integral_0^1 |phi'(s)|^2 ds = |delta|^2 + sum_k (2 pi k)^2 (|a_k|^2 + |b_k|^2) / 2   [rad^2]

and its joint arc is at most ``sqrt(E)`` (Cauchy-Schwarz, equal at constant
speed). The base quaternion ``q`` (x, y, z, w) follows ``q' = q (x) (w, 0) / 2``,
integrated by RK4 over ``steps`` equal steps of ``s`` with ``w`` at the steps'
ends and middles. The optimiser (CasADi, IPOPT) solves

    min E   s.t.   vec(q_cmd^* (x) q(1))_i = 0   for every axis i the arm can turn,
                   lower + margin <= phi(s_m) <= upper - margin   (``limit_points`` points; linear rows),
                   clearance rows >= 0 at every ``CLEARANCE_EVERY``-th of them (optional, :mod:`.clearance`).

The first-order holonomy of a small loop is its area times the connection's
curvature: a circle of radius ``rho`` in the plane of orthonormal ``(e_1, e_2)``
turns the base by ``pi rho^2 F(e_1, e_2)`` (a 3-vector). The initial guesses
are circles in the planes where ``u . F`` (``u`` the commanded rotation's axis,
an antisymmetric n x n form measured from small circles in every joint pair) is
largest: its top singular pairs ``sigma``. That also gives the isoperimetric
estimate of the shortest loop for a small rotation ``theta``:
``arc ~ 2 pi rho = 2 sqrt(pi theta / sigma_1)`` [rad].
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from ..model import FloatingArm
from .symbolic import SymbolicArm, symbolic_arm

#: Fourier harmonics of the loop (the highest is also the most a guess repeats one circle).
HARMONICS = 4
#: RK4 steps of the optimiser's attitude integration (the plan's orientations integrate 8 times per sample).
STEPS = 24
#: Points of ``s`` where joint limits are held (linear rows: cheap; at 32 a Panda loop crossed a limit between them).
LIMIT_POINTS = 128
#: Clearance rows are held at every this-many-th limit point (nonlinear rows: they cost).
CLEARANCE_EVERY = 4
#: IPOPT's optimality tolerance: the energy need not be minimal to 1e-10 (the rows are held to 1e-11 apart).
OPTIMALITY_TOL = 1e-7
#: Radius of the small circles that measure the curvature [rad].
PROBE_RADIUS = 1e-3


def quaternion_rate_matrix(w):
    """``M(w)`` with ``q' = M(w) q`` for ``q' = q (x) (w, 0) / 2``, ``q = (x, y, z, w)``."""
    wx, wy, wz = w[0], w[1], w[2]
    rows = [[0, wz, -wy, wx], [-wz, 0, wx, wy], [wy, -wx, 0, wz], [-wx, -wy, -wz, 0]]
    if isinstance(w, np.ndarray):
        return 0.5 * np.array(rows, dtype=float)
    return 0.5 * ca.vertcat(*[ca.horzcat(*r) for r in rows])


def rk4_quaternion_step(q, w_start, w_middle, w_end, h: float):
    """One RK4 step of ``q' = M(w) q`` over ``h``, ``w`` at the step's start, middle and end (numpy or CasADi), normalised."""
    M1, M2, M3 = (quaternion_rate_matrix(w) for w in (w_start, w_middle, w_end))
    k1 = M1 @ q
    k2 = M2 @ (q + 0.5 * h * k1)
    k3 = M2 @ (q + 0.5 * h * k2)
    k4 = M3 @ (q + h * k3)
    q = q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return q / (np.linalg.norm(q) if isinstance(q, np.ndarray) else ca.norm_2(q))


def quaternion_error(q_cmd, q):
    """Vector part of ``q_cmd^* (x) q`` (xyzw): ``sin(angle / 2)`` times the residual rotation's axis."""
    xc, yc, zc, wc = q_cmd[0], q_cmd[1], q_cmd[2], q_cmd[3]
    x, y, z, w = q[0], q[1], q[2], q[3]
    # (-v_c, w_c) (x) (v, w): vector part w_c v - w v_c - v_c x v
    ex = wc * x - w * xc - (yc * z - zc * y)
    ey = wc * y - w * yc - (zc * x - xc * z)
    ez = wc * z - w * zc - (xc * y - yc * x)
    return [ex, ey, ez]


@dataclass
class LoopSolution:
    """A solved loop.

    Attributes:
        x: (2K, n) Fourier coefficients [rad].
        success: IPOPT converged and the finely integrated rotation is within the accuracy.
        status: IPOPT's return status.
        energy: ``E`` [rad^2].
        residual: Angle between the finely integrated final base orientation and the commanded one [rad].
        guess: Name of the initial guess.
        solve_time: Seconds.
    """

    x: np.ndarray
    success: bool
    status: str
    energy: float
    residual: float
    guess: str
    solve_time: float


class LoopOptimizer:
    """The manoeuvre NLP of one arm (module docstring), built once; start, end and rotation are parameters.

    Args:
        arm: The floating arm.
        axes: The base axes the rotation rows hold (indices 0..2): those the arm can turn.
        margin: Joint-limit margin [rad].
        clearance: Optional callable ``phi -> rows`` (``>= 0`` when clear), CasADi.
        chain: The symbolic arm, if already built.
    """

    def __init__(self, arm: FloatingArm, axes: tuple[int, ...], margin: float, clearance=None, chain: SymbolicArm | None = None,
                 harmonics: int = HARMONICS, steps: int = STEPS, limit_points: int = LIMIT_POINTS, max_iter: int = 300) -> None:
        self.arm, self.axes, self.n, self.K, self.steps = arm, tuple(axes), arm.n, harmonics, steps
        chain = chain if chain is not None else symbolic_arm(arm)
        rate = ca.SX.sym("rate", self.n)
        w = -ca.solve(chain.H_b, ca.mtimes(chain.H_bm, rate))
        self.f_w = ca.Function("w", [chain.phi, rate], [w], {"cse": True})
        x = ca.SX.sym("x", 2 * self.K, self.n)
        phi0, delta, q_cmd = ca.SX.sym("phi0", self.n), ca.SX.sym("delta", self.n), ca.SX.sym("q_cmd", 4)
        q1 = self._holonomy_expression(x, phi0, delta, steps)
        self.f_q1 = ca.Function("q1", [x, phi0, delta], [q1])
        xv = ca.reshape(x, -1, 1)
        energy = ca.sumsqr(delta)
        for k in range(1, self.K + 1):
            energy += 0.5 * (2 * math.pi * k) ** 2 * (ca.sumsqr(x[2 * k - 2, :]) + ca.sumsqr(x[2 * k - 1, :]))
        # vec(q_cmd^* q1) per held axis, with q_cmd a parameter
        err = ca.vertcat(*quaternion_error(q_cmd, q1))[list(self.axes)]
        s_lim = (np.arange(limit_points) + 0.5) / limit_points
        G = self.basis(s_lim)[0]  # (M, 2K)
        points = [phi0 + float(s) * delta + ca.mtimes(ca.DM(G[m : m + 1, :]), x).T for m, s in enumerate(s_lim)]
        limit_rows = ca.vertcat(*points)
        rows = [err, limit_rows]
        self._clear_rows, self._clearance = 0, None
        if clearance is not None:
            clear = ca.vertcat(*[clearance(p) for p in points[::CLEARANCE_EVERY]])
            self._clear_rows = int(clear.numel())
            self._clearance = ca.Function("clear", [phi0], [clearance(phi0)])
            rows.append(clear)
        self.limit_points = limit_points
        self._rot_rows = len(self.axes)
        p = ca.vertcat(phi0, delta, q_cmd)
        nlp = {"x": xv, "p": p, "f": energy, "g": ca.vertcat(*rows)}
        opts = {"ipopt": {"print_level": 0, "max_iter": max_iter, "tol": OPTIMALITY_TOL, "constr_viol_tol": 1e-11,
                          "hessian_approximation": "limited-memory", "sb": "yes"}, "print_time": False}
        self.solver = ca.nlpsol("manoeuvre", "ipopt", nlp, opts)

    def basis(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``G(s)`` (M, 2K) and ``G'(s)`` (M, 2K): ``phi = phi_0 + s delta + G x``, ``phi' = delta + G' x``."""
        s = np.asarray(s, dtype=float)[:, None]
        k = np.arange(1, self.K + 1)[None, :]
        G = np.empty((s.shape[0], 2 * self.K))
        dG = np.empty_like(G)
        G[:, 0::2], G[:, 1::2] = np.sin(2 * np.pi * k * s), 1.0 - np.cos(2 * np.pi * k * s)
        dG[:, 0::2], dG[:, 1::2] = 2 * np.pi * k * np.cos(2 * np.pi * k * s), 2 * np.pi * k * np.sin(2 * np.pi * k * s)
        return G, dG

    def path(self, x: np.ndarray, phi0: np.ndarray, delta: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``phi(s)`` (M, n) [rad] and ``phi'(s)`` (M, n) [rad per unit s]."""
        G, dG = self.basis(s)
        return phi0 + np.asarray(s)[:, None] * delta + G @ x, delta + dG @ x

    def _holonomy_expression(self, x, phi0, delta, steps: int):
        s = np.arange(2 * steps + 1) / (2 * steps)
        G, dG = self.basis(s)
        phis = ca.repmat(phi0, 1, s.size) + ca.mtimes(delta, ca.DM(s).T) + ca.mtimes(x.T, ca.DM(G.T))
        rates = ca.repmat(delta, 1, s.size) + ca.mtimes(x.T, ca.DM(dG.T))
        W = self.f_w.map(s.size)(phis, rates)  # (3, 2 steps + 1)
        q = ca.DM([0.0, 0.0, 0.0, 1.0])
        h = 1.0 / steps
        for k in range(steps):
            q = rk4_quaternion_step(q, W[:, 2 * k], W[:, 2 * k + 1], W[:, 2 * k + 2], h)
        return q

    def orientations(self, x: np.ndarray, phi0: np.ndarray, delta: np.ndarray, s: np.ndarray, substeps: int = 8) -> np.ndarray:
        """Base quaternions (xyzw) at the increasing points ``s`` (``s[0] = 0``), RK4 with ``substeps`` per interval."""
        s = np.asarray(s, dtype=float)
        fine = np.concatenate([np.linspace(a, b, 2 * substeps + 1)[:-1] for a, b in zip(s[:-1], s[1:])] + [s[-1:]])
        phis, rates = self.path(x, phi0, delta, fine)
        W = np.asarray(self.f_w.map(fine.size)(phis.T, rates.T)).T
        out = np.empty((s.size, 4))
        q = np.array([0.0, 0.0, 0.0, 1.0])
        out[0] = q
        for i in range(s.size - 1):
            base = 2 * substeps * i
            h = (s[i + 1] - s[i]) / substeps
            for j in range(substeps):
                k = base + 2 * j
                q = rk4_quaternion_step(q, W[k], W[k + 1], W[k + 2], h)
            out[i + 1] = q
        return out

    def curvature(self, phi0: np.ndarray) -> np.ndarray:
        """(3, n, n) antisymmetric: ``F[:, i, j]`` the base rotation per unit area of a small loop in joints (i, j) [rad/rad^2]."""
        n, rho = self.n, PROBE_RADIUS
        F = np.zeros((3, n, n))
        zero = np.zeros(n)
        for i, j in itertools.combinations(range(n), 2):
            x = np.zeros((2 * self.K, n))
            x[1, i], x[0, j] = rho, rho  # b_1 along i, a_1 along j: a circle from i towards j
            q1 = np.asarray(self.f_q1(x, phi0, zero)).ravel()
            F[:, i, j] = 2.0 * q1[:3] / (math.pi * rho**2)
            F[:, j, i] = -F[:, i, j]
        return F

    def circle_guesses(self, F: np.ndarray, rotation: np.ndarray, count: int = 2, repeat: int = 1) -> list[tuple[str, np.ndarray, float]]:
        """Circles in the ``count`` best planes of ``u . F`` for the rotation vector ``rotation`` [rad].

        With ``repeat = k`` each circle is run ``k`` times (harmonic ``k``), its area ``1/k`` of one
        run's: its radius shrinks as ``1/sqrt(k)``, so it swings less far from the start, for an arc
        ``sqrt(k)`` times longer. Returns ``(name, x, sigma)`` per plane, ``sigma`` the form's
        singular value [rad/rad^2].
        """
        theta = float(np.linalg.norm(rotation))
        u = rotation / theta
        omega = np.tensordot(u, F, axes=1)
        U, S, Vt = np.linalg.svd(omega)
        out = []
        for r in range(0, min(2 * count, self.n - 1), 2):  # singular values of an antisymmetric form come in pairs
            if S[r] <= 0:
                break
            rho = math.sqrt(theta / (math.pi * S[r] * repeat))
            x = np.zeros((2 * self.K, self.n))
            k = 2 * (repeat - 1)  # e_1 = U[:, r], e_2 = V[:, r]: e_1 . omega e_2 = S[r]
            x[k + 1], x[k] = rho * U[:, r], rho * Vt[r]
            out.append((f"circle {r // 2 + 1}" + (f" run {repeat} times" if repeat > 1 else ""), x, float(S[r])))
        return out

    def fine_end(self, x: np.ndarray, phi0: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The loop's final base quaternion (xyzw) by RK4 on 8 times the NLP's steps."""
        return self.orientations(x, phi0, delta, np.linspace(0.0, 1.0, 2 * self.steps + 1), substeps=4)[-1]

    def solve(self, phi0: np.ndarray, phi1: np.ndarray, q_cmd: np.ndarray, guess: np.ndarray, lower: np.ndarray,
              upper: np.ndarray, name: str = "", accuracy: float = 1e-6, corrections: int = 3) -> LoopSolution:
        """Solve from ``guess`` ((2K, n)) between the ends, to the commanded quaternion (xyzw).

        The NLP's RK4 has :data:`STEPS` steps; where the finer integration (:meth:`fine_end`) ends
        more than ``accuracy`` [rad] from ``q_cmd``, the NLP is solved again from its answer for the
        target ``q_cmd (x) d``, ``d = q_fine^-1 (x) q_coarse`` its own error (defect correction), up
        to ``corrections`` times.
        """
        delta = np.asarray(phi1, dtype=float) - phi0
        cmd = pin.Quaternion(np.asarray(q_cmd, dtype=float))
        target, solution, spent = cmd, None, 0.0
        for _ in range(corrections + 1):
            solution = self._solve(phi0, phi1, target.coeffs(), guess, lower, upper, name)
            spent += solution.solve_time
            if not solution.success:
                break
            fine = pin.Quaternion(self.fine_end(solution.x, phi0, delta))
            solution.residual = float(np.linalg.norm(pin.log3((cmd.inverse() * fine).matrix())))
            if solution.residual <= accuracy:
                break
            coarse = pin.Quaternion(np.asarray(self.f_q1(solution.x, phi0, delta)).ravel())
            target, guess = cmd * (fine.inverse() * coarse), solution.x
        solution.success = solution.success and solution.residual <= accuracy
        solution.solve_time = spent
        return solution

    def _solve(self, phi0: np.ndarray, phi1: np.ndarray, q_cmd: np.ndarray, guess: np.ndarray, lower: np.ndarray,
               upper: np.ndarray, name: str = "") -> LoopSolution:
        """One IPOPT solve from ``guess``; ``residual`` the largest rotation row left."""
        t0 = time.perf_counter()
        delta = np.asarray(phi1, dtype=float) - phi0
        rows = self._rot_rows
        clear_lower = np.zeros(self._clear_rows)
        if self._clearance is not None:  # a row the ends already break (the cover is conservative) holds as well as they do
            ends = np.minimum(np.asarray(self._clearance(phi0)).ravel(), np.asarray(self._clearance(phi1)).ravel())
            clear_lower = np.tile(np.minimum(ends, 0.0), len(range(0, self.limit_points, CLEARANCE_EVERY)))
        lbg = np.concatenate([np.zeros(rows), np.tile(lower, self.limit_points), clear_lower])
        ubg = np.concatenate([np.zeros(rows), np.tile(upper, self.limit_points), np.full(self._clear_rows, np.inf)])
        out = self.solver(x0=np.asarray(guess).reshape(-1, order="F"), p=np.concatenate([phi0, delta, q_cmd]), lbg=lbg, ubg=ubg)
        status = self.solver.stats()["return_status"]
        x = np.asarray(out["x"]).reshape((2 * self.K, self.n), order="F")
        g = np.asarray(out["g"]).ravel()
        residual = float(np.max(np.abs(g[:rows]))) if rows else 0.0
        violation = float(np.max(np.maximum(np.maximum(lbg - g, g - ubg), 0.0), initial=0.0))
        # a loop IPOPT left at its iteration limit is still a loop when it holds every row: shorter ones may exist
        usable = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") or (status == "Maximum_Iterations_Exceeded" and violation <= 1e-8)
        success = usable and residual <= 1e-8  # the finer integration decides the accuracy (solve)
        return LoopSolution(x=x, success=success, status=status, energy=float(out["f"]), residual=residual, guess=name,
                            solve_time=time.perf_counter() - t0)
