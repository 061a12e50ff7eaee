"""Running the goals of a map: local worker processes (default) or a Dask distributed cluster.

Both runners take the task and a list of :class:`~hdc_pin.reachability.worker.GoalJob`
and yield each :class:`~hdc_pin.reachability.worker.GoalOutcome` as soon as it is
done, in whatever order the goals finish. Closing the iteration (Ctrl-C in
the caller) stops the work: local worker processes are terminated, Dask
futures cancelled.

- :class:`LocalRunner`: a ``spawn`` process pool, the model loaded once per
  worker by the pool's initializer; workers ignore SIGINT (the calling
  process handles Ctrl-C and stops them). A worker that dies breaks the pool:
  the goals not yet returned are submitted again to a new pool (at most
  :data:`MAX_POOL_BREAKS` breaks in a row without a goal finishing).
- :class:`DaskRunner`: one future per goal on an existing
  ``distributed.Client``. A worker that dies has its goals rescheduled by the
  scheduler; a goal that killed :data:`distributed.scheduler.allowed-failures`
  workers comes back as ``KilledWorker`` and is recorded as failed.

dask and distributed are imported only here, only when a Dask runner is made.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import signal
import uuid
from collections.abc import Iterator

from ..exceptions import OptionError, WorkersLost
from ..task import PlanningTask
from .worker import GoalJob, GoalOutcome, failed_outcome, plan_goal, problem_of

#: Pool breaks (a worker process died) in a row, without any goal finishing in between, before the map gives up.
MAX_POOL_BREAKS = 3
#: Seconds to wait for a Dask scheduler to answer.
SCHEDULER_TIMEOUT = 10.0


# -- local processes ---------------------------------------------------------------------

_worker_task: PlanningTask | None = None


def _init_worker(task: PlanningTask) -> None:
    """Pool initializer: ignore Ctrl-C (the parent stops the pool), load the model once."""
    global _worker_task
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _worker_task = task
    problem_of(task)


def _run_local(job: GoalJob) -> GoalOutcome:
    return plan_goal(_worker_task, job)


def _worker_pid() -> int:
    return os.getpid()


class LocalRunner:
    """Goals planned in ``workers`` local processes (default: one per core).

    Args:
        task: The planning task (sent once to each worker).
        workers: Number of worker processes, >= 1 (None: ``os.cpu_count()``).
    """

    def __init__(self, task: PlanningTask, workers: int | None = None) -> None:
        self.task = task
        self.workers = workers or os.cpu_count() or 1
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None

    def start(self) -> list[int]:
        """Start the worker processes and wait until each has loaded the model; returns their pids."""
        if self._pool is None:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker,
                initargs=(self.task,),
            )
            try:
                for future in [self._pool.submit(_worker_pid) for _ in range(self.workers)]:
                    future.result()
            except concurrent.futures.process.BrokenProcessPool as e:
                self.close()
                raise WorkersLost(f"the worker processes did not start ({e})") from e
        return sorted(p.pid for p in getattr(self._pool, "_processes", {}).values())

    def close(self) -> None:
        """Stop the pool, terminating any worker still planning."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = list(getattr(pool, "_processes", {}).values())  # CPython's ProcessPoolExecutor keeps them there
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            with contextlib.suppress(Exception):
                process.terminate()
        for process in processes:
            with contextlib.suppress(Exception):
                process.join(timeout=5.0)
        with contextlib.suppress(Exception):
            pool.shutdown(wait=True)

    def run(self, jobs: list[GoalJob]) -> Iterator[GoalOutcome]:
        """Plan ``jobs`` and yield each outcome as it finishes; the pool is stopped when the iteration ends."""
        pending = {job.index: job for job in jobs}
        breaks = 0
        try:
            while pending:
                self.start()
                futures = {self._pool.submit(_run_local, job): job for job in pending.values()}
                broken = False
                for future in concurrent.futures.as_completed(futures):
                    try:
                        outcome = future.result()
                    except concurrent.futures.process.BrokenProcessPool:
                        broken = True
                        continue
                    pending.pop(futures[future].index)
                    breaks = 0
                    yield outcome
                if broken:  # a worker died: its goals (and the queued ones) go to a new pool
                    breaks += 1
                    self.close()
                    if breaks >= MAX_POOL_BREAKS and pending:
                        raise WorkersLost(
                            f"worker processes died {breaks} times in a row before any goal finished "
                            f"({len(pending)} goals not planned; finished results are kept, rerun to resume)"
                        )
        finally:
            self.close()


# -- Dask ----------------------------------------------------------------------------------


def connect(address: str, timeout: float | None = None):
    """A ``distributed.Client`` of the scheduler at ``address``.

    Raises:
        OptionError: ``--scheduler``: no scheduler answers there within ``timeout`` [s].
    """
    timeout = SCHEDULER_TIMEOUT if timeout is None else timeout
    try:
        from distributed import Client

        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as e:
        reason = " ".join(str(e).split()) or type(e).__name__
        raise OptionError("--scheduler", f"cannot reach a Dask scheduler at {address!r} within {timeout:g} s ({reason})") from None


class DaskRunner:
    """Goals planned as futures on a Dask distributed cluster.

    Args:
        task: The planning task (sent with each goal; workers keep the model of the last task).
        client: A ``distributed.Client``.
    """

    def __init__(self, task: PlanningTask, client) -> None:
        self.task = task
        self.client = client

    def run(self, jobs: list[GoalJob]) -> Iterator[GoalOutcome]:
        """Submit one future per goal and yield each outcome as it finishes; unfinished futures are cancelled at the end."""
        from distributed import as_completed

        tag = uuid.uuid4().hex[:12]
        futures = [
            self.client.submit(plan_goal, self.task, job, key=f"hdc-pin-reach-{tag}-{job.index}", pure=False) for job in jobs
        ]
        by_key = {f.key: job for f, job in zip(futures, jobs)}
        try:
            for future in as_completed(futures, loop=self.client.loop):
                job = by_key[future.key]
                if future.status == "cancelled":  # not planned (the cluster dropped it): left for a rerun
                    continue
                if future.status == "finished":
                    outcome = future.result()
                else:  # KilledWorker (the goal took down too many workers) or another cluster error
                    error = future.exception()
                    outcome = failed_outcome(job, f"{type(error).__name__}: {error}")
                future.release()
                yield outcome
        finally:
            with contextlib.suppress(Exception):
                self.client.cancel([f for f in futures if not f.done()])
