"""Executors: where chunks run. In process, local worker processes, or Dask distributed.

All three take the same tasks and return the same results: a chunk's rows depend only on the
chunk (see :mod:`campaigns.kinds.scenarios`), so the executor only changes how fast and where.
Every process that runs a task runs BLAS with :data:`~campaigns.threads.BLAS_THREADS` threads
(parallelism is across workers, as Dask's nanny does it; see :mod:`campaigns.threads`), so a
chunk is computed with the same kernels, to the last bit, whichever pool runs it.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import signal
import socket
import struct
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import resource_tracker
from multiprocessing.connection import wait as wait_for
from typing import TypeVar

from .store import interrupts
from .threads import PinnedTask, blas_threads_pinned, pin_blas_threads

__all__ = [
    "DaskExecutor",
    "Executor",
    "ExecutorError",
    "InProcessExecutor",
    "ProcessExecutor",
    "check_scheduler",
    "make_executor",
]

T = TypeVar("T")
R = TypeVar("R")

class ExecutorError(ValueError):
    """An executor option is invalid or the scheduler cannot be reached (``name=value: what``)."""


class Executor:
    """Runs ``fn`` over tasks and yields results as they finish (in any order).

    Attributes
    ----------
    name : str
        ``"inprocess"``, ``"processes"`` or ``"dask"``.
    workers : int
        Parallel workers.
    """

    name = "executor"
    workers = 1

    def map_unordered(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        raise NotImplementedError

    def describe(self) -> dict:
        """Provenance for the manifest."""
        return {"executor": self.name, "workers": self.workers}

    def close(self) -> None:
        """Release workers (idempotent)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _until_interrupted(tasks: Iterable[T]) -> Iterator[T]:
    """``tasks``, stopped by a Ctrl-C whose ``KeyboardInterrupt`` a library dropped.

    A press that lands while an extension module initialises (cvxpy's SWIG ``_cvxcore``,
    imported lazily by the run) can have its exception cleared by that C code: the run went
    on to its last chunk before the CLI's checkpoint saw the recorded press
    (:mod:`campaigns.store.interrupts`). Checked before each task starts, it stops the run there.
    """
    for task in tasks:
        interrupts.raise_if_interrupted()
        yield task


class InProcessExecutor(Executor):
    """Runs every task in this process, one after the other (``--workers 1``), BLAS pinned per task."""

    name = "inprocess"

    def map_unordered(self, fn, tasks):
        for task in _until_interrupted(tasks):
            # Per task, not around the loop: the caller's code between two results runs unpinned.
            with blas_threads_pinned():
                result = fn(task)
            yield result


def _start_worker() -> None:
    """Worker initializer: pin BLAS threads, ignore Ctrl-C, exit as soon as the pool's parent dies.

    A killed runner (even SIGKILL) would otherwise leave its idle workers behind forever:
    they block on the task queue, whose write end they hold themselves. The parent sentinel
    (a pipe end that reaches EOF when the parent dies) is watched by a daemon thread.
    """
    pin_blas_threads()
    # Ctrl-C reaches the whole process group: the runner stops the pool, workers stay quiet.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = multiprocessing.parent_process()
    if parent is None or parent.sentinel is None:
        return

    def watch() -> None:
        wait_for([parent.sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _start_forkserver_deaf_to_ctrl_c() -> None:
    """Start the forkserver with SIGINT blocked; its first preload ignores it, then unblocks it.

    The forkserver ignores SIGINT only once its preload is imported, and a Ctrl-C during its
    start-up (``site`` or the preload) printed "Fatal Python error: init_import_site" or a
    traceback. A blocked signal stays blocked across ``exec``. This process only blocks it
    meanwhile (never ignores it), so a press here is delivered when the block ends.

    The resource tracker is started first: ``forkserver.ensure_running`` starts it too, and its
    start *unblocks* SIGINT on return (bpo-33613), which spawned the forkserver unprotected.
    """
    resource_tracker.ensure_running()
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        multiprocessing.forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


class ProcessExecutor(Executor):
    """Local worker processes (:class:`concurrent.futures.ProcessPoolExecutor`).

    Workers are forked from a forkserver that has imported the scenario code once, so a
    worker starts in milliseconds, and forking never happens from this (threaded) process.

    Parameters
    ----------
    workers : int
        Number of processes (>= 1).
    """

    name = "processes"

    def __init__(self, workers: int) -> None:
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
            raise ExecutorError(f"workers={workers!r}: must be an integer >= 1")
        self.workers = workers
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["campaigns._quiet_forkserver", "campaigns.kinds.scenarios"])
        _start_forkserver_deaf_to_ctrl_c()
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_start_worker)

    def map_unordered(self, fn, tasks):
        # At most 2 tasks per worker in flight: results stream back, memory stays flat, and a
        # Ctrl-C leaves little queued work to cancel.
        pending = set()
        try:
            for task in _until_interrupted(tasks):
                pending.add(self._pool.submit(fn, task))
                if len(pending) >= 2 * self.workers:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        yield fut.result()
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def check_scheduler(address: str, timeout: float = 10.0) -> None:
    """Refuse a TCP address that does not answer with the Dask protocol's handshake.

    A Dask scheduler (or worker) sends its handshake frame as soon as a connection is
    accepted: an 8-byte total length, an 8-byte frame count, frame lengths, then a msgpack
    map naming ``compression``, ``python`` and ``pickle-protocol``. An HTTP server (the Dask
    dashboard) or any other listener sends nothing or something else, and the Dask client
    would wait on it without bound. Other transports (``tls://``, ...) are left to the
    client's own timeout.

    Raises
    ------
    ExecutorError
        Within about ``timeout`` seconds, if the address cannot be reached or is not Dask.
    """
    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        raise ExecutorError(f"scheduler={address!r}: expected tcp://HOST:PORT")
    data = b""
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout) as sock:
            while b"compression" not in data and len(data) < 4096:
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                try:
                    more = sock.recv(4096)
                except TimeoutError:
                    break
                if not more:
                    break
                data += more
    except OSError as exc:
        raise ExecutorError(f"scheduler={address!r}: cannot connect ({exc})") from None
    if not _is_dask_handshake(data):
        got = f"it sent {data[:24]!r}" if data else f"it sent nothing within {timeout:g} s"
        raise ExecutorError(f"scheduler={address!r}: not a Dask scheduler ({got}); give the scheduler's address, "
                            "e.g. tcp://host:8786, not its dashboard")


def _is_dask_handshake(data: bytes) -> bool:
    if len(data) < 24:
        return False
    total, n_frames = struct.unpack_from("<QQ", data)
    return 0 < n_frames < 64 and total < 1 << 20 and b"compression" in data


class DaskExecutor(Executor):
    """Dask distributed: an existing scheduler (``address``) or a LocalCluster of ``workers``.

    A LocalCluster runs ``workers`` processes with one thread each. Every task pins its worker's
    BLAS threads first (:class:`~campaigns.threads.PinnedTask`), so a remote or restarted
    worker computes the same bits as this process. Tasks of a worker that dies
    are rescheduled by Dask on the others (up to ``distributed.scheduler.allowed-failures``
    times), so a lost worker costs time, not rows. Workers of a remote cluster must be able
    to import this project.

    Parameters
    ----------
    address : str or None
        Scheduler address, e.g. ``tcp://10.0.0.5:8786``; None starts a LocalCluster.
    workers : int
        LocalCluster size (ignored with ``address``).
    timeout : float
        Seconds to wait for the scheduler at ``address``.
    """

    name = "dask"

    def __init__(self, address: str | None = None, workers: int = 2, timeout: float = 10.0) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:  # pragma: no cover - dask[distributed] is a dependency
            raise ExecutorError(f"dask={exc.name!r}: not installed; pip install 'dask[distributed]'") from None
        self._cluster = None
        self.address = address
        try:
            if address:
                check_scheduler(address, timeout)
                self._client = Client(address, timeout=f"{timeout}s")
            else:
                if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
                    raise ExecutorError(f"workers={workers!r}: must be an integer >= 1")
                # Every port chosen by the OS: the scheduler's HTTP server binds 8787 when
                # dashboard_address is None, and any Jupyter or other cluster may hold it.
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                             scheduler_port=0, dashboard_address=":0")
                self._client = Client(self._cluster)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise ExecutorError(f"scheduler={address!r}: cannot connect ({exc})") from None
        self.workers = len(self._client.scheduler_info().get("workers", {})) or workers

    @property
    def client(self):
        return self._client

    def describe(self) -> dict:
        return {"executor": self.name, "workers": self.workers,
                "scheduler": self.address or "LocalCluster"}

    def map_unordered(self, fn, tasks):
        from distributed import as_completed

        run = uuid.uuid4().hex[:8]
        task = PinnedTask(fn)
        futures = [self._client.submit(task, t, key=f"wc-{run}-{getattr(t, 'id', i)}", pure=False)
                   for i, t in enumerate(tasks)]
        try:
            for _, result in as_completed(futures, with_results=True):
                interrupts.raise_if_interrupted()  # all were submitted at once: check per result
                yield result
        finally:
            for f in futures:
                f.cancel()

    def close(self) -> None:
        client = getattr(self, "_client", None)
        if client is not None:
            client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None


def make_executor(workers: int | None = None, scheduler: str | None = None, dask: bool = False,
                  n_tasks: int | None = None, timeout: float = 10.0) -> Executor:
    """The executor of the CLI options.

    Parameters
    ----------
    workers : int or None
        ``--workers``; default: the number of CPUs.
    scheduler : str or None
        ``--scheduler ADDRESS``: Dask distributed at that address.
    dask : bool
        ``--dask``: a Dask LocalCluster of ``workers`` processes.
    n_tasks : int or None
        Number of tasks; local processes are not started for fewer than two.
    timeout : float
        Seconds to wait for ``scheduler``.
    """
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise ExecutorError(f"workers={workers!r}: must be an integer >= 1")
    n = workers or os.cpu_count() or 1
    if scheduler:
        return DaskExecutor(address=scheduler, timeout=timeout)
    if dask:
        return DaskExecutor(workers=n)
    if n == 1 or (n_tasks is not None and n_tasks < 2):
        return InProcessExecutor()
    return ProcessExecutor(min(n, n_tasks) if n_tasks else n)
