"""Robust tuning (kind = "tune"): evaluations against the issue's numbers, the search, resume, bad input."""

from __future__ import annotations

import json

import copy
import itertools
import math
import tomllib

import numpy as np
import pandas as pd
import pytest

from campaigns import cli
from campaigns.executors import InProcessExecutor, ProcessExecutor
from campaigns.kinds import kind_handler
from campaigns.progress import EtaSmoother, RunProgress
from campaigns.runner import run_campaign
from campaigns.spec import SpecError, parse_spec, shipped_spec_path, spec_to_dict
from campaigns.spec.sources import table3_budgets
from campaigns.kinds.tune import TuneTask, evaluate_point, point_id
from controllers import Integral, lfc_dobc, lfc_loop
from worstcase import worst_peak

KI, LAM = "controllers.Integral.K_i", "controllers.DOBC.q_lambda"


def _raw(name: str = "tune") -> dict:
    return tomllib.loads(shipped_spec_path(name).read_text(encoding="utf-8"))


def _spec(raw: dict, origin: str = "t.toml"):
    return parse_spec(raw, origin)


def _small(popsize: int = 3, maxiter: int = 2, **tune) -> dict:
    """The shipped spec with a tiny search (no landscape grid): a few dozen evaluations."""
    raw = _raw()
    raw["tune"].update(popsize=popsize, maxiter=maxiter, landscape=0, **tune)
    return raw


def _evaluate(spec, values):
    problem = kind_handler("tune").problem(spec)
    return evaluate_point(TuneTask(point_id(values), values, problem)).record


# The issue's table: certified worst peak |Δf| [Hz] of the LFC DOBC loop over the test-16 box
# set at dt = 1 ms, measured on main by the dense pulse-response engine before the structured
# one existed (an independent computation). Printed to 3 decimals: tolerance half a unit of
# the last digit, relative 1e-3 as the floor for the large values.
ISSUE_WORST = [((0.2, 0.01), 1.371), ((0.2, 0.005), 0.690), ((0.05, 0.01), 1.007), ((0.2, 0.02), 2.682),
               ((0.5, 0.01), 5.885)]


@pytest.mark.parametrize(("values", "expected"), ISSUE_WORST, ids=[f"Ki={v[0]}-lam={v[1]}" for v, _ in ISSUE_WORST])
def test_evaluation_reproduces_the_issue_table(values, expected):
    rec = _evaluate(_spec(_raw()), values)
    assert rec["stable"] and rec["feasible"]
    assert rec["worst"] == pytest.approx(expected, rel=1e-3, abs=5e-4)
    # The certificate: the engine's bound is at or above the attained value, within 1e-9 relative.
    assert rec["worst"] <= rec["bound"] <= rec["worst"] * (1 + 1e-9) + 1e-12
    assert rec["fitness"] == rec["bound"]  # the optimiser minimises the certificate


def test_unstable_point_is_a_row_with_a_finite_penalty():
    # Issue table: K_i = 1.0 destabilises the loop (spectral radius > 1 on the unit circle test).
    spec = _spec(_raw())
    rec = _evaluate(spec, (1.0, 0.01))
    assert rec["stable"] is False and rec["feasible"] is False
    assert math.isnan(rec["worst"]) and rec["spectral_radius"] > 1.0
    assert math.isfinite(rec["fitness"])
    assert rec["fitness"] == pytest.approx(2 * spec.tune.penalty * rec["spectral_radius"], rel=1e-12)


def test_nominal_step_metrics_match_table4_case_b():
    # REPRODUCTION.md: the paper's tuning reproduces Table 4 Case B DOBC, peak 0.1354 Hz and
    # ISE 0.0135 (our reproduction, 4 digits), on the Case B step of the shipped spec.
    rec = _evaluate(_spec(_raw()), (0.2, 0.01))
    assert rec["step_df_max"] == pytest.approx(0.1354, abs=5e-5)
    assert rec["step_ISE"] == pytest.approx(0.0135, abs=5e-5)


def test_worst_over_a_delay_grid_is_the_worst_loop():
    # The design must hold across the grid: W = max over loops, each checked against the loop
    # built directly with the controllers API and the engine.
    raw = _raw()
    raw["grid"] = {"loop": {"delay": [0.0, 0.02]}}
    rec = _evaluate(_spec(raw), (0.2, 0.01))
    spec = _spec(_raw())
    from campaigns.kinds.scenarios import worst_case_set

    joint = worst_case_set(next(s for s in spec.sources if s.type == "worstcase"))
    direct = [worst_peak(lfc_loop(base=Integral(0.2), dobc=lfc_dobc(lam=0.01), delay=d, dt=1e-3), joint,
                         horizon=30.0).value for d in (0.0, 0.02)]
    assert rec["worst"] == pytest.approx(max(direct), rel=1e-12)
    assert "loop.delay=0.02" in rec["where"] if direct[1] > direct[0] else "loop.delay=0.0" in rec["where"]


def test_nadir_objective_is_minus_the_peak_on_a_symmetric_box():
    # Test 16's box is symmetric about the forecast (ζ = 1 ± 0.4 on both channels), so x ∈ S
    # implies −x ∈ S: the worst nadir is exactly minus the worst peak |Δf|.
    z = table3_budgets()["test16"]
    assert z["zeta_u_pv"] - 1 == pytest.approx(1 - z["zeta_l_pv"]) and z["zeta_u_load"] - 1 == pytest.approx(
        1 - z["zeta_l_load"])
    raw = _raw()
    raw["tune"]["objective"] = "nadir"
    rec = _evaluate(_spec(raw), (0.2, 0.01))
    assert rec["worst"] == pytest.approx(-1.371, abs=5e-4)
    assert rec["fitness"] == pytest.approx(-rec["bound"], rel=1e-12)


def test_constraint_violation_is_penalised_not_dropped():
    # The paper tuning settles in 8.46 s (±5 % band of the peak); a 7 s limit breaks it.
    raw = _raw()
    raw["tune"]["constraints"]["settling_time"] = 7.0
    spec = _spec(raw)
    rec = _evaluate(spec, (0.2, 0.01))
    assert rec["stable"] and not rec["feasible"]
    assert rec["violation"] == pytest.approx(rec["step_settling_time"] / 7.0 - 1.0, rel=1e-12)
    assert rec["fitness"] == pytest.approx(spec.tune.penalty * (1 + rec["violation"]), rel=1e-12)


def test_shipped_specs_round_trip():
    for name in ("tune", "tune_tv"):
        spec = _spec(_raw(name))
        assert parse_spec(spec_to_dict(spec), "again") == spec


# --------------------------------------------------------------------------- the search


class _Ticks(RunProgress):
    """Every (done, total) and work value the runner reports, the work fed to a real ETA smoother."""

    def __init__(self):
        self.counts, self.work_seen = [], []
        self.smoother, self._clock = EtaSmoother(), itertools.count()

    def __call__(self, done, total):
        self.counts.append((done, total))

    def work(self, done_s, total_s, sample=True):
        self.work_seen.append((done_s, total_s))
        self.smoother.update(float(next(self._clock)), done_s, total_s, sample)


@pytest.fixture(scope="module")
def small_ticks():
    return _Ticks()


@pytest.fixture(scope="module")
def small_run(tmp_path_factory, small_ticks):
    out = tmp_path_factory.mktemp("tune") / "run"
    spec = _spec(_small())
    summary = run_campaign(spec, out, executor=InProcessExecutor(), progress=small_ticks)
    return spec, out, summary


def test_progress_counts_every_evaluation_polish_included(small_run, small_ticks):
    spec, out, summary = small_run
    n = len(pd.read_csv(out / "tune.csv"))
    planned = small_ticks.counts[0][1]
    assert planned == spec.tune.max_evaluations()
    # The polish evaluated beyond the generations' bound (issue 18: `run tune` ended with
    # "done=466.0: must be in [0, total=465.0]"): the total grew with it, never below done.
    assert n > planned and summary.total == n
    assert all(done <= total for done, total in small_ticks.counts)
    assert small_ticks.counts[-1] == (n, n)
    assert all(done <= total for done, total in small_ticks.work_seen)
    assert small_ticks.work_seen[-1] == (n, n) and small_ticks.smoother.eta(1e9) == 0.0


def test_search_beats_the_paper_tuning_and_stores_every_point(small_run):
    spec, out, summary = small_run
    table = pd.read_csv(out / "tune.csv")
    # Every evaluated point is one row and one chunk of the store, keyed by its parameters.
    stored = set(json.loads((out / "manifest.json").read_text())["chunk_files"])
    assert len(table) == summary.computed == len(stored)
    assert table["point"].is_unique
    assert set(table["point"]) == stored
    best = table[table["best"]]
    assert len(best) == 1 and bool(best["feasible"].iloc[0])
    ref = table[(table[KI] == 0.2) & (table[LAM] == 0.01)]
    assert len(ref) == 1 and ref["worst"].iloc[0] == pytest.approx(1.371, abs=5e-4)
    # The issue's requirement: the best stable tuning beats the paper's 1.371 Hz.
    assert best["worst"].iloc[0] < 1.371
    assert best["bound"].iloc[0] == table.loc[table["feasible"], "bound"].min()
    lo, hi = spec.tune.bounds[0]
    assert table[KI].between(lo, hi).all()


def test_best_point_is_rerun_with_trajectories(small_run):
    spec, out, _ = small_run
    traces = sorted((out / "traces").glob("tune_best_*.csv"))
    assert traces
    wc = next(pd.read_csv(p) for p in traces if "box16" in p.name)
    best = pd.read_csv(out / "tune.csv").query("best")
    # The stored worst-case trajectory, re-simulated, reaches the worst peak (traces every 10 ms,
    # so the sampled maximum is within a few per cent below the exact one).
    peak = wc["DOBC:df"].abs().max()
    assert peak == pytest.approx(best["worst"].iloc[0], rel=0.05)
    assert peak <= best["worst"].iloc[0] * (1 + 1e-9)
    res = pd.read_csv(out / "results.csv")
    assert set(res["tuning"]) == {"best", "reference"}


def test_comparison_beside_the_paper_tuning(small_run):
    spec, out, _ = small_run
    cmp = pd.read_csv(out / "tune_comparison.csv")
    steps = cmp[cmp["quantity"] == "Table 3 step"]
    assert len(steps) == 16
    # Table 3 (paper, DOBC): test 16's step gives 0.135 Hz for the paper tuning (±0.003 Hz, REPRODUCTION.md).
    assert float(steps.loc[steps["case"] == "test16", "reference"].iloc[0]) == pytest.approx(0.135, abs=3e-3)
    box = cmp[cmp["quantity"] == "Table 3 box set"]
    assert float(box["reference"].iloc[0]) == pytest.approx(1.371, abs=5e-4)
    assert {"Table 3 ramp set", "Table 3 tv set", "Table 3 sum_budget set"} <= set(cmp["quantity"])


def test_resume_replays_without_recomputation(small_run, tmp_path):
    spec, out, _ = small_run
    import shutil

    copy_dir = tmp_path / "copy"
    shutil.copytree(out, copy_dir)
    chunks = sorted((copy_dir / "chunks").glob("pt-*.pkl"))
    for p in chunks[::3]:
        p.unlink()
    # The store resumes from a complete folder's verified chunks: the removed ones are missing.
    (copy_dir / "tune.csv").unlink()
    summary = run_campaign(spec, copy_dir, executor=InProcessExecutor(), resume=True)
    assert summary.computed == len(chunks[::3])
    assert (copy_dir / "tune.csv").read_bytes() == (out / "tune.csv").read_bytes()
    again = run_campaign(spec, copy_dir, executor=InProcessExecutor(), resume=True)
    assert again.computed == 0
    assert (copy_dir / "tune.csv").read_bytes() == (out / "tune.csv").read_bytes()


def test_worker_processes_give_the_same_search(small_run, tmp_path):
    spec, out, _ = small_run
    with ProcessExecutor(2) as ex:
        run_campaign(spec, tmp_path / "par", executor=ex)
    assert (tmp_path / "par" / "tune.csv").read_bytes() == (out / "tune.csv").read_bytes()


def test_a_range_with_unstable_points_keeps_them_as_rows(tmp_path):
    raw = _small(popsize=3, maxiter=1)
    raw["tune"]["parameters"][KI] = [0.3, 1.2]
    spec = _spec(raw)
    run_campaign(spec, tmp_path / "u", executor=InProcessExecutor())
    table = pd.read_csv(tmp_path / "u" / "tune.csv")
    unstable = table[~table["stable"]]
    assert len(unstable) > 0 and unstable["worst"].isna().all() and np.isfinite(table["fitness"]).all()
    assert bool(table.loc[table["best"], "stable"].iloc[0])


# --------------------------------------------------------------------------- bad input


def _set(path: str, value):
    def edit(raw):
        *head, last = path.split("/")
        t = raw
        for k in head:
            t = t.setdefault(k, {})
        t[last] = value
        return raw
    return edit


def _drop(key: str):
    def edit(raw):
        raw["tune"]["parameters"].pop(key)
        return raw
    return edit


BAD = [
    ("empty-range", _set(f"tune/parameters/{KI}", [0.2, 0.2]), f"tune.parameters.{KI}", "empty or inverted"),
    ("inverted-range", _set(f"tune/parameters/{KI}", [0.5, 0.02]), f"tune.parameters.{KI}", "empty or inverted"),
    ("not-a-range", _set(f"tune/parameters/{KI}", 0.2), f"tune.parameters.{KI}", "range [low, high]"),
    ("no-such-key", _set("tune/parameters/controllers.DOBC.q_lamda", [0.003, 0.05]),
     "tune.parameters.controllers.DOBC.q_lamda", "did you mean 'q_lambda'"),
    ("no-such-controller", _set("tune/parameters/controllers.PID.K_i", [0.1, 0.2]),
     "tune.parameters.controllers.PID.K_i", "NAME one of"),
    ("no-such-root", _set("tune/parameters/plnt.H", [1.0, 2.0]), "tune.parameters.plnt.H", "did you mean 'plant'"),
    ("unknown-plant-key", _set("tune/parameters/plant.Hx", [1.0, 2.0]), "tune.parameters.plant.Hx", "unknown plant"),
    ("no-parameters", lambda r: (r["tune"].__setitem__("parameters", {}), r)[1], "tune.parameters",
     "at least one"),
    ("unknown-tune-key", _set("tune/popsize_", 5), "tune.popsize_", "did you mean 'popsize'"),
    ("objective", _set("tune/objective", "ISE"), "tune.objective", "must be one of"),
    ("constraint-metric", _set("tune/constraints/ISEE", 0.1), "tune.constraints.ISEE", "did you mean 'ISE'"),
    ("lambda-floor-empties-range", _set("tune/constraints/q_lambda_min", 0.06), f"tune.parameters.{LAM}",
     "empty above"),
    ("controller", _set("tune/controller", "PID"), "tune.controller", "[[controllers]]"),
    ("all-unstable-1d", lambda r: _set(f"tune/parameters/{KI}", [1.0, 2.0])(_drop(LAM)(r)),
     f"tune.parameters.{KI}", "every probed point"),
    ("all-unstable-2d", _set(f"tune/parameters/{KI}", [1.0, 2.0]), "tune.parameters", "every probed point"),
]


@pytest.mark.parametrize(("edit", "key", "what"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_is_one_line_naming_file_key_and_value(edit, key, what):
    raw = edit(copy.deepcopy(_raw()))
    with pytest.raises(SpecError) as info:
        spec = _spec(raw, "bad.toml")
        kind_handler("tune").plan(spec)
    err = info.value
    err = err if err.file else err.in_file("bad.toml")
    assert err.key == key and what in err.what
    assert str(err).startswith(f"bad.toml: {key}=") and "\n" not in str(err)


@pytest.mark.parametrize("command", ["validate", "run"])
def test_cli_exits_2_on_an_all_unstable_range(tmp_path, capsys, command):
    raw = _raw()
    path = tmp_path / "unstable.toml"
    text = shipped_spec_path("tune").read_text(encoding="utf-8").replace(
        f'"{KI}" = [0.02, 0.5]', f'"{KI}" = [1.0, 2.0]')
    assert text != shipped_spec_path("tune").read_text(encoding="utf-8") and raw
    path.write_text(text, encoding="utf-8")
    args = [command, str(path)] + (["--out", str(tmp_path / "out"), "--workers", "1"] if command == "run" else [])
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: tune.parameters=" in err[0] and "every probed point" in err[0]
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- report and benchmark


def test_report_has_the_tune_section(small_run):
    from reports import render_report

    spec, out, _ = small_run
    html = render_report(out).read_text(encoding="utf-8")
    assert 'id="tune"' in html and "Robust tuning" in html
    assert "Worst-case landscape" in html and "Best tuning beside the spec" in html
    best = pd.read_csv(out / "tune.csv").query("best")
    from reports.tables import format_value

    # The optimum is named by the parameter's short name and unit (K_i [p.u./(Hz·s)]), in the headline too.
    assert f"K_i = {format_value(best[KI].iloc[0])} p.u./(Hz·s)" in html.split('id="tune"')[0]
    assert "Maximum number of iterations" not in html


def test_benchmark_script_writes_its_rows_and_keeps_the_others(tmp_path):
    # No timing assertion (busy machines): the rows exist, parallel and sequential records agree
    # (checked inside), and other benchmarks' rows survive the merge.
    from _scripts import benchmark_script

    with benchmark_script("bench_tune.py") as module:
        (tmp_path / "benchmarks.csv").write_text("benchmark,case,ours_s,baseline_s,ratio,note\nsearch,x,1,2,2,kept\n")
        assert module.main(["--quick", "--out", str(tmp_path)]) == 0
    rows = pd.read_csv(tmp_path / "benchmarks.csv")
    assert list(rows["benchmark"]) == ["search", "tune", "tune"]
    assert "6/6 stable" in rows["note"].iloc[1]
