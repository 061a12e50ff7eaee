"""Dask clusters on this machine, for ``hdc-pin bench reach`` and the tests.

- :func:`local_cluster`: a ``distributed.LocalCluster`` of worker processes
  (one thread each: the planner is Python, one goal per core), no dashboard,
  on 127.0.0.1.
- :class:`ExternalCluster`: a real ``dask scheduler`` and ``dask worker``
  started as subprocesses on 127.0.0.1 (as a user would start them), their
  address read from the scheduler file, stopped (terminate, then kill) on
  :meth:`ExternalCluster.close`; every wait is bounded in time.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..exceptions import ClusterError
from .runners import connect

#: Seconds to wait for the scheduler and the workers to come up.
START_TIMEOUT = 60.0


@contextlib.contextmanager
def local_cluster(workers: int = 2):
    """A ``distributed.Client`` of a new LocalCluster with ``workers`` processes of one thread; closed after."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None, silence_logs=40
    )
    try:
        client = Client(cluster, set_as_default=False)
        try:
            client.wait_for_workers(workers, timeout=START_TIMEOUT)
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def _dask_command() -> list[str]:
    """``dask`` of this environment (beside the interpreter), else the one on the PATH."""
    beside = Path(sys.executable).with_name("dask")
    return [str(beside)] if beside.exists() else [shutil.which("dask") or "dask"]


class ExternalCluster:
    """``dask scheduler`` and ``dask worker`` subprocesses on 127.0.0.1.

    Args:
        workers: Worker processes (``--nworkers``), one thread each.

    Attributes:
        address: The scheduler's address (``tcp://127.0.0.1:PORT``).
        scheduler, worker: The two processes.

    Raises:
        ClusterError: The scheduler or the workers did not start within :data:`START_TIMEOUT`.
    """

    def __init__(self, workers: int = 2) -> None:
        self._folder = tempfile.TemporaryDirectory(prefix="hdc-pin-dask-")
        folder = Path(self._folder.name)
        scheduler_file = folder / "scheduler.json"
        dask = _dask_command()
        self._logs = [open(folder / "scheduler.log", "wb"), open(folder / "worker.log", "wb")]
        self.worker = None
        self.scheduler = subprocess.Popen(
            dask + ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(scheduler_file)],
            stdout=self._logs[0], stderr=subprocess.STDOUT, start_new_session=True,
        )  # fmt: skip
        try:
            self.address = self._wait_for_address(scheduler_file)
            self.worker = subprocess.Popen(
                dask + ["worker", self.address, "--nworkers", str(workers), "--nthreads", "1", "--host", "127.0.0.1",
                        "--no-dashboard", "--local-directory", str(folder / "workers")],
                stdout=self._logs[1], stderr=subprocess.STDOUT, start_new_session=True,
            )  # fmt: skip
            self.workers = workers
        except BaseException:
            self.close()
            raise

    def _wait_for_address(self, scheduler_file: Path) -> str:
        deadline = time.monotonic() + START_TIMEOUT
        while time.monotonic() < deadline:
            if self.scheduler.poll() is not None:
                raise ClusterError(f"`dask scheduler` exited with code {self.scheduler.returncode}")
            with contextlib.suppress(OSError, ValueError, KeyError):
                return json.loads(scheduler_file.read_text())["address"]
            time.sleep(0.1)
        raise ClusterError(f"`dask scheduler` wrote no address within {START_TIMEOUT:g} s")

    def client(self):
        """A ``distributed.Client`` of the scheduler, once all workers have joined."""
        client = connect(self.address)
        try:
            client.wait_for_workers(self.workers, timeout=START_TIMEOUT)
        except BaseException:
            client.close()
            raise
        return client

    def close(self) -> None:
        """Stop the workers, then the scheduler (SIGTERM to each process group, SIGKILL after 10 s)."""
        for process in (self.worker, self.scheduler):
            if process is None or process.poll() is not None:
                continue
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGTERM)
            try:
                process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGKILL)
                process.wait(timeout=5.0)
        for log in self._logs:
            log.close()
        self._folder.cleanup()

    def __enter__(self) -> ExternalCluster:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
