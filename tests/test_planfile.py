"""Plan files: round trip, validation, atomic writes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import PAPER_SCENARIO

import hdc_pin
from hdc_pin.exceptions import PlanFileError
from hdc_pin.planfile import load_plan, parse_plan, write_plan_document
from hdc_pin.problem import Problem


@pytest.fixture(scope="module")
def plan_doc(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plans")
    problem = Problem.from_scenario(PAPER_SCENARIO)
    doc, _ = hdc_pin.write_plan(problem, folder / "plan.json", [1, -3, 0, 2], [0.7, 0.4, 1.0, 0.5])
    return folder / "plan.json", doc


def test_round_trip(plan_doc):
    path, doc = plan_doc
    plan = load_plan(path)
    assert plan.joints == ("joint1", "joint2", "joint3")
    assert [s.primitive for s in plan.segments] == [1, -3, 0, 2]
    assert plan.time[-1] == pytest.approx(2.6)
    np.testing.assert_allclose(plan.start, np.radians([15, 15, -25]))
    np.testing.assert_array_equal(plan.joints_path, np.array(doc["trajectory"]["joints"]))
    assert plan.result["status"] in ("reached", "not_reached")
    assert plan.urdf_path.name == "planar3_satellite.urdf" and plan.urdf_path.is_file()
    assert not json.loads(path.read_text())["robot"]["urdf"].startswith("/")  # relative to the plan


def test_urdf_path_is_relative_to_the_plan_file(plan_doc, tmp_path):
    path, doc = plan_doc
    moved = tmp_path / "deeper" / "plan.json"
    with pytest.raises(PlanFileError, match="not found"):
        parse_plan(json.loads(json.dumps(doc)), moved)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.pop("trajectory"), "missing trajectory"),
        (lambda d: d["trajectory"].update(time=[0.0]), "trajectory needs at least 2 samples"),
        (lambda d: d["trajectory"]["time"].append(99.0), "has shape"),
        (lambda d: d["trajectory"]["joints"][3].append(0.0), "not a numeric array of consistent shape"),
        (lambda d: d["trajectory"]["time"].reverse(), "trajectory.time decreases"),
        (lambda d: d["start"].update(joints=[0.0, 0.0]), "start.joints has shape"),
        (lambda d: d["segments"][0].update(direction=5), "segments[0] has invalid values"),
        (lambda d: d["goal"].update(position="up"), "goal.position has the wrong type"),
        (lambda d: d.update(version=3), "unsupported plan version 3"),
        (lambda d: d["trajectory"]["base_orientation_xyzw"][0].__setitem__(3, 0.5), "not unit length"),
    ],
)
def test_validation(plan_doc, edit, message):
    path, doc = plan_doc
    doc = json.loads(json.dumps(doc))
    edit(doc)
    with pytest.raises(PlanFileError, match=message.replace("[", r"\[").replace("]", r"\]")):
        parse_plan(doc, path)


def test_failed_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "plan.json"
    target.write_text("old")
    with pytest.raises(ValueError):
        write_plan_document(target, {"x": math.nan})  # strict JSON refuses NaN before anything is replaced
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]
