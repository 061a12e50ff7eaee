"""What every rollout backend computes, and the data it returns.

A backend integrates primitive sequences ``(P, T)`` of one arm from one start
configuration (the paper's section IV, steps 1-7). Segment ``j`` actuates the
signed primitive ``P^j`` for ``T^j`` units of its parameter ``tau``, the
other joints locked:

    d phi^a / d tau = f(phi^a)          (primitives.make_rate_function)

In ``unit`` rate mode ``tau`` is the joint-space arc length [rad] and also
the time [s] (unit joint speed); in ``paper`` mode ``tau`` is time [s].

No base integration is needed: with zero linear momentum the system CoM
``c_0`` is fixed, and with the attitude held at identity

    r_b(phi)          = c_0 - (c - r_b)(phi)      base position, world frame
    p_ee,world(phi)   = c_0 + (p_ee - c)(phi)     end effector, world frame

where the bracketed vectors are computed with the base at the origin.

An optional smooth time scaling (``time_scaling="smooth"``) maps the time
``t`` of a segment of duration ``T`` to ``tau = T sigma(t/T)`` with the
quintic ``sigma(u) = 10u^3 - 15u^4 + 6u^5``: rest to rest at every switch,
the same curve (only the speed along it changes), so the path and its
reactionlessness are exactly those of the constant-speed rollout.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin

from ..model import FloatingArm
from ..options import RolloutOptions
from ..primitives import Primitive

#: Rollout fidelities: ``fine`` (plans, verify, figures) and ``fast`` (the planner's inner loop:
#: looser step options, dense samples interpolated between the integration nodes).
FIDELITIES = ("fine", "fast")

#: Peak of sigma'(u) for the quintic time scaling (at u = 1/2).
SMOOTH_PEAK_RATE = 1.875


@dataclass(frozen=True)
class Segment:
    """One slot of ``(P, T)``: a signed primitive number (0 = stay) and a duration [s]."""

    primitive: int
    duration: float


@dataclass(frozen=True, eq=False)
class RolloutEnd:
    """End state of a rollout, as the planner needs it.

    Attributes:
        joints: (n,) final joint values [rad].
        ee_world: (3,) final end-effector position, world frame [m].
        violation: Largest joint-limit excess over all integration nodes [rad] (0 inside).
        margin: Smallest distance to a joint limit over all nodes [rad] (< 0 outside).
        singular: Number of the primitive that became singular (path stopped there), else None.
        rate_evaluations: Number of calls of a rate function.
    """

    joints: np.ndarray
    ee_world: np.ndarray
    violation: float
    margin: float
    singular: int | None
    rate_evaluations: int


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Dense samples of the whole motion (the plan file's ``trajectory``).

    No joint moves more than ``sample_spacing`` between consecutive samples and
    every segment boundary is a sample. Where the joint velocity jumps (a
    switch at constant speed) the boundary is stored twice, at the same time
    and configuration: once with the velocity that ends a segment and once
    with the one that starts the next.

    Attributes:
        time: (N,) [s].
        joints: (N, n) [rad].
        joint_velocities: (N, n) [rad/s].
        base_position: (N, 3) world frame [m].
        base_orientation_xyzw: (N, 4) unit quaternions (identity: attitude held).
        end_effector: (N, 3) world frame [m].
        segment: (N,) index of the segment each sample belongs to.
        violation: Largest joint-limit excess over the samples [rad].
        margin: Smallest distance to a joint limit over the samples [rad].
        joint_accelerations: (N, n) [rad/s^2], or None: only a trajectory timed
            under limits (:mod:`hdc_pin.timing.retime`) has them.
    """

    time: np.ndarray
    joints: np.ndarray
    joint_velocities: np.ndarray
    base_position: np.ndarray
    base_orientation_xyzw: np.ndarray
    end_effector: np.ndarray
    segment: np.ndarray
    violation: float
    margin: float
    joint_accelerations: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class CurveScan:
    """Nodes along one primitive's curve (see :meth:`RolloutBackend.scan`).

    Attributes:
        tau: (K,) parameter of each node from the scan's start [rad or s].
        joints: (K, n) joint values [rad].
        ee_world: (K, 3) end effector, world frame [m].
        stop: Why the scan ended: ``"length"``, ``"limit"`` or ``"singular"``.
    """

    tau: np.ndarray
    joints: np.ndarray
    ee_world: np.ndarray
    stop: str


def trajectory_from_samples(
    rollout: RolloutBackend,
    time: Sequence[float],
    joints: Sequence[np.ndarray],
    velocities: Sequence[np.ndarray],
    segment: Sequence[int],
    accelerations: Sequence[np.ndarray] | None = None,
    orientations: np.ndarray | None = None,
) -> Trajectory:
    """A :class:`Trajectory` from its samples: end effector and base placed through the fixed CoM,
    attitude held, or turned by ``orientations`` ((N, 4) base quaternions xyzw, a manoeuvre's):
    then ``p_world = c_0 + R (p - c_0)`` for the positions the held attitude would give."""
    joint_array = np.array(joints)
    ee = np.empty((len(time), 3))
    base = np.empty((len(time), 3))
    for i, p in enumerate(joint_array):
        ee[i], base[i] = rollout.ee_and_base_in_world(p)
    quat = np.zeros((len(time), 4))
    quat[:, 3] = 1.0
    if orientations is not None:
        quat = np.array(orientations, dtype=float)
        c0 = rollout.com_world
        for i, xyzw in enumerate(quat):
            R = pin.Quaternion(xyzw).matrix()
            ee[i], base[i] = c0 + R @ (ee[i] - c0), c0 + R @ (base[i] - c0)
    margin = float(np.min(rollout.arm.limit_margin(joint_array)))
    return Trajectory(
        time=np.array(time),
        joints=joint_array,
        joint_velocities=np.array(velocities),
        base_position=base,
        base_orientation_xyzw=quat,
        end_effector=ee,
        segment=np.array(segment, dtype=int),
        violation=max(0.0, -margin),
        margin=margin,
        joint_accelerations=None if accelerations is None else np.array(accelerations),
    )


def smooth_profile(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quintic rest-to-rest ``sigma(u)`` and ``sigma'(u)`` for ``u`` in [0, 1]."""
    u = np.asarray(u, dtype=float)
    return u**3 * (10 - 15 * u + 6 * u**2), 30 * u**2 * (1 - u) ** 2


class RolloutBackend(Protocol):
    """The rollout of one arm from one start configuration.

    Attributes:
        arm: The floating arm.
        start: (n,) start joint values [rad].
        options: The rollout options.
        primitives: The arm's primitives, numbered from 1.
        com_world: (3,) the fixed system CoM ``c_0``, world frame [m].
        ee_start_world: (3,) end effector at the start, world frame [m].
    """

    arm: FloatingArm
    start: np.ndarray
    options: RolloutOptions
    primitives: tuple[Primitive, ...]
    com_world: np.ndarray
    ee_start_world: np.ndarray

    def primitive(self, signed_primitive: int) -> Primitive:
        """The primitive of a signed number ``+-i`` (raises ScenarioError out of range)."""
        ...

    def end_state(self, segments: Sequence[Segment], start: np.ndarray | None = None) -> RolloutEnd:
        """End point and joint-limit figures of ``segments`` from the start, or from joints ``start`` (limits at every node)."""
        ...

    def scan(self, phi: np.ndarray, signed_primitive: int, length: float, spacing: float | None = None) -> CurveScan:
        """Nodes every ``spacing`` [rad] (default ``options.step``) along one primitive's curve from ``phi``, up to ``length``.

        Stops before the first node outside the joint limits, or where the
        primitive becomes singular.
        """
        ...

    def trajectory(
        self, segments: Sequence[Segment], sample_spacing: float | None = None, start: np.ndarray | None = None
    ) -> Trajectory:
        """Dense samples of ``segments`` (at most ``sample_spacing``, default ``options.sample_spacing``),
        from the start or from joints ``start``."""
        ...

    def joint_path(
        self, segments: Sequence[Segment], sample_spacing: float | None = None, start: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Time (N,) [s] and joints (N, n) [rad] of the samples :meth:`trajectory` would give."""
        ...

    def curve_samples(self, phi: np.ndarray, signed_primitive: int, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joints (K, n) [rad] and rates ``d phi / d tau`` (K, n) at the non-decreasing parameter
        values ``tau`` (K,) along one primitive's curve from ``phi`` (the planning rollout's
        curve: the sample at ``tau[-1]`` is its end point). Any time law ``tau(t)`` evaluated
        here stays on the curve, hence reactionless (:mod:`hdc_pin.timing.retime`).

        Raises:
            SingularPrimitive: The primitive becomes singular before ``tau[-1]``.
        """
        ...

    def joint_rate(self, phi: np.ndarray, signed_primitive: int) -> np.ndarray:
        """(n,) joint rates of a signed primitive at ``phi`` [rad per unit of tau] (locked joints 0).

        Raises:
            SingularPrimitive: The primitive is singular at ``phi``.
        """
        ...

    def ee_jacobian(self, phi: np.ndarray) -> np.ndarray:
        """``J* = J_ee - J_com`` (3, n): end-effector velocity, world frame, per joint rate."""
        ...

    def ee_and_base_in_world(self, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End effector and base position in the world frame [m] at joints ``phi``."""
        ...
