"""Tests of the machine-readable results: tidy long form, units, JSON document of worst cases."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from conftest_report import write_paper_campaign

from reports import load_campaign
from reports.tidy import LONG_COLUMNS, column_units, results_long, worstcase_document


def _results() -> pd.DataFrame:
    return pd.DataFrame({
        "campaign": ["table4", "table4", "table2"],
        "case": ["B", "B", "A"],
        "scenario": ["case_B", "case_B", "case_A"],
        "controller": ["Integral", "DOBC", "TLBO"],
        "ISE": [0.7219, 0.0135, 0.1749],
        "df_max": [1.111, 0.1354, np.nan],
        "stable": [True, True, False],
        "settling_band": ["±5 % of peak"] * 3,
    })


def test_results_long_one_row_per_scenario_and_metric():
    long = results_long(_results())
    assert list(long.columns) == list(LONG_COLUMNS)
    # 3 rows × (ISE, df_max, stable) = 9 cells, minus the empty df_max of TLBO; the text
    # column settling_band is a label, not a metric.
    assert len(long) == 8
    expected = [
        ("Integral", "ISE", 0.7219, "Hz²·s"), ("Integral", "df_max", 1.111, "Hz"), ("Integral", "stable", 1.0, "bool"),
        ("DOBC", "ISE", 0.0135, "Hz²·s"), ("DOBC", "df_max", 0.1354, "Hz"), ("DOBC", "stable", 1.0, "bool"),
        # Table 2 integrates the AVR voltage error [p.u.].
        ("TLBO", "ISE", 0.1749, "p.u.²·s"), ("TLBO", "stable", 0.0, "bool"),
    ]
    got = list(long[["controller", "metric", "value", "unit"]].itertuples(index=False, name=None))
    assert got == expected


def test_results_long_round_trips_to_the_wide_values():
    res = _results()
    long = results_long(res)
    wide = long.pivot_table(index="controller", columns="metric", values="value", aggfunc="first")
    # Exact: the long form copies values, it computes nothing.
    np.testing.assert_array_equal(wide.loc[res["controller"], "ISE"].to_numpy(), res["ISE"].to_numpy())


def test_results_long_units_override():
    long = results_long(_results(), units={"ISE": "Hz²·s (custom)"})
    assert set(long.loc[long["metric"] == "ISE", "unit"]) == {"Hz²·s (custom)"}


def test_results_long_needs_id_columns():
    with pytest.raises(KeyError, match="scenario"):
        results_long(pd.DataFrame({"campaign": ["c"], "case": ["B"], "controller": ["X"], "df_max": [1.0]}))


def test_results_long_empty():
    long = results_long(_results().iloc[0:0])
    assert long.empty and list(long.columns) == list(LONG_COLUMNS)


def test_column_units_name_mixed_units():
    units = column_units(_results())
    assert units["df_max"] == "Hz"
    assert units["ISE"] == "Hz²·s (table4) | p.u.²·s (table2)"
    assert units["scenario"] == "" and units["settling_band"] == ""
    assert units["stable"] == "bool"


LFC_UNITS = {"df": "Hz", "dP_pv": "p.u.", "dP_L": "p.u.", "u": "p.u.", "dP_DG": "p.u."}
"""The LFC record's signal units (controllers.PLANT_TYPES["lfc"].units, the part these rows use)."""


def _worst_rows() -> pd.DataFrame:
    """A step row, two input worst cases (diesel power [p.u.], Δf [Hz]) and a channels row of a tie-line flow."""
    return pd.DataFrame({
        "campaign": ["units"] * 4, "case": ["step", "diesel", "freq", "tie"],
        "scenario": ["s0", "s1", "s2", "s3"], "controller": ["Integral"] * 4,
        "dP_L": [0.1, np.nan, np.nan, np.nan],
        "df_max": [0.56, np.nan, np.nan, np.nan],
        "peak": [np.nan, 0.174, 0.770, np.nan], "bound": [np.nan, 0.174, 0.770, np.nan],
        "worst": [np.nan, np.nan, np.nan, 0.031], "worst_bound": [np.nan, np.nan, np.nan, 0.031],
        "output": [np.nan, "dP_DG", "df", "dP_tie"], "unit": [np.nan, np.nan, np.nan, "MW"],
    })


def test_each_long_row_has_the_unit_of_its_own_quantity():
    long = results_long(_worst_rows(), signal_unit="Hz", signal_units=LFC_UNITS)
    got = {(c, m): u for c, m, u in long[["case", "metric", "unit"]].itertuples(index=False, name=None)}
    # The step's amplitude is a load [p.u.] and its peak a frequency [Hz]; an input worst case's
    # bound is in its output's unit, a channels row's in the unit it names (MW, not in the record).
    assert got == {("step", "dP_L"): "p.u.", ("step", "df_max"): "Hz",
                   ("diesel", "peak"): "p.u.", ("diesel", "bound"): "p.u.",
                   ("freq", "peak"): "Hz", ("freq", "bound"): "Hz",
                   ("tie", "worst"): "MW", ("tie", "worst_bound"): "MW"}


def test_column_units_list_the_cases_of_each_unit():
    units = column_units(_worst_rows(), signal_unit="Hz", signal_units=LFC_UNITS)
    assert units["bound"] == "p.u. (diesel) | Hz (freq)" and units["peak"] == units["bound"]
    assert units["worst"] == "MW" and units["worst_bound"] == "MW" and units["dP_L"] == "p.u."
    assert units["output"] == "" and units["unit"] == ""


@pytest.fixture(scope="module")
def paper_folder(tmp_path_factory):
    return write_paper_campaign(tmp_path_factory.mktemp("paper"))


def test_worstcase_document_is_strict_json_with_arrays(paper_folder):
    doc = worstcase_document(load_campaign(paper_folder))
    text = json.dumps(doc, allow_nan=False)  # raises on NaN or inf
    back = json.loads(text)
    assert back["version"] == 1 and back["campaign"] == "paper"
    # 16 tests × 2 loops × 5 sets (step included) in the synthetic worstcase.csv.
    assert len(back["worst_cases"]) == 160
    assert back["units"]["peak_hz"] == "Hz" and back["units"]["t_peak_s"] == "s"
    first = back["worst_cases"][0]
    assert first["test"] == "test1" and first["set"] == "step"
    assert first["bound_hz"] is None  # NaN in the CSV
    assert first["disturbance"] is None  # a step has no worst-case trajectory


def test_worstcase_document_trajectories(paper_folder):
    doc = worstcase_document(load_campaign(paper_folder))
    box16 = next(w for w in doc["worst_cases"]
                 if (w["test"], w["controller"], w["set"]) == ("test16", "DOBC", "box"))
    dist = box16["disturbance"]
    # 190 periods of 0.1 s from 1 s; amplitudes 0.16 p.u. load and −0.08 p.u. PV for test16.
    assert len(dist["period_start_s"]) == 190
    assert dist["period_start_s"][0] == pytest.approx(1.0, abs=1e-12)
    assert dist["period_start_s"][-1] == pytest.approx(19.9, abs=1e-9)
    assert max(abs(v) for v in dist["dP_L"]) == pytest.approx(0.16, rel=1e-12)
    assert max(abs(v) for v in dist["dP_pv"]) == pytest.approx(0.08, rel=1e-12)
    resp = box16["response"]
    # The trace file: t from 0 to 20 s in 401 samples, with the Δf column.
    assert set(resp) == {"t", "dP_pv", "dP_L", "df"} and len(resp["t"]) == 401
    assert box16["peak_hz"] == pytest.approx(0.405, rel=1e-12)


def test_worstcase_document_without_worst_cases(tmp_path):
    folder = tmp_path / "c"
    folder.mkdir()
    (folder / "manifest.json").write_text(json.dumps({"campaign": "tiny"}), encoding="utf-8")
    pd.DataFrame({"campaign": ["tiny"], "case": ["B"], "scenario": ["s"], "controller": ["X"]}).to_csv(
        folder / "results.csv", index=False)
    assert worstcase_document(load_campaign(folder))["worst_cases"] == []


def test_worstcase_document_of_a_stress_campaign(tmp_path):
    from conftest_report import write_stress_campaign

    doc = worstcase_document(load_campaign(write_stress_campaign(tmp_path / "s")))
    json.dumps(doc, allow_nan=False)
    # 16 grid points × 2 loops, every row a worst case; unstable rows have df_max null.
    assert len(doc["worst_cases"]) == 32
    assert sum(w["df_max"] is None for w in doc["worst_cases"]) == 20
    assert doc["units"]["df_max"] == "Hz" and doc["units"]["plant.H"] == "s"
    assert all(w["disturbance"] is None for w in doc["worst_cases"])
