"""Collision clearance as smooth constraints of the trajectory optimiser: spheres on the arm, boxes on the bus.

Every collision geometry of the model (the checker's, :mod:`hdc_pin.collision`)
is replaced by its axis-aligned bounding box in its own frame (coal's local
AABB), placed in its joint's frame. A box on the base (the bus) stays a box;
a box on a moving link is covered by spheres along its longest side
(centres evenly spaced, each sphere holding the box's cross-section over
its share of the length). For every pair the checker checks:

- a sphere ``(p, r)`` and a base box (centre ``c``, axes ``R``, half sides ``b``):
  ``(sum_i ((R^T (p - c))_i / (b_i + r + m))^8)^(1/8) >= 1``, a super-ellipsoid inside
  the box grown by ``r + m`` (its corners are rounded off: the measured
  clearance of the real geometry decides at the end);
- two spheres: ``|p_1 - p_2|^2 >= (r_1 + r_2 + m)^2``,

with ``m`` the margin [m]. The positions are the symbolic chain's
(:class:`hdc_pin.optimal.symbolic.SymbolicArm`, base frame: the base's
translation moves both sides alike).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..collision import CollisionChecker
from .symbolic import SymbolicArm

#: Exponent of the super-ellipsoid that stands for a box.
BOX_EXPONENT = 8
#: Most spheres on one geometry.
MAX_SPHERES = 3


@dataclass(frozen=True)
class Sphere:
    """A sphere fixed on joint ``joint``'s frame: centre (3,) there [m] and radius [m]."""

    joint: int
    centre: np.ndarray
    radius: float


@dataclass(frozen=True)
class Box:
    """A box fixed on joint ``joint``'s frame: centre (3,), axes (3, 3) there, half sides (3,) [m]."""

    joint: int
    centre: np.ndarray
    axes: np.ndarray
    half: np.ndarray


def _local_box(obj) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, axes and half sides of a geometry's local AABB, in its joint's frame."""
    obj.geometry.computeLocalAABB()
    aabb = obj.geometry.aabb_local
    lo, hi = np.array(aabb.min_), np.array(aabb.max_)
    M = obj.placement
    return M.rotation @ (0.5 * (lo + hi)) + M.translation, np.array(M.rotation), 0.5 * (hi - lo)


def _spheres(joint: int, centre: np.ndarray, axes: np.ndarray, half: np.ndarray) -> list[Sphere]:
    """Spheres covering a box: along its longest side, each holding the cross-section over its share."""
    long = int(np.argmax(half))
    others = [i for i in range(3) if i != long]
    cross = math.hypot(half[others[0]], half[others[1]])
    count = int(min(MAX_SPHERES, max(1, math.ceil(half[long] / max(cross, 1e-3)))))
    share = half[long] / count
    radius = math.hypot(cross, share)
    offsets = (np.arange(count) * 2 + 1 - count) * share
    return [Sphere(joint, centre + axes[:, long] * t, radius) for t in offsets]


@dataclass(frozen=True, eq=False)
class ClearanceRows:
    """The clearance constraints of the checker's pairs.

    Attributes:
        function: ``phi -> g`` (k,), each row ``>= 0`` when clear (module docstring).
        pairs: (k,) index of each row's pair in the checker's ``collisionPairs``.
    """

    function: ca.Function
    pairs: np.ndarray

    def __call__(self, phi):
        return self.function(phi)


def clearance_constraints(chain: SymbolicArm, checker: CollisionChecker, margin: float) -> ClearanceRows:
    """The clearance constraints of the checker's pairs (:class:`ClearanceRows`, module docstring)."""
    objects = checker.geometry.geometryObjects
    shapes: dict[int, list] = {}
    for index, obj in enumerate(objects):
        centre, axes, half = _local_box(obj)
        if obj.parentJoint <= 1:
            shapes[index] = [Box(obj.parentJoint, centre, axes, half)]
        else:
            shapes[index] = _spheres(obj.parentJoint, centre, axes, half)
    phi = chain.phi

    def point(joint: int, local: np.ndarray) -> ca.SX:
        return chain.positions[joint] + ca.mtimes(chain.rotations[joint], ca.DM(local))

    rows, owners = [], []
    for index, pair in enumerate(checker.geometry.collisionPairs):
        a, b = shapes[pair.first], shapes[pair.second]
        for sa in a:
            for sb in b:
                if isinstance(sa, Box) and isinstance(sb, Box):
                    continue  # two boxes on the base: they do not move
                if isinstance(sb, Box):
                    sa, sb = sb, sa
                if isinstance(sa, Box):
                    p = point(sb.joint, sb.centre)
                    box_centre = point(sa.joint, sa.centre)
                    axes = ca.mtimes(chain.rotations[sa.joint], ca.DM(sa.axes))
                    u = ca.mtimes(axes.T, p - box_centre) / ca.DM(sa.half + sb.radius + margin)
                    rows.append(ca.sum1(u**BOX_EXPONENT) ** (1.0 / BOX_EXPONENT) - 1.0)
                else:
                    d = point(sa.joint, sa.centre) - point(sb.joint, sb.centre)
                    rows.append(ca.sumsqr(d) - (sa.radius + sb.radius + margin) ** 2)
                owners.append(index)
    function = ca.Function("clearance", [phi], [ca.vertcat(*rows) if rows else ca.SX.zeros(0)], {"cse": True})
    return ClearanceRows(function, np.array(owners, dtype=int))
