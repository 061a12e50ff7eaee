"""Distances between the collision bodies of the satellite and the arm (coal, via Pinocchio).

Pairs checked: every pair of collision geometries of the URDF except

- those on the same body, and those on *adjacent* bodies, i.e. a body and
  its parent in the kinematic tree (the bus and the arm's first link, each
  link and the previous one). Fixed links are merged into their moving body
  by Pinocchio, so a fixed tool or flange counts as part of its link;
- those that cannot move relative to each other: no planned joint lies
  between them (gripper fingers locked on the hand, two bodies on the bus).
  Their distance is the same all along the path;
- those an SRDF's ``disable_collisions`` lists (the robot maker's pairs that
  cannot or may touch, e.g. the UR5's forearm and wrist links): a scenario's
  ``robot.srdf``, by default example-robot-data's SRDF of ``robot.arm``.

Two queries, both on coal's geometry (meshes as OBBRSS bounding-volume trees):

- :meth:`CollisionChecker.collides`: is any checked pair closer than a
  margin? A boolean query with coal's ``security_margin``; fast for small
  margins, the planner's constraint.
- :meth:`CollisionChecker.clearance`: the exact smallest distance, computed
  only for the pairs closer than ``below`` (screened by the boolean query
  first, because a mesh-mesh distance costs far more).
"""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import ModelError
from .model import FloatingArm

#: A path check looks at every this-many-th dense sample first (:meth:`CollisionChecker.first_colliding_sample`).
COARSE_STRIDE = 5


@dataclass(frozen=True)
class Clearance:
    """The smallest distance over the checked pairs at one configuration.

    Attributes:
        distance: Signed distance [m] (negative: penetration).
        pair: Names of the two geometries.
    """

    distance: float
    pair: tuple[str, str]


def read_disabled_pairs(srdf: Path) -> tuple[tuple[str, str], ...]:
    """The ``<disable_collisions link1= link2=/>`` pairs of an SRDF file, as link names.

    Raises:
        ModelError: The file is missing or is not XML.
    """
    try:
        root = ET.parse(srdf).getroot()
    except (OSError, ET.ParseError) as e:
        raise ModelError(str(srdf), f"cannot read the SRDF ({e})") from None
    pairs = []
    for element in root.iter("disable_collisions"):
        a, b = element.get("link1"), element.get("link2")
        if a and b:
            pairs.append((a, b))
    return tuple(pairs)


def _ancestors(model: pin.Model, joint: int) -> set[int]:
    """Joint ``joint`` and every joint above it, up to the universe (0, excluded)."""
    out = set()
    while joint > 0:
        out.add(joint)
        joint = model.parents[joint]
    return out


class CollisionChecker:
    """Collision queries between the checked pairs (see the module docstring).

    Args:
        arm: The floating arm; its URDF's ``<collision>`` elements are used.
        disabled: Pairs of link names never checked (an SRDF's
            ``disable_collisions``); names the model does not have are ignored.
    """

    def __init__(self, arm: FloatingArm, disabled: Sequence[tuple[str, str]] = ()) -> None:
        self.arm = arm
        model = arm.model
        source = str(arm.urdf_path) if arm.urdf_path is not None else f"the URDF of {arm.end_effector!r}'s robot"
        try:
            if arm.urdf_path is not None:  # mesh paths relative to the file's folder
                self.geometry = pin.buildGeomFromUrdf(
                    model, str(arm.urdf_path), pin.GeometryType.COLLISION, package_dirs=[str(arm.urdf_path.parent)]
                )
            else:  # a composed URDF: mesh paths are absolute
                self.geometry = pin.buildGeomFromUrdfString(model, arm.urdf_text, pin.GeometryType.COLLISION, package_dirs=[])
        except (ValueError, RuntimeError) as e:
            raise ModelError(source, f"cannot load the collision geometry ({str(e).splitlines()[0]})") from e
        planned = {model.getJointId(name) for name in arm.joint_names}
        skip = {frozenset(pair) for pair in disabled}
        objects = self.geometry.geometryObjects
        link = [model.frames[o.parentFrame].name for o in objects]
        chain = [_ancestors(model, o.parentJoint) for o in objects]
        for i in range(len(objects)):
            for j in range(i + 1, len(objects)):
                a, b = objects[i].parentJoint, objects[j].parentJoint
                if a == b or model.parents[a] == b or model.parents[b] == a:
                    continue
                if not (chain[i] ^ chain[j]) & planned:
                    continue  # rigidly attached to each other
                if frozenset((link[i], link[j])) in skip:
                    continue
                self.geometry.addCollisionPair(pin.CollisionPair(i, j))
        self.data = pin.GeometryData(self.geometry)
        self._model_data = model.createData()
        self._margin = None

    @property
    def pair_names(self) -> list[tuple[str, str]]:
        """The checked pairs, by geometry name."""
        objects = self.geometry.geometryObjects
        return [(objects[p.first].name, objects[p.second].name) for p in self.geometry.collisionPairs]

    def _set_margin(self, margin: float) -> None:
        if margin != self._margin:
            for request in self.data.collisionRequests:
                request.security_margin = margin
            self._margin = margin

    def collides(self, q: np.ndarray, margin: float = 0.0) -> bool:
        """True if some checked pair is closer than ``margin`` [m, >= 0] at configuration ``q``."""
        if not self.geometry.collisionPairs:
            return False
        self._set_margin(max(margin, 0.0))
        return bool(pin.computeCollisions(self.arm.model, self._model_data, self.geometry, self.data, q, True))

    def colliding_pairs(self, q: np.ndarray, margin: float = 0.0) -> list[int]:
        """Indices (in ``geometry.collisionPairs``) of every checked pair closer than ``margin`` [m, >= 0] at ``q``."""
        if not self.geometry.collisionPairs:
            return []
        self._set_margin(max(margin, 0.0))
        pin.computeCollisions(self.arm.model, self._model_data, self.geometry, self.data, q, False)
        return [k for k, result in enumerate(self.data.collisionResults) if result.isCollision()]

    def first_colliding_sample(self, joints: np.ndarray, margin: float = 0.0) -> int | None:
        """Index of a sample of a path ``joints`` (N, n planned joints) where some checked pair is
        closer than ``margin`` [m], or None if every sample is clear.

        Every :data:`COARSE_STRIDE`-th sample is checked first (most colliding paths show
        there, at a fraction of the cost), then the others; each sample once.
        """
        q = self.arm.q_reference.copy()
        count = len(joints)
        coarse = range(0, count, COARSE_STRIDE)
        rest = (k for k in range(count) if k % COARSE_STRIDE)
        for k in itertools.chain(coarse, rest):
            self.arm.configuration(joints[k], out=q)
            if self.collides(q, margin):
                return k
        return None

    def clearance(self, q: np.ndarray, body_joint: int | None = None, below: float = math.inf) -> Clearance | None:
        """Smallest distance over the checked pairs at ``q``, among those closer than ``below``.

        Args:
            q: Configuration.
            body_joint: Only the pairs with a geometry on this joint's body
                (1: the satellite bus), or None for all pairs.
            below: Only pairs closer than this [m] count (screened with the
                boolean query); ``inf`` computes every distance.

        Returns:
            The closest pair, or None if no pair counts.
        """
        if not self.geometry.collisionPairs:
            return None
        model, data, geometry, gdata = self.arm.model, self._model_data, self.geometry, self.data
        if math.isinf(below):
            pin.computeDistances(model, data, geometry, gdata, q)
            candidates = range(len(geometry.collisionPairs))
        else:
            self._set_margin(max(below, 0.0))  # coal takes no negative margin on meshes
            pin.computeCollisions(model, data, geometry, gdata, q, False)
            candidates = [k for k, r in enumerate(gdata.collisionResults) if r.isCollision()]
        objects = geometry.geometryObjects
        best = None
        for k in candidates:
            pair = geometry.collisionPairs[k]
            a, b = objects[pair.first], objects[pair.second]
            if body_joint is not None and body_joint not in (a.parentJoint, b.parentJoint):
                continue
            distance = float(
                gdata.distanceResults[k].min_distance if math.isinf(below) else pin.computeDistance(geometry, gdata, k).min_distance
            )
            if best is None or distance < best.distance:
                best = Clearance(distance, (a.name, b.name))
        return best
