"""Base inertia ``H_b`` and coupling inertia ``H_bm`` (the paper's eq. 1).

Pinocchio's centroidal map ``A_g(q)`` (6 x nv) gives the system momentum
about its centre of mass, in world-aligned axes, linear rows first:

    h_g = A_g(q) v,        v = [v_b, w_b, qdot]  (base twist in the base frame)

In its angular rows the base-linear columns are exactly zero (a uniform
translation adds no angular momentum about the CoM), so with zero momentum

    L = H_b w_b + H_bm qdot = 0,   H_b = A_g[3:6, 3:6],  H_bm = A_g[3:6, arm]

which are the paper's tilde matrices (linear momentum already eliminated).
At the start the base frame is the world frame, and while the attitude is
held the world-aligned rows are the base-frame rows. The null space of the
*local-frame* rows of the joint-space inertia would not do unless the base
frame sits at the system CoM; the centroidal rows always do.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .exceptions import ScenarioError
from .model import AXES, FloatingArm


def compute_base_and_coupling_inertia(
    arm: FloatingArm, data: pin.Data, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``H_b`` (3, 3) and ``H_bm`` (3, n) [kg m^2] at configuration ``q``.

    Columns of ``H_bm`` are the planned joints, in :attr:`FloatingArm.joint_names`
    order. Rows are the world-aligned x, y, z axes.
    """
    A_g = pin.computeCentroidalMap(arm.model, data, q)
    return A_g[3:6, 3:6].copy(), A_g[3:6, list(arm.v_index)].copy()


def solve_base_twist(arm: FloatingArm, data: pin.Data, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Base twist ``[v_b, w_b]`` (6,) in the base frame [m/s, rad/s] from zero momentum.

    Solves all six rows ``A_g[:, :6] x = -A_g[:, arm] qdot`` (linear and
    angular momentum both zero), not only the controlled rows: this is the
    independent check used by :mod:`hdc_pin.verify`. Locked joints have zero
    rate.
    """
    A_g = pin.computeCentroidalMap(arm.model, data, q)
    rhs = -A_g[:, list(arm.v_index)] @ np.asarray(qdot, dtype=float)
    return np.linalg.solve(A_g[:, :6], rhs)


def check_free_axes_stay_still(arm: FloatingArm, samples: int = 8, seed: int = 0) -> None:
    """Refuse a partial ``controlled_axes`` that would let the base rotate.

    Holding only some axes (``"z"`` for a planar arm) is exact when the other
    axes cannot be excited: their rows of ``H_bm`` vanish and ``H_b`` does not
    couple them to the held ones, as for an arm moving in the base x-y plane.
    Planning assumes the attitude stays at identity, so any other case is
    refused here. Checked at ``samples`` random configurations within limits.

    Raises:
        ScenarioError: If a free axis would rotate.
    """
    held = [AXES.index(a) for a in arm.controlled_axes]
    free = [i for i in range(3) if i not in held]
    if not free:
        return
    rng = np.random.default_rng(seed)
    data = arm.create_data()
    lo = np.where(np.isfinite(arm.lower), arm.lower, -np.pi)
    hi = np.where(np.isfinite(arm.upper), arm.upper, np.pi)
    for _ in range(samples):
        H_b, H_bm = compute_base_and_coupling_inertia(arm, data, arm.configuration(rng.uniform(lo, hi)))
        scale = max(np.abs(H_b).max(), 1e-300)
        # Relative 1e-9: exact zeros in theory; rounding of an eigen product is ~1e-15.
        if np.abs(H_bm[free]).max() > 1e-9 * scale or np.abs(H_b[np.ix_(free, held)]).max() > 1e-9 * scale:
            free_axes = "".join(AXES[i] for i in free)
            raise ScenarioError(
                "robot.controlled_axes",
                f"{arm.controlled_axes!r} leaves the base free to rotate about {free_axes!r} for this arm; "
                "hold all three axes ('xyz')",
            )
