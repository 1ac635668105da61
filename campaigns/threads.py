"""BLAS threads: every process that computes a campaign's results runs BLAS with the same count.

A matrix product split over several BLAS threads sums its blocks in another order than one
thread does, and on some CPUs (seen on an AMD EPYC) the last bits of a result then depend on
the thread count. A campaign's parallelism is across worker processes, so every process that
computes results runs BLAS (and OpenMP) with :data:`BLAS_THREADS` = 1 thread: the main process
during :func:`campaigns.runner.run_campaign` and :func:`campaigns.registry.run_paper_campaign`
(and so ``wc-campaign run``), local worker processes (their pool initializer) and Dask workers
(every task, whoever started the cluster). Results are then bit for bit the same whichever
executor runs them and whatever ``OPENBLAS_NUM_THREADS`` the user exported.

Two mechanisms, both needed: :mod:`threadpoolctl` sets the thread count of every BLAS and
OpenMP library already loaded (a library reads the environment variables once, when it loads,
so setting them after numpy's import changes nothing), and :data:`BLAS_THREAD_VARIABLES` cover
the libraries loaded later (e.g. a solver's own OpenBLAS) and the processes started meanwhile.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Generic, TypeVar

__all__ = [
    "BLAS_THREADS",
    "BLAS_THREAD_VARIABLES",
    "BlasThreadsError",
    "PinnedTask",
    "blas_threads_pinned",
    "loaded_blas_threads",
    "pin_blas_threads",
]

T = TypeVar("T")
R = TypeVar("R")

BLAS_THREADS = 1
"""Threads of BLAS and OpenMP in every process that computes results (parallelism is across processes)."""

BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Environment variables a BLAS or OpenMP library reads when it loads."""

_lock = threading.Lock()
_pinned: int | None = None  # the count this process is pinned to now (None: the libraries' own)


class BlasThreadsError(ValueError):
    """A thread count that is not an integer >= 1 (``threads=value``)."""


def _check(threads: object) -> int:
    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise BlasThreadsError(f"threads={threads!r}: must be an integer >= 1")
    return threads


def _limit(threads: int, environment: bool = True):
    """Set the variables, load numpy's and scipy's BLAS, limit every loaded library; returns the controller."""
    if environment:
        for var in BLAS_THREAD_VARIABLES:
            os.environ[var] = str(threads)
    import numpy  # noqa: F401  (its OpenBLAS)
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS)
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=threads)


def pin_blas_threads(threads: int = BLAS_THREADS, environment: bool = True) -> None:
    """Pin this whole process to ``threads`` BLAS/OpenMP threads, for good (worker processes).

    Idempotent and cheap once pinned. With ``environment`` the variables stay set, so
    libraries loaded later and processes started later use the same count; without, the
    processes this one starts see the environment it was given (a test suite that starts the
    command line as a user's shell would).

    Raises
    ------
    BlasThreadsError
        If ``threads`` is not an integer >= 1.
    """
    global _pinned
    _check(threads)
    with _lock:
        if _pinned != threads:
            _limit(threads, environment)
            _pinned = threads


@contextmanager
def blas_threads_pinned(threads: int = BLAS_THREADS) -> Iterator[None]:
    """Within the block, BLAS/OpenMP run ``threads`` threads; afterwards the previous counts return.

    For the main process of a run (the API's entry points, so that a caller's process is left
    as found); also a decorator, ``@blas_threads_pinned()``. Inside a block or a process already pinned to ``threads`` it changes nothing
    and costs nothing. The environment variables are restored too; a library first loaded
    inside the block keeps ``threads``.

    Raises
    ------
    BlasThreadsError
        If ``threads`` is not an integer >= 1.
    """
    global _pinned
    _check(threads)
    with _lock:
        if _pinned == threads:
            limits = None
        else:
            saved_env = {var: os.environ.get(var) for var in BLAS_THREAD_VARIABLES}
            saved, limits, _pinned = _pinned, _limit(threads), threads
    if limits is None:
        yield
        return
    try:
        yield
    finally:
        with _lock:
            limits.restore_original_limits()
            for var, value in saved_env.items():
                if value is None:
                    os.environ.pop(var, None)
                else:
                    os.environ[var] = value
            _pinned = saved


def loaded_blas_threads() -> dict[str, int]:
    """Thread count of every BLAS and OpenMP library loaded in this process (file name → threads)."""
    from threadpoolctl import threadpool_info

    return {os.path.basename(lib["filepath"]): int(lib["num_threads"]) for lib in threadpool_info()}


@dataclass(frozen=True, slots=True)
class PinnedTask(Generic[T, R]):
    """``fn`` run in a process pinned to :data:`BLAS_THREADS` (picklable when ``fn`` is).

    What a Dask worker runs: whoever started the worker (a LocalCluster, ``dask worker`` on
    another machine, a restart by its nanny), its first task pins the process.
    """

    fn: Callable[[T], R]

    def __call__(self, task: T) -> R:
        pin_blas_threads()
        return self.fn(task)
