"""Smoke test of the issue-7 benchmark script (tests/benchmarks/bench.py) at tiny sizes.

No timing assertions: timings depend on the machine. Checked: the CSV has the columns the
report reads, every section produces its rows, our peaks equal forced_response's, and no
search finds more than the exact worst case.
"""

import csv
import math

import pytest
from _scripts import benchmark_script

pytestmark = pytest.mark.slow  # ~5 s of CPU: one exact worst case, a few forced_response calls



@pytest.fixture(scope="module")
def bench():
    with benchmark_script("bench.py") as module:
        yield module


@pytest.fixture(scope="module")
def tiny(bench):
    return bench.BenchSettings(horizon=3.0, sizes=(6,), chunk=4, baseline_sample=2, baseline_full_max=0,
                               search_budgets=(15,), repeats=1, periods_tau=(20, 40), periods_horizon=(10, 20),
                               batches=(1, 4), batches_arrays=(1, 4))


@pytest.fixture(scope="module")
def rows(bench, tiny):
    return bench.run(tiny)


def test_csv_has_the_report_columns(bench, rows, tmp_path):
    path = bench.write_csv(rows, tmp_path / "benchmarks.csv")
    with path.open(encoding="utf-8") as f:
        table = list(csv.DictReader(f))
    assert tuple(table[0].keys()) == ("benchmark", "case", "ours_s", "baseline_s", "ratio", "note", "peak_rss_mb")
    assert len(table) == len(rows)
    kinds = {r["benchmark"] for r in table}
    assert {"throughput", "search", "wc_cost", "scaling_wc_tau", "scaling_wc_horizon", "scaling_sim_pc",
            "scaling_sim_arr", "machine"} <= kinds
    for r in table:
        if r["ratio"]:
            assert float(r["ratio"]) == pytest.approx(float(r["baseline_s"]) / float(r["ours_s"]), rel=1e-12)


def test_throughput_peaks_equal_forced_response(bench, rows):
    tp = [r for r in rows if r.benchmark == "throughput"]
    assert len(tp) == 2  # one size, both input paths
    for r in tp:
        assert r.max_rel_diff <= bench.PEAK_RTOL  # same recursion: round-off only
        assert r.ours_peak == pytest.approx(r.baseline_peak, rel=bench.PEAK_RTOL)
        assert "sampled: 2 of 6" in r.note  # the extrapolation is said


def test_search_never_beats_the_exact_worst_case(rows):
    search = [r for r in rows if r.benchmark == "search"]
    assert len(search) == 2  # two optimisers × one budget
    for r in search:
        assert r.ours_peak >= r.baseline_peak > 0
    cost = [r for r in rows if r.benchmark == "wc_cost"]
    assert len(cost) == 2 and all(r.ours_peak == pytest.approx(r.baseline_peak, rel=1e-9) for r in cost)


def test_scaling_rows_have_a_fitted_exponent(rows):
    fits = [r for r in rows if r.benchmark.startswith("scaling_") and r.case == "fit"]
    assert len(fits) == 4
    assert all("growth exponent" in r.note and math.isnan(r.ours_s) for r in fits)


def test_scipy_fallback_is_labelled(bench, tiny):
    from campaigns.kinds.table3 import TABLE3_TESTS, table3_sets
    from controllers import lfc_dobc, lfc_loop

    joint = table3_sets(TABLE3_TESTS[-1])["box"]
    s = bench.BenchSettings(search_budgets=(10,), search_optimizers=("DualAnnealing",), repeats=1)
    out, wc = bench.worst_vs_search(lfc_loop(dobc=lfc_dobc()), joint, s, backend="scipy")
    assert len(out) == 1 and out[0].note.startswith("FALLBACK")
    assert wc.value >= out[0].baseline_peak


def test_growth_exponent_of_a_power_law(bench):
    assert bench.growth_exponent([1, 10, 100], [2.0, 20.0, 200.0]) == pytest.approx(1.0)
