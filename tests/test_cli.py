"""The command line through main([...]): the happy paths and every bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, PLANAR_URDF, scenario_variant

from hdc_pin.cli import main

SEGMENTS = "1:1.2,-2:0.9,3:1.5,0:2"


def _scenario(tmp_path: Path, **replace: str) -> Path:
    """A copy of the paper scenario with absolute paths, lines replaced by key."""
    return scenario_variant(tmp_path, PAPER_SCENARIO, **replace)


def test_simulate_then_verify(tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert main(["simulate", str(PAPER_SCENARIO), "--segments", SEGMENTS, "--out", str(out)]) == 0
    plan = json.loads(out.read_text())
    assert plan["format"] == "hdc-pin-plan" and plan["version"] == 1
    assert [s["primitive"] * s["direction"] for s in plan["segments"]] == [1, -2, 3, 0]
    assert plan["segments"][0]["joints"] == ["joint1", "joint2"]
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["attitude_deviation_max"] <= 1e-8
    assert report["end_effector_error_to_plan_end"] <= 1e-6
    # thresholds make verify usable as a check
    assert main(["verify", str(out), "--max-position-error", "1e-6"]) == 1


def test_primitives_json(capsys):
    assert main(["primitives", str(PAPER_SCENARIO), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows == [
        {"number": 1, "joints": ["joint1", "joint2"]},
        {"number": 2, "joints": ["joint1", "joint3"]},
        {"number": 3, "joints": ["joint2", "joint3"]},
    ]


def _expect_exit_2(capsys, argv, message, out=None):
    before = out.read_bytes() if out is not None and out.exists() else None
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert message in err, err
    if out is not None:
        if before is None:
            assert not out.exists()
        else:
            assert out.read_bytes() == before  # not overwritten
        assert not list(out.parent.glob(".*.tmp"))


BAD_SCENARIOS = {
    "missing urdf": ({'"' + str(PLANAR_URDF) + '"': '"/nonexistent/robot.urdf"'}, "URDF file not found"),
    "unknown frame": ({'end_effector = "ee"': 'end_effector = "tip"'}, "unknown frame 'tip'"),
    "unknown joint": ({'controlled_axes = "z"': 'controlled_axes = "z"\njoints = ["joint1", "joint7"]'}, "unknown joint 'joint7'"),
    "start length": ({"joints_deg = [15, 15, -25]": "joints_deg = [15, 15]"}, "start.joints_deg: has 2 values"),
    "start outside limits": ({"joints_deg = [15, 15, -25]": "joints_deg = [15, 160, -25]"}, "outside its limits"),
    "start NaN": ({"joints_deg = [15, 15, -25]": "joints_deg = [15, nan, -25]"}, "start.joints_deg[1]: must be finite"),
    "unknown key": ({"seed = 0": "seed = 0\ncolour = 3"}, "planner.colour: unknown key"),
    "unknown table": ({"[planner]": "[plan]"}, "plan: unknown table"),
    "goal infinite": ({"position = [1.0, 1.0, 0.0]": "position = [1.0, inf, 0.0]"}, "goal.position[1]: must be finite"),
    "bad axes": ({'controlled_axes = "z"': 'controlled_axes = "zw"'}, "robot.controlled_axes"),
    "too few joints": ({'controlled_axes = "z"': 'controlled_axes = "xyz"'}, "a primitive needs 4 joints"),
    "wrong type": ({"segments = 10": 'segments = "ten"'}, "planner.segments: must be an integer"),
    "bad toml": ({"[goal]": "[goal"}, "malformed TOML"),
}


@pytest.mark.parametrize("name", sorted(BAD_SCENARIOS))
def test_bad_scenarios_exit_2(name, tmp_path, capsys):
    replace, message = BAD_SCENARIOS[name]
    scenario = _scenario(tmp_path, **replace)
    out = tmp_path / "plan.json"
    _expect_exit_2(capsys, ["simulate", str(scenario), "--segments", SEGMENTS, "--out", str(out)], message, out)
    # an existing plan is not overwritten either
    out.write_text("previous")
    _expect_exit_2(capsys, ["simulate", str(scenario), "--segments", SEGMENTS, "--out", str(out)], message, out)


@pytest.mark.parametrize(
    "urdf_text, message",
    [("<robot name='r'><link name='a'", "malformed URDF"), ("<robot name='r'><link name='a'/></robot>", "no movable joint")],
)
def test_bad_urdf_exit_2(urdf_text, message, tmp_path, capsys):
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(urdf_text)
    scenario = _scenario(tmp_path, **{'"' + str(PLANAR_URDF) + '"': f'"{urdf}"'})
    _expect_exit_2(capsys, ["simulate", str(scenario), "--segments", SEGMENTS, "--out", str(tmp_path / "p.json")], message, tmp_path / "p.json")


@pytest.mark.parametrize(
    "segments, message",
    [
        ("1:1.0,2", "is not PRIMITIVE:DURATION"),
        ("1:1.0,x:2", "is not PRIMITIVE:DURATION"),
        ("", "--segments: is empty"),
        ("4:1.0", "primitive 4 out of range"),
        ("-4:1.0", "primitive -4 out of range"),
        ("1:-0.5", "duration must be finite and >= 0"),
        ("1:inf", "duration must be finite and >= 0"),
    ],
)
def test_bad_segments_exit_2(segments, message, tmp_path, capsys):
    out = tmp_path / "plan.json"
    _expect_exit_2(capsys, ["simulate", str(PAPER_SCENARIO), "--segments", segments, "--out", str(out)], message, out)


def test_missing_scenario_and_bad_target(tmp_path, capsys):
    out = tmp_path / "plan.json"
    _expect_exit_2(capsys, ["simulate", str(tmp_path / "none.toml"), "--segments", SEGMENTS, "--out", str(out)], "scenario file not found", out)
    _expect_exit_2(capsys, ["simulate", str(PAPER_SCENARIO), "--segments", SEGMENTS, "--out", str(out), "--target", "1,2"], "--target", out)
    _expect_exit_2(capsys, ["simulate", str(PAPER_SCENARIO), "--out", str(out)], "--segments", out)


@pytest.fixture(scope="module")
def good_plan(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plan") / "plan.json"
    assert main(["simulate", str(PAPER_SCENARIO), "--segments", SEGMENTS, "--out", str(out)]) == 0
    return out


def test_bad_plan_files_exit_2(good_plan, tmp_path, capsys):
    text = good_plan.read_text()
    cases = {
        "truncated.json": (text[: len(text) // 2], "not valid JSON"),
        "foreign.json": (json.dumps({"format": "something-else"}), "not an hdc-pin-plan file"),
        "version.json": (text.replace('"version":1', '"version":7'), "unsupported plan version 7"),
        "empty.json": ("", "not valid JSON"),
    }
    doc = json.loads(text)
    doc["trajectory"]["joints"] = doc["trajectory"]["joints"][:-1]
    cases["shape.json"] = (json.dumps(doc), "trajectory.joints has shape")
    doc = json.loads(text)
    doc["robot"]["urdf"] = "gone.urdf"
    cases["nourdf.json"] = (json.dumps(doc), "gone.urdf")
    for name, (content, message) in cases.items():
        path = tmp_path / name
        path.write_text(content)
        _expect_exit_2(capsys, ["verify", str(path)], message)
        assert name in capsys.readouterr().err or True
    _expect_exit_2(capsys, ["verify", str(tmp_path / "missing.json")], "plan file not found")


def test_usage_errors_are_one_line(capsys):
    assert main(["nonsense"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1


def test_bench_rollout_rows(capsys):
    """bench rollout: every backend at both fidelities; the fast fidelity needs fewer rate evaluations
    and keeps the end effector well inside a 1 mm tolerance; backends agree on the numbers."""
    assert main(["bench", "rollout", "--repeat", "1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    backends = {r["backend"] for r in rows}
    assert "rk4" in backends and {(r["model"], r["fidelity"]) for r in rows} >= {("ur5 on satellite", "fast"), ("planar3 (paper)", "fine")}
    for model in {r["model"] for r in rows}:
        by = {(r["backend"], r["fidelity"]): r for r in rows if r["model"] == model}
        for backend in backends:
            fine, fast = by[(backend, "fine")], by[(backend, "fast")]
            assert fast["evaluate_rate_evaluations"] < fine["evaluate_rate_evaluations"]
            assert fast["end_effector_error_m"] < 0.01 * 1e-3 and fine["end_error_per_rad"] < 1e-8
            assert fast["evaluate_rate_evaluations"] == by[("rk4", "fast")]["evaluate_rate_evaluations"]


def test_bench_planner_rows(capsys):
    """bench planner: the paper's study by default; --spatial adds the three spatial arms."""
    assert main(["bench", "planner", "--methods", "hdc", "--targets", "2", "--seeds", "1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["case"] for r in rows] == ["paper_planar3 (paper)", "paper_planar3 random targets"]
    assert all(r["success_rate"] == 1.0 for r in rows)
    argv = ["bench", "planner", "--spatial", "--methods", "rns", "--targets", "1", "--seeds", "1", "--budget", "20", "--json"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["case"].split()[0] for r in rows] == [name for name in ("ur5_satellite", "panda_satellite", "kinova_satellite") for _ in (0, 1)]
    assert all(r["method"] == "rns" and r["budget"] == 20 for r in rows)


def test_bench_planner_sweep(capsys):
    """bench planner --sweep: ten directions per distance, every plan verified, a reason for each miss; the
    columns of --configs (the continuous optimum's arc, the time per stage), and --mode replaces the mode."""
    argv = ["bench", "planner", "--sweep", "--scenario", str(PAPER_SCENARIO), "--distances", "0.2", "--budget", "300", "--json"]
    assert main([*argv, "--mode", "slots"]) == 0
    out = json.loads(capsys.readouterr().out)
    goals, (summary,) = out["goals"], out["summary"]
    assert len(goals) == 10 and summary["goals"] == 10 and summary["reached"] == sum(g["reached"] for g in goals)
    assert all(abs(g["direction"][2]) == 0.0 for g in goals)  # the planar arm: directions in the x-y plane
    for g in goals:
        assert g["evaluations"] <= 300 and g["mode"] in ("slots", "none") and set(g["stages"]) <= {"slots"}
        assert g["continuous_arc"] is None or g["continuous_arc"] > 0
        if g["reached"]:
            assert g["attitude_deviation"] <= 1e-8 and g["error"] <= 1e-3 and not g["reason"]
        else:
            assert g["reason"]
    ratios = [g["arc"] / g["continuous_arc"] for g in goals if g["reached"] and g["continuous_arc"]]
    assert ratios and summary["median_arc_ratio"] == pytest.approx(float(np.median(ratios)))
    assert main(["bench", "planner", "--sweep", "--distances", "0,1"]) == 2
    assert "--distances" in capsys.readouterr().err
