"""Executors: in process, local processes and Dask give the same bytes; a lost Dask worker costs no row."""

from __future__ import annotations

import os
import signal
import tomllib

from pathlib import Path

import pytest

from campaigns.executors import (
    DaskExecutor,
    ExecutorError,
    InProcessExecutor,
    ProcessExecutor,
    make_executor,
)
from campaigns.runner import run_campaign
from campaigns.kinds.scenarios import plan
from campaigns.spec import parse_spec
from _specs import PAPER_CONTROLLERS, STEP_SOURCE

# 24 loops (12 inertias x 2 controllers), a step and a noisy load each: 24 chunks of 2 rows.
SPEC = ("""\
[campaign]
name = "executors"
kind = "sweep"
seed = 5

[plant]
preset = "APPENDIX_A_LFC"

[loop]
horizon = 20.0

""" + PAPER_CONTROLLERS + """
""" + STEP_SOURCE + """
[[sources]]
name = "noise"
type = "noise"
power = 1e-7
replicates = 1
dP_L = 0.1

[grid]
plant.H = [1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9, 2.0, 2.1]
loop.delay = [0.0]
""")


@pytest.fixture(scope="module")
def spec():
    return parse_spec(tomllib.loads(SPEC), "executors.toml")


@pytest.fixture(scope="module")
def reference(spec, tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    with InProcessExecutor() as ex:
        run_campaign(spec, out, executor=ex)
    return (out / "results.csv").read_bytes()


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    # Port 0 everywhere: the scheduler's HTTP server binds its fixed default if dashboard_address is None.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, scheduler_port=0,
                                  dashboard_address=":0") as c:
        yield c


def test_plan_is_independent_of_the_executor(spec):
    p = plan(spec)
    assert len(p.chunks) == 24 and p.n_rows == 48
    assert [c.id for c in p.chunks] == [c.id for c in plan(spec).chunks]


def test_processes_match_in_process_bit_for_bit(spec, reference, tmp_path):
    with ProcessExecutor(2) as ex:
        run_campaign(spec, tmp_path, executor=ex)
    assert (tmp_path / "results.csv").read_bytes() == reference


@pytest.mark.dask
def test_dask_matches_processes_bit_for_bit(spec, reference, cluster, tmp_path):
    with DaskExecutor(address=cluster.scheduler_address) as ex:
        assert ex.describe() == {"executor": "dask", "workers": 2, "scheduler": cluster.scheduler_address}
        run_campaign(spec, tmp_path, executor=ex)
    assert (tmp_path / "results.csv").read_bytes() == reference


@pytest.mark.dask
def test_killing_a_dask_worker_loses_no_row(spec, reference, cluster, tmp_path):
    killed = []
    with DaskExecutor(address=cluster.scheduler_address) as ex:
        pids = ex.client.run(os.getpid)  # worker address -> pid

        def kill_one_worker_after_the_first_chunk(done, total):
            if done and not killed:
                addr, pid = min(pids.items())
                os.kill(pid, signal.SIGKILL)  # the nanny restarts it; its tasks are rescheduled
                killed.append((addr, done, total))

        run_campaign(spec, tmp_path, executor=ex, progress=kill_one_worker_after_the_first_chunk)
        assert killed and killed[0][1] < killed[0][2]  # killed mid-campaign
        ex.client.wait_for_workers(2, timeout=60)
        assert pids[killed[0][0]] not in ex.client.run(os.getpid).values()
    assert (tmp_path / "results.csv").read_bytes() == reference


@pytest.mark.dask
def test_dask_local_cluster_lets_the_os_choose_every_port():
    """Dask's fixed default ports are often held by a Jupyter or another cluster; binding them
    fails or warns (an error here). Ports the OS chose (bind to port 0) come from its ephemeral
    range, which no fixed default of Dask's lies in."""
    pytest.importorskip("distributed")
    low, high = map(int, Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    with DaskExecutor(workers=1) as ex:
        info = ex.client.scheduler_info()
        ports = {int(info["address"].rsplit(":", 1)[1]), *map(int, info["services"].values())}
    assert len(ports) >= 2 and all(low <= port <= high for port in ports), (ports, low, high)


def test_make_executor_choices():
    assert isinstance(make_executor(1), InProcessExecutor)
    assert isinstance(make_executor(4, n_tasks=1), InProcessExecutor)  # no pool for one task
    with make_executor(2, n_tasks=10) as ex:
        assert isinstance(ex, ProcessExecutor) and ex.describe() == {"executor": "processes", "workers": 2}
    with pytest.raises(ExecutorError, match=r"workers=0: must be an integer >= 1"):
        make_executor(0)
    with pytest.raises(ExecutorError, match=r"scheduler='tcp://127.0.0.1:9': cannot connect"):
        make_executor(scheduler="tcp://127.0.0.1:9", timeout=0.5)
