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


#: Schemes of a scheduler address ``--scheduler`` takes.
SCHEDULER_SCHEMES = ("tcp", "tls")
#: Largest handshake a scheduler sends first [bytes] (a real one is about 60).
MAX_HANDSHAKE_BYTES = 1 << 16


def _refuse(address: str, reason: str) -> OptionError:
    return OptionError("--scheduler", f"{address!r}: {reason}")


def check_scheduler_address(address: str) -> tuple[str, str, int]:
    """``(scheme, host, port)`` of a scheduler address ``tcp://host:port`` or ``tls://host:port``
    (``host:port``: tcp), split by distributed's own address parsers.

    Raises:
        OptionError: ``--scheduler``: another scheme, no host or no port.
    """
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as e:
        raise _refuse(address, f"not a scheduler address tcp://HOST:PORT ({' '.join(str(e).split())})") from None
    if scheme not in SCHEDULER_SCHEMES:
        raise _refuse(address, f"scheme {scheme!r}; a scheduler is reached over {' or '.join(SCHEDULER_SCHEMES)} (tcp://HOST:PORT)")
    if not host or any(c.isspace() for c in host) or not (isinstance(port, int) and 0 < port < 65536):
        raise _refuse(address, "not a scheduler address tcp://HOST:PORT (a host name and a port 1..65535)")
    return scheme, host, port


def _read_exactly(sock, count: int, deadline: float) -> bytes:
    import time

    data = b""
    while len(data) < count:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("no answer")
        sock.settimeout(left)
        chunk = sock.recv(count - len(data))
        if not chunk:
            raise ConnectionError("the peer closed the connection")
        data += chunk
    return data


def probe_scheduler(host: str, port: int, timeout: float) -> None:
    """Check that a Dask scheduler answers at ``host:port`` (plain TCP) within ``timeout`` [s], before a Client connects.

    A scheduler sends its handshake first: an 8-byte length, then frames that
    distributed's own protocol (:func:`distributed.protocol.utils.unpack_frames`,
    :func:`distributed.protocol.core.loads`) reads as a dict with ``pickle-protocol``.
    The length is checked before anything is read (a peer answering with
    HTTP-like bytes would otherwise make distributed allocate exabytes), and the
    whole exchange is bounded by ``timeout`` (a silent peer is given up).

    Raises:
        OSError, TimeoutError, ValueError: Nothing answers, nothing in time, or not a scheduler.
    """
    import socket
    import struct
    import time

    from distributed.protocol.core import loads
    from distributed.protocol.utils import unpack_frames

    deadline = time.monotonic() + timeout
    with socket.create_connection((host, port), timeout=timeout) as sock:
        (length,) = struct.unpack("<Q", _read_exactly(sock, 8, deadline))
        if not 8 <= length <= MAX_HANDSHAKE_BYTES:
            raise ValueError("the peer does not speak the Dask protocol (no scheduler handshake)")
        try:
            handshake = loads(unpack_frames(_read_exactly(sock, length, deadline)), deserialize=False)
        except Exception:  # whatever the bytes are, they are not a handshake
            handshake = None
        if not (isinstance(handshake, dict) and "pickle-protocol" in handshake):
            raise ValueError("the peer does not speak the Dask protocol (no scheduler handshake)")


def connect(address: str, timeout: float | None = None):
    """A ``distributed.Client`` of the scheduler at ``address`` (``tcp://host:port`` or ``tls://host:port``).

    The address is checked first (:func:`check_scheduler_address`), a plain TCP
    scheduler probed (:func:`probe_scheduler`), and the client then connects
    with the rest of ``timeout``. A TLS scheduler is reached with distributed's
    own TLS settings (``distributed.comm.tls.*`` in the Dask configuration).
    Tasks travel to the workers as pickles: the scheduler and its workers must be trusted.

    Raises:
        OptionError: ``--scheduler``: a bad address, or no scheduler answers there within ``timeout`` [s].
    """
    import time

    timeout = SCHEDULER_TIMEOUT if timeout is None else timeout
    scheme, host, port = check_scheduler_address(address)
    start = time.monotonic()
    try:
        if scheme == "tcp":
            probe_scheduler(host, port, timeout)
        from distributed import Client

        left = max(1.0, timeout - (time.monotonic() - start))
        return Client(address, timeout=left, set_as_default=False)
    except Exception as e:  # one line, whatever distributed raised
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
