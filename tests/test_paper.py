"""The paper's tables: reproduced numbers against the paper, with per-quantity tolerances."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from campaigns.kinds.paper import TABLE1_LAMBDAS, lab, table1, table2, table4
from campaigns.kinds.reference import paper_value
from controllers import QFilter

TARGETS = pd.read_csv(Path(__file__).parent / "data" / "paper_targets.csv", dtype=str)


@pytest.fixture(scope="module")
def comparison():
    rows = table2().comparison + table4().comparison + lab().comparison
    return pd.DataFrame(rows).set_index(["table", "case", "row", "metric"])


@pytest.mark.parametrize("target", TARGETS.to_dict("records"),
                         ids=[f"{r['table']}-{r['case']}-{r['row']}-{r['metric']}" for r in TARGETS.to_dict("records")])
def test_reproduces_paper_within_target(comparison, target):
    key = (target["table"], target["case"], target["row"], target["metric"])
    paper, _ = paper_value(*key)
    got = comparison.loc[key, "reproduced"]
    assert got == pytest.approx(paper, rel=float(target["rel_tol"])), target["why"]
    assert comparison.loc[key, "verdict"] == "match"


def test_table1_exact_closed_form():
    # gain −10·n·log10(1+(λω)²) and phase −n·atan(λω) at ω = 0.1: exact to 1e-3 dB / 0.01° (issue #2).
    rows = {r["scenario"]: r for r in table1().results}
    for lam in TABLE1_LAMBDAS:
        r = rows[f"lambda={lam:g}"]
        w = 0.1 * lam
        assert r["gain_at_0.1rad_s"] == pytest.approx(-40 * np.log10(1 + w * w), abs=1e-3)
        assert r["phase_at_0.1rad_s"] == pytest.approx(-4 * np.degrees(np.arctan(w)), abs=0.01)
        assert r["cutoff"] == pytest.approx(0.435 / lam, rel=2.5e-3)  # 0.435/λ printed to 3 digits
        assert abs(QFilter(4, lam).gain_db(r["cutoff"]) + 3) < 1e-9


def test_table1_flags_paper_rows_that_disagree():
    c = pd.DataFrame(table1().comparison)
    # λ=0.2 phase (−4.58°) matches; λ=5 gain (−4.37 vs −3.88 dB) does not, with a reason.
    row = c[(c.row == "lambda=0.2") & (c.metric == "phase_at_0.1rad_s")].iloc[0]
    assert row.verdict == "match"
    bad = c[(c.row == "lambda=5") & (c.metric == "gain_at_0.1rad_s")].iloc[0]
    assert bad.verdict == "mismatch" and "does not follow" in bad.reason
    assert (c[c.metric == "cutoff"].verdict == "mismatch").all()


def test_table2_unavailable_rows_named_not_invented():
    c = pd.DataFrame(table2().comparison)
    for name in ("MOEO", "NSGAII", "FSA"):
        rows = c[c.row == name]
        assert len(rows) == 12 and (rows.verdict == "unavailable").all() and rows.reproduced.isna().all()


def test_table2_tolerance_gives_each_row_its_own_reason():
    c = pd.DataFrame(table2().comparison)
    why = {name: set(c[c.row == name].tolerance) for name in ("TLBO", "ABC", "DOBC")}
    # One band per row type, ±10 % of the paper, with that row's reason (issue #14: the ABC and
    # DOBC rows used to say "issue target for the TLBO row").
    assert all(len(v) == 1 and next(iter(v)).startswith("rel 10% (") for v in why.values())
    assert "TLBO gains are published" in why["TLBO"].pop()
    assert "ABC gains are not the paper's" in why["ABC"].pop()
    assert "DOBC structure is not stated" in why["DOBC"].pop()


def test_dobc_settling_mismatch_is_explained(comparison):
    row = comparison.loc[("4", "B", "DOBC", "settling_time")]
    assert row.verdict == "mismatch" and "±5 % of peak" in row.reason and "rings" in row.reason


def test_lab_ratio_and_recovery():
    res = {r["controller"]: r for r in lab().results}
    ratio = res["DOBC"]["df_max"] / res["Integral"]["df_max"]
    # REPRODUCTION: 0.80/2.19 = 0.365, recovery 5.3 s and 0.78 s (two printed digits).
    assert ratio == pytest.approx(0.80 / 2.19, abs=5e-3)
    assert res["Integral"]["recovery_time"] == pytest.approx(5.3, abs=0.05)
    assert res["DOBC"]["recovery_time"] == pytest.approx(0.78, abs=0.01)


def test_lab_integral_peak_is_calibrated_not_a_match(comparison):
    """The lab disturbance is scaled so the Integral peak equals the paper's: that row cannot
    disagree, so its verdict is ``calibrated`` (left out of the match count)."""
    row = comparison.loc[("hw", "hardware", "Integral", "df_max")]
    assert row.verdict == "calibrated" and "lab_integral_peak" in row.reason
    assert row.reproduced == pytest.approx(row.paper, rel=1e-9)


def test_lab_ratio_text_takes_the_paper_values_from_the_data(monkeypatch):
    """The DOBC/Integral ratio printed in the reason is computed from the paper's table data."""
    import campaigns.kinds.paper as paper_module

    def doubled_dobc(table, case, row, metric):
        value, unit = paper_value(table, case, row, metric)
        return (2 * value if row == "DOBC" else value), unit

    monkeypatch.setattr(paper_module, "paper_value", doubled_dobc)
    row = next(r for r in lab().comparison if r["row"] == "DOBC" and r["metric"] == "df_max")
    assert f"vs paper {0.8 / 2.4:.3f}" in row["reason"]
