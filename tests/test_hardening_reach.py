"""Issue 21 (second hardening round): the defects of ``hdc-pin reach``, the URDF check cache,
the long mode and the plan loaders.

As in ``tests/test_hardening.py``: each test drives the command line through
``main([...])`` (or a subprocess where a signal is sent), asserts the exit
code, the one-line message and that nothing was written or damaged. Test
names carry the issue's item numbers.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import PAPER_SCENARIO, PLANAR_URDF, exit_2, scenario_variant, signal_mid_map, snapshot

from hdc_pin.cli import main
from hdc_pin.reachability.store import row_name

#: A small map: 9 goals of the planar arm, a tiny budget (each goal takes well under a second).
QUICK = ["--grid", "0.1", "--extent", "0.1", "--max-evaluations", "20", "--no-pictures"]
#: Bound of every wait on a subprocess [s].
WAIT = 120.0


def _reach(out: Path, *extra) -> int:
    return main(["reach", str(PAPER_SCENARIO), "--out", str(out), *QUICK, "--workers", "1", *map(str, extra)])


@pytest.fixture(scope="module")
def finished_map(tmp_path_factory) -> Path:
    """A finished 9-goal map folder (copied by the tests that change it)."""
    out = tmp_path_factory.mktemp("map") / "map"
    assert _reach(out) == 0
    return out


def _copy_map(source: Path, folder: Path) -> Path:
    import shutil

    out = folder / "map"
    shutil.copytree(source, out)
    return out


def _table(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


# -- High -------------------------------------------------------------------------------


def test_04_resume_replans_rows_that_contradict_the_manifest(finished_map, tmp_path, capfd):
    """A row with another goal and ``reached: true`` (its plan file gone), a row whose
    ``reached`` is the string "false", a row of another seed: each is planned again, and
    said so; the summary counts what the CSV shows."""
    out = _copy_map(finished_map, tmp_path)
    rows = {i: json.loads((out / row_name(i)).read_text()) for i in range(9)}
    reached = [i for i, r in rows.items() if r["reached"]]
    unreached = [i for i, r in rows.items() if not r["reached"]]
    assert reached and unreached
    moved, stringly, reseeded = reached[0], unreached[0], reached[1]
    original = {i: dict(rows[i]) for i in (moved, stringly, reseeded)}
    rows[moved].update(goal_x=rows[moved]["goal_x"] + 0.5)
    (out / rows[moved]["plan"]).unlink()
    rows[stringly]["reached"] = "false"
    rows[reseeded]["seed"] += 1
    for i in (moved, stringly, reseeded):
        (out / row_name(i)).write_text(json.dumps(rows[i]))
    capfd.readouterr()
    assert _reach(out) == 0
    printed = capfd.readouterr().out
    assert "planned 3 goals again whose row files disagreed with the map" in printed, printed
    assert "9 goals (6 done before this run)" in printed
    for i in (moved, stringly, reseeded):
        again = json.loads((out / row_name(i)).read_text())
        for key in ("goal_x", "goal_y", "goal_z", "seed", "reached", "segments", "evaluations"):
            assert again[key] == original[i][key], (i, key)
    table = _table(out)
    shown = sum(r["reached"] == "true" for r in table)
    assert f", {shown} reached (" in printed and all(r["reached"] in ("true", "false") for r in table)


# -- Medium ------------------------------------------------------------------------------


def test_05_a_planted_cache_record_never_changes_a_verdict(tmp_path, capfd, monkeypatch):
    """A record that claims a URDF with ``mass="nan"`` passed (or hides its mimic joint), and a
    FIFO at the record's path: simulate still checks the URDF, in bounded time."""
    from hdc_pin.urdf_cache import _record_path, cache_folder

    monkeypatch.setenv("HDC_PIN_CACHE_DIR", str(tmp_path / "cache"))
    good = PLANAR_URDF.read_text()
    nan = good.replace('<mass value="2.0"/>', '<mass value="nan"/>', 1)
    assert nan != good
    folder = tmp_path / "robot"
    folder.mkdir()
    urdf = folder / "planar.urdf"
    urdf.write_text(nan)
    scenario = scenario_variant(folder, PAPER_SCENARIO, **{f'"{PLANAR_URDF}"': '"planar.urdf"'})
    # a record copied from the good URDF's check, planted under the bad text's name
    assert main(["simulate", str(PAPER_SCENARIO), "--segments", "1:0.1", "--out", str(tmp_path / "ok.json")]) == 0
    (good_record,) = cache_folder().iterdir()
    planted = _record_path(cache_folder(), nan)
    planted.write_text(good_record.read_text())
    exit_2(capfd, ["simulate", scenario, "--segments", "1:0.1", "--out", folder / "plan.json"], "link 'link1' has mass nan kg", folder)
    # the same with a record rewritten to name the bad text's digest
    import hashlib

    facts = json.loads(good_record.read_text())
    facts["urdf_sha256"] = hashlib.sha256(nan.encode()).hexdigest()
    planted.write_text(json.dumps(facts))
    exit_2(capfd, ["simulate", scenario, "--segments", "1:0.1", "--out", folder / "plan.json"], "link 'link1' has mass nan kg", folder)
    # a FIFO where the record would be: no hang, the URDF checked
    planted.unlink()
    os.mkfifo(planted)
    tic = time.perf_counter()
    exit_2(capfd, ["simulate", scenario, "--segments", "1:0.1", "--out", folder / "plan.json"], "link 'link1' has mass nan kg", folder)
    assert time.perf_counter() - tic < 30
    # a record that hides a mimic joint is not taken
    from hdc_pin.urdf_cache import quick_facts

    mimic = good.replace('<joint name="joint3" type="revolute">', '<joint name="joint3" type="revolute"><mimic joint="joint2"/>', 1)
    assert mimic != good and quick_facts(mimic)["mimic"] == {"joint3": "joint2"}
    from hdc_pin.urdf_cache import _summary_from_record

    facts = dict(json.loads(good_record.read_text()), urdf_sha256=hashlib.sha256(mimic.encode()).hexdigest())
    hidden = tmp_path / "hidden.json"
    hidden.write_text(json.dumps(facts))
    assert _summary_from_record(hidden, mimic) is None
    assert _summary_from_record(good_record, good) is not None  # an honest record is used


def test_06_no_traceback_from_odd_inputs(finished_map, tmp_path, capfd):
    big = tmp_path / "big.json"
    big.write_text("[[1" + "0" * 400 + ", 0, 0]]")
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--targets", big], "point 0 is not finite", tmp_path)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000 + "]" * 100000)
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--targets", deep], "nested too deeply", tmp_path)
    wide = tmp_path / "wide.csv"
    wide.write_text("1,2," + "3" * 200000 + "\n")
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--targets", wide], "not CSV", tmp_path)
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--grid", "1e-10", "--extent", "1e300"], "more than 200000 goals", tmp_path)
    for key in ("planner", "goals"):
        out = _copy_map(finished_map, tmp_path / key)
        manifest = json.loads((out / "reach.json").read_text())
        manifest[key] = []
        (out / "reach.json").write_text(json.dumps(manifest))
        exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", out, *QUICK], "holds another map", out)
    for name in ("results.csv", "start.json"):
        out = _copy_map(finished_map, tmp_path / name)
        (out / name).unlink()
        (out / name).mkdir()
        exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", out, *QUICK], f"{name}: is not a regular file", out)
    out = _copy_map(finished_map, tmp_path / "plan")
    (out / row_name(4)).unlink()
    plan = out / "plans" / "goal_000004.json"
    if plan.exists():
        plan.unlink()
    plan.mkdir()
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", out, *QUICK], "goal_000004.json: is not a regular file", out)
    # a row file {"index": 1}: planned again, no traceback
    out = _copy_map(finished_map, tmp_path / "row")
    (out / row_name(1)).write_text('{"index": 1}')
    assert _reach(out) == 0
    assert json.loads((out / row_name(1)).read_text())["goal_x"] is not None


def test_06_a_full_disk_mid_map_exits_2(tmp_path, capfd, monkeypatch):
    import hdc_pin.files

    real = hdc_pin.files.os.fsync
    calls = []

    def fsync(fd):
        calls.append(fd)
        if len(calls) > 4:  # the manifest and the start plan go through, then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(hdc_pin.files.os, "fsync", fsync)
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", *QUICK, "--workers", "1"], "No space left on device")


def test_07_targets_are_read_bounded(tmp_path, capfd):
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--targets", "/dev/zero"], "not a regular file", tmp_path)
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    tic = time.perf_counter()
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--targets", fifo], "not a regular file", tmp_path)
    assert time.perf_counter() - tic < 20
    many = tmp_path / "many.csv"
    many.write_text("1,2,3\n" * 1_000_000)
    tic = time.perf_counter()
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--targets", many], "more than the 200000 goals", tmp_path)
    assert time.perf_counter() - tic < 8
    huge = tmp_path / "huge.csv"
    with open(huge, "wb") as f:
        f.truncate(40 << 20)  # sparse: 40 MiB of zero bytes
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--targets", huge], "larger than 32 MiB", tmp_path)


def _workers_of(pid: int) -> list[int]:
    import psutil

    return [p.pid for p in psutil.Process(pid).children(recursive=True)]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_09_sigterm_and_sighup_stop_a_map_as_ctrl_c(tmp_path, sig):
    import psutil

    out = tmp_path / "map"
    command = [sys.executable, "-m", "hdc_pin.cli", "reach", str(PAPER_SCENARIO), "--out", str(out), "--grid", "0.1", "--extent", "0.1",
               "--max-evaluations", "300", "--workers", "1", "--no-pictures"]  # fmt: skip
    def workers_seen(process):
        workers = _workers_of(process.pid)
        assert workers
        return workers

    returncode, err, workers = signal_mid_map(command, out, sig, WAIT, before=workers_seen)
    assert returncode == 130 and b"hdc-pin: interrupted" in err, err
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE for p in workers):
        time.sleep(0.1)
    assert not any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE for p in workers)
    finished = sorted(int(p.stem) for p in (out / "goals").glob("*.json"))
    assert [int(r["index"]) for r in _table(out)] == finished  # results.csv rebuilt from the rows


class _FakePeer:
    """A TCP server on 127.0.0.1 that is not a Dask scheduler: silent, or answering like HTTP."""

    def __init__(self, answer: bytes | None) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.answer, self.conns = answer, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            self.conns.append(conn)
            if self.answer is not None:
                conn.sendall(self.answer)

    def close(self) -> None:
        self.server.close()
        for conn in self.conns:
            conn.close()


def test_10_scheduler_that_is_not_one_exits_2_in_bounded_time(tmp_path, capfd, monkeypatch):
    import hdc_pin.reachability.runners as runners

    monkeypatch.setattr(runners, "SCHEDULER_TIMEOUT", 2.0)
    for answer in (None, b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n"):
        peer = _FakePeer(answer)
        try:
            tic = time.perf_counter()
            exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", *QUICK, "--scheduler", f"tcp://127.0.0.1:{peer.port}"],
                   "--scheduler: cannot reach a Dask scheduler", tmp_path)  # fmt: skip
            assert time.perf_counter() - tic < 8
        finally:
            peer.close()
    for address, message in (("not a url", "not a scheduler address"), ("http://localhost:8786", "scheme 'http'"), ("tcp://127.0.0.1", "missing port")):
        tic = time.perf_counter()
        exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", *QUICK, "--scheduler", address], message, tmp_path)
        assert time.perf_counter() - tic < 5


def test_15_long_mode_unreachable_goal_says_long(tmp_path, capfd):
    """(Item 15) ``--mode long`` to a goal out of reach reports a long plan, not "slots plan"."""
    capfd.readouterr()
    assert main(["plan", str(PAPER_SCENARIO), "--mode", "long", "--target", "30,30,0", "--out", str(tmp_path / "p.json")]) == 1
    out = capfd.readouterr().out
    assert "\nlong plan:" in out and "slots plan" not in out and "farther than the arm can reach" in out


def test_12_workers_are_clamped_to_the_cores(tmp_path, capfd):
    cores = len(os.sched_getaffinity(0))
    targets = tmp_path / "one.csv"
    targets.write_text("3.3,0.7,0\n")
    capfd.readouterr()
    assert main(["reach", str(PAPER_SCENARIO), "--out", str(tmp_path / "m"), "--targets", str(targets), "--max-evaluations", "5",
                 "--no-pictures", "--workers", "1024"]) == 0  # fmt: skip
    assert f"--workers 1024: this machine has {cores} cores; running {cores} worker processes" in capfd.readouterr().out


# -- Low ---------------------------------------------------------------------------------


def test_15_messages(tmp_path, capfd):
    err = exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--grid", "1e-300", "--extent", "1"], "more than 200000 goals", tmp_path)
    assert len(err) < 200
    radii = ",".join(["0.1"] * 101)
    err = exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--radius", radii, "--directions", "4"], "expected 1 to 100 numbers", tmp_path)
    assert " or " not in err
    # a BOM before a targets CSV header, and before a URDF
    targets = tmp_path / "bom.csv"
    targets.write_bytes(b"\xef\xbb\xbfx,y,z\n3.3,0.7,0\n")
    from hdc_pin.reachability.goals import read_targets

    assert read_targets(targets).points.tolist() == [[3.3, 0.7, 0.0]]
    urdf = tmp_path / "bom.urdf"
    urdf.write_bytes(b"\xef\xbb\xbf" + PLANAR_URDF.read_bytes())
    scenario = scenario_variant(tmp_path, PAPER_SCENARIO, **{f'"{PLANAR_URDF}"': '"bom.urdf"'})
    assert main(["simulate", str(scenario), "--segments", "1:0.1", "--out", str(tmp_path / "p.json")]) == 0


def test_16_figures_and_replay_refuse_a_plan_with_primitive_999(tmp_path, capfd):
    plan = tmp_path / "plan.json"
    assert main(["simulate", str(PAPER_SCENARIO), "--segments", "1:0.5,2:0.5", "--out", str(plan)]) == 0
    doc = json.loads(plan.read_text())
    doc["segments"][0]["primitive"] = 999
    bad = tmp_path / "p999.json"
    bad.write_text(json.dumps(doc))
    out = tmp_path / "out"
    out.mkdir()
    assert main(["verify", str(bad)]) == 1
    exit_2(capfd, ["figures", bad, "--out-dir", out / "figures"], "segments[0].primitive is 999", out)
    exit_2(capfd, ["replay", bad, "--html", out / "replay.html"], "segments[0].primitive is 999", out)


def test_18_minor(finished_map, tmp_path, capfd):
    """``--scheduler ''`` is refused, ``--extent`` with ``--radius`` is refused, a second run on a
    folder another run holds is refused, and a corrupt start.json is written again before planning."""
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", *QUICK, "--scheduler", ""], "--scheduler: is empty", tmp_path)
    exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", tmp_path / "m", "--radius", "0.1", "--directions", "4", "--extent", "1"], "--extent: goes with --grid only", tmp_path)
    out = _copy_map(finished_map, tmp_path)
    import fcntl

    with open(out / ".lock", "a") as held:
        fcntl.flock(held.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)  # another run holds the folder
        exit_2(capfd, ["reach", PAPER_SCENARIO, "--out", out, *QUICK], "is in use by another 'hdc-pin reach' run", out)
    (out / "start.json").write_text("{ corrupt")
    (out / row_name(2)).unlink()
    before = snapshot(out / "plans")
    assert _reach(out) == 0
    assert json.loads((out / "start.json").read_text())["format"] == "hdc-pin-plan"
    assert (out / row_name(2)).is_file() and set(snapshot(out / "plans")) >= set(before)
