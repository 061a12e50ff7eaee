"""Joint configurations whose end effector is at the goal (inverse kinematics of the reactionless map).

With the CoM fixed and the attitude held, the end effector in the world frame
is a function of the joints alone, ``p(phi) = c_0 + (p_ee - c)(phi)``, with
Jacobian ``J* = J_ee - J_com``. Because the brackets of the primitives span
every joint direction, any configuration within the limits can be reached
reactionlessly; so a goal is reachable where ``p(phi*) = p_goal`` has a
solution ``phi*`` inside the limits and clear of collisions. The steering
uses such a ``phi*`` as a joint-space waypoint when descending on the
end-effector error alone stalls.

Solved by damped least squares, ``dphi = J*^T (J* J*^T + lambda^2 I)^-1 e``,
each step clipped into the limits' margin, from the current configuration
and from random configurations within the limits (seeded), keeping the
collision-free solution closest to the current configuration.
"""

from __future__ import annotations

import numpy as np

from ..problem import Problem

#: Damping of the least-squares steps [m].
IK_DAMPING = 1e-3
#: Largest joint step of one iteration [rad].
IK_STEP_LIMIT = 0.2


def ik_bounds(arm, phi0: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint bounds (n,), (n,) of an IK search [rad]: the limits moved in by ``margin`` [rad]; an
    unbounded side (continuous joint) is ``phi0 -+ pi``, a full turn about the configuration ``phi0``."""
    lower = np.where(np.isfinite(arm.lower), arm.lower + margin, phi0 - np.pi)
    upper = np.where(np.isfinite(arm.upper), arm.upper - margin, phi0 + np.pi)
    return lower, upper


def solve_ik(
    problem: Problem,
    phi0: np.ndarray,
    tolerance: float,
    margin: float,
    rng: np.random.Generator,
    starts: int = 8,
    iterations: int = 200,
) -> list[np.ndarray]:
    """Configurations with the end effector within ``tolerance`` [m] of the goal, closest to ``phi0`` first.

    Args:
        problem: The problem (its rollout gives ``p`` and ``J*``; its collision check, the clearance).
        phi0: (n,) the configuration to stay close to [rad].
        tolerance: End-effector accuracy of a solution [m].
        margin: Distance the solutions keep from the joint limits [rad].
        rng: Seeded generator of the random starts.
        starts: Number of starts (``phi0`` first, then random ones).
        iterations: Largest number of steps per start.

    Returns:
        The distinct solutions found (within the limits' margin, no collision), nearest first.
    """
    rollout, arm, goal = problem.rollout, problem.arm, problem.goal
    lower, upper = ik_bounds(arm, phi0, margin)
    found: list[np.ndarray] = []
    for k in range(starts):
        phi = np.clip(phi0, lower, upper) if k == 0 else rng.uniform(lower, upper)
        for _ in range(iterations):
            ee, _ = rollout.ee_and_base_in_world(phi)
            e = goal - ee
            if float(np.linalg.norm(e)) <= tolerance:
                if not problem.collides(phi) and not any(np.allclose(phi, other, atol=1e-3) for other in found):
                    found.append(phi.copy())
                break
            J = rollout.ee_jacobian(phi)
            step = J.T @ np.linalg.solve(J @ J.T + IK_DAMPING**2 * np.eye(3), e)
            step *= min(1.0, IK_STEP_LIMIT / max(float(np.abs(step).max()), 1e-300))
            phi = np.clip(phi + step, lower, upper)
    found.sort(key=lambda s: float(np.linalg.norm(s - phi0)))
    return found
