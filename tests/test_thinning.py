"""Issue 22, item 4: the HTML replay thins the keyframes and path points that interpolation reproduces."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import exit_2

from hdc_pin.cli import main
from hdc_pin.present.thinning import POSITION_FRACTION, QUATERNION_TOLERANCE, arc_parameter, interpolation_error, keep_indices


def test_every_dropped_sample_is_within_the_tolerance():
    rng = np.random.default_rng(1)
    u = np.sort(rng.uniform(0, 10, 2000))
    values = np.column_stack([np.sin(u), np.where(u < 5, 0.3 * u, 1.5), 1e-3 * rng.normal(size=u.size)])
    tolerance = np.array([1e-4, 1e-4, 5e-3])
    kept = keep_indices(u, values, tolerance, fixed=[700])
    assert kept[0] == 0 and kept[-1] == u.size - 1 and 700 in kept
    assert np.all(interpolation_error(u, values, kept) <= tolerance)
    assert kept.size < u.size / 4  # smooth and straight stretches need few samples
    tight = keep_indices(u, values, 1e-12)
    assert tight.size > 0.9 * u.size  # a tolerance below the noise keeps (almost) everything


def test_a_straight_path_keeps_its_ends_only():
    points = np.linspace([0.0, 0.0, 0.0], [1.0, 2.0, 3.0], 500)
    assert keep_indices(arc_parameter(points), points, 1e-9).tolist() == [0, 499]
    assert keep_indices(np.arange(2), points[:2], 1e-9).tolist() == [0, 1]


def _commands(page: Path) -> list[dict]:
    import umsgpack

    text = page.read_text()
    start = text.index("var commands = [")
    return [umsgpack.unpackb(base64.b64decode(c)) for c in re.findall(r'"([A-Za-z0-9+/=]+)"', text[start : text.index("];", start)])]


def _tracks(page: Path) -> dict:
    (animation,) = [c for c in _commands(page) if c["type"] == "set_animation"]
    out = {}
    for clip in animation["animations"]:
        for track in clip["clip"]["tracks"]:
            keys = track["keys"]
            out[(clip["path"], track["name"])] = (np.array([k["time"] for k in keys]), np.array([k["value"] for k in keys]))
    return out


def _path_vertices(page: Path) -> np.ndarray:
    (path,) = [c for c in _commands(page) if c["type"] == "set_object" and c["path"].endswith("end_effector_path")]
    array = path["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    return np.frombuffer(array.data if hasattr(array, "data") else array, dtype=np.float32).reshape(-1, 3)


def test_the_thinned_replay_shows_the_same_motion(tmp_path, ur5_plan):
    full, thin = tmp_path / "full.html", tmp_path / "thin.html"
    assert main(["replay", str(ur5_plan), "--html", str(full), "--no-thinning"]) == 0
    assert main(["replay", str(ur5_plan), "--html", str(thin)]) == 0
    assert thin.stat().st_size < full.stat().st_size
    a, b = _tracks(full), _tracks(thin)
    assert a.keys() == b.keys()
    from hdc_pin.planfile.format import load_plan
    from hdc_pin.present.scene import build_scene, recording_visualizer

    radius = build_scene(recording_visualizer()[0], load_plan(ur5_plan)).radius
    for key, (times, values) in a.items():
        kept_times, kept_values = b[key]
        assert kept_times[0] == times[0] and kept_times[-1] == times[-1] and len(kept_times) <= len(times)
        rebuilt = np.column_stack([np.interp(times, kept_times, kept_values[:, j]) for j in range(values.shape[1])])
        error = np.max(np.abs(rebuilt - values))
        if key[1].endswith("quaternion"):
            assert error <= QUATERNION_TOLERANCE + 1e-12, key
        else:
            assert error <= POSITION_FRACTION * radius + 1e-12, key
    assert sum(len(t) for t, _ in b.values()) < sum(len(t) for t, _ in a.values())
    full_path, thin_path = _path_vertices(full), _path_vertices(thin)
    assert len(thin_path) < len(full_path)


def test_max_frames_bounds_the_keyframes(tmp_path, ur5_plan, capfd):
    page = tmp_path / "few.html"
    assert main(["replay", str(ur5_plan), "--html", str(page), "--max-frames", "5", "--no-thinning"]) == 0
    assert {len(t) for t, _ in _tracks(page).values()} == {5}
    for bad in ("1", "0", "100001"):
        exit_2(capfd, ["replay", ur5_plan, "--html", tmp_path / "x.html", "--max-frames", bad], "--max-frames", tmp_path)


def test_the_command_line_default_is_the_scene_default():
    from hdc_pin.cli.check import MAX_FRAMES
    from hdc_pin.present.scene import MAX_FRAMES as SCENE_MAX_FRAMES

    assert MAX_FRAMES == SCENE_MAX_FRAMES


@pytest.mark.parametrize("thin", [True, False])
def test_switches_keep_their_colours(tmp_path, planar_plan, thin):
    """Every primitive switch of the path is a vertex, so no segment takes another primitive's colour."""
    page = tmp_path / "p.html"
    assert main(["replay", str(planar_plan), "--html", str(page), *([] if thin else ["--no-thinning"])]) == 0
    from hdc_pin.planfile.format import load_plan
    from hdc_pin.present.scene import _sample_primitives

    plan = load_plan(planar_plan)
    primitives = _sample_primitives(plan)
    switches = np.flatnonzero(primitives[1:] != primitives[:-1])
    vertices = _path_vertices(page).astype(float)
    for k in switches:
        for point in (plan.end_effector_path[k], plan.end_effector_path[k + 1]):
            assert np.min(np.linalg.norm(vertices - point, axis=1)) < 1e-6
