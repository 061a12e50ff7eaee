"""Shared fixtures: the paper's planar arm and a UR5 on a satellite."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from hdc_pin.compose import example_robot_urdf, mount_arm_on_box
from hdc_pin.model import FloatingArm, load_floating_arm
from hdc_pin.rollout import Segment

ROOT = Path(__file__).resolve().parent.parent
PLANAR_URDF = ROOT / "models" / "planar3_satellite.urdf"
PAPER_SCENARIO = ROOT / "scenarios" / "paper_planar3.toml"
PAPER_START = np.radians([15.0, 15.0, -25.0])
#: UR5 on a 500 kg, 1.2 m cube satellite, mounted on its top face, and a start away from singularities.
UR5_BASE = {"mass": 500.0, "size": (1.2, 1.2, 1.2), "mount_xyz": (0.0, 0.0, 0.6)}
UR5_START = (0.3, -1.0, 1.2, -0.5, 0.8, 0.3)


#: Rollout sequences of the planar arm and the UR5, with a stop and both signs.
PLANAR_SEQUENCE = [Segment(1, 0.8), Segment(-2, 0.6), Segment(0, 2.0), Segment(3, 1.1), Segment(-1, 0.5)]
UR5_SEQUENCE = [Segment(1, 0.4), Segment(-5, 0.3), Segment(9, 0.4), Segment(0, 1.0), Segment(-14, 0.3)]


@pytest.fixture(scope="session", autouse=True)
def urdf_check_cache(tmp_path_factory) -> Path:
    """The tests' own URDF-check cache (never the user's ~/.cache); subprocesses inherit it."""
    folder = tmp_path_factory.mktemp("hdc-pin-cache")
    os.environ["HDC_PIN_CACHE_DIR"] = str(folder)
    return folder


@pytest.fixture(params=["planar", "ur5"])
def case(request, planar_arm, ur5_arm, ur5_start):
    """(arm, start, sequence) of the planar arm and of the UR5."""
    if request.param == "planar":
        return planar_arm, PAPER_START, PLANAR_SEQUENCE
    return ur5_arm, ur5_start, UR5_SEQUENCE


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


KINOVA_START = np.array([1.5707, 2.618, 4.7124, 3.1415, 2.618, 0.0])  # "arm_up", joint 3 within [19, 341] deg


@pytest.fixture(scope="session")
def kinova_arm(tmp_path_factory) -> FloatingArm:
    """Kinova Jaco 2 on a 200 kg satellite: joints 1, 4 and 6 are continuous (nq = 2)."""
    folder = tmp_path_factory.mktemp("kinova")
    urdf = mount_arm_on_box(
        example_robot_urdf("kinova"), folder / "kinova_satellite.urdf", mass=200.0, size=(0.8, 0.8, 0.8), mount_xyz=(0.0, 0.0, 0.4)
    )
    return load_floating_arm(urdf, "j2s6s200_end_effector", "xyz")


PLANAR_SEGMENTS = "1:1.2,-2:0.9,3:1.5,-1:0.6,2:1.0"


def simulate_plan(scenario: Path, segments: str, out: Path) -> Path:
    """``hdc-pin simulate`` a sequence into ``out`` (asserting success)."""
    from hdc_pin.cli import main

    assert main(["simulate", str(scenario), "--segments", segments, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def planar_plan(tmp_path_factory) -> Path:
    """A simulated plan of the paper's planar arm (five segments)."""
    return simulate_plan(PAPER_SCENARIO, PLANAR_SEGMENTS, tmp_path_factory.mktemp("planar") / "plan.json")


@pytest.fixture(scope="session")
def ur5_plan(tmp_path_factory) -> Path:
    """A simulated plan of the UR5 on a satellite (two segments, meshes included)."""
    return simulate_plan(ROOT / "scenarios" / "ur5_satellite.toml", "1:0.3,-4:0.3", tmp_path_factory.mktemp("ur5") / "plan.json")


def scenario_variant(tmp_path: Path, source: Path, **replace: str) -> Path:
    """A copy of a scenario in ``tmp_path``: model paths made absolute, text replaced (old=new)."""
    text = source.read_text().replace('"../models/', f'"{ROOT / "models"}/')
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def exit_2_each(capfd, prefix: list, cases: list[tuple[list, str]], folder: Path | None = None) -> None:
    """:func:`exit_2` for ``prefix + extra`` of every ``(extra, message)`` in ``cases``."""
    for extra, message in cases:
        exit_2(capfd, [*prefix, *extra], message, folder)


def shows_goal(plan: Path, folder: Path, figure: str, count: int, legend: str) -> None:
    """``figures`` writes ``count`` PNGs, ``figure`` among them, and the ``replay --html`` legend names ``legend``."""
    from hdc_pin.cli import main

    figures = folder / "figures"
    assert main(["figures", str(plan), "--out-dir", str(figures)]) == 0
    assert (figures / figure).stat().st_size > 10000 and len(list(figures.glob("*.png"))) == count
    html = folder / "replay.html"
    assert main(["replay", str(plan), "--html", str(html)]) == 0
    assert legend in html.read_text()


def verify_report(capsys, argv: list[str], code: int) -> dict:
    """``hdc-pin verify ARGV`` exits ``code``; its JSON report."""
    from hdc_pin.cli import main

    capsys.readouterr()
    assert main(["verify", *[str(a) for a in argv]]) == code
    return json.loads(capsys.readouterr().out)


def snapshot(folder: Path) -> dict:
    """Every file and folder under ``folder`` with its bytes: what a refused command must leave as it was."""
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in sorted(folder.rglob("*"))}


def exit_2(capfd, argv: list[str], message: str, folder: Path | None = None) -> str:
    """``hdc-pin`` ``main(argv)`` exits 2 with one line naming the problem, and ``folder`` is left as it was."""
    from hdc_pin.cli import main

    before = snapshot(folder) if folder is not None else None
    capfd.readouterr()
    assert main([str(a) for a in argv]) == 2
    captured = capfd.readouterr()  # file-descriptor level: C++ output (urdfdom) would show here
    err = captured.err
    assert err.count("\n") == 1 and err.startswith("hdc-pin: error: ") and "Traceback" not in err, err
    assert message in err, err
    if folder is not None:
        assert snapshot(folder) == before
    return err


def edited_plan(source: Path, folder: Path, edit, name: str = "edited.json") -> Path:
    """A copy of a plan in ``folder`` (its URDF path made absolute), edited by ``edit(doc)``."""
    doc = json.loads(source.read_text())
    doc["robot"]["urdf"] = str((source.parent / doc["robot"]["urdf"]).resolve())
    edit(doc)
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def signal_mid_map(command: list[str], out: Path, sig: int = signal.SIGINT, wait: float = 120.0, before=None):
    """Run ``command`` (a ``reach`` into ``out``), send ``sig`` once two goals are done; returns
    ``(returncode, stderr, before(process))`` (``before`` runs just before the signal)."""
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    try:
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and len(list((out / "goals").glob("*.json"))) < 2:
            assert process.poll() is None, process.communicate()
            time.sleep(0.02)
        seen = before(process) if before is not None else None
        process.send_signal(sig)
        _, err = process.communicate(timeout=wait)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
    return process.returncode, err, seen
