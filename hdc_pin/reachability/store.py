"""The folder of a reachability map: what it holds, how results are kept, how a rerun resumes.

Layout of ``DIR`` (docs/formats.md, "hdc-pin reach")::

    reach.json            what the map is: format, version, task digest, planner options, goal set (every point)
    start.json            a plan file of the arm staying at its start (for the viewer and the figure)
    robot.urdf            the URDF every plan of the map points at (the model's, or the composed one of an arm on a base)
    goals/000042.json     the table row of goal 42, written once the goal is finished
    plans/goal_000042.json  the plan file of goal 42, if it was reached (written before its row)
    results.csv           the table: one row per finished goal, in goal order
    results.parquet       the same table, typed columns (pyarrow)

Every file is written atomically (:func:`hdc_pin.files.write_atomically`):
a goal is finished exactly when its row file exists, and its plan file is
complete by then. ``results.csv`` is rebuilt from the rows. A rerun with the
same ``reach.json`` skips the finished goals; another task, other planner
options or another goal set is refused (:class:`MapMismatch`), so one folder
never mixes two maps.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from ..exceptions import MapMismatch, OutputError
from ..files import write_output, write_outputs_together
from ..planfile.format import write_plan_document
from .table import ROW_TYPES, class_problem, of_type, table_csv, table_parquet, type_name
from .worker import CLASS_COLUMNS, GoalOutcome

FORMAT = "hdc-pin-reach"
VERSION = 1
MANIFEST = "reach.json"
TABLE = "results.csv"
PARQUET = "results.parquet"
START_PLAN = "start.json"
COMPOSED_URDF = "robot.urdf"
ROWS = "goals"
#: The lock file of a running map (:meth:`MapFolder._take_lock`).
LOCK = ".lock"


def read_manifest(path: Path) -> dict:
    """A map's ``reach.json``, checked to be of this format and version.

    Raises:
        OutputError: Unreadable, not JSON, another format or version.
    """
    try:
        stored = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        raise OutputError(path, f"cannot read the map's manifest ({e})") from None
    if not isinstance(stored, dict) or stored.get("format") != FORMAT:
        raise OutputError(path, f"is not a map manifest (format {FORMAT!r})")
    if stored.get("version") != VERSION:
        raise OutputError(path, f"map version {stored.get('version')!r}; this hdc-pin reads version {VERSION}")
    return stored


def map_urdf_reference(index: int) -> str:
    """``robot.urdf`` of the plan file of goal ``index``: the map's ``robot.urdf``, relative to the plan (``../robot.urdf``)."""
    return Path(os.path.relpath(COMPOSED_URDF, Path(plan_name(index)).parent)).as_posix()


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
    planner = stored.get("planner") if isinstance(stored.get("planner"), dict) else {}
    for key, value in wanted["planner"].items():
        if planner.get(key) != value:
            out.append(f"planner.{key} ({planner.get(key)!r} there, {value!r} here)")
    goals = wanted["goals"]
    there = stored.get("goals") if isinstance(stored.get("goals"), dict) else {}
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
        compact: Write the plan files of reached goals in the compact encoding (version 2;
            not part of the map: a folder may hold both kinds).

    Raises:
        OutputError: ``DIR`` is a file, holds other files and no ``reach.json``,
            or cannot be written; its ``reach.json`` is unreadable or of another format.
        MapMismatch: ``DIR`` holds another map.
    """

    def __init__(self, folder: str | Path, manifest: dict, compact: bool = False) -> None:
        self.compact = compact
        self.folder = folder = Path(folder)
        self.manifest = {"format": FORMAT, "version": VERSION, **_jsonable(manifest)}
        path = folder / MANIFEST
        if folder.exists() and not folder.is_dir():
            raise OutputError(folder, "is a file, not a folder: --out names the map folder")
        self._check_kinds()
        if path.is_file():
            stored = read_manifest(path)
            differences = _differences(stored, self.manifest)
            if differences:
                raise MapMismatch(
                    folder,
                    f"holds another map: {'; '.join(differences[:3])}. Rerun with the same scenario, goals and "
                    "options to resume it, or choose another --out",
                )
            self.resumed = True
        else:
            if folder.is_dir() and any(p.name != LOCK for p in folder.iterdir()):
                raise OutputError(folder, f"is not empty and holds no {MANIFEST}: choose a new or empty folder for the map")
            self.resumed = False
        self._check_writable()
        self._lock = self._take_lock()

    def _check_kinds(self) -> None:
        """Every name the map uses is of its kind (a file, or a folder), or not there yet.

        Raises:
            OutputError: e.g. ``results.csv`` is a folder.
        """
        for name, folder in ((MANIFEST, False), (TABLE, False), (PARQUET, False), (START_PLAN, False), (COMPOSED_URDF, False), (ROWS, True), ("plans", True)):
            path = self.folder / name
            if path.is_symlink() or (path.exists() and path.is_dir() != folder):
                raise OutputError(path, f"is not a {'folder' if folder else 'regular file'}: the map keeps its {name} there")

    def _take_lock(self):
        """Lock the folder for this run (``.lock``, an advisory ``flock``), so two runs never plan one map.

        Raises:
            OutputError: Another ``hdc-pin reach`` holds the folder.
        """
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return None
        try:
            handle = open(self.folder / LOCK, "a")
        except OSError as e:
            raise OutputError(self.folder, f"cannot write the map folder ({e.strerror or e})") from None
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            raise OutputError(self.folder, "is in use by another 'hdc-pin reach' run: wait for it, or choose another --out") from None
        return handle

    def close(self) -> None:
        """Release the folder's lock (the lock file stays; it holds nothing)."""
        handle, self._lock = getattr(self, "_lock", None), None
        if handle is not None:
            handle.close()

    def start_plan_ok(self) -> bool:
        """``start.json`` is there and reads as a plan file (a corrupt one is written again)."""
        from ..exceptions import HdcPinError
        from ..planfile.format import load_plan

        if not self.has_start_plan():
            return False
        try:
            load_plan(self.folder / START_PLAN)
        except HdcPinError:
            return False
        return True

    def _check_writable(self) -> None:
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=self.folder, prefix=".probe."):
                pass
        except OSError as e:
            raise OutputError(self.folder, f"cannot write the map folder ({e.strerror or e})") from None

    def begin(self, urdf_text: str | None) -> None:
        """Write ``robot.urdf`` (the URDF the map's plans point at; None: none) and ``reach.json``
        (a new map), before any goal is planned."""
        if urdf_text is not None:
            urdf = self.folder / COMPOSED_URDF
            if not urdf.is_file() or urdf.read_bytes() != urdf_text.encode("utf-8"):
                write_output(urdf, urdf_text, "the map's URDF")
        if not self.resumed:
            write_output(self.folder / MANIFEST, json.dumps(self.manifest, allow_nan=False) + "\n", "the map's manifest")

    def has_start_plan(self) -> bool:
        """``start.json`` is there."""
        return (self.folder / START_PLAN).is_file()

    def write_start_plan(self, document: dict) -> None:
        """Write ``start.json``: the plan of the arm staying at its start."""
        write_plan_document(self.folder / START_PLAN, document)

    def finished(self, seed_of: Callable[[Sequence[float]], int] | None = None) -> dict[int, dict]:
        """The rows of the finished goals, by index.

        A row file counts only if it agrees with the manifest (:func:`row_problem`:
        its goal is the manifest's goal of its index, its seed ``seed_of(goal)``,
        every column of the type the map writes, a reached goal's plan file there);
        any other row file is left out, so its goal is planned again, and the
        reason is kept in :attr:`replanned` (``"goal 3: ..."``).
        """
        rows: dict[int, dict] = {}
        self.replanned: list[str] = []
        points = self.manifest["goals"]["points"]
        for path in sorted((self.folder / ROWS).glob("*.json")):
            try:
                if not path.is_file() or path.stat().st_size > MAX_ROW_BYTES:
                    raise ValueError("not a row file")
                row = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError, RecursionError, UnicodeDecodeError):
                row = None
            index = row.get("index") if isinstance(row, dict) else None
            if type(index) is not int or not 0 <= index < len(points) or path.name != Path(row_name(index)).name:
                self.replanned.append(f"{ROWS}/{path.name}: not a row file of this map")
                continue
            problem = row_problem(row, points[index], None if seed_of is None else seed_of(points[index]), self.folder)
            if problem is not None:
                self.replanned.append(f"goal {index}: its row file {problem}")
                continue
            rows[index] = row
        return rows

    def check_pending(self, indices: Iterable[int]) -> None:
        """Before planning: the row and plan file names of the goals to plan are free or regular files.

        Raises:
            OutputError: One of them is a folder (or another non-file): the goal could not be recorded.
        """
        for index in indices:
            for name in (row_name(index), plan_name(index)):
                path = self.folder / name
                if path.is_symlink() or (path.exists() and not path.is_file()):
                    raise OutputError(path, "is not a regular file: the map would write the goal's result there")

    def record(self, outcome: GoalOutcome) -> dict:
        """Write a finished goal: its plan file (if reached), then its row file. Returns the row."""
        row = dict(outcome.row)
        index = int(row["index"])
        row["plan"] = None
        if outcome.document is not None:  # pointing at the map's robot.urdf: the folder holds all its plans need
            document = {**outcome.document, "robot": {**outcome.document["robot"], "urdf": map_urdf_reference(index)}}
            write_plan_document(self.folder / plan_name(index), document, compact=self.compact)  # OutputError if it cannot
            row["plan"] = plan_name(index)
        row["worker_time"] = outcome.worker_time
        self.write_row(row)
        return row

    def write_row(self, row: dict) -> None:
        """Write (or rewrite, once classified) the row file of ``row["index"]``."""
        index = int(row["index"])
        write_output(self.folder / row_name(index), json.dumps(row, allow_nan=False) + "\n", f"the row of goal {index}")

    def write_table(self, rows: Iterable[dict]) -> Path:
        """Rewrite ``results.csv`` and ``results.parquet`` from ``rows`` (sorted by index)."""
        rows = list(rows)
        path = self.folder / TABLE
        write_outputs_together({path: table_csv(rows), self.folder / PARQUET: table_parquet(rows)}, "the results table")
        return path


#: Largest row file read back [bytes] (a row is a few hundred bytes).
MAX_ROW_BYTES = 1 << 20


def row_problem(row: dict, goal: Sequence[float], seed: int | None, folder: Path) -> str | None:
    """Why a row file cannot count as its goal's result (None if it can).

    It must hold every column (:data:`~hdc_pin.reachability.table.ROW_TYPES`: ``"reached": "false"`` is a
    string, not a boolean; the class columns may be absent, in a row of an older map, and are
    otherwise consistent with ``reached`` and ``stop``), the manifest's goal of its index exactly, the goal's
    seed (``seed``, unless None), and, if reached, the plan file it names
    (:func:`plan_name`) must be there.
    """
    for column, (kind, nullable) in ROW_TYPES.items():
        if column not in row:
            if column in CLASS_COLUMNS:  # a row of a map made before the classes: classified on resume
                continue
            return f"has no {column!r}"
        value = row[column]
        if not ((nullable and value is None) or of_type(value, kind)):
            return f"has {column} = {value!r}, not {type_name(kind)}"
    wrong_class = class_problem(row)
    if wrong_class is not None:
        return wrong_class
    if [row["goal_x"], row["goal_y"], row["goal_z"]] != [float(v) for v in goal]:
        return f"is for the goal {[row['goal_x'], row['goal_y'], row['goal_z']]}, the map's goal {row['index']} is {list(goal)}"
    if seed is not None and row["seed"] != seed:
        return f"has seed {row['seed']}, the goal's seed is {seed}"
    if row["reached"]:
        if row["plan"] != plan_name(row["index"]):
            return f"is reached but names the plan {row['plan']!r}, not {plan_name(row['index'])!r}"
        if not (folder / row["plan"]).is_file():
            return f"is reached but its plan file {row['plan']} is missing"
    return None
