"""The folder of a reachability map: what it holds, how results are kept, how a rerun resumes.

Layout of ``DIR`` (docs/formats.md, "hdc-pin reach")::

    reach.json            what the map is: format, version, task digest, planner options, goal set (every point)
    start.json            a plan file of the arm staying at its start (for the viewer and the figure)
    robot.urdf            the composed URDF, for a robot made of an arm and a base (the plans point at it)
    goals/000042.json     the table row of goal 42, written once the goal is finished
    plans/goal_000042.json  the plan file of goal 42, if it was reached (written before its row)
    results.csv           the table: one row per finished goal, in goal order

Every file is written atomically (:func:`hdc_pin.files.write_atomically`):
a goal is finished exactly when its row file exists, and its plan file is
complete by then. ``results.csv`` is rebuilt from the rows. A rerun with the
same ``reach.json`` skips the finished goals; another task, other planner
options or another goal set is refused (:class:`MapMismatch`), so one folder
never mixes two maps.
"""

from __future__ import annotations

import csv
import io
import json
import math
import tempfile
from collections.abc import Iterable
from pathlib import Path

from ..exceptions import MapMismatch, OutputError
from ..files import write_atomically
from ..planfile.format import write_plan_document
from .worker import COLUMNS, GoalOutcome

FORMAT = "hdc-pin-reach"
VERSION = 1
MANIFEST = "reach.json"
TABLE = "results.csv"
START_PLAN = "start.json"
COMPOSED_URDF = "robot.urdf"
ROWS = "goals"


def row_name(index: int) -> str:
    """The row file of goal ``index``, relative to the map folder."""
    return f"{ROWS}/{index:06d}.json"


def plan_name(index: int) -> str:
    """The plan file of goal ``index``, relative to the map folder."""
    return f"plans/goal_{index:06d}.json"


def _differences(stored: dict, wanted: dict) -> list[str]:
    """What differs between two manifests, in words."""
    out = []
    if stored.get("task") != wanted["task"]:
        out.append("the scenario (robot, start, rollout or search space)")
    for key, value in wanted["planner"].items():
        if stored.get("planner", {}).get(key) != value:
            out.append(f"planner.{key} ({stored.get('planner', {}).get(key)!r} there, {value!r} here)")
    goals, there = wanted["goals"], stored.get("goals", {})
    if there.get("points") != goals["points"]:
        out.append(f"the goal set ({there.get('kind')} of {there.get('count')} goals there, {goals['kind']} of {goals['count']} here)")
    return out


def _jsonable(value):
    """Plain JSON data (tuples as lists, paths as strings)."""
    return json.loads(json.dumps(value, default=str))


class MapFolder:
    """A map folder, opened for one map (created, or checked against ``manifest`` to resume).

    Args:
        folder: The map folder ``DIR``.
        manifest: ``task`` (digest), ``planner`` (options) and ``goals``
            (:meth:`~hdc_pin.reachability.goals.GoalSet.describe`); format and version are added.

    Raises:
        OutputError: ``DIR`` is a file, holds other files and no ``reach.json``,
            or cannot be written; its ``reach.json`` is unreadable or of another format.
        MapMismatch: ``DIR`` holds another map.
    """

    def __init__(self, folder: str | Path, manifest: dict) -> None:
        self.folder = folder = Path(folder)
        self.manifest = {"format": FORMAT, "version": VERSION, **_jsonable(manifest)}
        path = folder / MANIFEST
        if folder.exists() and not folder.is_dir():
            raise OutputError(folder, "is a file, not a folder: --out names the map folder")
        if path.is_file():
            stored = self._read_manifest(path)
            differences = _differences(stored, self.manifest)
            if differences:
                raise MapMismatch(
                    folder,
                    f"holds another map: {'; '.join(differences[:3])}. Rerun with the same scenario, goals and "
                    "options to resume it, or choose another --out",
                )
            self.resumed = True
        else:
            if folder.is_dir() and any(folder.iterdir()):
                raise OutputError(folder, f"is not empty and holds no {MANIFEST}: choose a new or empty folder for the map")
            self.resumed = False
        self._check_writable()

    def _read_manifest(self, path: Path) -> dict:
        try:
            stored = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as e:
            raise OutputError(path, f"cannot read the map's manifest ({e})") from None
        if not isinstance(stored, dict) or stored.get("format") != FORMAT:
            raise OutputError(path, f"is not a map manifest (format {FORMAT!r})")
        if stored.get("version") != VERSION:
            raise OutputError(path, f"map version {stored.get('version')!r}; this hdc-pin reads version {VERSION}")
        return stored

    def _check_writable(self) -> None:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=self.folder, prefix=".probe."):
                pass
        except OSError as e:
            raise OutputError(self.folder, f"cannot write the map folder ({e.strerror or e})") from None

    def begin(self, composed_urdf: str | None) -> None:
        """Write the composed URDF (if any) and ``reach.json`` (a new map), before any goal is planned."""
        if composed_urdf is not None:
            urdf = self.folder / COMPOSED_URDF
            if not urdf.is_file() or urdf.read_text(encoding="utf-8") != composed_urdf:
                write_atomically(urdf, composed_urdf)
        if not self.resumed:
            write_atomically(self.folder / MANIFEST, json.dumps(self.manifest, allow_nan=False) + "\n")

    def has_start_plan(self) -> bool:
        """``start.json`` is there."""
        return (self.folder / START_PLAN).is_file()

    def write_start_plan(self, document: dict) -> None:
        """Write ``start.json``: the plan of the arm staying at its start."""
        write_plan_document(self.folder / START_PLAN, document)

    def finished(self) -> dict[int, dict]:
        """The rows of the finished goals, by index (a row file that cannot be read does not count)."""
        rows: dict[int, dict] = {}
        count = self.manifest["goals"]["count"]
        for path in sorted((self.folder / ROWS).glob("*.json")):
            try:
                row = json.loads(path.read_text(encoding="utf-8"))
                index = int(row["index"])
            except (OSError, ValueError, KeyError, TypeError):
                continue
            if 0 <= index < count and path.name == Path(row_name(index)).name:
                rows[index] = row
        return rows

    def record(self, outcome: GoalOutcome) -> dict:
        """Write a finished goal: its plan file (if reached), then its row file. Returns the row."""
        row = dict(outcome.row)
        index = int(row["index"])
        row["plan"] = None
        if outcome.document is not None:
            write_plan_document(self.folder / plan_name(index), outcome.document)
            row["plan"] = plan_name(index)
        row["worker_time"] = outcome.worker_time
        write_atomically(self.folder / row_name(index), json.dumps(row, allow_nan=False) + "\n")
        return row

    def write_table(self, rows: Iterable[dict]) -> Path:
        """Rewrite ``results.csv`` from ``rows`` (sorted by index)."""
        path = self.folder / TABLE
        write_atomically(path, table_csv(rows))
        return path


def format_value(value) -> str:
    """One CSV cell: empty for None (or NaN), ``true``/``false``, floats in full precision."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def table_csv(rows: Iterable[dict]) -> str:
    """The results table as CSV text: the header :data:`~hdc_pin.reachability.worker.COLUMNS`, one line per row by index."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in sorted(rows, key=lambda r: r["index"]):
        writer.writerow([format_value(row.get(c)) for c in COLUMNS])
    return buffer.getvalue()
