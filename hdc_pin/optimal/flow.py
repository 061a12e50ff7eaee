"""The projected (exactly reactionless) flow of a constant ambient rate, as compiled CasADi functions.

On one interval of length ``dt`` the joints follow

    qdot = P(phi) v,   P(phi) = I - H^T (H H^T)^-1 H,   H = H_held(phi)      [rad/s]

so ``H_held qdot = 0`` at every instant. :class:`ProjectedFlow` integrates it
with ``steps`` RK4 steps as one SX function ``(phi, v, dt) -> phi_end``,
mapped over all intervals at once, and its Jacobian with respect to ``phi``
and ``v`` by automatic differentiation. The multiple-shooting realisation
(:mod:`.realise`) uses a fine flow for the residuals and a coarse one for
the Jacobian.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .symbolic import SymbolicArm


class ProjectedFlow:
    """RK4 of ``qdot = P(phi) v`` over an interval, vectorised over intervals.

    Args:
        chain: The symbolic arm (its ``H_held``).
        steps: RK4 steps per interval.
    """

    def __init__(self, chain: SymbolicArm, steps: int) -> None:
        n = chain.n
        self.steps = steps
        f_H = ca.Function("H_held", [chain.phi], [chain.H_held])
        x, v = ca.SX.sym("x", n), ca.SX.sym("v", n)
        H = f_H(x)
        field = ca.Function("field", [x, v], [v - ca.mtimes(H.T, ca.solve(ca.mtimes(H, H.T), ca.mtimes(H, v)))])
        phi, w, dt = ca.SX.sym("phi", n), ca.SX.sym("w", n), ca.SX.sym("dt")
        y, h = phi, dt / steps
        for _ in range(steps):
            k1 = field(y, w)
            k2 = field(y + h / 2 * k1, w)
            k3 = field(y + h / 2 * k2, w)
            k4 = field(y + h * k3, w)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self._segment = ca.Function("segment", [phi, w, dt], [y])
        self._jacobian = self._segment.jacobian()  # (phi, w, dt, y) -> (dy/dphi, dy/dw, dy/ddt), AD at evaluation
        self._maps: dict[int, tuple[ca.Function, ca.Function]] = {}

    def _mapped(self, count: int) -> tuple[ca.Function, ca.Function]:
        if count not in self._maps:
            self._maps[count] = (self._segment.map(count), self._jacobian.map(count))
        return self._maps[count]

    def ends(self, knots: np.ndarray, rates: np.ndarray, dts: np.ndarray) -> np.ndarray:
        """(N, n) ends of the flows from ``knots`` (N, n) with ``rates`` (N, n) over ``dts`` (N,) [rad]."""
        segment, _ = self._mapped(len(dts))
        return np.asarray(segment(knots.T, rates.T, np.asarray(dts)[None, :])).T

    def jacobians(self, knots: np.ndarray, rates: np.ndarray, dts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(dPhi/dphi, dPhi/dv)`` of every interval, each (N, n, n)."""
        _, jacobian = self._mapped(len(dts))
        n, N = knots.shape[1], len(dts)
        A, B, _ = jacobian(knots.T, rates.T, np.asarray(dts)[None, :], np.zeros((n, N)))
        A, B = np.asarray(A), np.asarray(B)  # (n, N n): blocks side by side
        return A.reshape(n, N, n).transpose(1, 0, 2), B.reshape(n, N, n).transpose(1, 0, 2)
