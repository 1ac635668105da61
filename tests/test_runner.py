"""The runner end to end: SIGKILL and resume, Table 4 through a TOML sweep, unstable rows, the store."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from campaigns import cli
from campaigns.kinds.paper import table4
from campaigns.runner import run_campaign
from campaigns.kinds.scenarios import noise_rng, plan, run_chunk
from campaigns.spec import load_spec, parse_spec
from campaigns.store import Store
from _specs import PAPER_CONTROLLERS, STEP_SOURCE

# 40 loops (10 inertias x 2 integral gains x 2 controllers -> 40 chunks), a step and a noisy load
# each: ~3 s in one process (building a loop costs more than simulating it), long enough to be
# killed in the middle.
KILL_SPEC = ("""\
[campaign]
name = "killme"
kind = "sweep"
seed = 3

[plant]
preset = "APPENDIX_A_LFC"

""" + PAPER_CONTROLLERS + """
""" + STEP_SOURCE + """
[[sources]]
name = "noise"
type = "noise"
power = 1e-7
dP_L = 0.1

[grid]
plant.H = [1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2, 2.4, 2.6, 2.8]
controllers.Integral.K_i = [0.1, 0.3]

[output]
chunk_size = 4
""")


def _chunk_files(folder: Path) -> list[Path]:
    """Finished chunks (their seals) of the run being built for ``folder``."""
    d = Store(folder).staging / "chunks"
    return sorted(d.glob("*.seal.json")) if d.is_dir() else []


def test_sigkill_then_resume_equals_an_uninterrupted_run(tmp_path):
    spec_path = tmp_path / "kill.toml"
    spec_path.write_text(KILL_SPEC)
    spec = load_spec(spec_path)
    n_chunks = len(plan(spec).chunks)
    assert n_chunks == 40
    killed = tmp_path / "killed"
    exe = Path(sys.executable).parent / "wc-campaign"
    proc = subprocess.Popen([str(exe), "run", str(spec_path), "--out", str(killed), "--workers", "2", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while len(_chunk_files(killed)) < 3:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no chunk within 60 s"
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    done_at_kill = len(_chunk_files(killed))
    assert 3 <= done_at_kill < n_chunks, done_at_kill  # killed in the middle
    assert not killed.exists()  # the run is built beside its folder and swapped in when complete
    manifest = json.loads((Store(killed).staging / "manifest.json").read_text())
    assert manifest["status"] == "running" and manifest["finished"] is None

    assert cli.main(["run", str(spec_path), "--out", str(killed), "--resume", "--workers", "2", "--quiet"]) == 0
    manifest = json.loads((killed / "manifest.json").read_text())
    assert manifest["status"] == "complete" and len(manifest["resumed"]) == 1
    assert manifest["chunks_resumed"] >= done_at_kill

    # The reference runs in this process: another executor than the killed run's, and the
    # results must not care.
    reference = tmp_path / "reference"
    run_campaign(spec, reference, workers=1)
    assert (killed / "results.csv").read_bytes() == (reference / "results.csv").read_bytes()
    res = pd.read_csv(killed / "results.csv", dtype={"item": str, "scenario": str})
    assert len(res) == 80 and res["item"].is_unique and res["seq"].tolist() == list(range(80))
    assert not list((killed / "chunks").glob(".*.tmp")) and not Store(killed).staging.exists()


def test_table4_cases_through_a_toml_sweep():
    """Cases B, C, D of Table 4 as a user campaign: the same numbers as campaigns.kinds.paper.table4."""
    text = ("""
[campaign]
name = "t4"
kind = "sweep"

[plant]
preset = "APPENDIX_A_LFC"

""" + PAPER_CONTROLLERS + """
[[sources]]
name = "B"
type = "steps"
dP_pv = -0.066
dP_L = 0.133

[[sources]]
name = "D"
type = "noise"
power = 1e-9
sample_time = 0.01
seed = 2023
dP_pv = -0.066
dP_L = 0.133

[grid]
loop.delay = [0.0, 0.02]
""")
    spec = parse_spec(tomllib.loads(text))
    p = plan(spec)
    rows = pd.DataFrame([r for c in p.chunks for r in run_chunk(c).rows])
    paper = pd.DataFrame(table4().results).set_index(["case", "controller"])
    got = rows.set_index(["case", "delay", "controller"])
    for case, delay, src in (("B", 0.0, "B"), ("C", 0.02, "B"), ("D", 0.0, "D")):
        for ctrl in ("Integral", "DOBC"):
            for metric in ("df_max", "ISE", "ITSE", "IAE", "ITAE", "settling_time", "peak_time", "nadir", "rocof"):
                # Same loop, same inputs, same simulator: equal to rounding of the batched products.
                assert got.loc[(src, delay, ctrl), metric] == pytest.approx(paper.loc[(case, ctrl), metric],
                                                                            rel=1e-12, abs=1e-15), (case, ctrl, metric)


def test_unstable_points_are_rows_with_nan_metrics():
    text = KILL_SPEC.replace("plant.H = [1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.2, 2.4, 2.6, 2.8]", "plant.H = [0.5, 1.0]")
    text = text.replace("controllers.Integral.K_i = [0.1, 0.3]", "")
    p = plan(parse_spec(tomllib.loads(text)))
    rows = pd.DataFrame([r for c in p.chunks for r in run_chunk(c).rows])
    bad = rows[rows["plant.H"] == 0.5]
    assert len(bad) == 4 and not bad["stable"].any()
    assert (bad["spectral_radius"] > 1).all()
    for metric in ("df_max", "ISE", "IAE", "settling_time"):
        assert bad[metric].isna().all()
    good = rows[rows["plant.H"] == 1.0]
    assert good["stable"].all() and good["df_max"].notna().all()


def test_noise_is_common_to_controllers_and_independent_of_order():
    spec = parse_spec(tomllib.loads(KILL_SPEC))
    p = plan(spec)
    noise = [it for it in p.items if it.scenario.source.type == "noise"]
    first = {}
    for it in noise:
        # Same disturbance (source, horizon, replicate) -> same draw for any plant and controller.
        draw = noise_rng(it, spec.seed).normal(size=5)
        first.setdefault("draw", draw)
        np.testing.assert_array_equal(draw, first["draw"])
    other = noise_rng(noise[0], spec.seed + 1).normal(size=5)
    assert not np.array_equal(other, first["draw"])
    # A chunk's rows do not depend on which chunks ran before it.
    c = p.chunks[7]
    a = run_chunk(c).rows
    for other_chunk in p.chunks[:3]:
        run_chunk(other_chunk)
    assert run_chunk(c).rows == a


def test_avr_sweep_reproduces_table2_rows():
    """An AVR campaign (PID + feed-forward DOBC, V_ref step at t = 0) gives Table 2's numbers."""
    from campaigns.kinds.paper import table2

    text = """
[campaign]
name = "avr"
kind = "sweep"

[plant]
preset = "APPENDIX_A_AVR"

[[controllers]]
name = "TLBO"
type = "pid"
K_p = 0.5302
K_i = 0.4001
K_d = 0.1787

[[controllers]]
name = "DOBC"
type = "dobc"
base = "TLBO"
q_order = 4
q_lambda = 0.01
structure = "feedforward"

[[sources]]
name = "A"
type = "steps"
t_step = 0.0
V_ref = 1.0

[grid]
loop.delay = [0.0, 0.02]
"""
    p = plan(parse_spec(tomllib.loads(text)))
    got = pd.DataFrame([r for c in p.chunks for r in run_chunk(c).rows]).set_index(["delay", "controller"])
    paper = pd.DataFrame(table2().results).set_index(["case", "controller"])
    for case, delay in (("A", 0.0), ("B", 0.02)):
        for ctrl in ("TLBO", "DOBC"):
            for metric in ("ISE", "ITSE", "IAE", "ITAE", "MO", "settling_time"):
                assert got.loc[(delay, ctrl), metric] == pytest.approx(paper.loc[(case, ctrl), metric],
                                                                       rel=1e-12), (case, ctrl, metric)
