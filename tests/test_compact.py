"""Issue 22, item 4: the compact plan file (version 2) reads as the default one, bit for bit, in every command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, PLANAR_SEGMENTS, exit_2

import hdc_pin
from hdc_pin.cli import main
from hdc_pin.exceptions import PlanFileError
from hdc_pin.planfile.compact import decode_array, encode_array
from hdc_pin.planfile.format import load_plan, write_plan_document

#: A long plan of the paper arm: 60 moving segments back and forth (about 4600 samples).
LONG_SEGMENTS = ",".join(["1:1.2,-2:0.9,3:1.5,-1:1.2,2:0.9,-3:1.5"] * 10)


def _pair(tmp_path: Path, segments: str, name: str) -> tuple[Path, Path]:
    plain, compact = tmp_path / f"{name}.json", tmp_path / f"{name}_compact.json"
    for out, extra in ((plain, []), (compact, ["--compact"])):
        assert main(["simulate", str(PAPER_SCENARIO), "--segments", segments, "--out", str(out), *extra]) == 0
    return plain, compact


@pytest.fixture(scope="module")
def long_pair(tmp_path_factory):
    return _pair(tmp_path_factory.mktemp("compact"), LONG_SEGMENTS, "long")


def _verify_json(capsys, plan: Path, *extra: str) -> dict:
    capsys.readouterr()
    assert main(["verify", str(plan), *extra]) == 0
    report = json.loads(capsys.readouterr().out)
    report.pop("plan")
    return report


def _scene(page: Path) -> list:
    """The meshcat commands of an HTML replay, meshcat's random object ids replaced."""
    import base64
    import re

    import umsgpack

    text = page.read_text()
    start = text.index("var commands = [")
    commands = re.findall(r'"([A-Za-z0-9+/=]+)"', text[start : text.index("];", start)])
    uuid = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")

    def clean(node):
        if isinstance(node, dict):
            return {k: clean(v) for k, v in node.items()}
        if isinstance(node, list):
            return [clean(v) for v in node]
        return "UUID" if isinstance(node, str) and uuid.match(node) else node

    return [clean(umsgpack.unpackb(base64.b64decode(c))) for c in commands]


def test_encoding_is_exact_for_every_float():
    rng = np.random.default_rng(0)
    special = np.array([0.0, -0.0, 5e-324, -5e-324, 1e308, -1e308, np.pi, 1.0 + 2**-52])
    for array in (rng.normal(size=(500, 7)), np.cumsum(rng.normal(size=300)) * 1e-3, special, np.zeros((0, 3))):
        node = json.loads(json.dumps(encode_array(array, "<f8")))
        back = decode_array(node, "trajectory.x", Path("p.json"))
        assert back.shape == array.shape and np.array_equal(back.view("<u8"), array.view("<u8"))


def test_compact_file_gives_identical_verify_figures_and_is_3x_smaller(long_pair, capsys):
    plain, compact = long_pair
    assert json.loads(plain.read_text())["version"] == 1 and json.loads(compact.read_text())["version"] == 2
    assert plain.stat().st_size >= 3 * compact.stat().st_size, (plain.stat().st_size, compact.stat().st_size)
    a, b = load_plan(plain), load_plan(compact)
    assert a.time.size > 4000
    for name in ("time", "joints_path", "joint_velocities", "base_position", "base_orientation_xyzw", "end_effector_path", "segment_index"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    assert json.dumps(_verify_json(capsys, plain)) == json.dumps(_verify_json(capsys, compact))  # every figure, bit for bit
    assert json.dumps(_verify_json(capsys, plain, "--substeps", "3")) == json.dumps(_verify_json(capsys, compact, "--substeps", "3"))


def test_the_default_plan_file_is_unchanged(tmp_path):
    """Written again from its own document, the default file is the same bytes (version 1, plain lists)."""
    plain, _ = _pair(tmp_path, PLANAR_SEGMENTS, "short")
    doc = json.loads(plain.read_text())
    assert all(isinstance(v, list) for v in doc["trajectory"].values())
    write_plan_document(tmp_path / "again.json", doc)
    assert (tmp_path / "again.json").read_bytes() == plain.read_bytes()


def test_every_reader_reads_the_compact_file(tmp_path):
    plain, compact = _pair(tmp_path, PLANAR_SEGMENTS, "plan")
    for plan, tag in ((plain, "p"), (compact, "c")):
        assert main(["replay", str(plan), "--html", str(tmp_path / f"{tag}.html")]) == 0
        assert main(["figures", str(plan), "--out-dir", str(tmp_path / f"fig_{tag}")]) == 0
        assert main(["retime", str(plan), "--out", str(tmp_path / f"timed_{tag}.json")]) == 0
        for fmt, suffix in (("csv", "csv"), ("json", "json"), ("ros2", "yaml")):
            assert main(["export", str(tmp_path / f"timed_{tag}.json"), "--format", fmt, "--out", str(tmp_path / f"{tag}.{suffix}")]) == 0
    for suffix in ("csv", "json", "yaml", "base.yaml"):
        assert (tmp_path / f"p.{suffix}").read_text() == (tmp_path / f"c.{suffix}").read_text(), suffix
    assert _scene(tmp_path / "p.html") == _scene(tmp_path / "c.html")
    assert sorted(p.name for p in (tmp_path / "fig_c").iterdir()) == sorted(p.name for p in (tmp_path / "fig_p").iterdir())
    assert main(["retime", str(compact), "--out", str(tmp_path / "timed_cc.json"), "--compact"]) == 0
    timed, timed_compact = load_plan(tmp_path / "timed_c.json"), load_plan(tmp_path / "timed_cc.json")
    assert json.loads((tmp_path / "timed_cc.json").read_text())["trajectory"]["joint_accelerations"]["encoding"] == "base64"
    assert np.array_equal(timed.joint_accelerations, timed_compact.joint_accelerations)


def test_reach_writes_compact_plans(tmp_path):
    out = tmp_path / "map"
    args = ["reach", str(PAPER_SCENARIO), "--out", str(out), "--radius", "0.05", "--directions", "3", "--max-evaluations", "200", "--workers", "1"]
    assert main([*args, "--compact"]) == 0
    table = hdc_pin.load_map(out)
    plans = [out / r["plan"] for r in table.rows if r["plan"]]
    assert plans and all(json.loads(p.read_text())["version"] == 2 for p in plans)
    assert all(main(["verify", str(p), "--max-attitude-deviation", "1e-8"]) == 0 for p in plans)
    assert main(args) == 0  # resumed without --compact: the same map


def _broken(tmp_path: Path, compact: Path, edit, name: str) -> Path:
    doc = json.loads(compact.read_text())
    doc["robot"]["urdf"] = str((compact.parent / doc["robot"]["urdf"]).resolve())
    edit(doc["trajectory"])
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t["joints"].update(data=t["joints"]["data"][:-7]), "trajectory.joints: the base64 data is truncated or corrupt"),
        (lambda t: t["joints"].update(data=t["joints"]["data"][: len(t["joints"]["data"]) // 2 // 4 * 4]), "trajectory.joints: the compressed data is truncated"),
        (lambda t: t["time"].update(data="!!!!" + t["time"]["data"][4:]), "trajectory.time: the base64 data is truncated or corrupt"),
        (lambda t: t["time"].update(data="AAAA" + t["time"]["data"][4:]), "trajectory.time: the compressed data is corrupt"),
        (lambda t: t["joints"].update(shape=[t["joints"]["shape"][0], 4]), "trajectory.joints: "),
        (lambda t: t["end_effector"].update(filter="xor"), "trajectory.end_effector: unknown filter 'xor'"),
        (lambda t: t["end_effector"].update(dtype=">f4"), "trajectory.end_effector: unknown dtype '>f4'"),
        (lambda t: t["end_effector"].update(shape=[10**9, 3]), "trajectory.end_effector: shape [1000000000, 3] would decode to 24000000000 bytes"),
        (lambda t: t["segment"].update(compression="lz4"), "trajectory.segment: unknown compression 'lz4'"),
    ],
)
def test_a_broken_compact_file_is_one_error(tmp_path, capfd, long_pair, edit, message):
    path = _broken(tmp_path, long_pair[1], edit, "broken.json")
    for command in (["verify", path], ["replay", path, "--html", tmp_path / "r.html"], ["retime", path, "--out", tmp_path / "t.json"]):
        exit_2(capfd, command, f"{path}: {message}", tmp_path)


def test_encoded_arrays_need_version_2(tmp_path, long_pair):
    doc = json.loads(long_pair[1].read_text())
    doc["robot"]["urdf"] = str((long_pair[1].parent / doc["robot"]["urdf"]).resolve())
    doc["version"] = 1
    path = tmp_path / "v1.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(PlanFileError, match="trajectory.time has the wrong type"):
        load_plan(path)
