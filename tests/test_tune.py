"""Robust tuning (kind = "tune"): evaluations against the issue's numbers, the search, resume, bad input."""

from __future__ import annotations

import json

import copy
import itertools
import math
import shutil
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
from campaigns.kinds.tune_costs import evaluation_seconds
from campaigns.sizing import check_size
from controllers import Deadband, Integral, Saturation, lfc_dobc, lfc_limited_loop, lfc_loop
from worstcase import certify, falsify, worst_peak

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


def _ticked_run(tmp_path_factory, folder: str, doc: dict, ticks: _Ticks):
    """An in-process run of ``doc`` into a fresh ``folder``, its progress recorded by ``ticks``."""
    out = tmp_path_factory.mktemp(folder) / "run"
    spec = _spec(doc)
    return spec, out, run_campaign(spec, out, executor=InProcessExecutor(), progress=ticks)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory, small_ticks):
    return _ticked_run(tmp_path_factory, "tune", _small(), small_ticks)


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


def _copy_without_table(out, tmp_path):
    """A copy of the run folder ``out`` without its ``tune.csv``, for a resume to write again."""
    copy_dir = tmp_path / "copy"
    shutil.copytree(out, copy_dir)
    (copy_dir / "tune.csv").unlink()
    return copy_dir


def test_resume_replays_without_recomputation(small_run, tmp_path):
    spec, out, _ = small_run
    copy_dir = _copy_without_table(out, tmp_path)
    chunks = sorted((copy_dir / "chunks").glob("pt-*.pkl"))
    for p in chunks[::3]:
        p.unlink()
    # The store resumes from a complete folder's verified chunks: the removed ones are missing.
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


def _limited(edit=None):
    """The tiny limited tune (:func:`_limited_doc`) instead of the shipped spec, then ``edit``."""
    def make(_raw):
        raw = _limited_doc()
        return edit(raw) if edit else raw
    return make


def _tv(edit):
    def make(_raw):
        return edit(tomllib.loads(shipped_spec_path("tune_tv").read_text(encoding="utf-8")))
    return make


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
    ("limited-objective", _set("tune/limited_objective", "exact"), "tune.limited_objective", "must be one of"),
    ("limited-objective-without-limits", _set("tune/limited_objective", "certified"), "tune.limited_objective",
     "only used with [[plant.limits]]"),
    ("limited-nadir", _limited(_set("tune/objective", "nadir")), "tune.objective", "only objective = 'peak'"),
    ("limited-lp-budget", _limited(_set("tune/lp_budget", 10)), "tune.lp_budget", "not used with [[plant.limits]]"),
    ("limited-set-horizon", _limited(lambda r: (r["sources"][0].__setitem__("set_horizon", 1.5), r)[1]),
     "sources.worst.set_horizon", "must equal loop.horizon"),
    ("max-compute-hours", _set("tune/max_compute_hours", 0.0), "tune.max_compute_hours", "must be > 0"),
    # The size guard (issue 18): the evaluation count x the cost of one, above tune.max_compute_hours = 24 h.
    ("huge-popsize", _set("tune/popsize", 10**13), "tune.popsize", "h of single-worker compute"),
    ("huge-maxiter", _set("tune/maxiter", 10**13), "tune.maxiter", "h of single-worker compute"),
    ("huge-landscape", _set("tune/landscape", 10**7), "tune.landscape", "h of single-worker compute"),
    ("huge-lp-budget", _tv(_set("tune/lp_budget", 10**13)), "tune.lp_budget", "h of single-worker compute"),
    ("huge-max-simulations", _limited(lambda r: (r["sources"][0].__setitem__("max_simulations", 10**9), r)[1]),
     "sources.worst.max_simulations", "h of single-worker compute"),
    # Every tune setting at its default or below: the loop's own size (30 001 samples) is named.
    ("over-a-lowered-limit", _set("tune/max_compute_hours", 0.01), "loop.horizon", "max_compute_hours=0.01"),
]


@pytest.mark.parametrize(("edit", "key", "what"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input_is_one_line_naming_file_key_and_value(edit, key, what):
    raw = edit(copy.deepcopy(_raw()))
    with pytest.raises(SpecError) as info:
        spec = _spec(raw, "bad.toml")
        check_size(spec)  # validate's and run's size guard, before the plan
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


# --------------------------------------------------------------------------- loops with limits (issue 19)

# Three 0.5 s periods per channel at dt = 0.1 s (tests/test_limits_kind.py's problem): a falsification
# of a few dozen simulations, a MILP HiGHS closes in seconds.
LIMITS = ({"type": "deadband", "signal": "df_gov", "width": 0.3},
          {"type": "saturation", "signal": "dP_DG", "lower": -0.05, "upper": 0.06})
LIMITED_SOURCE = {"name": "worst", "type": "worstcase", "set": "box", "budget": "test16", "t0": 0.5, "tau": 0.5,
                  "set_horizon": 2.0, "max_simulations": 40, "milp_time_limit": 30.0}


def _limited_doc(objective: str = "falsified", maxiter: int = 1) -> dict:
    """A tune of the Integral gain of a limited DOBC loop: a population of 5, ``maxiter`` generations."""
    return {"campaign": {"name": "tune_limits", "kind": "tune", "seed": 1},
            "plant": {"preset": "APPENDIX_A_LFC", "limits": [dict(e) for e in LIMITS]},
            "loop": {"dt": 0.1, "horizon": 2.0},
            "controllers": [{"name": "Integral", "type": "integral", "K_i": 0.2},
                            {"name": "DOBC", "type": "dobc", "base": "Integral", "q_order": 3, "q_lambda": 0.01}],
            "sources": [dict(LIMITED_SOURCE),
                        {"name": "step", "type": "steps", "t_step": 0.5, "dP_pv": -0.066, "dP_L": 0.133}],
            "tune": {"controller": "DOBC", "popsize": 2, "maxiter": maxiter, "limited_objective": objective,
                     "parameters": {KI: [0.05, 0.5]}}}


def _direct_loop(k_i: float):
    """The limited DOBC loop at K_i, built with the controllers API (not through the spec)."""
    return lfc_limited_loop(limits=(Deadband("df_gov", 0.3), Saturation("dP_DG", -0.05, 0.06)), base=Integral(k_i),
                            dobc=lfc_dobc(lam=0.01), dt=0.1)


def _direct_set():
    from campaigns.kinds.scenarios import worst_case_set

    return worst_case_set(next(s for s in _spec(_limited_doc()).sources if s.type == "worstcase"))


@pytest.fixture(scope="module")
def limited_ticks():
    return _Ticks()


@pytest.fixture(scope="module")
def limited_run(tmp_path_factory, limited_ticks):
    return _ticked_run(tmp_path_factory, "tune_limits", _limited_doc(), limited_ticks)


def test_limited_tune_counts_every_evaluation_and_the_certificate(limited_run, limited_ticks):
    spec, out, summary = limited_run
    n = len(pd.read_csv(out / "tune.csv"))
    # scipy's population is at least 5 (popsize 2 x 1 parameter would be 2): 5 x (1 + 1) + the reference,
    # and the optimum's certificate.
    assert limited_ticks.counts[0][1] == 5 * 2 + 1 + 1
    assert summary.total == summary.computed == n + 1
    assert all(done <= total for done, total in limited_ticks.counts)
    assert limited_ticks.counts[-1] == (n + 1, n + 1)


def test_limited_tune_minimises_the_falsified_value_and_says_so(limited_run):
    spec, out, _ = limited_run
    table = pd.read_csv(out / "tune.csv")
    assert (table["minimised"] == "falsified lower bound").all()
    assert table["bound"].isna().all() and (table["status"] == "lower bound only").all()
    assert (table["fitness"] == table["worst"]).all()
    best = table[table["best"]].iloc[0]
    assert best["worst"] == table["worst"].min()
    # Independent recomputation: the engine's falsification at the reported K_i, on the loop built with the
    # controllers API. Same deterministic search, so equal to float round-off of the CSV (rel 1e-9).
    fal = falsify(_direct_loop(float(best[KI])), _direct_set(), "df", max_simulations=40, n_random_seeds=2, seed=0)
    assert best["worst"] == pytest.approx(fal.value, rel=1e-9, abs=1e-12)
    summary = json.loads((out / "tune.json").read_text())
    assert summary["minimised"] == "falsified lower bound" and summary["limited_objective"] == "falsified"


def test_limited_optimum_is_certified_once(limited_run):
    spec, out, _ = limited_run
    table = pd.read_csv(out / "tune.csv")
    best = table[table["best"]].iloc[0]
    cert = json.loads((out / "tune.json").read_text())["certificate"]
    # The certificate brackets the falsified optimum: its simulated lower bound starts from the same
    # falsification, its upper bound is proved (HiGHS's feasibility tolerance, 1e-6 relative, below it).
    assert cert["worst"] >= best["worst"] * (1 - 1e-12)
    assert cert["bound"] >= cert["worst"] * (1 - 1e-6)
    assert cert["gap"] == pytest.approx((cert["bound"] - cert["worst"]) / cert["bound"], rel=1e-12)
    assert cert["status"] in ("certified", "lower bound only")
    assert best["certified_worst"] == cert["worst"] and best["certified_status"] == cert["status"]
    assert table.loc[~table["best"], "certified_worst"].isna().all()
    res = pd.read_csv(out / "results.csv")
    row = res[(res["tuning"] == "best") & (res["case"] == "worst")].iloc[0]
    assert row["df_max_lower"] == cert["worst"] and row["df_max_upper"] == cert["bound"]
    assert row["minimised"] == "falsified lower bound"
    trace = pd.read_csv(next((out / "traces").glob("tune_best_worst_*.csv")))
    assert any(c.startswith("DOBC:active:") for c in trace.columns)  # where each limit binds


def test_limited_resume_reads_the_points_and_the_certificate(limited_run, tmp_path):
    spec, out, _ = limited_run
    copy_dir = _copy_without_table(out, tmp_path)
    # Nothing recomputed, the certificate included: the deterministic falsification replays the same search.
    summary = run_campaign(spec, copy_dir, executor=InProcessExecutor(), resume=True)
    assert summary.computed == 0
    assert (copy_dir / "tune.csv").read_bytes() == (out / "tune.csv").read_bytes()


def test_limited_worker_processes_give_the_same_search(limited_run, tmp_path):
    spec, out, _ = limited_run
    with ProcessExecutor(2) as ex:
        run_campaign(spec, tmp_path / "par", executor=ex)
    par, seq = pd.read_csv(tmp_path / "par" / "tune.csv"), pd.read_csv(out / "tune.csv")
    # The search is the deterministic falsification's: bit for bit. The certificate at the optimum is a MILP
    # that may stop at its time limit, where its bound depends on the machine's load (tests/test_limits_kind.py).
    cert = [c for c in seq.columns if c.startswith("certified_")]
    pd.testing.assert_frame_equal(par.drop(columns=cert), seq.drop(columns=cert), check_exact=True)
    assert par["best"].equals(seq["best"])


@pytest.mark.parametrize("objective", ["falsified", "certified"])
def test_limited_spec_round_trips_with_its_objective_filled_in(objective):
    spec = _spec(_limited_doc(objective))
    doc = spec_to_dict(spec)
    assert doc["tune"]["limited_objective"] == objective  # `show` prints the default too
    assert parse_spec(doc, "again") == spec
    assert "limited_objective" not in spec_to_dict(_spec(_raw()))["tune"]  # a linear tune has none


def test_limited_report_states_what_was_minimised(limited_run):
    from reports import render_report

    spec, out, _ = limited_run
    html = render_report(out).read_text(encoding="utf-8")
    section = html.split('id="tune"')[1]
    assert "Minimised: the falsified lower bound of the worst case (tune.limited_objective = &#39;falsified&#39;)" \
        in section or "Minimised: the falsified lower bound of the worst case (tune.limited_objective = 'falsified')" \
        in section
    from reports.robustness import fmt

    cert = json.loads((out / "tune.json").read_text())["certificate"]
    assert (f"Certified at the optimum (falsification + MILP): lower bound {fmt(cert['worst'])} Hz, upper bound "
            f"{fmt(cert['bound'])} Hz") in section
    # The margin that holds whatever the search missed: to the proved upper bound.
    assert f"at the upper bound, margin to the 0.5 Hz limit {fmt(0.5 - cert['bound'])} Hz" in section


def test_certified_objective_minimises_the_milp_bound():
    spec = _spec(_limited_doc("certified"))
    rec = _evaluate(spec, (0.2,))
    assert rec["minimised"] == "certified upper bound (MILP)"
    assert rec["fitness"] == rec["bound"] and rec["worst"] <= rec["bound"]
    # Independent: the engine's certificate on the loop built with the controllers API. Both close to the
    # 1 % gap on this small problem, so the two upper bounds agree within it.
    loop, joint = _direct_loop(0.2), _direct_set()
    direct = certify(loop, joint, "df", incumbent=falsify(loop, joint, "df", max_simulations=40, seed=0),
                     time_limit=30.0, seed=0)
    assert rec["status"] == "certified" and direct.gap <= 0.01
    assert rec["bound"] == pytest.approx(direct.upper, rel=0.01)
    assert rec["worst"] <= direct.upper * (1 + 1e-6) and direct.lower <= rec["bound"] * (1 + 1e-6)


def test_cli_runs_a_limited_tune_and_tune_csv_says_what_it_minimised(tmp_path, capsys):
    from campaigns.spec import to_toml

    path = tmp_path / "tune_limits.toml"
    path.write_text(to_toml(_limited_doc(maxiter=0)), encoding="utf-8")
    assert cli.main(["validate", str(path)]) == 0
    line = capsys.readouterr().out
    assert "minimising the falsified lower bound" in line and "+ the optimum's certificate" in line
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    table = pd.read_csv(out / "tune.csv")
    # No generation: the initial population of 5, whose first member is the spec's K_i = 0.2 (the reference).
    assert len(table) == 5 and (table["minimised"] == "falsified lower bound").all()
    assert "Certified at the optimum" in (out / "report.html").read_text(encoding="utf-8")


def test_size_guard_cost_of_one_limited_evaluation():
    from campaigns.kinds.costs import sweep_estimate
    from campaigns.kinds.tune_costs import FALSIFY_SECONDS_PER_SAMPLE, FALSIFY_SECONDS_PER_SIMULATION

    # One evaluation = the tuned design's share of the sweep estimate (1 of 2 controllers) + 40 falsification
    # steps over 21 samples, per grid loop; the certified objective adds the MILP's time limit (30 s).
    doc = _limited_doc()
    doc["grid"] = {"loop": {"delay": [0.0, 0.1]}}
    spec = _spec(doc)
    step = FALSIFY_SECONDS_PER_SIMULATION + 21 * FALSIFY_SECONDS_PER_SAMPLE
    expected = sweep_estimate(spec, 1).seconds / 2 + 2 * 40 * step
    assert evaluation_seconds(spec) == pytest.approx(expected, rel=1e-12)
    assert evaluation_seconds(spec, certify=True) - evaluation_seconds(spec) == pytest.approx(2 * 30.0, rel=1e-12)


@pytest.mark.parametrize("command", ["validate", "run"])
def test_cli_refuses_a_tune_over_its_compute_limit(tmp_path, capsys, command):
    text = shipped_spec_path("tune").read_text(encoding="utf-8").replace("popsize = 10", "popsize = 10000000000000")
    path = tmp_path / "huge.toml"
    path.write_text(text, encoding="utf-8")
    args = [command, str(path)] + (["--out", str(tmp_path / "out"), "--workers", "1"] if command == "run" else [])
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: tune.popsize=10000000000000: the tune needs about" in err[0]
    assert "evaluations x" in err[0] and "tune.max_compute_hours=24.0" in err[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("n", "popsize"), [(1, 2), (2, 2), (2, 3)])
def test_max_evaluations_is_scipys_count(n, popsize):
    # Independent: scipy's own count for the same settings. Its population is at least 5 (popsize 2 x 1
    # parameter draws 5, not 2: the total used to fall short and the progress bar ran past it).
    from scipy.optimize import differential_evolution

    from campaigns.spec.tune_spec import TuneSpec

    res = differential_evolution(lambda x: float(np.sum(x ** 2)) + 1.0, [(0.0, 1.0)] * n, popsize=popsize,
                                 maxiter=3, tol=1e-300, polish=False, rng=0, updating="deferred",
                                 init="latinhypercube")
    tune = TuneSpec(parameters=tuple((f"plant.p{i}", (0.0, 1.0)) for i in range(n)), popsize=popsize, maxiter=3)
    assert res.nit == 3 and tune.max_evaluations() == res.nfev + 1  # + the reference point


def test_limited_trajectories_come_with_the_certificate():
    problem = kind_handler("tune").problem(_spec(_limited_doc()))
    with pytest.raises(ValueError, match="needs certify=True"):
        TuneTask(point_id((0.2,)), (0.2,), problem, traces=True)
    assert TuneTask(point_id((0.2,)), (0.2,), problem, traces=True, certify=True).certifies
