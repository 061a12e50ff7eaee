"""Distances between the collision bodies of the satellite and the arm (coal, via Pinocchio).

Pairs checked: every pair of collision geometries of the URDF except those
on the same body and those on *adjacent* bodies, i.e. a body and its parent
in the kinematic tree (the bus and the arm's first link, each link and the
previous one). Fixed links are merged into their moving body by Pinocchio,
so a fixed tool or flange counts as part of its link.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .exceptions import ModelError
from .model import FloatingArm


@dataclass(frozen=True)
class Clearance:
    """The smallest distance over the checked pairs at one configuration.

    Attributes:
        distance: Signed distance [m] (negative: penetration).
        pair: Names of the two geometries.
    """

    distance: float
    pair: tuple[str, str]


class CollisionChecker:
    """Minimum distance between non-adjacent collision bodies.

    Args:
        arm: The floating arm; its URDF's ``<collision>`` elements are used.
    """

    def __init__(self, arm: FloatingArm) -> None:
        self.arm = arm
        model = arm.model
        folder = str(arm.urdf_path.parent)
        try:
            self.geometry = pin.buildGeomFromUrdf(
                model, str(arm.urdf_path), pin.GeometryType.COLLISION, package_dirs=[folder]
            )
        except (ValueError, RuntimeError) as e:
            raise ModelError(str(arm.urdf_path), f"cannot load the collision geometry ({str(e).splitlines()[0]})") from e
        objects = self.geometry.geometryObjects
        for i in range(len(objects)):
            for j in range(i + 1, len(objects)):
                a, b = objects[i].parentJoint, objects[j].parentJoint
                if a == b or model.parents[a] == b or model.parents[b] == a:
                    continue
                self.geometry.addCollisionPair(pin.CollisionPair(i, j))
        self.data = pin.GeometryData(self.geometry)
        self._model_data = model.createData()

    @property
    def pair_names(self) -> list[tuple[str, str]]:
        """The checked pairs, by geometry name."""
        objects = self.geometry.geometryObjects
        return [(objects[p.first].name, objects[p.second].name) for p in self.geometry.collisionPairs]

    def clearance(self, q: np.ndarray, body_joint: int | None = None) -> Clearance | None:
        """Smallest distance over the checked pairs at ``q`` (None if there are none).

        Args:
            q: Configuration.
            body_joint: Only the pairs with a geometry on this joint's body
                (1: the satellite bus), or None for all pairs.
        """
        if not self.geometry.collisionPairs:
            return None
        pin.computeDistances(self.arm.model, self._model_data, self.geometry, self.data, q)
        objects = self.geometry.geometryObjects
        best = None
        for pair, result in zip(self.geometry.collisionPairs, self.data.distanceResults):
            a, b = objects[pair.first], objects[pair.second]
            if body_joint is not None and body_joint not in (a.parentJoint, b.parentJoint):
                continue
            if best is None or result.min_distance < best.distance:
                best = Clearance(float(result.min_distance), (a.name, b.name))
        return best
