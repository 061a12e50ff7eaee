"""Issue 12: the sixteen defects of the hostile review, and the ones found while documenting.

Each test drives the command line through ``main([...])`` as a new user
would, and asserts the exit code, the one-line message (no traceback) and
that nothing was written or damaged. Test names carry the issue's item
numbers (``test_01_...`` is item 1); ``test_extra_...`` are the defects
found while writing docs/formats.md.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
import warnings
from pathlib import Path

import pytest
from conftest import PAPER_SCENARIO, PLANAR_URDF, ROOT, edited_plan, exit_2, scenario_variant, snapshot

import hdc_pin
from hdc_pin.cli import main

UR5_SCENARIO = ROOT / "scenarios" / "ur5_satellite.toml"
PLANAR_SEGMENTS = "1:1.2,-2:0.9,3:1.5,0:2"


# -- helpers ---------------------------------------------------------------------------


def _strict_json(text: str):
    """Parse JSON refusing NaN and Infinity tokens (what a strict parser does)."""

    def refuse(token):
        raise AssertionError(f"non-strict JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def _write_arm(path: Path, mimic: str = "") -> Path:
    """scripts/custom_urdf.py's 6-joint arm (a world root, a continuous wrist, a tool frame)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("custom_urdf", ROOT / "scripts" / "custom_urdf.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    script.write_arm(path)
    if mimic:
        path.write_text(path.read_text().replace('<axis xyz="0 0 1"/></joint>\n  <link name="l6">', f'<axis xyz="0 0 1"/>{mimic}</joint>\n  <link name="l6">'))
    return path


ARM_SCENARIO = """[robot]
urdf = "{urdf}"
end_effector = "tool"

[robot.base]
mass = 300.0
size = [1.0, 1.0, 1.0]
mount_xyz = [0.0, 0.0, 0.5]

[start]
joints = [0.3, 0.6, -1.2, 0.4, 0.9, 0.0]

[goal]
offset = [0.05, 0.0, 0.0]

[planner]
max_evaluations = 300
"""


def _arm_scenario(folder: Path, name: str = "myarm", urdf: str | None = None) -> Path:
    """``folder/NAME.toml`` mounting ``folder/NAME.urdf`` (the custom arm) on a 300 kg bus."""
    urdf = urdf or f"{name}.urdf"
    if not (folder / urdf).exists():
        _write_arm(folder / urdf)
    scenario = folder / f"{name}.toml"
    scenario.write_text(ARM_SCENARIO.format(urdf=urdf))
    return scenario


def _planar_copy(folder: Path, urdf_text: str | None = None, **replace: str) -> Path:
    """The paper scenario in ``folder`` with its own copy of the planar URDF (optionally edited)."""
    urdf = folder / "planar.urdf"
    urdf.write_text(urdf_text if urdf_text is not None else PLANAR_URDF.read_text())
    scenario = scenario_variant(folder, PAPER_SCENARIO, **{f'"{PLANAR_URDF}"': '"planar.urdf"', **replace})
    return scenario


@pytest.fixture(scope="module")
def planar_plan(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("planar") / "plan.json"
    assert main(["simulate", str(PAPER_SCENARIO), "--segments", PLANAR_SEGMENTS, "--out", str(out)]) == 0
    return out


def _read_only_folder(tmp_path: Path) -> Path:
    """A folder in which no file can be created, even by root (``/proc`` then)."""
    if hasattr(os, "geteuid") and os.geteuid() != 0:
        folder = tmp_path / "read-only"
        folder.mkdir()
        folder.chmod(0o555)
        return folder
    if Path("/proc").is_dir():
        try:
            fd, probe = tempfile.mkstemp(dir="/proc")
        except OSError:
            return Path("/proc")
        os.close(fd)
        os.unlink(probe)
    pytest.skip("no folder that refuses new files here")


# -- High -------------------------------------------------------------------------------


def test_01_plan_never_overwrites_the_arm_urdf(tmp_path, capfd):
    """``urdf = "myarm.urdf"`` on ``[robot.base]``, ``--out myarm.json``: the arm's file stays
    as it was, the composed URDF is ``myarm.robot.urdf``, and the next run works as well."""
    scenario = _arm_scenario(tmp_path)
    arm = (tmp_path / "myarm.urdf").read_bytes()
    out = tmp_path / "myarm.json"
    for _ in range(2):
        assert main(["simulate", str(scenario), "--segments", "1:0.1", "--out", str(out)]) == 0
        assert (tmp_path / "myarm.urdf").read_bytes() == arm
        assert json.loads(out.read_text())["robot"]["urdf"] == "myarm.robot.urdf"
    assert main(["plan", str(scenario), "--out", str(out), "--max-evaluations", "3", "--quiet"]) in (0, 1)
    assert (tmp_path / "myarm.urdf").read_bytes() == arm
    assert "satellite" in (tmp_path / "myarm.robot.urdf").read_text()
    # An arm file that has the composed URDF's name: refused, nothing written.
    other = tmp_path / "other"
    other.mkdir()
    scenario = _arm_scenario(other, "plan", urdf="plan.robot.urdf")
    exit_2(capfd, ["simulate", scenario, "--segments", "1:0.1", "--out", other / "plan.json"], "plan.robot.urdf: is an input file (robot.urdf)", other)
    exit_2(capfd, ["plan", scenario, "--out", other / "plan.json"], "is an input file (robot.urdf)", other)


def _non_finite_plans(source: Path, folder: Path) -> list[Path]:
    def huge_joint(doc):
        doc["trajectory"]["joints"][5][0] = 1e300

    def huge_times(doc):
        doc["trajectory"]["time"] = [t * 1e300 for t in doc["trajectory"]["time"]]

    return [edited_plan(source, folder, huge_joint, "joint.json"), edited_plan(source, folder, huge_times, "times.json")]


def test_02_verify_never_passes_on_non_finite_values(planar_plan, tmp_path, capsys):
    """A trajectory value of 1e300, or times scaled by 1e300: the replay diverges. The report is
    strict JSON (null where not finite, the keys in ``non_finite``), no warning is printed, and
    verify exits 1, with thresholds or without."""
    for plan in _non_finite_plans(planar_plan, tmp_path):
        for thresholds in ([], ["--max-attitude-deviation", "1e-8", "--max-position-error", "10"]):
            capsys.readouterr()
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # a RuntimeWarning fails the test
                assert main(["verify", str(plan), *thresholds]) == 1, plan.name
            out = capsys.readouterr()
            report = _strict_json(out.out)
            assert out.err == ""
            assert "attitude_deviation_max" in report["non_finite"] and report["attitude_deviation_max"] is None
            assert report["goal_reached"] is False and report["record_mismatches"]
    capsys.readouterr()
    assert main(["verify", str(planar_plan)]) == 0  # the plan itself passes
    report = _strict_json(capsys.readouterr().out)
    assert report["non_finite"] == [] and report["record_mismatches"] == []


NAN_MASS = PLANAR_URDF.read_text().replace('<mass value="2.0"/>', '<mass value="nan"/>', 1)


def test_03_nan_link_mass_exits_2_naming_the_link(tmp_path, capfd):
    assert NAN_MASS != PLANAR_URDF.read_text()
    scenario = _planar_copy(tmp_path, NAN_MASS)
    for command in (["simulate", scenario, "--segments", PLANAR_SEGMENTS], ["plan", scenario]):
        exit_2(capfd, [*command, "--out", tmp_path / "plan.json"], "link 'link1' has mass nan kg", tmp_path)


# -- Medium ------------------------------------------------------------------------------


@pytest.fixture
def no_planning(monkeypatch):
    """Planning fails the test: an output location is refused before the planner runs."""
    import hdc_pin.planner

    def refuse(*args, **kwargs):
        raise AssertionError("the planner ran before the output location was checked")

    monkeypatch.setattr(hdc_pin.planner, "plan", refuse)


def test_04_unwritable_out_exits_2_before_planning(tmp_path, capfd, no_planning, planar_plan):
    scenario = _arm_scenario(tmp_path)
    folder = tmp_path / "a_folder"
    folder.mkdir()
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    read_only = _read_only_folder(tmp_path)
    cases = [
        (folder, "a_folder: is a folder, not a file"),
        (a_file / "plan.json", "cannot create its folder: " + str(a_file) + " is not a folder"),
        (read_only / "plan.json", "cannot write in the folder"),
        (read_only / "missing" / "plan.json", "cannot create the folder"),
    ]
    for out, message in cases:
        for command in (["plan", scenario], ["simulate", scenario, "--segments", "1:0.1"]):
            exit_2(capfd, [*command, "--out", out], message, tmp_path)  # no stray myarm.robot.urdf either
    # a missing parent folder is created, as documented
    assert main(["simulate", str(scenario), "--segments", "1:0.1", "--out", str(tmp_path / "new" / "deeper" / "p.json")]) == 0
    assert (tmp_path / "new" / "deeper" / "p.robot.urdf").is_file()
    # replay --html and figures --out-dir, checked before the work
    plans = planar_plan.parent
    exit_2(capfd, ["replay", planar_plan, "--html", folder], "is a folder, not a file", plans)
    exit_2(capfd, ["replay", planar_plan, "--html", read_only / "r.html"], "cannot write in the folder", plans)
    exit_2(capfd, ["replay", planar_plan, "--html", planar_plan], "is an input file (the plan file)", plans)
    exit_2(capfd, ["figures", planar_plan, "--out-dir", a_file], "a_file: is not a folder", plans)
    exit_2(capfd, ["figures", planar_plan, "--out-dir", read_only], "cannot write in the folder", plans)


def test_05_out_naming_an_input_is_refused(tmp_path, capfd, no_planning):
    """--out naming the scenario, the model's own URDF, the arm's URDF or the SRDF: exit 2, all unchanged."""
    scenario = _planar_copy(tmp_path)
    for out, what in ((scenario, "the scenario"), (tmp_path / "planar.urdf", "the URDF")):
        for command in (["plan", scenario], ["simulate", scenario, "--segments", PLANAR_SEGMENTS]):
            exit_2(capfd, [*command, "--out", out], f"is an input file ({what})", tmp_path)
    arm = tmp_path / "arm"
    arm.mkdir()
    scenario = _arm_scenario(arm)
    srdf = arm / "mine.srdf"
    srdf.write_text('<robot name="my_arm"><disable_collisions link1="l1" link2="l3" reason="test"/></robot>')
    scenario.write_text(scenario.read_text().replace('end_effector = "tool"', 'end_effector = "tool"\nsrdf = "mine.srdf"'))
    for out, what in ((arm / "myarm.urdf", "robot.urdf"), (srdf, "the SRDF"), (scenario, "the scenario")):
        exit_2(capfd, ["plan", scenario, "--out", out], f"is an input file ({what})", arm)


def test_05_out_with_a_urdf_suffix_keeps_plan_and_urdf_apart(tmp_path, capsys):
    """``--out ur5plan.urdf``: the plan and the composed ``ur5plan.robot.urdf`` are two files; verify passes."""
    out = tmp_path / "ur5plan.urdf"
    assert main(["simulate", str(UR5_SCENARIO), "--segments", "1:0.3,-4:0.3", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["robot"]["urdf"] == "ur5plan.robot.urdf"
    capsys.readouterr()
    assert main(["verify", str(out), "--max-attitude-deviation", "1e-8"]) == 0


@pytest.mark.parametrize("flag", ["--max-attitude-deviation", "--max-position-error"])
@pytest.mark.parametrize("value", ["nan", "inf", "-1e-3"])
def test_06_verify_thresholds_are_finite_and_non_negative(planar_plan, capfd, flag, value):
    exit_2(capfd, ["verify", planar_plan, f"{flag}={value}"], f"{flag}: must be a finite number >= 0, got {float(value)}")


def test_07_joints_moving_in_zero_time_are_refused(planar_plan, tmp_path, capfd):
    def zero_times(doc):
        doc["trajectory"]["time"] = [0.0] * len(doc["trajectory"]["time"])

    plan = edited_plan(planar_plan, tmp_path, zero_times)
    for command in (["verify", plan], ["figures", plan, "--out-dir", tmp_path / "figures"], ["replay", plan, "--html", tmp_path / "r.html"]):
        exit_2(capfd, command, "trajectory.joints move in zero time between samples 1 and 2 (t = 0.0 s)", tmp_path)


def test_08_planned_mimic_joint_exits_2(tmp_path, capfd):
    _write_arm(tmp_path / "myarm.urdf", mimic='<mimic joint="j1" multiplier="1"/>')
    scenario = _arm_scenario(tmp_path)
    exit_2(
        capfd,
        ["simulate", scenario, "--segments", "1:0.1", "--out", tmp_path / "p.json"],
        "joint 'j6' is coupled by <mimic> ('j6' follows 'j1')",
        tmp_path,
    )


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace('<mass value="1.5"/>', '<mass value="-1.5"/>', 1), "link 'l2' has mass -1.5 kg (must be finite and >= 0)"),
        (lambda t: t.replace('<origin xyz="0 0 0.35"/><axis xyz="0 1 0"/>', '<origin xyz="0 0 0.35"/><axis xyz="0 0 0"/>', 1), "joint 'j3' has a zero axis"),
        (
            lambda t: re.sub(r'(<link name="l\d">)\s*<inertial>.*?</inertial>', r"\1", t, flags=re.S),
            "the links the planned joints move have no mass ('l1', 'l2', 'l3', 'l4', 'l5', 'l6', 'tool')",
        ),
    ],
    ids=["negative-mass", "zero-axis", "massless-arm"],
)
def test_09_bad_masses_and_axes_exit_2(tmp_path, capfd, edit, message):
    urdf = _write_arm(tmp_path / "myarm.urdf")
    text = urdf.read_text()
    urdf.write_text(edit(text))
    assert urdf.read_text() != text
    scenario = _arm_scenario(tmp_path)
    for command in (["simulate", scenario, "--segments", "1:0.1"], ["plan", scenario]):
        exit_2(capfd, [*command, "--out", tmp_path / "p.json"], message, tmp_path)


@pytest.mark.parametrize(
    "replace, message",
    [
        ({"segments = 10": "segments = 100000000"}, "planner.segments: must be <= 1000, got 100000000"),
        ({"segments = 10": "segments = 1000"}, "planner.segments: 1000 segments of up to 6 s at planner.sample_spacing = 0.01 rad could make more than 200000"),
        ({"max_evaluations = 20000": "max_evaluations = 20000\nstep = 1e-300"}, "planner.step: must be >= 0.001, got 1e-300"),
        ({"max_evaluations = 20000": "max_evaluations = 20000\nsample_spacing = 1e-300"}, "planner.sample_spacing: must be >= 0.0001, got 1e-300"),
    ],
    ids=["segments", "segments-samples", "step", "sample_spacing"],
)
def test_10_resource_bombs_in_the_scenario_exit_2(tmp_path, capfd, replace, message):
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **replace)
    for command in (["plan", scenario], ["simulate", scenario, "--segments", "1:1"]):
        exit_2(capfd, [*command, "--out", tmp_path / "p.json"], message, tmp_path)


def test_10_resource_bombs_on_the_command_line_exit_2(tmp_path, capfd, planar_plan):
    out = tmp_path / "p.json"
    for segments in ("1:1e9", "1:2000,2:2000", "1:1e308"):
        exit_2(capfd, ["simulate", PAPER_SCENARIO, "--segments", segments, "--out", out], "--segments: the durations (sum", tmp_path)
    exit_2(capfd, ["verify", planar_plan, "--substeps", "100000000"], "--substeps: must be <= 1000, got 100000000")
    assert main(["simulate", str(PAPER_SCENARIO), "--segments", "1:1,2:1,3:1", "--out", str(out)]) == 0  # in bounds


def test_11_composition_uses_no_file_in_the_temp_dir(tmp_path, monkeypatch):
    """The composed URDF is made in memory: a tampered file where the old cache lived
    (``<temp>/hdc-pin-composed/<scenario>-<hash>.urdf``) is never read, nothing is created there."""
    import pinocchio as pin

    from hdc_pin.problem import Problem

    temp = tmp_path / "temp"
    cache = temp / "hdc-pin-composed"
    cache.mkdir(parents=True)
    from hdc_pin.compose import example_robot_urdf, mount_arm_on_box

    bus = {"mass": 500.0, "size": (1.2, 1.2, 1.2), "mount_xyz": (0.0, 0.0, 0.6)}  # the scenario's
    honest = mount_arm_on_box(example_robot_urdf("ur5"), tmp_path / "honest.urdf", **bus).read_text()
    tampered = re.sub(r'<mass value="500"\s*/>', '<mass value="5"/>', honest)  # the bus, 500 -> 5 kg
    assert tampered != honest
    for name in ("ur5_satellite.urdf", "ur5_satellite-0123456789abcdef.urdf", "ur5.urdf"):
        (cache / name).write_text(tampered)
    (cache / "ur5_satellite-truncated.urdf").write_text(tampered[:100])
    before = snapshot(temp)
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    opened: list[str] = []

    def audit(event, args):
        if event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
            if str(cache) in os.fsdecode(args[0]):
                opened.append(os.fsdecode(args[0]))

    sys.addaudithook(audit)  # stays installed; it only records paths under this test's own cache folder
    problem = Problem.from_scenario(UR5_SCENARIO)
    hdc_pin.write_plan(problem, tmp_path / "plan.json", [1, -4], [0.3, 0.3])
    assert opened == []
    assert pin.computeTotalMass(problem.arm.model) == pytest.approx(500.0 + 20.9939, abs=1e-3)
    assert snapshot(temp) == before


# -- Low -------------------------------------------------------------------------------


def test_12_undecodable_or_deeply_nested_input_exits_2(tmp_path, capfd):
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xff\xfe[robot]\n")
    exit_2(capfd, ["simulate", bom, "--segments", "1:1", "--out", tmp_path / "p.json"], "bom.toml: not a UTF-8 text file", tmp_path)
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 100000 + "]" * 100000 + "\n")
    exit_2(capfd, ["plan", deep, "--out", tmp_path / "p.json"], "deep.toml: malformed TOML (nested too deeply)", tmp_path)
    nested = tmp_path / "nested.json"
    nested.write_text("[" * 100000 + "]" * 100000)
    exit_2(capfd, ["verify", nested], "nested.json: not a plan file: JSON nested too deeply", tmp_path)
    inner = tmp_path / "inner.json"
    inner.write_text('{"format": "hdc-pin-plan", "version": 1, "robot": ' + "[" * 100000 + "]" * 100000 + "}")
    exit_2(capfd, ["verify", inner], "inner.json: not a plan file: JSON nested too deeply", tmp_path)


@pytest.mark.parametrize(
    "value, message",
    [("1e300", "planner.max_duration: must be <= 1e+06, got 1e+300"), ("1000.0", "planner.max_duration: 1000 s lets one segment move a joint 1000 rad, more than 100 rad")],
    ids=["1e300", "1000"],
)
def test_13_huge_max_duration_names_planner_max_duration(tmp_path, capfd, value, message):
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{"max_duration = 6.0": f"max_duration = {value}"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy overflow warning on the way
        exit_2(capfd, ["plan", scenario, "--out", tmp_path / "p.json"], message, tmp_path)


def test_14_verify_cross_checks_the_plans_records(planar_plan, tmp_path, capfd):
    """A recorded end effector 7.5 m off, a primitive 999, a joint that its primitive does not
    move, a duration its samples do not span, a false status: exit 1 and listed in
    ``record_mismatches``. A tolerance <= 0 is refused when the plan is loaded."""

    def moved_end_effector(doc):
        doc["result"]["end_effector"][0] += 7.5

    def primitive_999(doc):
        doc["segments"][0]["primitive"] = 999

    def foreign_joint(doc):  # segment 0 is primitive 1 (joints 1, 2): move joint 3 in its samples
        doc["trajectory"]["joints"][3][2] += 0.01

    def longer_duration(doc):
        doc["segments"][1]["duration"] += 0.5

    def false_status(doc):
        doc["goal"]["position"] = doc["result"]["end_effector"][:2] + [doc["result"]["end_effector"][2] + 0.5]
        doc["result"]["status"] = "reached"

    cases = {
        "ee.json": (moved_end_effector, "result.end_effector is 7.5 m from the replayed end_effector_final"),
        "p999.json": (primitive_999, "segments[0].primitive is 999; the model has primitives 1..3"),
        "joint.json": (foreign_joint, "segments[0] is primitive 1 (joint1, joint2), but joint 'joint3' moves in its samples"),
        "duration.json": (longer_duration, "segments[1].duration is 1.4 s; its samples span 0.9 s"),
        "status.json": (false_status, "result.status is 'reached', but the replay ends"),
    }
    for name, (edit, message) in cases.items():
        plan = edited_plan(planar_plan, tmp_path, edit, name)
        capfd.readouterr()
        assert main(["verify", str(plan)]) == 1, name
        report = _strict_json(capfd.readouterr().out)
        assert any(message in line for line in report["record_mismatches"]), (name, report["record_mismatches"])
    for tolerance in ("-1", "0", "1e999"):  # 1e999 is a JSON number that Python reads as infinity
        plan = edited_plan(planar_plan, tmp_path, lambda d: d["goal"].update(tolerance="TOLERANCE"), "tolerance.json")
        plan.write_text(plan.read_text().replace('"TOLERANCE"', tolerance))
        exit_2(capfd, ["verify", plan], "goal.tolerance must be a finite number > 0")


def test_15_closed_loop_names_the_link(tmp_path, capfd):
    loop = PLANAR_URDF.read_text().replace(
        "</robot>",
        '<joint name="joint4" type="revolute"><parent link="link3"/><child link="link1"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>',
    )
    scenario = _planar_copy(tmp_path, loop)
    exit_2(
        capfd,
        ["simulate", scenario, "--segments", "1:1", "--out", tmp_path / "p.json"],
        "link 'link1' is the child of two joints ('joint1' and 'joint4'): a closed kinematic loop",
        tmp_path,
    )


def test_16_docs_point_at_no_missing_file():
    """No text of the project names CONTRACTS.md, and every relative link of the Markdown files exists."""
    import re

    texts = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
    texts += sorted((ROOT / "hdc_pin").rglob("*.py")) + sorted((ROOT / "scripts").glob("*.py"))
    for path in texts:
        text = path.read_text()
        assert "CONTRACTS.md" not in text, path
        if path.suffix == ".md":
            for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
                if "://" not in target:
                    assert (path.parent / target).exists(), (path, target)
    assert "docs/formats.md" in (ROOT / "README.md").read_text()


# -- found while documenting ------------------------------------------------------------


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["robot"]["locked_joints"].update(joint2="x"), "robot.locked_joints['joint2'] must be a finite number, got 'x'"),
        (lambda d: d["robot"]["locked_joints"].update(joint2=True), "robot.locked_joints['joint2'] must be a finite number, got True"),
        (lambda d: d.update(version=1.0), "unsupported plan version 1.0 (this hdc-pin reads 1 and 2)"),
        (lambda d: d.update(version=True), "unsupported plan version True (this hdc-pin reads 1 and 2)"),
        (lambda d: d["segments"][0].update(direction=0), "segments[0] has invalid values: direction 0 with primitive 1"),
        (lambda d: d["segments"][3].update(direction=1), "segments[3] has invalid values: direction 1 with primitive 0"),
        (lambda d: d["segments"][0].update(primitive=1.5), "segments[0] is malformed"),
        (lambda d: d["segments"][0].update(duration="1.2"), "segments[0] is malformed"),
        (lambda d: d["robot"]["joint_limits"][0].__setitem__(0, False), "robot.joint_limits holds a value that is not a number or null"),
        (lambda d: d["trajectory"].update(segment=[9] * len(d["trajectory"]["segment"])), "trajectory.segment must hold row numbers of segments, 0..3"),
        (lambda d: d["trajectory"]["segment"].reverse(), "trajectory.segment decreases"),
    ],
    ids=["locked-string", "locked-bool", "version-1.0", "version-true", "direction-0", "stay-with-direction", "primitive-float", "duration-string", "limit-bool", "segment-index", "segment-order"],
)
def test_extra_plan_file_values_are_checked(planar_plan, tmp_path, capfd, edit, message):
    plan = edited_plan(planar_plan, tmp_path, edit)
    for command in (["verify", plan], ["figures", plan, "--out-dir", tmp_path / "figures"]):
        exit_2(capfd, command, message, tmp_path)


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
def test_extra_non_strict_json_plan_is_refused(planar_plan, tmp_path, capfd, token):
    """Python's json reads ``NaN``; a plan file is strict JSON: a NaN goal tolerance is refused."""
    text = planar_plan.read_text()
    doc = json.loads(text)
    old = json.dumps(doc["goal"]["tolerance"])
    plan = tmp_path / "nan.json"
    plan.write_text(edited_plan(planar_plan, tmp_path, lambda d: None).read_text().replace(f'"tolerance": {old}', f'"tolerance": {token}'))
    assert token in plan.read_text()
    exit_2(capfd, ["verify", plan], f"not strict JSON: {token} is not a number")


@pytest.mark.parametrize("key", ["initial_primitives", "initial_durations"])
def test_extra_empty_initial_guess_is_refused(tmp_path, capfd, key):
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{"max_evaluations = 20000": "max_evaluations = 20000"})
    text = "\n".join(f"{key} = []" if line.startswith(f"{key} =") else line for line in scenario.read_text().splitlines())
    scenario.write_text(text + "\n")
    kind = "integers" if key == "initial_primitives" else "numbers"
    exit_2(capfd, ["plan", scenario, "--out", tmp_path / "p.json"], f"planner.{key}: must be a non-empty list of {kind}", tmp_path)


def test_extra_simulate_names_the_flag(capfd, tmp_path):
    for segments, message in (("4:1.0", "--segments: item 1: primitive 4 out of range -3..3"), ("1:1,-9:1", "--segments: item 2: primitive -9 out of range -3..3")):
        exit_2(capfd, ["simulate", PAPER_SCENARIO, "--segments", segments, "--out", tmp_path / "p.json"], message, tmp_path)


def test_extra_joint_limit_pairs_name_the_scenario_key(tmp_path, capfd):
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{"joint_limits_deg = [-150, 150]": "joint_limits_deg = [[-150, 150], [-150, 150]]"})
    exit_2(capfd, ["plan", scenario, "--out", tmp_path / "p.json"], "robot.joint_limits_deg: needs 3 (lower, upper) pairs, got 2", tmp_path)


def test_extra_write_error_exits_2_and_leaves_nothing(tmp_path, capfd, monkeypatch):
    """An OSError while writing (disk full) is an OutputError, exit 2; the composed URDF written
    just before the plan is taken back, and an existing one is put back as it was."""
    import errno

    import hdc_pin.files

    write = hdc_pin.files.write_atomically

    def full(path, data):  # the disk fills up when the plan file (not the URDF) is written
        if str(path).endswith(".json"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        write(path, data)

    scenario = _arm_scenario(tmp_path)
    monkeypatch.setattr(hdc_pin.files, "write_atomically", full)
    argv = ["simulate", scenario, "--segments", "1:0.1", "--out", tmp_path / "p.json"]
    exit_2(capfd, argv, "p.json: cannot write the plan file (No space left on device)", tmp_path)
    (tmp_path / "p.robot.urdf").write_text("a previous plan's URDF")
    exit_2(capfd, argv, "cannot write the plan file", tmp_path)


def test_alias_arm_name_is_refused(tmp_path, capfd):
    """``arm = "ur3"``: example-robot-data maps it to the UR5's URDF. Refused, naming the file and the robot."""
    scenario = scenario_variant(tmp_path, UR5_SCENARIO, **{'arm = "ur5"': 'arm = "ur3"'})
    exit_2(
        capfd,
        ["plan", scenario, "--out", tmp_path / "p.json"],
        "robot.arm: 'ur3' is not a robot of its own in example-robot-data: it loads ur_description/urdf/ur5_robot.urdf, "
        "the URDF of 'ur5'; write arm = 'ur5' for that robot",
        tmp_path,
    )
    from hdc_pin.compose import example_robot_aliases, example_robot_names

    assert example_robot_aliases()["ur3"] == "ur5" and "ur3" not in example_robot_names()
    assert {"ur5", "panda", "kinova", "ur3_limited"} <= set(example_robot_names())
    unknown = scenario_variant(tmp_path, UR5_SCENARIO, **{'arm = "ur5"': 'arm = "ur9"'})
    err = exit_2(capfd, ["plan", unknown, "--out", tmp_path / "p.json"], "unknown example-robot-data arm 'ur9'; known: ", tmp_path)
    assert "ur3," not in err and "ur3_limited" in err
