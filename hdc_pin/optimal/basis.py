"""Polynomial basis of one collocation interval: Lagrange polynomials and Gauss-Legendre points on [0, 1]."""

from __future__ import annotations

import numpy as np


class LagrangeBasis:
    """Lagrange polynomials on the nodes ``[0, tau_1 .. tau_d]`` of one interval (``tau`` in (0, 1)).

    ``values(s)[i, j] = L_j(s_i)``, ``slopes(s)[i, j] = L_j'(s_i)`` (per unit ``tau``).
    """

    def __init__(self, tau: np.ndarray) -> None:
        self.nodes = np.concatenate([[0.0], np.asarray(tau, dtype=float)])
        self.polys = []
        for j in range(len(self.nodes)):
            p = np.poly1d([1.0])
            for r, node in enumerate(self.nodes):
                if r != j:
                    p *= np.poly1d([1.0, -node]) / (self.nodes[j] - node)
            self.polys.append(p)

    def values(self, s: np.ndarray) -> np.ndarray:
        return np.stack([p(s) for p in self.polys], axis=-1)

    def slopes(self, s: np.ndarray) -> np.ndarray:
        return np.stack([p.deriv()(s) for p in self.polys], axis=-1)


def gauss_legendre(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points (d,) in (0, 1) and their weights (sum 1)."""
    x, w = np.polynomial.legendre.leggauss(degree)
    return 0.5 * (x + 1.0), 0.5 * w
