"""A proof that a goal is outside the arm's kinematic workspace: branch and bound over the box of the limits.

:mod:`.kinematic`'s multi-start search finds configurations; it cannot show
that none exists. This module can: it covers the box of the joint limits (the
planner's margin kept, as the search's bounds) with sub-boxes and discards a
box only when a *rigorous* lower bound on ``|p(phi) - g|`` over the whole box
exceeds the tolerance. When no box is left, no configuration within the
limits puts the end effector within the tolerance of ``g``, whatever the
collisions (they can only remove configurations), so the goal is proven
kinematically unreachable.

The bounds. With zero momentum and the attitude held, the end effector in the
world frame is ``p(phi) = c_0 + (p_ee - c)(phi)`` (:mod:`.kinematic`), with
``c = sum_b (m_b / M) x_b`` over the bodies. Rotating revolute joint ``j`` by
``delta`` moves every point ``x`` outboard of it along an arc of radius at
most ``|x - a_j|`` (``a_j``: the joint's origin, on its axis), and the
triangle inequality along the chain bounds that distance by the *chain
length* ``d(j -> x)``: the sum of the joint placements' translations from
``j`` out to ``x``'s body plus ``x``'s offset in that body (a constant of the
model, whatever the configuration). Hence, for every ``phi`` [m/rad]::

    |dp/dphi_j|              <= L_j  = d(j -> ee) + sum_{b outboard j} (m_b / M) d(j -> com_b)
    |d2p/dphi_j dphi_k|      <= M_jk = d(o -> ee) + sum_{b outboard o} (m_b / M) d(o -> com_b)

where ``o`` is the outer of ``j`` and ``k`` when one is outboard of the other
(``d/dphi_j [w_k x (x - a_k)] = w_j x (w_k x (x - a_k))``, of length at most
``|x - a_k|``), and ``M_jk = 0`` when neither is (no body moves with both);
the end-effector term counts only when the end effector is outboard.

For a box of centre ``c`` and half widths ``h``, with ``e = |g - p(c)|`` and
``u = (g - p(c)) / e``, every ``phi`` in the box has (the mean value theorem,
then Taylor's with the second-order remainder along ``u``)::

    |p(phi) - g| >= e - sum_j L_j h_j
    |p(phi) - g| >= u . (g - p(phi)) >= e - sum_j |u . J*_j(c)| h_j - 1/2 sum_jk M_jk h_j h_k

The second bound is the sharp one near the workspace's boundary, where ``u``
is nearly normal to the reachable directions. A box whose larger bound,
less :data:`ROUNDING_SLACK` for the floating-point error of the kinematics,
exceeds the tolerance is discarded; any other box is halved across the joint
of the largest ``L_j h_j``. A box centre within the tolerance is a witness
that the goal is in the workspace of the limits (then only collisions can
make it unreachable, and the search's classification stands unproven).

Only revolute joints have these bounds (a prismatic joint's chain length
depends on its travel); an arm with a planned prismatic joint gets no proof.
A joint whose range exceeds a turn is searched over one turn from its lower
limit (``p`` is ``2 pi`` periodic in it). The cost grows as ``(range /
h)^(n - 3)`` near the boundary and as ``1 / distance`` to it: the paper
arm's map goals took at most 24219 boxes (0.7 s, 4.9 mm out of reach), a
goal 1.2 mm out 63727 (2.3 s); on the UR5, goals 0.1-0.4 m outside the
workspace were still unproven after 200000 boxes (5-7 s each). The budget
(:data:`PROOF_BOXES`) is therefore 200000, after which it stops unproven.
Interval arithmetic on the chain would be the next step for 6- and 7-joint
arms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..problem import Problem
from ..search.ik import ik_bounds

#: Box evaluations after which the proof stops unproven (each is one forward kinematics with its Jacobian).
PROOF_BOXES = 200_000
#: Allowance for the floating-point error of the kinematics in the bound [m] (it is ~1e-15 m per metre of arm).
ROUNDING_SLACK = 1e-9
#: Pinocchio's revolute joint models (short names), the joints the bounds hold for.
REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
            "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned")


@dataclass(frozen=True)
class UnreachabilityProof:
    """The outcome of :func:`prove_unreachable`.

    Attributes:
        proven: Every configuration within the bounds is farther than the tolerance from the goal.
        boxes: Box evaluations spent.
        closest: Smallest end-effector distance to the goal at an evaluated box centre [m].
        witness: (n,) a box centre within the tolerance [rad] (the goal is in the workspace of the limits), or None.
        why_not: Why no proof was attempted or finished (None when proven).
    """

    proven: bool
    boxes: int
    closest: float
    witness: np.ndarray | None = None
    why_not: str | None = None

    def describe(self) -> str:
        """The outcome in words (one line)."""
        if self.proven:
            return (f"proven by branch and bound over the box of the limits ({self.boxes} boxes, "
                    f"closest box centre {self.closest:.4g} m from the goal)")
        return f"not proven: {self.why_not}"


def chain_bounds(arm) -> tuple[np.ndarray, np.ndarray]:
    """The derivative bounds ``L`` (n,) [m/rad] and ``M`` (n, n) [m/rad^2] of the module docstring.

    Raises:
        ValueError: A planned joint is not revolute (the bounds do not hold).
    """
    model = arm.model
    ids = [model.getJointId(name) for name in arm.joint_names]
    for name, jid in zip(arm.joint_names, ids):
        if model.joints[jid].shortname() not in REVOLUTE:
            raise ValueError(f"joint {name!r} is {model.joints[jid].shortname()}, not revolute")
    total_mass = sum(model.inertias[b].mass for b in range(1, model.njoints))
    ee_joint = model.frames[arm.ee_frame_id].parentJoint
    ee_offset = float(np.linalg.norm(model.frames[arm.ee_frame_id].placement.translation))

    def chain(outer: int, body: int, offset: float) -> float:
        """``d(outer -> x)`` for a point ``offset`` [m] from the origin of joint ``body``'s frame, outboard of ``outer``."""
        length, joint = offset, body
        while joint != outer:
            length += float(np.linalg.norm(model.jointPlacements[joint].translation))
            joint = model.parents[joint]
        return length

    def outboard(joint: int, of: int) -> bool:
        return joint in model.subtrees[of]

    def bound(outer: int) -> float:
        value = chain(outer, ee_joint, ee_offset) if outboard(ee_joint, outer) else 0.0
        for body in model.subtrees[outer]:
            inertia = model.inertias[body]
            value += inertia.mass / total_mass * chain(outer, body, float(np.linalg.norm(inertia.lever)))
        return value

    n = len(ids)
    of_joint = [bound(jid) for jid in ids]  # the bound of each joint as the outer one
    M = np.zeros((n, n))
    for a in range(n):
        for b in range(n):
            if outboard(ids[b], ids[a]):
                M[a, b] = of_joint[b]
            elif outboard(ids[a], ids[b]):
                M[a, b] = of_joint[a]
    return np.array(of_joint), M


def prove_unreachable(problem: Problem, max_boxes: int = PROOF_BOXES) -> UnreachabilityProof:
    """Prove that no configuration within the limits (less the planner's margin) puts the end effector
    within ``problem.tolerance`` of ``problem.goal`` (module docstring).

    Args:
        problem: The problem of the goal (arm, start, goal, tolerance, planner margin).
        max_boxes: Box evaluations after which the proof stops unproven.

    Returns:
        The outcome: proven, or why not (a witness, the budget, a joint the bounds do not cover).
    """
    arm, rollout = problem.arm, problem.rollout
    goal, tolerance = np.asarray(problem.goal, dtype=float), float(problem.tolerance)
    try:
        L, M = chain_bounds(arm)
    except ValueError as e:
        return UnreachabilityProof(False, 0, float("inf"), why_not=f"the bounds need revolute joints ({e})")
    lower, upper = ik_bounds(arm, np.asarray(problem.start, dtype=float), problem.task.planner.limit_margin)
    upper = np.minimum(np.maximum(upper, lower), lower + 2 * np.pi)  # p is 2 pi periodic in a revolute joint
    boxes = [((lower + upper) / 2, (upper - lower) / 2)]
    spent, closest = 0, float("inf")
    while boxes:
        if spent >= max_boxes:
            return UnreachabilityProof(False, spent, closest, why_not=f"{len(boxes)} boxes left after the budget of {max_boxes}")
        centre, half = boxes.pop()
        spent += 1
        offset = goal - rollout.ee_and_base_in_world(centre)[0]
        e = float(np.linalg.norm(offset))
        closest = min(closest, e)
        if e <= tolerance:
            return UnreachabilityProof(False, spent, closest, witness=centre,
                                       why_not=f"a configuration within the limits is {e:.3g} m from the goal")
        if e - float(L @ half) - ROUNDING_SLACK > tolerance:
            continue
        along = np.abs(offset / e @ rollout.ee_jacobian(centre))
        if e - float(along @ half) - 0.5 * float(half @ M @ half) - ROUNDING_SLACK > tolerance:
            continue
        j = int(np.argmax(L * half))
        step = np.zeros_like(half)
        step[j] = half[j] / 2
        half = half.copy()
        half[j] /= 2
        boxes += [(centre - step, half), (centre + step, half)]
    return UnreachabilityProof(True, spent, closest)
