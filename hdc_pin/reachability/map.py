"""Reactionless reachability maps: many goals planned in parallel, the results as one table.

:func:`reach` plans every goal of a goal set (:mod:`hdc_pin.reachability.goals`)
with the task's planner, in local worker processes (default) or on a Dask
distributed cluster (``client``), and returns a :class:`ReachTable`, one row
per goal (columns :data:`~hdc_pin.reachability.worker.COLUMNS`). With ``out`` the map
is kept in a folder (:mod:`hdc_pin.reachability.store`): every finished goal is
written at once, every reached plan to its own plan file, and a rerun skips
the goals already finished.

Each goal's planner seed is :func:`goal_seed` of the base seed
(``planner.seed``) and the goal's coordinates, so a goal gets the same plan
whatever the number of workers, the order of the goals or the goal set it
is in (unless ``planner.max_time`` cuts a search short: that depends on the
machine's speed)::

    task = hdc_pin.load_task("scenarios/paper_planar3.toml")
    table = hdc_pin.reach(task, [(3.3, 0.7, 0.0), (3.2, 0.8, 0.0)])
    print(table.reached_share, table.column("arc"))
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..compose import relocatable_urdf_text
from ..exceptions import OutputError
from ..model import is_planar_arm
from ..planfile.document import fill_result
from ..planfile.write import plan_document, plan_urdf_path
from ..problem import Problem
from ..task import PlanningTask
from .goals import GoalSet, as_goal_set
from .proof import prove_unreachable
from .runners import DaskRunner, LocalRunner
from .store import COMPOSED_URDF, MANIFEST, START_PLAN, TABLE, MapFolder, plan_name, read_manifest
from .table import read_table_csv, table_csv
from .worker import CLASSES, COLUMNS, FAILED, UNREACHABLE, GoalJob, classify

#: Seconds between two rewrites of ``results.csv`` during a map (each row file is written at once).
TABLE_INTERVAL = 5.0


def goal_seed(base_seed: int, goal: Sequence[float]) -> int:
    """The planner seed of a goal: a hash of the base seed and the goal's coordinates (as stored), in [0, 2^31)."""
    text = f"{int(base_seed)}:" + ",".join(repr(float(v)) for v in goal)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "big") & 0x7FFFFFFF


def task_digest(task: PlanningTask, urdf_text: str) -> str:
    """A digest of everything a map's plans depend on but the goal and the planner options (those are stored apart)."""
    goal = task.goal.__class__(offset=(0.0, 0.0, 0.0), tolerance=task.goal.tolerance, orientation_xyzw=task.goal.orientation_xyzw,
                               orientation_tolerance=task.goal.orientation_tolerance)  # a pose map's orientation is the map's
    neutral = task.replace(goal=goal, source=None)
    neutral = neutral.replace(planner=neutral.planner.__class__())
    return hashlib.sha256((repr(neutral) + "\n" + urdf_text).encode()).hexdigest()


def _planner_options(task: PlanningTask) -> dict:
    import dataclasses

    return {f.name: getattr(task.planner, f.name) for f in dataclasses.fields(task.planner)}


@dataclass(frozen=True)
class ReachTable:
    """The results of a map: one row per goal, in goal order.

    Attributes:
        rows: Dicts with the keys :data:`~hdc_pin.reachability.worker.COLUMNS`: ``index``,
            ``goal_x, goal_y, goal_z`` (world frame [m]), ``distance`` from the start
            end effector [m], ``seed``, ``reached``, ``error`` (end-effector distance to
            the goal of the best plan [m]), ``segments``, ``arc`` [rad], ``evaluations``,
            ``wall_time`` (the planner's [s]), ``stop``, ``mode``, ``attitude_deviation``
            (replay of a reached plan [rad]), ``failure`` (the error of a goal that
            raised), ``plan`` (plan file, relative to the map folder), ``class``
            (:data:`~hdc_pin.reachability.worker.CLASSES`), ``reason`` (why a goal was not
            reached: the planner's, or the kinematic check's evidence), ``ik_distance`` (the
            kinematic check's best end-effector distance [m]). Missing values are None.
        start: (3,) the end effector at the start, world frame [m].
        planar: The arm moves in a plane z = const.
        folder: The map folder, or None.
        resumed: Goals that were finished in the folder before this run.
        replanned: Row files found in the folder that disagreed with the map (and why):
            their goals were planned again (:meth:`~hdc_pin.reachability.store.MapFolder.finished`).
        classified: Finished goals of an older map (no ``class``, or unreachable without ``proven``) classified or proven by this run (:func:`classify_old_rows`).
    """

    rows: tuple[dict, ...]
    start: tuple[float, float, float]
    planar: bool
    folder: Path | None = None
    resumed: int = 0
    replanned: tuple[str, ...] = ()
    classified: int = 0

    columns = COLUMNS

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> list:
        """The values of one column, in goal order."""
        if name not in COLUMNS:
            raise KeyError(f"no column {name!r}; columns: {', '.join(COLUMNS)}")
        return [row.get(name) for row in self.rows]

    @property
    def goals(self) -> np.ndarray:
        """(k, 3) goal positions [m]."""
        return np.array([[r["goal_x"], r["goal_y"], r["goal_z"]] for r in self.rows], dtype=float).reshape(-1, 3)

    @property
    def reached_share(self) -> float:
        """Share of the goals reached (0 for an empty table)."""
        return sum(bool(r["reached"]) for r in self.rows) / len(self.rows) if self.rows else 0.0

    @property
    def class_counts(self) -> dict[str, int]:
        """Goals of each class (:data:`~hdc_pin.reachability.worker.CLASSES`, in that order); a row
        without a class (a table of an older map, read back) counts as ``unclassified``."""
        counts = dict.fromkeys(CLASSES, 0)
        for row in self.rows:
            key = row.get("class") or "unclassified"
            counts[key] = counts.get(key, 0) + 1
        return counts

    def to_csv(self) -> str:
        """The table as CSV text (the same as the map folder's ``results.csv``)."""
        return table_csv(self.rows)


def load_map(folder: str | Path) -> ReachTable:
    """The table of a map folder, read back from its ``reach.json`` and ``results.csv``
    (:func:`~hdc_pin.reachability.table.read_table_csv`: a table of an older map, without the class
    columns, reads with None there). Nothing is planned or written.

    Raises:
        OutputError: No map there, or its manifest or table unreadable.
    """
    folder = Path(folder)
    manifest = read_manifest(folder / MANIFEST)
    rows = read_table_csv(folder / TABLE)
    start = manifest.get("start_end_effector")
    if not (isinstance(start, list) and len(start) == 3 and all(isinstance(v, (int, float)) for v in start)):
        raise OutputError(folder / MANIFEST, "has no start_end_effector (x, y, z)")
    return ReachTable(tuple(rows), tuple(float(v) for v in start), bool(manifest.get("planar")), folder)


def _start_plan(problem, folder: Path, urdf: Path) -> dict:
    """The plan document of the arm staying at its start (one stationary segment of 0 s)."""
    out = folder / START_PLAN
    document, trajectory = plan_document(problem, out, [0], [0.0], urdf)
    fill_result(document, out, trajectory, {"source": "reach start"})
    return document


def map_urdf_text(problem: Problem) -> str:
    """The text of a map's ``robot.urdf``: the model's URDF, its relative mesh paths made absolute
    (:func:`~hdc_pin.compose.relocatable_urdf_text`), so the plans find the meshes from the map folder."""
    if problem.urdf_path is None:
        return problem.arm.urdf_text
    return relocatable_urdf_text(problem.arm.urdf_text, problem.urdf_path.parent)


def classify_old_rows(problem: Problem, store: MapFolder, rows: dict[int, dict]) -> int:
    """Classify the finished rows of a map made before the class columns (no ``class``), and prove the
    kinematically unreachable rows of a map made before the proofs (no ``proven``); rewrite their row
    files; returns how many. The kinematic check runs here, with the row's seed
    (:func:`~hdc_pin.reachability.worker.classify`); the planner's reason is not known any more."""
    count = 0
    for index in sorted(rows):
        row = rows[index]
        if "class" in row:
            if row["class"] == UNREACHABLE and "proven" not in row:  # classified before the proofs: prove it now
                proof = prove_unreachable(problem.with_goal((row["goal_x"], row["goal_y"], row["goal_z"])))
                row.update(proven=proof.proven, reason=f"{row['reason']}; {proof.describe()}")
                store.write_row(row)
                count += 1
            continue
        if row["stop"] == FAILED:
            row.update({"class": FAILED, "reason": row["failure"], "ik_distance": None, "proven": None})
        else:
            goal = problem.with_goal((row["goal_x"], row["goal_y"], row["goal_z"]), orientation_xyzw=problem.task.goal.orientation_xyzw)
            row.update(classify(goal, row, row["seed"], f"the planner stopped: {row['stop']} (planned before reasons were recorded)"))
        store.write_row(row)
        count += 1
    return count


def make_jobs(problem, goal_set: GoalSet, folder: Path, urdf: Path, skip: Sequence[int] = ()) -> list[GoalJob]:
    """The jobs of a map's goals (all but the indices in ``skip``); plans named in ``folder``, pointing at ``urdf``."""
    start = problem.rollout.ee_start_world
    base_seed = problem.task.planner.seed
    skip = set(skip)
    return [
        GoalJob(i, tuple(p), goal_seed(base_seed, p), math.dist(p, start), plan_name(i), str(folder), str(urdf))
        for i, p in enumerate(goal_set.points.tolist())
        if i not in skip
    ]


def reach(
    task: PlanningTask | Problem,
    goals: GoalSet | Sequence[Sequence[float]] | np.ndarray,
    client=None,
    *,
    out: str | Path | None = None,
    workers: int | None = None,
    progress: Callable[[dict | None, int, int, int], None] | None = None,
    pictures: bool = True,
    compact: bool = False,
) -> ReachTable:
    """Plan every goal of ``goals`` and return the table.

    Args:
        task: The planning task (or its :class:`~hdc_pin.problem.Problem`, already
            built); its goal is replaced by each goal in turn, its planner options
            (``task.planner``: budget, mode, time limit, base seed) apply to every goal.
        goals: A :class:`~hdc_pin.reachability.goals.GoalSet` or (k, 3) positions, world frame [m].
        client: A ``distributed.Client``: plan on its cluster. None: local worker processes.
        out: The map folder (created; resumed when it holds this map). None: nothing is written.
        workers: Local worker processes (default: one per core); ignored with ``client``.
        progress: Called as ``progress(row, done, total, reached)`` after each finished goal
            (and once before the first, with ``row = None``: the goals finished before this run).
        pictures: With ``out``, draw ``map.png`` and ``map.html`` once every goal is finished.
        compact: With ``out``, write the plan files in the compact encoding (:mod:`hdc_pin.planfile.compact`).

    Returns:
        The table, in goal order. Interrupted (Ctrl-C), the finished goals stay in ``out``.

    Raises:
        HdcPinError: A task the model does not fit, bad goals, an ``out`` that
            cannot hold this map (:class:`~hdc_pin.exceptions.MapMismatch`: it holds another).
    """
    problem = task if isinstance(task, Problem) else Problem(task)
    task = problem.task
    goal_set = as_goal_set(goals)
    start = tuple(float(v) for v in problem.rollout.ee_start_world)
    planar = is_planar_arm(problem.arm, problem.start)
    store = None
    scratch = None
    if out is not None:
        manifest = {
            "scenario": None if task.source is None else str(task.source),
            "task": task_digest(task, problem.arm.urdf_text),
            "planner": _planner_options(task),
            "start_end_effector": list(start),
            "planar": planar,
            "goals": goal_set.describe(),
        }
        store = MapFolder(out, manifest, compact=compact)
        folder = store.folder.resolve()
    else:  # the plans are still built and replayed (the same table); a composed URDF needs a file for that
        scratch = tempfile.TemporaryDirectory(prefix="hdc-pin-reach-")
        folder = Path(scratch.name)
    try:
        composed = problem.urdf_path is None
        # the workers replay each plan against the model's own URDF (a Dask worker needs no view of the
        # map folder for a URDF file); the map's files then point at its robot.urdf (MapFolder.record)
        urdf = folder / COMPOSED_URDF if composed else plan_urdf_path(problem, folder / START_PLAN)
        rows = store.finished(lambda goal: goal_seed(task.planner.seed, goal)) if store is not None else {}
        classified = 0
        replanned = tuple(store.replanned) if store is not None else ()
        jobs = make_jobs(problem, goal_set, folder, urdf, skip=list(rows))
        if store is not None:  # before anything is written
            store.check_pending(job.index for job in jobs)
        if store is not None:
            store.begin(map_urdf_text(problem))
            classified = classify_old_rows(problem, store, rows)
            if not store.start_plan_ok():  # after robot.urdf: its replay reads it (a corrupt one is replaced)
                store.write_start_plan(_start_plan(problem, folder, folder / COMPOSED_URDF))
        elif composed:
            (folder / COMPOSED_URDF).write_text(problem.arm.urdf_text, encoding="utf-8")
        if client is not None:
            runner = DaskRunner(task, client)
        else:  # no more processes than goals to plan
            runner = LocalRunner(task, max(1, min(workers or os.cpu_count() or 1, len(jobs))))
        total, resumed = len(goal_set), len(rows)
        reached = sum(bool(r["reached"]) for r in rows.values())
        if progress is not None:
            progress(None, len(rows), total, reached)
        last_table = time.monotonic()
        try:
            if jobs:
                for outcome in runner.run(jobs):
                    row = store.record(outcome) if store is not None else {**outcome.row, "worker_time": outcome.worker_time}
                    previous = rows.get(row["index"])  # a goal is planned once; a second answer replaces the first
                    reached += bool(row["reached"]) - bool(previous is not None and previous["reached"])
                    rows[row["index"]] = row
                    if progress is not None:
                        progress(row, len(rows), total, reached)
                    if store is not None and time.monotonic() - last_table >= TABLE_INTERVAL:
                        store.write_table(rows.values())
                        last_table = time.monotonic()
        finally:
            if store is not None:
                store.write_table(rows.values())
        table = ReachTable(
            tuple(rows[i] for i in sorted(rows)), start, planar, None if store is None else store.folder, resumed, replanned, classified
        )
        if store is not None and pictures and len(rows) == total:
            from ..present.reach_pictures import write_map_pictures  # matplotlib and meshcat: only when drawing

            spacing = goal_set.parameters.get("spacing") if goal_set.kind == "grid" else None
            write_map_pictures(
                table, store.folder, store.folder / START_PLAN, slice_half_width=None if spacing is None else 0.5 * spacing
            )
        return table
    finally:
        if store is not None:
            store.close()
        if scratch is not None:
            scratch.cleanup()
