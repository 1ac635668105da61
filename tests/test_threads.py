"""BLAS threads: in-process and worker results are the same bytes whatever thread count is exported.

This process is pinned by ``conftest.py``, so the comparison runs in fresh interpreters that
start with the user's environment: ``OPENBLAS_NUM_THREADS`` and ``OMP_NUM_THREADS`` unset,
``1`` and ``2``. Besides the bytes (which differ between thread counts only on some CPUs), each
interpreter reports the thread counts its libraries run with before, during and after the
run and in a worker, which fail on any CPU if a process is left unpinned.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_executors import SPEC

from campaigns.threads import (
    BLAS_THREAD_VARIABLES,
    BLAS_THREADS,
    BlasThreadsError,
    PinnedTask,
    blas_threads_pinned,
    loaded_blas_threads,
    pin_blas_threads,
)

PROBE = '''\
import json, sys
from pathlib import Path

import numpy, scipy.linalg  # both BLAS libraries loaded, at the exported thread count

from campaigns.executors import InProcessExecutor, ProcessExecutor
from campaigns.runner import run_campaign
from campaigns.spec import load_spec
from campaigns.threads import loaded_blas_threads


def worker_threads(_):
    return loaded_blas_threads()


if __name__ == "__main__":
    spec, out = load_spec(sys.argv[1]), Path(sys.argv[2])
    report = {"before": loaded_blas_threads(), "during": []}

    def progress(done, total):
        report["during"].append(loaded_blas_threads())

    with InProcessExecutor() as ex:
        run_campaign(spec, out / "inprocess", executor=ex, progress=progress)
    with ProcessExecutor(2) as ex:
        run_campaign(spec, out / "processes", executor=ex)
        report["workers"] = list(ex.map_unordered(worker_threads, [0, 1]))
    report["after"] = loaded_blas_threads()
    print(json.dumps(report))
'''


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    """Per exported thread count (None: unset): the probe's report and both results' hashes."""
    root = tmp_path_factory.mktemp("threads")
    (root / "probe.py").write_text(PROBE)
    (root / "spec.toml").write_text(SPEC)
    clean = {k: v for k, v in os.environ.items() if k not in BLAS_THREAD_VARIABLES}
    out = {}
    for threads in (None, "1", "2"):
        env = clean | ({} if threads is None else {"OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads})
        folder = root / f"threads-{threads}"
        proc = subprocess.run([sys.executable, str(root / "probe.py"), str(root / "spec.toml"), str(folder)],
                              env=env, capture_output=True, text=True, timeout=600, check=False)
        assert proc.returncode == 0, proc.stderr
        report = json.loads(proc.stdout.splitlines()[-1])
        report["sha"] = {name: _sha(folder / name / "results.csv") for name in ("inprocess", "processes")}
        out[threads] = report
    return out


@pytest.mark.slow
def test_in_process_and_workers_give_the_same_bytes_at_any_exported_thread_count(probes):
    hashes = {(threads, name): sha for threads, r in probes.items() for name, sha in r["sha"].items()}
    assert len(set(hashes.values())) == 1, hashes


@pytest.mark.slow
def test_every_computing_process_runs_the_pinned_count_and_the_caller_gets_its_own_back(probes):
    for threads, r in probes.items():
        assert r["during"] and all(set(d.values()) == {BLAS_THREADS} for d in r["during"]), (threads, r["during"])
        assert all(set(w.values()) == {BLAS_THREADS} for w in r["workers"]), (threads, r["workers"])
        # Libraries loaded before the run are left as the caller had them (a library first
        # loaded during the run, e.g. a solver's own OpenBLAS, keeps the pinned count).
        assert {k: r["after"][k] for k in r["before"]} == r["before"], threads
    # The exported count is what the libraries ran with before: the probe saw the environment.
    assert _most(probes["2"]["before"]) == 2 and _most(probes["1"]["before"]) == 1


def _most(threads: dict[str, int]) -> int:
    # Some wheels bundle a single-threaded OpenBLAS (scs's): it stays at 1 whatever is asked.
    return max(threads.values())


def test_a_block_sets_the_count_and_restores_the_previous_one():
    pin_blas_threads()  # conftest did; idempotent
    before, env = loaded_blas_threads(), os.environ.get("OPENBLAS_NUM_THREADS")
    assert set(before.values()) == {BLAS_THREADS}
    with blas_threads_pinned(2):
        assert _most(loaded_blas_threads()) == 2
        assert os.environ["OPENBLAS_NUM_THREADS"] == "2"
        with blas_threads_pinned(2):  # nested at the same count: nothing to do
            assert _most(loaded_blas_threads()) == 2
        assert _most(loaded_blas_threads()) == 2
    assert loaded_blas_threads() == before and os.environ.get("OPENBLAS_NUM_THREADS") == env


def test_a_pinned_task_runs_its_function_in_a_pinned_process():
    with blas_threads_pinned(2):
        task = PinnedTask(abs)
        assert task(-3) == 3
        # A worker process stays pinned for good (the block's exit restores the caller's count).
        assert set(loaded_blas_threads().values()) == {BLAS_THREADS}


@pytest.mark.parametrize("threads", [0, -1, 1.0, "1", True, None])
def test_bad_thread_counts_are_refused(threads):
    with pytest.raises(BlasThreadsError, match=r"threads="):
        pin_blas_threads(threads)
    with pytest.raises(BlasThreadsError, match=r"threads="):
        with blas_threads_pinned(threads):
            pass
