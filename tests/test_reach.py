"""Issue 11: reachability maps, planned in local processes or on real Dask clusters.

The reference table of a small planar grid is computed in this process, one
goal after the other, by the very worker function (:func:`plan_goal`); the
local pool (1 and 2 processes), a 2-process ``distributed.LocalCluster`` and a
real ``dask scheduler`` + ``dask worker`` started here on 127.0.0.1 must give
the same table. Errors are compared to 1e-9 m (the plans are the same, so they
agree exactly in practice; the bound is the issue's).
"""

from __future__ import annotations

import csv
import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_SCENARIO, ROOT, exit_2, signal_mid_map

import hdc_pin
from hdc_pin.cli import main
from hdc_pin.problem import Problem
from hdc_pin.reachability.goals import circle_directions, fibonacci_directions, grid_goals, read_targets, sphere_goals
from hdc_pin.reachability.map import goal_seed, make_jobs, reach
from hdc_pin.reachability.store import row_name
from hdc_pin.reachability.worker import COLUMNS, plan_goal
from hdc_pin.scenario import load_task

#: The small planar map: a 3 x 3 grid, 0.1 m apart, around the paper arm's start end effector, 300 evaluations a goal.
BUDGET = 300
GRID = ["--grid", "0.1", "--extent", "0.1", "--max-evaluations", str(BUDGET)]
#: Errors of the same goal from two runners agree to this [m] (the issue's bound).
ERROR_AGREEMENT = 1e-9
#: Bound of every wait on a subprocess [s].
WAIT = 120.0


@pytest.fixture(scope="module")
def task():
    base = load_task(PAPER_SCENARIO)
    return base.replace(planner=base.planner.replace(max_evaluations=BUDGET))


@pytest.fixture(scope="module")
def problem(task):
    return Problem(task)


@pytest.fixture(scope="module")
def goals(problem):
    return grid_goals(problem.rollout.ee_start_world, 0.1, (0.1,), planar=True)


@pytest.fixture(scope="module")
def reference(task, problem, goals, tmp_path_factory):
    """The table computed here, goal after goal, by the worker function itself."""
    folder = tmp_path_factory.mktemp("reference")
    jobs = make_jobs(problem, goals, folder, problem.urdf_path)
    return [plan_goal(task, job).row for job in jobs]


def _same_table(rows, reference) -> None:
    """Same goals, seeds, reached flags, segments, evaluations; errors within ERROR_AGREEMENT."""
    assert [r["index"] for r in rows] == list(range(len(reference)))
    for row, ref in zip(rows, reference):
        for key in ("goal_x", "goal_y", "goal_z", "seed", "reached", "segments", "evaluations", "stop", "mode"):
            assert row[key] == ref[key], (key, row, ref)
        assert abs(row["error"] - ref["error"]) <= ERROR_AGREEMENT, (row, ref)


def _read_csv(path: Path) -> list[dict]:
    """results.csv back to typed rows."""

    def value(key, text):
        if text == "":
            return None
        if key in ("reached", "proven"):
            return text == "true"
        if key in ("index", "seed", "segments", "evaluations"):
            return int(text)
        if key in ("stop", "mode", "failure", "plan", "class", "reason"):
            return text
        return float(text)

    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == COLUMNS
        return [{k: value(k, v) for k, v in row.items()} for row in reader]


def _map(tmp_path: Path, *extra: str, name: str = "map") -> tuple[int, Path]:
    out = tmp_path / name
    code = main(["reach", str(PAPER_SCENARIO), "--out", str(out), *GRID, *extra])
    return code, out


# -- goal sets -------------------------------------------------------------------------


def test_grid_and_sphere_goal_sets():
    start = np.array([1.0, 2.0, 3.0])
    grid = grid_goals(start, 0.1, (0.2, 0.1, 0.0), planar=False)
    assert len(grid) == 5 * 3 * 1
    np.testing.assert_allclose(grid.points.mean(axis=0), start, atol=1e-12)
    assert np.isclose(np.diff(np.unique(grid.points[:, 0])), 0.1).all()
    planar = grid_goals(start, 0.1, (0.1,), planar=True)
    assert len(planar) == 9 and np.all(planar.points[:, 2] == 3.0)
    sphere = fibonacci_directions(50)
    np.testing.assert_allclose(np.linalg.norm(sphere, axis=1), 1.0)
    assert abs(sphere.mean(axis=0)).max() < 0.05  # spread evenly: the mean direction is near zero
    circle = circle_directions(8)
    np.testing.assert_allclose(circle[2], [0.0, 1.0, 0.0], atol=1e-12)
    goals = sphere_goals(start, [0.1, 0.2], 8, planar=True)
    np.testing.assert_allclose(np.linalg.norm(goals.points - start, axis=1), [0.1] * 8 + [0.2] * 8)
    assert np.all(goals.points[:, 2] == 3.0)


def test_targets_files(tmp_path):
    csv_file = tmp_path / "t.csv"
    csv_file.write_text("goal_x,goal_y,goal_z\n1,2,3\n\n4.5,5,6\n")
    assert read_targets(csv_file).points.tolist() == [[1, 2, 3], [4.5, 5, 6]]
    bare = tmp_path / "bare.csv"
    bare.write_text("1,2,3\n")
    assert read_targets(bare).points.tolist() == [[1, 2, 3]]
    js = tmp_path / "t.json"
    js.write_text(json.dumps({"targets": [[1, 2, 3], {"x": 4, "y": 5, "z": 6}]}))
    assert read_targets(js).points.tolist() == [[1, 2, 3], [4, 5, 6]]


def test_goal_seeds_depend_on_the_goal_and_base_seed_only():
    assert goal_seed(0, (1.0, 2.0, 3.0)) == goal_seed(0, [1, 2, 3])
    assert len({goal_seed(0, (1.0, 2.0, 3.0)), goal_seed(1, (1.0, 2.0, 3.0)), goal_seed(0, (1.0, 2.0, 3.1))}) == 3


# -- bad input ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, message",
    [
        (["--grid", "-0.1", "--extent", "0.2"], "--grid: must be a finite number > 0"),
        (["--grid", "nan", "--extent", "0.2"], "--grid: must be a finite number > 0"),
        (["--grid", "0.1"], "--extent: --grid needs --extent"),
        (["--grid", "0.1", "--extent", "0.1,-1"], "--extent: expected finite numbers >= 0"),
        (["--grid", "0.1", "--extent", "0.1,0.1,0.1"], "--extent: the arm is planar"),
        (["--grid", "0.0001", "--extent", "5"], "more than 200000"),
        (["--radius", "-0.2", "--directions", "8"], "--radius: expected finite numbers >= 0"),
        (["--radius", "0", "--directions", "8"], "--radius: must be a finite number > 0"),
        (["--radius", "0.2", "--directions", "0"], "--directions: must be an integer >= 1"),
        (["--radius", "0.2"], "--directions: --radius needs --directions N"),
        (["--grid", "0.1", "--extent", "0.1", "--radius", "0.2", "--directions", "3"], "give exactly one of"),
        ([], "give exactly one of"),
        (["--grid", "0.1", "--extent", "0.1", "--workers", "0"], "--workers: must be >= 1"),
        (["--grid", "0.1", "--extent", "0.1", "--max-evaluations", "0"], "--max-evaluations: must be >= 1"),
        (["--grid", "0.1", "--extent", "0.1", "--max-time", "nan"], "planner.max_time"),
    ],
)
def test_bad_goal_flags(tmp_path, capfd, args, message):
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "map", *args], message, tmp_path)


def test_bad_targets_files(tmp_path, capfd):
    cases = {
        "missing.csv": (None, "file not found"),
        "row.csv": ("1,2,3\n1,2\n", "line 2"),
        "nan.csv": ("1,2,nan\n", "not finite"),
        "words.csv": ("a,b,c\n", "line 1: expected X,Y,Z numbers"),
        "empty.csv": ("\n", "no points"),
        "bad.json": ("[[1, 2, 3], [1, 2]]", "point 1 is not three numbers"),
        "nan.json": ("[[1, 2, NaN]]", "malformed JSON"),
        "broken.json": ("[[1, 2, 3]", "malformed JSON"),
    }
    for name, (text, message) in cases.items():
        path = tmp_path / name
        if text is not None:
            path.write_text(text)
        exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "map", "--targets", path], message, tmp_path)


def test_bad_scenario_out_and_scheduler(tmp_path, capfd, monkeypatch):
    import hdc_pin.reachability.runners as reach_exec

    exit_2(capfd, ["reach", tmp_path / "nope.toml", "--out", tmp_path / "map", *GRID], "scenario file not found", tmp_path)
    file = tmp_path / "a_file"
    file.write_text("keep")
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", file, *GRID], "is a file, not a folder", tmp_path)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", other, *GRID], "is not empty and holds no reach.json", tmp_path)
    monkeypatch.setattr(reach_exec, "SCHEDULER_TIMEOUT", 2.0)
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "map", *GRID, "--scheduler", "tcp://127.0.0.1:9"], "--scheduler: cannot reach a Dask scheduler", tmp_path)
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", "tcp://127.0.0.1:9")
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "map", *GRID], "--scheduler: cannot reach", tmp_path)
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "map", *GRID, "--workers", "2"], "--workers:", tmp_path)


# -- local processes -----------------------------------------------------------------------


def test_local_map_writes_the_table_plans_and_pictures(tmp_path, reference, capsys):
    code, out = _map(tmp_path, "--workers", "2")
    assert code == 0
    printed = capsys.readouterr().out
    assert "9 goals (0 done before this run)" in printed and "\r" not in printed  # no bar when stdout is not a terminal
    rows = _read_csv(out / "results.csv")
    _same_table(rows, reference)
    reached = [r for r in rows if r["reached"]]
    assert 0 < len(reached) < len(rows)  # the grid crosses the edge of the reactionless workspace
    for row in rows:
        if row["reached"]:
            plan = hdc_pin.load_plan(out / row["plan"])  # a real plan file, replayable by verify
            assert plan.result["status"] == "reached" and plan.result["source"] == "reach"
            np.testing.assert_allclose(plan.goal, [row["goal_x"], row["goal_y"], row["goal_z"]])
            assert main(["verify", str(out / row["plan"]), "--max-attitude-deviation", "1e-8", "--max-position-error", "0.001"]) == 0
        else:
            assert row["plan"] is None and row["stop"] == "max_evaluations"
    assert sorted(p.name for p in (out / "plans").iterdir()) == sorted(Path(r["plan"]).name for r in reached)
    assert (out / "map.png").stat().st_size > 10000 and (out / "map.html").stat().st_size > 10000
    hidden = [p for p in out.rglob(".*")]  # the folder's lock file stays, empty (docs/formats.md)
    assert hidden == [out / ".lock"] and (out / ".lock").stat().st_size == 0, f"temporary files left behind: {hidden}"
    capsys.readouterr()
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(out), *GRID]) == 0  # finished: nothing planned again
    assert "9 goals (9 done before this run)" in capsys.readouterr().out


def test_api_one_worker_gives_the_same_table(task, goals, reference):
    table = hdc_pin.reach(task, goals, workers=1)
    assert table.columns == COLUMNS and len(table) == 9
    _same_table(list(table.rows), reference)
    assert table.reached_share == sum(r["reached"] for r in reference) / 9
    assert all(p is None for p in table.column("plan"))  # no folder: no plan files


def test_another_map_in_the_folder_is_refused(tmp_path, capfd):
    out = tmp_path / "map"
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(out), "--radius", "0.05", "--directions", "2", "--max-evaluations", "50", "--workers", "1"]) == 0
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", out, "--radius", "0.05", "--directions", "2", "--max-evaluations", "60"], "holds another map: planner.max_evaluations (50 there, 60 here)", tmp_path)
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", out, "--radius", "0.05", "--directions", "3", "--max-evaluations", "50"], "holds another map: the goal set", tmp_path)


def _spawned_workers() -> list:
    import psutil

    return [p for p in psutil.Process().children() if "multiprocessing.spawn" in " ".join(p.cmdline()) and "resource_tracker" not in " ".join(p.cmdline())]


def test_local_worker_killed_mid_map(task, goals, reference, tmp_path):
    """A worker process killed while planning: its goals go to a new pool; nothing lost, nothing duplicated."""
    killed = []

    def kill_one(row, done, total, reached):
        if row is not None and not killed:
            victim = _spawned_workers()[0]
            killed.append(victim.pid)
            victim.kill()

    table = reach(task, goals, out=tmp_path / "map", workers=2, progress=kill_one, pictures=False)
    assert killed
    _same_table(list(table.rows), reference)
    assert len(list((tmp_path / "map" / "goals").iterdir())) == 9
    _same_table(_read_csv(tmp_path / "map" / "results.csv"), reference)


def test_interrupted_map_is_resumed(tmp_path, reference):
    """Ctrl-C (SIGINT) mid-map: exit 130, the finished goals kept; the same command then finishes the rest."""
    out = tmp_path / "map"
    command = [sys.executable, "-m", "hdc_pin.cli", "reach", str(PAPER_SCENARIO), "--out", str(out), *GRID, "--workers", "1"]
    returncode, err, _ = signal_mid_map(command, out, signal.SIGINT, WAIT)
    assert returncode == 130 and b"hdc-pin: interrupted" in err, err
    finished = sorted(int(p.stem) for p in (out / "goals").glob("*.json"))
    assert 2 <= len(finished) < 9
    kept = _read_csv(out / "results.csv")
    assert [r["index"] for r in kept] == finished  # the table holds exactly the finished goals
    for row in kept:
        ref = reference[row["index"]]
        assert row["reached"] == ref["reached"] and abs(row["error"] - ref["error"]) <= ERROR_AGREEMENT
    before = {i: (out / row_name(i)).read_bytes() for i in finished}
    resumed = subprocess.run(command, capture_output=True, timeout=WAIT, cwd=ROOT)
    assert resumed.returncode == 0, resumed.stderr
    assert f"9 goals ({len(finished)} done before this run)".encode() in resumed.stdout
    assert all((out / row_name(i)).read_bytes() == data for i, data in before.items())  # finished goals not planned again
    _same_table(_read_csv(out / "results.csv"), reference)


def test_progress_bar_on_a_terminal(tmp_path):
    """On a terminal, tqdm shows done/total and the reached share."""
    import fcntl
    import struct
    import termios

    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))  # a terminal 100 columns wide
    command = [sys.executable, "-m", "hdc_pin.cli", "reach", str(PAPER_SCENARIO), "--out", str(tmp_path / "map"),
               "--radius", "0.05", "--directions", "2", "--max-evaluations", "50", "--workers", "1", "--no-pictures"]  # fmt: skip
    process = subprocess.Popen(command, stdout=follower, stderr=subprocess.PIPE, cwd=ROOT)
    os.close(follower)
    screen = b""
    deadline = time.monotonic() + WAIT
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([leader], [], [], 0.5)
            if ready:
                try:
                    chunk = os.read(leader, 4096)
                except OSError:  # the terminal closed: the command ended
                    break
                if not chunk:
                    break
                screen += chunk
            elif process.poll() is not None:
                break
        process.wait(timeout=WAIT)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
        os.close(leader)
    text = screen.decode("utf-8", "replace")
    assert process.returncode == 0, process.stderr.read()
    assert "2/2" in text and "reached" in text and "goal" in text, text


def test_a_goal_that_raises_is_recorded_as_failed(task, goals, tmp_path, monkeypatch):
    """A thread-based LocalCluster in this process sees the patched planner: goal 4 raises, the map goes on."""
    from distributed import Client, LocalCluster

    import hdc_pin.reachability.worker as worker

    real = worker.plan

    def flaky(problem, *args, **kwargs):
        if np.allclose(problem.goal, goals.points[4]):
            raise RuntimeError("boom at goal 4")
        return real(problem, *args, **kwargs)

    monkeypatch.setattr(worker, "plan", flaky)  # the planner as the worker calls it
    some = goals.points[3:6]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, Client(cluster, set_as_default=False) as client:
        table = reach(task, some, client, out=tmp_path / "map", pictures=False)
    failed = [r for r in table.rows if r["stop"] == "failed"]
    assert [r["index"] for r in failed] == [1] and failed[0]["failure"] == "RuntimeError: boom at goal 4"
    assert not failed[0]["reached"] and failed[0]["plan"] is None
    assert [r["stop"] for r in table.rows if r["index"] != 1] == ["target_reached", "target_reached"]
    assert _read_csv(tmp_path / "map" / "results.csv")[1]["failure"] == "RuntimeError: boom at goal 4"


# -- Dask ----------------------------------------------------------------------------------


def test_local_cluster_gives_the_same_table_and_survives_a_killed_worker(task, goals, reference, tmp_path):
    """A real 2-process LocalCluster: the same table; then a worker killed while planning: its goals re-run."""
    from hdc_pin.reachability.cluster import local_cluster

    with local_cluster(2) as client:
        table = reach(task, goals, client, out=tmp_path / "map", pictures=False)
        _same_table(list(table.rows), reference)

        pids = client.run(os.getpid)
        killed = []

        def kill_busy(row, done, total, reached):
            if row is None or killed:
                return
            busy = [address for address, keys in client.processing().items() if keys]
            if busy:
                killed.append(busy[0])
                os.kill(pids[busy[0]], signal.SIGKILL)

        again = reach(task, goals, client, out=tmp_path / "again", progress=kill_busy, pictures=False)
        assert killed, "no worker was planning when the first goal finished"
        _same_table(list(again.rows), reference)
        assert sorted(int(p.stem) for p in (tmp_path / "again" / "goals").iterdir()) == list(range(9))


def test_external_scheduler_through_the_command_line(tmp_path, reference, capsys, monkeypatch):
    """`dask scheduler` and `dask worker` started here on 127.0.0.1, used through --scheduler and the environment."""
    from hdc_pin.reachability.cluster import ExternalCluster

    with ExternalCluster(workers=2) as cluster:
        cluster.client().close()  # both workers joined
        code, out = _map(tmp_path, "--scheduler", cluster.address)
        assert code == 0 and f"on Dask scheduler {cluster.address}" in capsys.readouterr().out
        _same_table(_read_csv(out / "results.csv"), reference)
        targets = tmp_path / "targets.csv"
        targets.write_text("x,y,z\n" + "\n".join(",".join(repr(v) for v in (r["goal_x"], r["goal_y"], r["goal_z"])) for r in reference[:3]))
        monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", cluster.address)
        assert main(["reach", str(PAPER_SCENARIO), "--out", str(tmp_path / "env"), "--targets", str(targets), "--max-evaluations", str(BUDGET)]) == 0
        assert f"on Dask scheduler {cluster.address}" in capsys.readouterr().out
        _same_table(_read_csv(tmp_path / "env" / "results.csv"), reference[:3])
    assert cluster.scheduler.poll() is not None and cluster.worker.poll() is not None


# -- pictures and the package -----------------------------------------------------------------


def test_map_figure_of_a_spatial_grid_has_three_slices(tmp_path):
    """A 3 x 3 x 3 grid drawn as three slices through the start (a table made here, not planned)."""
    from hdc_pin.present.reach_pictures import figure_map, goal_colours
    from hdc_pin.reachability.map import ReachTable

    start = np.array([0.1, 0.2, 0.3])
    points = grid_goals(start, 0.05, (0.05,), planar=False).points
    rows = tuple(
        dict.fromkeys(COLUMNS) | {"index": i, "goal_x": p[0], "goal_y": p[1], "goal_z": p[2], "reached": i % 2 == 0,
                                  "arc": float(i), "stop": "failed" if i == 1 else "target_reached"}
        for i, p in enumerate(points)
    )  # fmt: skip
    table = ReachTable(rows, tuple(start), planar=False)
    figure_map(table, tmp_path / "map.png", slice_half_width=0.025)
    from matplotlib.image import imread

    image = imread(tmp_path / "map.png")
    assert image.shape[1] > 2.5 * image.shape[0]  # three panels side by side
    colours = goal_colours(table)
    assert tuple(colours[1]) == (0.85, 0.1, 0.1) and tuple(colours[3]) == (0.62, 0.62, 0.62)


def test_map_html_holds_the_arm_and_the_point_cloud(tmp_path):
    import base64
    import re

    out = tmp_path / "map"
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(out), "--radius", "0.05", "--directions", "3", "--max-evaluations", "50", "--workers", "1"]) == 0
    text = (out / "map.html").read_text()
    commands = [base64.b64decode(c) for c in re.findall(r'"([A-Za-z0-9+/=]{40,})"', text)]
    assert any(b"PointsMaterial" in c for c in commands) and any(b"robot" in c for c in commands)
    assert "3 goals" in text or "of 3 goals" in text


def test_import_and_help_load_no_dask():
    code = "import sys, hdc_pin, hdc_pin.cli; hdc_pin.cli.build_parser(); print(sorted(m for m in ('dask', 'distributed', 'tqdm', 'matplotlib') if m in sys.modules)); assert callable(hdc_pin.reach)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True).stdout
    assert out.strip() == "[]"


def test_every_column_is_documented():
    """docs/formats.md describes every column of the results table."""
    text = (ROOT / "docs" / "formats.md").read_text()
    table = text[text.index("| column | unit | meaning |") : text.index("**Resuming.**")]
    assert [name for name in COLUMNS if f"**{name}**" not in table] == []
