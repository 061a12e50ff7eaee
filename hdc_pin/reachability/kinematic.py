"""Is a goal in the arm's kinematic workspace? A multi-start bounded inverse kinematics, with a collision check.

With zero momentum the system's centre of mass stays at ``c_0`` and, the
attitude held, the end effector in the world frame is a function of the
planned joints alone (:meth:`~hdc_pin.rollout.base.RolloutBackend.ee_and_base_in_world`)::

    p(phi) = c_0 + (p_ee - c)(phi),        J*(phi) = dp/dphi = J_ee - J_com   (3, n) [m/rad]

The brackets of the primitives span every joint direction, so any joint
configuration within the limits can be reached reactionlessly
(:mod:`hdc_pin.search.ik`). A goal ``g`` is therefore *kinematically
reachable* when some ``phi`` inside the limits (the planner's
``planner.limit_margin`` kept from them) and clear of collisions (the
planner's ``planner.collision_margin``) has ``|p(phi) - g| <= tolerance``;
else it is *kinematically unreachable*, and no planner can reach it.

:func:`kinematic_check` searches for such a ``phi``: it solves the bounded
least-squares problem

    min_phi  1/2 |p(phi) - g|^2     subject to  lower + m <= phi <= upper - m

(:func:`scipy.optimize.least_squares`, trust-region reflective, with the
analytic Jacobian ``J*``) from :data:`IK_STARTS` starts: the start
configuration first, then configurations drawn uniformly within the bounds by
a generator seeded with the goal's seed (so the check is deterministic under
the map's seed). Each local solution is collision-checked. The search stops at
the first collision-free solution within the tolerance. The evidence kept is
``best_distance``: the smallest ``|p(phi) - g|`` [m] over the collision-free
local solutions (``inf`` if every one collides). A local search cannot prove
that no configuration exists; :data:`IK_STARTS` starts over the whole box of
the limits make a miss unlikely, and the map's reached goals, whose plans end
at such a configuration, check the search (docs/reach.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..problem import Problem
from ..search.ik import ik_bounds

#: Starts of the search: the start configuration, then random ones within the bounds.
IK_STARTS = 16
#: Largest residual evaluations of one local solve.
IK_MAX_EVALUATIONS = 100
#: Stopping tolerances of one local solve (scipy's ``xtol``, ``ftol``, ``gtol``).
IK_SOLVER_TOLERANCE = 1e-10


@dataclass(frozen=True)
class KinematicCheck:
    """The outcome of :func:`kinematic_check`.

    Attributes:
        reachable: A collision-free configuration within the limits puts the end effector within the tolerance.
        best_distance: Smallest end-effector distance to the goal of the collision-free local solutions [m]
            (``inf`` if every solution collides).
        best_joints: (n,) that solution [rad] (None if every solution collides).
        colliding_within_tolerance: Local solutions within the tolerance that collide (the goal is
            in the workspace of the limits, but only through a collision).
        starts: Starts the search ran (fewer than :data:`IK_STARTS` once a solution was found).
        tolerance: The goal tolerance used [m].
    """

    reachable: bool
    best_distance: float
    best_joints: np.ndarray | None
    colliding_within_tolerance: int
    starts: int
    tolerance: float

    def describe(self) -> str:
        """The evidence in words (one line)."""
        if self.reachable:
            return f"an inverse-kinematics solution within the limits and clear of collisions is {self.best_distance:.3g} m from the goal"
        best = "none clear of collisions" if not math.isfinite(self.best_distance) else f"best {self.best_distance:.4g} m"
        text = (
            f"no joint configuration within the limits and clear of collisions puts the end effector within "
            f"{self.tolerance:g} m of the goal (bounded inverse kinematics from {self.starts} starts: {best})"
        )
        if self.colliding_within_tolerance:
            text += f"; {self.colliding_within_tolerance} solutions within the tolerance collide"
        return text


def kinematic_check(problem: Problem, seed: int, starts: int = IK_STARTS) -> KinematicCheck:
    """Search a configuration that puts the end effector at ``problem.goal`` (module docstring).

    Args:
        problem: The problem of the goal (goal, tolerance, start, arm, collision checker, planner options).
        seed: Seeds the random starts (a map uses the goal's planner seed).
        starts: Number of starts (the start configuration first), >= 1.

    Returns:
        The outcome, with the best distance as evidence.
    """
    rollout, goal, tolerance = problem.rollout, np.asarray(problem.goal, dtype=float), float(problem.tolerance)
    phi0 = np.asarray(problem.start, dtype=float)
    lower, upper = ik_bounds(problem.arm, phi0, problem.task.planner.limit_margin)
    upper = np.maximum(upper, lower)  # a joint whose range is narrower than twice the margin: held at one value
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x1C]))

    def residual(phi: np.ndarray) -> np.ndarray:
        return rollout.ee_and_base_in_world(phi)[0] - goal

    fixed = upper - lower <= 0
    free = ~fixed
    best_distance, best_joints, colliding, ran = math.inf, None, 0, 0
    for k in range(max(1, int(starts))):
        ran += 1
        phi = np.clip(phi0, lower, upper) if k == 0 else rng.uniform(lower, upper)
        if free.any():
            full = phi.copy()

            def res(x: np.ndarray) -> np.ndarray:
                full[free] = x
                return residual(full)

            def jac(x: np.ndarray) -> np.ndarray:
                full[free] = x
                return rollout.ee_jacobian(full)[:, free]

            solution = least_squares(
                res,
                phi[free],
                jac=jac,
                bounds=(lower[free], upper[free]),
                method="trf",
                xtol=IK_SOLVER_TOLERANCE,
                ftol=IK_SOLVER_TOLERANCE,
                gtol=IK_SOLVER_TOLERANCE,
                max_nfev=IK_MAX_EVALUATIONS,
            )
            phi[free] = np.clip(solution.x, lower[free], upper[free])
        distance = float(np.linalg.norm(residual(phi)))
        if problem.collides(phi):
            colliding += distance <= tolerance
            continue
        if distance < best_distance:
            best_distance, best_joints = distance, phi.copy()
        if distance <= tolerance:
            break
    return KinematicCheck(best_distance <= tolerance, best_distance, best_joints, colliding, ran, tolerance)
