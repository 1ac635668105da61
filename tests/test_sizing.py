"""The size guard: estimates from the spec alone, and `validate`/`run` refusing specs too big for the machine."""

from __future__ import annotations

import tomllib
import tracemalloc

import pytest

from campaigns import cli
from campaigns.kinds.scenarios import plan
from campaigns.spec.loop_spec import MAX_DELAY_STATES, check_delay_states, delay_states
from campaigns.sizing import (
    BASE_BYTES,
    BYTES_PER_ROW,
    MAX_COMPUTE_S,
    SIM_BYTES_PER_SAMPLE,
    check_size,
    estimate_size,
    parse_memory,
    worst_case_bytes,
)
from campaigns.spec import SpecError, parse_spec
from _specs import PAPER_CONTROLLERS

BASE = ("""\
[campaign]
name = "size"
kind = "sweep"

[plant]
preset = "APPENDIX_A_LFC"

[loop]
horizon = {horizon}

""" + PAPER_CONTROLLERS + """
[[sources]]
name = "step"
type = "steps"
dP_L = 0.1
""")

NOISE = """
[[sources]]
name = "noise"
type = "noise"
replicates = {replicates}
"""

WORST = """
[[sources]]
name = "wc"
type = "worstcase"
budget = "test1"
tau = {tau}
t0 = 0.2
"""


def _spec(horizon: float = 30.0, replicates: int | None = None, tau: float | None = None, grid: str = ""):
    text = BASE.format(horizon=horizon)
    if replicates is not None:
        text += NOISE.format(replicates=replicates)
    if tau is not None:
        text += WORST.format(tau=tau)
    return text + (f"\n[grid]\n{grid}\n" if grid else "")


def _axis(n: int) -> str:
    return "[" + ", ".join(f"{1 + i * 1e-4:.4f}" for i in range(n)) + "]"


BIG = [
    pytest.param(_spec(horizon=1e7), "loop.horizon=10000000.0", id="horizon=1e7"),
    pytest.param(_spec(replicates=10**8), "sources.noise.replicates=100000000", id="replicates=1e8"),
    pytest.param(_spec(grid=f"plant.H = {_axis(10**4)}\nplant.D = {_axis(10**4)}"), "grid.plant.H=[1.0, 1.0001",
                 id="grid 1e4 x 1e4"),
]


@pytest.mark.parametrize(("text", "key"), BIG)
@pytest.mark.parametrize("command", ["validate", "run"])
def test_a_spec_too_big_for_the_machine_is_refused_in_one_line(tmp_path, capsys, text, key, command):
    path, line = _refused(tmp_path, capsys, text, command)
    assert line.startswith(f"wc-campaign: error: {path}: {key}"), line
    assert "of memory" in line and "more than --max-memory=" in line


def _refused(tmp_path, capsys, text: str, command: str) -> tuple:
    """The spec file and the one error line of ``command`` on ``text`` (exit 2, no output folder)."""
    path = tmp_path / "spec.toml"
    path.write_text(text)
    out = tmp_path / "out"
    args = [command, str(path)] + (["--out", str(out), "--quiet"] if command == "run" else [])
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists(), err
    return path, err[0]


DELAYS = [
    # 100 000 s at dt = 1 ms: 1e8 delay states, 2e17 B to build each loop (it used to pass validate
    # and die in run on a 728 TiB array); 20 s at dt = 10 ms: 2 000 states (validate took > 200 s).
    pytest.param("[loop]\ndelay = 100000.0\n", "loop.delay=100000.0", "1e+08 delay states", "178 PiB", id="1e5 s"),
    pytest.param("[loop]\ndt = 0.01\ndelay = 20.0\n", "loop.delay=20.0", "2000 delay states", "76.3 MiB",
                 id="20 s at 10 ms"),
    pytest.param("[grid]\nloop.delay = [0.0, 100000.0]\n", "grid.loop.delay=100000.0", "1e+08 delay states",
                 "178 PiB", id="grid 1e5 s"),
]


@pytest.mark.parametrize(("extra", "key", "states", "memory"), DELAYS)
@pytest.mark.parametrize("command", ["validate", "run"])
def test_delay_states_are_counted(tmp_path, capsys, extra, key, states, memory, command):
    text = BASE.format(horizon=30.0)
    if extra.startswith("[loop]"):
        text = text.replace("[loop]\n", extra)
    else:
        text += extra
    path, line = _refused(tmp_path, capsys, text, command)
    # 20 B per squared state (LOOP_BYTES_PER_STATE_SQUARED): 20·(1e8)² B = 178 PiB, 20·2000² B = 76.3 MiB.
    assert line.startswith(f"wc-campaign: error: {path}: {key}: needs delay/dt="), line
    assert states in line and memory in line and "MAX_DELAY_STATES=1000" in line


def test_delay_states_at_the_limit_are_admitted():
    # 1 s at dt = 1 ms is exactly MAX_DELAY_STATES registers; a fractional delay keeps one more.
    assert check_delay_states("loop.delay", 1.0, 1e-3) == MAX_DELAY_STATES
    assert delay_states(0.0205, 1e-3) == 21 and delay_states(0.02, 1e-3) == 20 and delay_states(0.0, 1e-3) == 0


LIMITED = BASE.format(horizon=20.0).replace('preset = "APPENDIX_A_LFC"\n', """preset = "APPENDIX_A_LFC"

[[plant.limits]]
type = "saturation"
signal = "dP_DG"
lower = -0.5
upper = 0.5
""") + WORST.format(tau=0.1) + 'set = "box"\n'

SEARCHES = [
    pytest.param("max_simulations = 10000000000000\n", "sources.wc.max_simulations=10000000000000", id="max_sim=1e13"),
    pytest.param("search_seeds = 10000000000000\nmax_simulations = 10000000000001\n",
                 "sources.wc.search_seeds=10000000000000", id="seeds=1e13"),
]


@pytest.mark.parametrize(("extra", "key"), SEARCHES)
@pytest.mark.parametrize("command", ["validate", "run"])
def test_limited_searches_no_machine_finishes_are_refused_in_one_line(tmp_path, capsys, extra, key, command):
    path, line = _refused(tmp_path, capsys, LIMITED + extra, command)
    # Independent count: 2 worst-case rows (one per controller) x 1e13 simulations x 20 001 samples
    # at SECONDS_PER_SAMPLE = 7e-7 s is 2.8e11 s = 8.89e3 years (plus 1.35 s of linear searches).
    assert line.startswith(f"wc-campaign: error: {path}: {key}: the campaign needs about 8.89e+03 yr of "
                           "compute"), line
    assert f"more than MAX_COMPUTE_S={MAX_COMPUTE_S / 3.15e7:.3g} yr per worker" in line


def test_whole_numbers_that_only_cap_or_chunk_work_pass(tmp_path, capsys):
    # A simulation budget a machine can spend (1e5: 2.8e2 s), a chunk far above the rows it holds and
    # the largest TOML seed: nothing is allocated or run for their size, so nothing is refused.
    text = (LIMITED + "max_simulations = 100000\n").replace('[campaign]\n', '[campaign]\nseed = 9223372036854775807\n')
    path = tmp_path / "spec.toml"
    path.write_text(text + "\n[output]\nchunk_size = 10000000000000\n")
    assert cli.main(["validate", str(path)]) == 0, capsys.readouterr().err
    # The estimate counts the rows a chunk really holds: the same as a chunk of exactly all 4 rows.
    huge = estimate_size(parse_spec(tomllib.loads(path.read_text())), workers=2)
    exact = estimate_size(parse_spec(tomllib.loads(text + "\n[output]\nchunk_size = 4\n")), workers=2)
    assert (huge.bytes, huge.seconds) == (exact.bytes, exact.seconds)


def test_max_memory_decides(tmp_path, capsys):
    path = tmp_path / "small.toml"
    path.write_text(_spec(horizon=10.0))
    assert cli.main(["validate", str(path)]) == 0
    capsys.readouterr()
    # One process with the engine imported is already BASE_BYTES, so 1 MiB refuses anything.
    assert cli.main(["validate", str(path), "--max-memory", "1M"]) == 2
    assert "more than --max-memory=1 MiB" in capsys.readouterr().err
    assert cli.main(["run", str(path), "--out", str(tmp_path / "o"), "--max-memory", "1M", "--quiet"]) == 2
    assert not (tmp_path / "o").exists()


def test_rows_match_the_plan_and_memory_adds_up():
    spec = parse_spec(tomllib.loads(_spec(horizon=10.0, replicates=3, grid="plant.H = [1.0, 2.0, 3.0]")))
    est = estimate_size(spec, workers=2)
    # Independent count: the expanded plan (no two grid points share a row here).
    assert est.rows == plan(spec).n_rows == 3 * (1 + 3) * 2
    samples = 10.0 / 1e-3 + 1
    batch = min(spec.output.chunk_size, est.rows)
    expected = BASE_BYTES * 3 + est.rows * BYTES_PER_ROW + 2 * batch * samples * SIM_BYTES_PER_SAMPLE
    assert est.bytes == pytest.approx(expected, rel=1e-12)


def test_worst_case_memory_is_periods_plus_samples():
    spec = parse_spec(tomllib.loads(_spec(tau=0.1)))
    est = estimate_size(spec, workers=1)
    rows = 2 * 2  # (step + worst case) x 2 controllers, every row in one chunk of 32
    # 198 periods of 0.1 s from 0.2 s to 20 s; 30 001 samples at 1 ms over 30 s.
    expected = (BASE_BYTES * 2 + rows * BYTES_PER_ROW + rows * 30001 * SIM_BYTES_PER_SAMPLE
                + worst_case_bytes(198, 30001))
    assert est.bytes == pytest.approx(expected, rel=1e-9)


def test_many_periods_fit_now_that_the_engine_keeps_no_pulse_matrix(tmp_path, capsys):
    # (20 - 0.2) / 0.002 = 9900 periods per channel over 30 001 samples: the pulse-response
    # matrix (2 x 9900 x 30 001 floats, 4.4 GiB) is never built, so 2 GiB is plenty.
    path = tmp_path / "wc.toml"
    path.write_text(_spec(tau=0.002))
    assert cli.main(["validate", str(path), "--max-memory", "2G"]) == 0
    assert worst_case_bytes(9900, 30001) < 2 * 9900 * 30001 * 8 / 40


@pytest.mark.parametrize("method", ["closed_form", "lp"])
def test_worst_case_bytes_bounds_the_measured_peak(method):
    # Independent value: tracemalloc's peak of one cold search (Python and numpy allocations,
    # cvxpy's problem data; the solver's native workspace for a 2 x 190-variable LP is small).
    from campaigns.kinds.paper import lfc_controllers
    from campaigns.spec.settings import PAPER_SETTINGS
    from campaigns.kinds.table3 import TABLE3_TESTS, table3_sets
    from worstcase import worst_peak

    loop = lfc_controllers(PAPER_SETTINGS)["DOBC"]
    joint = table3_sets(TABLE3_TESTS[-1])["box"]
    tracemalloc.start()
    try:
        worst_peak(loop, joint, "df", method=method)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    bound = worst_case_bytes(190, 20001)
    # An upper bound, but not a loose one: within 50x of the measured peak (2.4 MiB closed form,
    # 61 MiB by LPs, against an 83 MiB bound).
    assert peak <= bound < 50 * peak


def test_check_size_returns_the_estimate_under_the_limit():
    spec = parse_spec(tomllib.loads(_spec(horizon=10.0)))
    est = check_size(spec, max_memory=2**40)
    assert est.rows == 2
    # At the defaults the sample count (horizon / dt) is the biggest factor; dt is at its default,
    # the horizon a third of it, so dt is named.
    with pytest.raises(SpecError, match=r"^<spec>: loop.dt=0.001: the campaign needs about 801 MiB of memory"):
        check_size(spec, max_memory=2**20)


@pytest.mark.parametrize(("text", "value"), [("8G", 8 * 2**30), ("512MiB", 512 * 2**20), ("1.5T", int(1.5 * 2**40)),
                                             ("100", 100), ("64kb", 64 * 2**10), ("2 GB", 2 * 2**30)])
def test_parse_memory(text, value):
    assert parse_memory(text) == value


@pytest.mark.parametrize("text", ["", "abc", "-1G", "0", "1X", "G"])
def test_parse_memory_rejects(text):
    with pytest.raises(ValueError, match=r"max_memory="):
        parse_memory(text)
