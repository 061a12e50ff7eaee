"""Tests of hdc_pin.figures: the four PNGs of a planar and a UR5 plan, their data, and bad inputs."""

from __future__ import annotations

import json
import shutil
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from PIL import Image

from hdc_pin.exceptions import OutputError, PlanFileError, SingularPrimitive
from hdc_pin.model import is_planar_arm
from hdc_pin.planfile import load_plan
from hdc_pin.planfile.read import arm_of_plan, segment_spans
from hdc_pin.present.figures import FIGURE_NAMES, primitive_paths, write_figures
from hdc_pin.present.style import primitive_color
from hdc_pin.rollout import PathIntegrator

#: Smallest figure width [px]: readable labels at the default 150 dpi need at least this.
MIN_WIDTH = 800
#: A figure with axes, curves and labels inks well over this fraction of its pixels; a blank one 0.
MIN_INKED_FRACTION = 0.02




def _png_size(path: Path) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk, checking the signature, the IHDR CRC and the IEND chunk."""
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name}: not a PNG"
    length, kind = struct.unpack(">I4s", raw[8:16])
    assert kind == b"IHDR" and length == 13
    body = raw[16 : 16 + 13]
    (crc,) = struct.unpack(">I", raw[29:33])
    assert zlib.crc32(b"IHDR" + body) == crc, f"{path.name}: IHDR CRC mismatch"
    assert raw[-12:] == b"\x00\x00\x00\x00IEND\xaeB`\x82", f"{path.name}: truncated (no IEND)"
    width, height = struct.unpack(">II", body[:8])
    return width, height


def _check_figures(paths: list[Path], out_dir: Path) -> None:
    assert [p.name for p in paths] == list(FIGURE_NAMES)
    for path in paths:
        assert path.parent == out_dir and path.is_file()
        width, height = _png_size(path)
        assert width >= MIN_WIDTH and height >= 0.4 * MIN_WIDTH, (path.name, width, height)
        pixels = np.asarray(Image.open(path).convert("L"))
        assert pixels.shape == (height, width)
        inked = float(np.mean(pixels < 200))  # darker than light grey: lines, text, bands
        assert inked > MIN_INKED_FRACTION, (path.name, inked)
    assert not [p for p in out_dir.iterdir() if p.name.startswith(".")], "temporary files left behind"


def test_planar_figures(planar_plan, tmp_path):
    out = tmp_path / "figs" / "nested"  # created on demand
    _check_figures(write_figures(planar_plan, out), out)


def test_ur5_figures(ur5_plan, tmp_path):
    _check_figures(write_figures(load_plan(ur5_plan), tmp_path), tmp_path)


def test_figures_replace_existing_files(planar_plan, tmp_path):
    stale = tmp_path / FIGURE_NAMES[2]
    stale.write_bytes(b"old")
    write_figures(planar_plan, tmp_path, dpi=100)
    width, _ = _png_size(stale)
    assert width >= MIN_WIDTH  # 11 in at 100 dpi


def _first_move(path: np.ndarray, start: np.ndarray) -> np.ndarray:
    moved = np.linalg.norm(path - start, axis=1) > 0
    return path[np.argmax(moved)] - start


def test_primitive_paths_planar(planar_plan):
    """Every signed primitive's path starts at the end effector and moves it; none is singular here."""
    plan = load_plan(planar_plan)
    arm = arm_of_plan(plan)
    paths, skipped, duration = primitive_paths(plan, arm, 0.6)
    assert skipped == [] and sorted(paths) == [-3, -2, -1, 1, 2, 3]
    assert duration == pytest.approx(0.6)  # unit rate mode: duration = joint arc [rad]
    start = plan.end_effector_path[0]
    for p, ee in paths.items():
        # 1e-12 m: both are forward kinematics of the same start configuration.
        np.testing.assert_allclose(ee[0], start, atol=1e-12)
        # Opposite directions of one primitive leave the start the opposite way: the
        # first moves (0.01 rad; the start is stored twice, at rest and moving) are
        # antiparallel to within a few degrees (cos < -0.99, i.e. within 8 deg).
        if p > 0:
            a, b = (_first_move(paths[s], start) for s in (p, -p))
            assert np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)) < -0.99
        # 0.6 rad of joint arc with links of 1 m moves the end effector by 5 cm to 2 m.
        assert 0.05 < np.linalg.norm(ee[-1] - start) < 2.0


def test_singular_primitive_is_skipped(planar_plan, tmp_path, monkeypatch):
    """A primitive singular at the start is left out of Fig. 1 (and named) instead of failing."""
    original = PathIntegrator.trajectory

    def trajectory(self, segments):
        if abs(segments[0].primitive) == 2:
            raise SingularPrimitive(2, self.start)
        return original(self, segments)

    monkeypatch.setattr(PathIntegrator, "trajectory", trajectory)
    plan = load_plan(planar_plan)
    paths, skipped, _ = primitive_paths(plan, arm_of_plan(plan))
    assert skipped == [2, -2] and sorted(paths) == [-3, -1, 1, 3]
    assert len(write_figures(plan, tmp_path)) == 4


def test_segment_spans_follow_the_plan(planar_plan):
    plan = load_plan(planar_plan)
    spans = segment_spans(plan)
    assert [p for _, _, p in spans] == [1, -2, 3, -1, 2]
    ends = np.cumsum([1.2, 0.9, 1.5, 0.6, 1.0])
    # 1e-12 s: sums of five durations given to 2 decimals.
    np.testing.assert_allclose([t1 for _, t1, _ in spans], ends, atol=1e-12)
    np.testing.assert_allclose([t0 for t0, _, _ in spans], np.r_[0.0, ends[:-1]], atol=1e-12)
    assert plan.time[-1] == pytest.approx(ends[-1], abs=1e-12)


def test_planar_detection(planar_plan, ur5_plan):
    """The planar arm moves in its plane (one x-y panel); the UR5 does not."""
    for path, planar in ((planar_plan, True), (ur5_plan, False)):
        plan = load_plan(path)
        assert is_planar_arm(arm_of_plan(plan), plan.start) is planar
        if planar:  # and indeed its samples stay in one z plane
            assert np.ptp(np.vstack([plan.end_effector_path, plan.base_position])[:, 2]) <= 1e-12


def test_primitive_colours_are_distinct():
    colours = [primitive_color(p) for p in range(-15, 16)]
    assert len(set(colours)) == len(colours)
    assert all(0.0 <= c <= 1.0 for rgb in colours for c in rgb)


def test_missing_and_corrupt_plans(planar_plan, tmp_path):
    out = tmp_path / "out"
    missing = tmp_path / "nope.json"
    with pytest.raises(PlanFileError, match="nope.json"):
        write_figures(missing, out)
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text(planar_plan.read_text()[:500])
    with pytest.raises(PlanFileError, match="corrupt.json.*not valid JSON"):
        write_figures(corrupt, out)
    assert not out.exists()  # nothing written for a bad plan


def test_plan_whose_urdf_is_gone(planar_plan, tmp_path):
    urdf = tmp_path / "robot.urdf"
    shutil.copy(ROOT / "models" / "planar3_satellite.urdf", urdf)
    doc = json.loads(planar_plan.read_text())
    doc["robot"]["urdf"] = "robot.urdf"
    plan_path = tmp_path / "plan.json"
    plan_path.write_text(json.dumps(doc))
    plan = load_plan(plan_path)  # loads while the URDF is there
    urdf.unlink()
    for source in (plan_path, plan):
        with pytest.raises(PlanFileError, match="plan.json.*robot.urdf"):
            write_figures(source, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_output_folder_that_is_a_file(planar_plan, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="file"):
        write_figures(planar_plan, blocker / "figs")


def test_malformed_rollout_block(planar_plan, tmp_path):
    doc = json.loads(planar_plan.read_text())
    doc["robot"]["urdf"] = str(load_plan(planar_plan).urdf_path)
    doc["rollout"]["step"] = "fast"
    bad = tmp_path / "plan.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(PlanFileError, match="rollout"):
        write_figures(bad, tmp_path / "out")


def test_long_plan_figures_stay_readable(tmp_path):
    """A plan of 200 segments: bands without per-segment labels, a title that says how many."""
    from conftest import PAPER_SCENARIO, simulate_plan

    from hdc_pin.present.figures import MAX_LABELLED_SEGMENTS, write_figures

    segments = ",".join(f"{(k % 3) + 1 if k % 2 else -((k % 3) + 1)}:0.3" for k in range(200))
    plan = simulate_plan(PAPER_SCENARIO, segments, tmp_path / "long.json")
    paths = write_figures(plan, tmp_path / "figures")
    assert len(paths) == 4 and all(p.stat().st_size > 10_000 for p in paths)
    from matplotlib.figure import Figure

    from hdc_pin.planfile.read import segment_spans
    from hdc_pin.present.figures import MAX_MARKED_SWITCHES, draw_segment_bands

    spans = segment_spans(load_plan(plan))
    assert len(spans) == 200 > MAX_MARKED_SWITCHES > MAX_LABELLED_SEGMENTS
    ax = Figure().subplots()
    draw_segment_bands(ax, spans, labels=True)
    assert len(ax.patches) == 200 and not ax.texts and not ax.lines  # bands only
    ax = Figure().subplots()
    draw_segment_bands(ax, spans[:10], labels=True)
    assert len(ax.texts) == 10 and len(ax.lines) == 9  # a label per segment, a line per switch
