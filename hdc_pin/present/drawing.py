"""What the figures draw of one configuration: line segments through the joint origins and the bus outline."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..model import FloatingArm


@dataclass(frozen=True)
class ArmDrawing:
    """What the figures draw of one configuration, world frame [m].

    Attributes:
        links: (k, 2, 3) segments between joint origins (and to the end effector).
        joints: (m, 3) joint origins of the arm.
        base_origin: (3,) base frame origin.
        base_outline: (8, 3) corners of the base's box visual, or None.
        end_effector: (3,) end-effector position.
    """

    links: np.ndarray
    joints: np.ndarray
    base_origin: np.ndarray
    base_outline: np.ndarray | None
    end_effector: np.ndarray


def _floats(element: ET.Element | None, attribute: str, default: str) -> np.ndarray:
    text = default if element is None else element.get(attribute, default)
    return np.array([float(v) for v in text.split()])


def _base_boxes(arm: FloatingArm) -> list[tuple[pin.SE3, np.ndarray]]:
    """Box visuals of the base link from the URDF: (placement in the base frame, size)."""
    model = arm.model
    body = next((f for f in model.frames if f.parentJoint == 1 and f.type == pin.FrameType.BODY), None)
    if body is None:
        return []
    try:
        root = ET.fromstring(arm.urdf_text)
    except ET.ParseError:
        return []
    boxes = []
    for link in root.findall("link"):
        if link.get("name") != body.name:
            continue
        for visual in link.findall("visual"):
            box = visual.find("geometry/box")
            if box is None:
                continue
            origin = visual.find("origin")
            try:
                size = _floats(box, "size", "")
                xyz = _floats(origin, "xyz", "0 0 0")
                rpy = _floats(origin, "rpy", "0 0 0")
            except ValueError:
                continue
            if size.shape == (3,) and xyz.shape == (3,) and rpy.shape == (3,):
                boxes.append((body.placement * pin.SE3(pin.rpy.rpyToMatrix(rpy), xyz), size))
    return boxes


class ArmGeometry:
    """Forward kinematics of the plan's model for drawing."""

    def __init__(self, arm: FloatingArm) -> None:
        self.arm = arm
        self.data = arm.create_data()
        self.boxes = _base_boxes(arm)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        self._corners = corners * 0.5

    def draw(self, phi: np.ndarray, base_position: np.ndarray, base_xyzw: np.ndarray) -> ArmDrawing:
        """The drawing of joints ``phi`` with the base at the given pose (world frame)."""
        arm, model, data = self.arm, self.arm.model, self.data
        pin.forwardKinematics(model, data, arm.configuration_with_base(phi, base_position, base_xyzw))
        pin.updateFramePlacements(model, data)
        origins = [data.oMi[j].translation.copy() for j in range(model.njoints)]
        links = [(origins[model.parents[j]], origins[j]) for j in range(2, model.njoints)]
        ee_frame = model.frames[arm.ee_frame_id]
        ee = data.oMf[arm.ee_frame_id].translation.copy()
        links.append((origins[ee_frame.parentJoint], ee))
        outline = None
        if self.boxes:
            placement, size = self.boxes[0]
            M = data.oMi[1] * placement
            outline = (M.rotation @ (self._corners * size).T).T + M.translation
        return ArmDrawing(
            links=np.array(links),
            joints=np.array(origins[2:]),
            base_origin=origins[1],
            base_outline=outline,
            end_effector=ee,
        )
