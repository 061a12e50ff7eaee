"""Shared fixtures: the paper's planar arm and a UR5 on a satellite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hdc_pin.bench import UR5_BASE, UR5_START
from hdc_pin.compose import example_robot_urdf, mount_arm_on_box
from hdc_pin.model import FloatingArm, load_floating_arm

ROOT = Path(__file__).resolve().parent.parent
PLANAR_URDF = ROOT / "models" / "planar3_satellite.urdf"
PAPER_SCENARIO = ROOT / "scenarios" / "paper_planar3.toml"
PAPER_START = np.radians([15.0, 15.0, -25.0])


@pytest.fixture(scope="session")
def planar_arm() -> FloatingArm:
    return load_floating_arm(PLANAR_URDF, "ee", "z")


@pytest.fixture(scope="session")
def ur5_urdf(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("ur5")
    return mount_arm_on_box(example_robot_urdf("ur5"), folder / "ur5_satellite.urdf", **UR5_BASE)


@pytest.fixture(scope="session")
def ur5_arm(ur5_urdf) -> FloatingArm:
    return load_floating_arm(ur5_urdf, "tool0", "xyz")


@pytest.fixture(scope="session")
def ur5_start() -> np.ndarray:
    return np.array(UR5_START)
