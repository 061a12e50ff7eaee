"""Planning one goal of a reachability map: the function that runs in the worker processes.

:func:`plan_goal` takes the picklable :class:`~hdc_pin.task.PlanningTask`
and a :class:`GoalJob` (index, goal, seed, plan file name) and returns a
:class:`GoalOutcome`: one row of the results table and, for a reached goal,
the finished plan document (dense trajectory, independent replay, result
block), which the calling process writes. Nothing is written here.

The model is loaded once per worker thread (:func:`problem_of` keeps the
last task's :class:`~hdc_pin.problem.Problem`); each goal is then
``problem.with_goal(goal)``, sharing the model, the rollout and the collision
checker. A goal whose planning raises is returned as failed
(``stop = "failed"``, the exception in ``failure``), so the map goes on.

The worker needs the model's files at the paths the task names (one
machine, or a shared file system): the URDF, its meshes, and for a composed
robot the map folder's ``robot.urdf`` (the plan replay reads it).
"""

from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path
from typing import NamedTuple

from ..planfile.document import fill_result
from ..planfile.write import plan_document
from ..planner import explain, plan
from ..problem import Problem
from ..task import PlanningTask
from .kinematic import kinematic_check
from .proof import prove_unreachable

#: Columns of the results table, in order (docs/formats.md, "hdc-pin reach").
COLUMNS = (
    "index",
    "goal_x",
    "goal_y",
    "goal_z",
    "distance",
    "seed",
    "reached",
    "error",
    "segments",
    "arc",
    "evaluations",
    "wall_time",
    "stop",
    "mode",
    "attitude_deviation",
    "failure",
    "plan",
    "class",
    "reason",
    "ik_distance",
    "proven",
)
#: The classes of a goal (column ``class``): the planner reached it; it did not, though the goal is in
#: the kinematic workspace (or not shown outside it); no configuration within the limits and clear of
#: collisions puts the end effector there (:mod:`hdc_pin.reachability.kinematic`); the goal raised.
REACHED, NOT_REACHED, UNREACHABLE, FAILED = "reached", "not_reached", "kinematically_unreachable", "failed"
CLASSES = (REACHED, NOT_REACHED, UNREACHABLE, FAILED)
#: The columns added with the classes (``proven`` after them): row files and tables written before lack these.
CLASS_COLUMNS = ("class", "reason", "ik_distance", "proven")


class GoalJob(NamedTuple):
    """One goal of a map.

    Attributes:
        index: Position of the goal in the goal set (0-based).
        goal: (x, y, z) world frame [m].
        seed: The planner seed of this goal (:func:`hdc_pin.reachability.map.goal_seed`).
        distance: Distance of the goal from the end effector at the start [m].
        plan: The plan file's path relative to ``folder``.
        folder: The map folder (absolute; the plan's URDF path is made relative to the plan file).
        urdf: The URDF the plan file points at (the model's own file, or the map's composed ``robot.urdf``).
    """

    index: int
    goal: tuple[float, float, float]
    seed: int
    distance: float
    plan: str
    folder: str
    urdf: str


class GoalOutcome(NamedTuple):
    """What a worker returns for one goal.

    Attributes:
        row: The table row (:data:`COLUMNS`; ``plan`` filled in by the writer).
        document: The plan document of a reached goal, else None.
        worker_time: Seconds spent in :func:`plan_goal` (planning, plan document, replay).
        pid: The worker process.
        cpu_time: CPU seconds of the worker thread in that time (below ``worker_time`` when the core is shared).
    """

    row: dict
    document: dict | None
    worker_time: float
    pid: int
    cpu_time: float = 0.0


_local = threading.local()


def problem_of(task: PlanningTask):
    """The :class:`~hdc_pin.problem.Problem` of ``task``, built once per thread and task."""
    cached = getattr(_local, "cached", None)
    if cached is None or cached[0] != task:
        _local.cached = cached = (task, Problem(task))
    return cached[1]


def load_model(task: PlanningTask) -> None:
    """Load the task's model in this worker (:func:`problem_of`), e.g. before timing a map."""
    problem_of(task)


def _row(job: GoalJob, **values) -> dict:
    """A table row of ``job`` with the given values, the others empty (None)."""
    row = dict.fromkeys(COLUMNS)
    row.update(index=job.index, goal_x=job.goal[0], goal_y=job.goal[1], goal_z=job.goal[2], distance=job.distance, seed=job.seed)
    row.update(values)
    return row


def failed_outcome(job: GoalJob, message: str, worker_time: float = 0.0, pid: int = 0) -> GoalOutcome:
    """The outcome of a goal whose planning raised (or whose workers died): ``stop = "failed"``, the message in ``failure``."""
    message = " ".join(message.split())
    row = _row(job, reached=False, stop="failed", failure=message, reason=message, **{"class": FAILED})
    return GoalOutcome(row, None, worker_time, pid)


def classify(problem, row: dict, seed: int, reason: str | None) -> dict:
    """The class columns of a planned goal's ``row``: ``reached``; else the kinematic check
    (:func:`~hdc_pin.reachability.kinematic.kinematic_check`, seeded with ``seed``) decides between
    ``kinematically_unreachable`` (its evidence as the reason) and ``not_reached`` (the planner's ``reason``);
    a pose goal whose point is reachable but whose pose the multi-start IK of :mod:`hdc_pin.search.pose` does
    not find is ``kinematically_unreachable`` too, with that evidence and ``proven = False``.
    ``ik_distance`` is the check's best distance [m] (None if every solution collides); it is run for
    reached goals too (their plan is the witness; the distance checks the search). For an unreachable
    goal the branch and bound of :func:`~hdc_pin.reachability.proof.prove_unreachable` then tries to prove
    it so: ``proven`` is its outcome (None for the other classes), its words end the reason."""
    check = kinematic_check(problem, seed)
    distance = check.best_distance if math.isfinite(check.best_distance) else None
    if row["reached"]:
        return {"class": REACHED, "reason": None, "ik_distance": distance, "proven": None}
    if check.reachable and row["stop"] == "pose_unreachable":  # the point is reachable, the pose's IK found no configuration
        return {"class": UNREACHABLE, "reason": reason, "ik_distance": distance, "proven": False}
    if not check.reachable:
        proof = prove_unreachable(problem)
        reason = f"{check.describe()}; {proof.describe()}"
        return {"class": UNREACHABLE, "reason": reason, "ik_distance": distance, "proven": proof.proven}
    return {"class": NOT_REACHED, "reason": reason or f"the planner stopped: {row['stop']}", "ik_distance": distance, "proven": None}


def plan_goal(task: PlanningTask, job: GoalJob) -> GoalOutcome:
    """Plan ``job``'s goal with the task's planner options (its seed replaced by ``job.seed``).

    Never raises an ``Exception``: a goal whose planning fails is returned with
    ``reached = False``, ``stop = "failed"`` and the error in ``failure``.
    """
    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        row, document = _plan(task, problem_of(task), job)
    except Exception as e:  # the map goes on; the goal is recorded as failed
        return failed_outcome(job, f"{type(e).__name__}: {e}", time.perf_counter() - t0, os.getpid())
    return GoalOutcome(row, document, time.perf_counter() - t0, os.getpid(), time.thread_time() - c0)


def _plan(task: PlanningTask, problem, job: GoalJob) -> tuple[dict, dict | None]:
    goal = problem.with_goal(job.goal, orientation_xyzw=task.goal.orientation_xyzw)  # a pose map: the same orientation at every goal
    result = plan(goal, options=task.planner.replace(seed=job.seed))
    why = explain(result, goal)
    document, document_status = None, None
    reached = result.reached
    attitude = None
    if reached:  # the plan file's dense samples and the independent replay decide too
        out = Path(job.folder) / job.plan
        document, trajectory = plan_document(goal, out, result.primitives, result.durations, Path(job.urdf), result.continuous)
        fill_result(document, out, trajectory, result.result_block(source="reach"))
        document_status = document["result"]["status"]
        reached = document_status == "reached"
        attitude = document["result"]["attitude_deviation_max"]
        if not reached:
            document = None
    row = _row(
        job,
        reached=reached,
        error=result.error if math.isfinite(result.error) else None,
        segments=result.segment_count,
        arc=result.arc,
        evaluations=result.evaluations,
        wall_time=result.wall_time,
        stop=result.stop,
        mode=result.mode,
        attitude_deviation=attitude,
    )
    if not reached and not why:  # the planner's answer missed in the plan file's dense samples or replay
        why = f"the plan file's dense samples or its replay miss the goal (result.status = {document_status!r})"
    row.update(classify(goal, row, job.seed, why))
    return row, document
