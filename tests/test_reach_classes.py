"""Issue 22, item 3: reach maps that say why (classes, the kinematic check, Parquet, plans replayable from the folder)."""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, exit_2

import hdc_pin
from hdc_pin.cli import main
from hdc_pin.compose import relocatable_urdf_text
from hdc_pin.exceptions import OutputError
from hdc_pin.model import reach_bound
from hdc_pin.problem import Problem
from hdc_pin.reachability.kinematic import IK_STARTS, kinematic_check
from hdc_pin.reachability.table import read_table_csv
from hdc_pin.reachability.worker import CLASS_COLUMNS, CLASSES, COLUMNS
from hdc_pin.scenario import load_task

#: Two shells of 3 directions around the paper arm's start end effector (it is near full stretch):
#: 3 goals reached, 1 missed within the budget, 2 outside the workspace (measured).
SHELLS = ["--radius", "0.05,0.6", "--directions", "3", "--max-evaluations", "200", "--workers", "1"]
EXPECTED = {"reached": 3, "not_reached": 1, "kinematically_unreachable": 2, "failed": 0}


@pytest.fixture(scope="module")
def problem():
    return Problem(load_task(PAPER_SCENARIO))


@pytest.fixture(scope="module")
def shells(tmp_path_factory):
    out = tmp_path_factory.mktemp("classes") / "map"
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(out), *SHELLS]) == 0
    return out


# -- the kinematic check -------------------------------------------------------------------


def test_kinematic_check_reaches_the_start_and_proves_a_far_goal_unreachable(problem):
    here = kinematic_check(problem.with_goal(problem.rollout.ee_start_world), seed=1)
    assert here.reachable and here.starts == 1 and here.best_distance <= 1e-9  # the start configuration solves it
    centre = np.asarray(problem.rollout.com_world)
    bound = reach_bound(problem.arm)  # |p_ee - c| <= bound for every configuration
    far = centre + np.array([bound + 0.5, 0.0, 0.0])
    check = kinematic_check(problem.with_goal(far), seed=1)
    assert not check.reachable and check.starts == IK_STARTS
    assert check.best_distance >= 0.5 - 1e-9  # no solution can be nearer than the reach bound allows
    assert np.all(problem.arm.limit_margin(check.best_joints) >= problem.task.planner.limit_margin - 1e-12)
    assert "16 starts" in check.describe() and f"{check.best_distance:.4g}" in check.describe()


def test_kinematic_check_is_deterministic_under_the_seed(problem):
    goal = problem.with_goal(np.asarray(problem.rollout.ee_start_world) + [0.3, 0.0, 0.0])  # outward: outside
    a, b = kinematic_check(goal, seed=7), kinematic_check(goal, seed=7)
    assert not a.reachable and a.best_distance == b.best_distance and np.array_equal(a.best_joints, b.best_joints)
    c = kinematic_check(goal, seed=8)
    assert abs(c.best_distance - a.best_distance) < 1e-6  # the same minimum from other starts


# -- a map with classes ---------------------------------------------------------------------


def test_map_classifies_every_goal(shells, capsys):
    rows = read_table_csv(shells / "results.csv")
    counts = {c: sum(r["class"] == c for r in rows) for c in CLASSES}
    assert counts == EXPECTED
    tolerance = load_task(PAPER_SCENARIO).goal.tolerance
    for row in rows:
        assert (row["class"] == "reached") == row["reached"]
        if row["class"] == "kinematically_unreachable":
            assert row["ik_distance"] > tolerance and f"best {row['ik_distance']:.4g} m" in row["reason"]
            assert row["proven"] is True and "proven by branch and bound over the box of the limits" in row["reason"]
        else:
            assert row["proven"] is None
            assert row["ik_distance"] <= tolerance  # a reached goal's plan ends at a solution: the search finds one
        if row["class"] == "not_reached":
            assert "evaluations was spent" in row["reason"]  # the planner's own reason
    table = hdc_pin.load_map(shells)
    assert table.class_counts == EXPECTED and [r["index"] for r in table.rows] == list(range(6))
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(shells), *SHELLS]) == 0  # finished: the counts printed
    printed = capsys.readouterr().out
    assert "classes: 3 reached, 1 not reached, 2 kinematically unreachable, 0 failed; 2 of the 2 kinematically unreachable proven so" in printed


def test_parquet_loads_with_dask_as_the_csv(shells):
    import dask.dataframe as dd

    frame = dd.read_parquet(str(shells / "results.parquet")).compute()
    assert list(frame.columns) == list(COLUMNS)
    rows = read_table_csv(shells / "results.csv")
    assert len(frame) == len(rows)
    for record, row in zip(frame.to_dict("records"), rows):
        for column in COLUMNS:
            value = record[column]
            if row[column] is None:
                assert value is None or value != value, (column, value)  # null: None, NA or NaN
            else:
                assert value == row[column], (column, value, row[column])  # floats bit for bit
    assert str(frame["ik_distance"].dtype) == "float64" and str(frame["seed"].dtype) == "int64"


def test_pictures_draw_the_classes(shells):
    text = (shells / "map.html").read_text()
    assert "kinematically unreachable: 2" in text and "not reached (in the kinematic workspace): 1" in text
    from hdc_pin.present.reach_pictures import UNREACHABLE_COLOUR, goal_colours

    table = hdc_pin.load_map(shells)
    colours = goal_colours(table)
    unreachable = [i for i, r in enumerate(table.rows) if r["class"] == "kinematically_unreachable"]
    assert all(tuple(colours[i]) == UNREACHABLE_COLOUR for i in unreachable)
    assert (shells / "map.png").stat().st_size > 10000


def test_plans_replay_from_a_moved_map_folder(shells, tmp_path):
    moved = tmp_path / "elsewhere" / "deeper" / "map"
    shutil.copytree(shells, moved)
    plan = next(iter(sorted((moved / "plans").glob("goal_*.json"))))
    assert json.loads(plan.read_text())["robot"]["urdf"] == "../robot.urdf"
    assert (moved / "robot.urdf").read_text() == Path(load_task(PAPER_SCENARIO).robot.urdf).read_text()  # no meshes: the same text
    assert main(["replay", str(plan), "--html", str(tmp_path / "replay.html")]) == 0
    assert main(["verify", str(plan), "--max-attitude-deviation", "1e-8"]) == 0
    assert hdc_pin.load_plan(moved / "start.json").urdf_path == (moved / "robot.urdf").resolve()


def test_a_map_made_before_the_classes_loads_and_is_classified_on_resume(shells, tmp_path, capsys):
    old = tmp_path / "old"
    shutil.copytree(shells, old)
    before = read_table_csv(shells / "results.csv")
    for path in (old / "goals").glob("*.json"):  # the row files and table of an older hdc-pin
        row = json.loads(path.read_text())
        path.write_text(json.dumps({k: v for k, v in row.items() if k not in CLASS_COLUMNS}))
    reader = csv.DictReader(io.StringIO((old / "results.csv").read_text()))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, [c for c in reader.fieldnames if c not in CLASS_COLUMNS], lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    writer.writerows(reader)
    (old / "results.csv").write_text(buffer.getvalue())
    (old / "results.parquet").unlink()
    table = hdc_pin.load_map(old)  # the old table loads
    assert table.class_counts == {**dict.fromkeys(CLASSES, 0), "unclassified": 6}
    assert [r["error"] for r in table.rows] == [r["error"] for r in before]
    capsys.readouterr()
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(old), *SHELLS]) == 0
    printed = capsys.readouterr().out
    assert "classified 6 goals of a map made before the classes" in printed and "6 goals (6 done before this run)" in printed
    after = read_table_csv(old / "results.csv")
    for a, b in zip(after, before):
        assert (a["class"], a["ik_distance"], a["error"], a["evaluations"]) == (b["class"], b["ik_distance"], b["error"], b["evaluations"])
    assert all("class" in json.loads(p.read_text()) for p in (old / "goals").glob("*.json"))
    assert (old / "results.parquet").is_file()


def test_a_map_made_before_the_proofs_is_proven_on_resume(shells, tmp_path, capsys):
    old = tmp_path / "old"
    shutil.copytree(shells, old)
    for path in (old / "goals").glob("*.json"):  # the row files of a map of stop 25: classes, no proofs
        row = json.loads(path.read_text())
        row.pop("proven")
        row["reason"] = row["reason"] and row["reason"].split("; proven")[0]
        path.write_text(json.dumps(row))
    capsys.readouterr()
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(old), *SHELLS]) == 0
    assert "classified 2 goals of a map made before the classes or the proofs" in capsys.readouterr().out
    assert [r["proven"] for r in read_table_csv(old / "results.csv")] == [r["proven"] for r in read_table_csv(shells / "results.csv")]


def test_a_row_whose_class_disagrees_is_planned_again(shells, tmp_path, capsys):
    folder = tmp_path / "map"
    shutil.copytree(shells, folder)
    path = folder / "goals" / "000001.json"  # reached
    row = json.loads(path.read_text())
    path.write_text(json.dumps({**row, "class": "kinematically_unreachable"}))
    capsys.readouterr()
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(folder), *SHELLS]) == 0
    assert "goal 1: its row file has class = 'kinematically_unreachable' with reached = True" in capsys.readouterr().out
    assert json.loads(path.read_text())["class"] == "reached"


def test_bad_results_tables_are_refused(tmp_path, shells):
    bad = tmp_path / "results.csv"
    bad.write_text("x,y,z\n1,2,3\n")
    with pytest.raises(OutputError, match="is not a map's results table"):
        read_table_csv(bad)
    text = (shells / "results.csv").read_text().splitlines()
    bad.write_text("\n".join([text[0], text[1].replace(",false,", ",maybe,", 1)]) + "\n")
    with pytest.raises(OutputError, match="line 2: reached = 'maybe' is not a boolean"):
        read_table_csv(bad)


def test_load_map_of_no_map_is_one_error(tmp_path):
    with pytest.raises(OutputError, match="cannot read the map's manifest"):
        hdc_pin.load_map(tmp_path)


def test_relocatable_urdf_makes_relative_meshes_absolute(tmp_path):
    text = '<robot name="r"><link name="a"><visual><geometry><mesh filename="meshes/a.stl"/></geometry></visual></link>' \
        '<link name="b"><visual><geometry><mesh filename="package://p/b.stl"/></geometry></visual></link></robot>'
    out = relocatable_urdf_text(text, tmp_path)
    assert f'filename="{(tmp_path / "meshes" / "a.stl").resolve()}"' in out and 'filename="package://p/b.stl"' in out
    plain = '<robot name="r"><link name="a"/></robot>'
    assert relocatable_urdf_text(plain, tmp_path) is plain


def test_a_map_folder_whose_parquet_name_is_a_folder_is_refused(tmp_path, capfd):
    out = tmp_path / "map"
    (out / "results.parquet").mkdir(parents=True)
    (out / "reach.json").write_text("{}")
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", out, *SHELLS], "results.parquet: is not a regular file", tmp_path)
