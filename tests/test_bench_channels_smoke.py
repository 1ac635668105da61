"""Smoke test of the issue-20 benchmark script (tests/benchmarks/bench_channels.py) at tiny sizes.

No timing assertions: timings depend on the machine. Checked: every section produces its rows
and the CSV columns, the exact rows agree with their brute force, and the fits are numbers.
"""

import csv
import math

import pytest
from _scripts import benchmark_script

pytestmark = pytest.mark.slow  # ~10 s of CPU: a few tiny worst cases and 2 × 2 × 190 brute-force LPs



@pytest.fixture(scope="module")
def bench():
    with benchmark_script("bench_channels.py") as module:
        yield module


@pytest.fixture(scope="module")
def rows(bench):
    return (bench.closed_rows((2, 3), 4, 5) + bench.growth_rows((3, 4), (2, 3), (4, 6))
            + bench.budget_row(4, 3, 5) + bench.exact_rows(4))


def test_sections_and_csv(bench, rows, tmp_path):
    assert {r.benchmark for r in rows} == {"closed", "growth_states", "growth_channels", "growth_periods", "budget",
                                           "exact"}
    fits = [r for r in rows if r.case == "fit"]
    assert len(fits) == 3 and all("time ~" in r.note for r in fits)
    for r in rows:
        if r.case != "fit":
            assert r.ours_s > 0 and r.baseline_s > 0 and math.isfinite(r.ratio)
    for r in rows:
        if r.benchmark in ("budget", "exact"):
            assert "HIGHS optimal" in r.note  # the default ("auto") settings: HiGHS, uncapped, closed
    table = bench.format_exponents(rows)
    assert [line.split(" | ")[0] for line in table.splitlines()[2:]] == ["| states", "| channels", "| periods"]
    path = bench.write_csv(rows, tmp_path / "bench_channels.csv")
    with open(path) as fh:
        header = next(csv.reader(fh))
    assert header == ["benchmark", "case", "ours_s", "baseline_s", "ratio", "note", "peak_rss_mb"]


def test_exact_rows_match_brute_force(rows):
    # Both are the same LP maximum: the engine's certified search and one HiGHS LP per sample.
    for r in (r for r in rows if r.benchmark == "exact"):
        rel = float(r.note.split("(rel ")[1].split(")")[0])
        assert rel <= 1e-6  # HiGHS vertices at 1e-7 absolute tolerances on values ~0.01: 1e-6 relative
        assert float(r.note.split("relative gap ")[1]) <= 1e-6  # the benchmark's GAP, closed by default
