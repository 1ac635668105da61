"""Table 3: the paper's steps reproduced, and the worst case ordered step ≤ box ≤ budget."""

import pandas as pd
import pytest

from campaigns.kinds.paper import PAPER_SETTINGS
from campaigns.kinds.reference import paper_value
from campaigns.kinds.table3 import TABLE3_TESTS, table3

SUBSET = (TABLE3_TESTS[0], TABLE3_TESTS[15])


@pytest.fixture(scope="module")
def steps():
    return table3(tests=TABLE3_TESTS, sets=("step",))


@pytest.fixture(scope="module")
def subset():
    return table3(tests=SUBSET, sets=("step", "box", "budget"))


@pytest.fixture(scope="module")
def worst(subset):
    return subset.extra["worstcase"]


def test_every_test_has_its_worst_case_traces_and_budget(subset, worst):
    # Issue #14: trajectories for every test, not only test16, every 10 ms to the set's horizon.
    n = round(PAPER_SETTINGS.wc_horizon / 0.01) + 1
    for test in SUBSET:
        for controller in ("DOBC", "Integral"):
            for wset in ("box", "budget"):
                trace = subset.traces[f"worstcase_{test.test}_{controller}_{wset}"]
                assert list(trace.columns) == ["t", "dP_pv", "dP_L", "df"] and len(trace) == n
                peak = worst.set_index(["test", "controller", "set"]).loc[(test.test, controller, wset), "peak_hz"]
                # The 10 ms samples never exceed the peak found at every 1 ms sample.
                assert trace["df"].abs().max() <= peak * (1 + 1e-9)
        rows = worst[worst.test == test.test]
        for col in ("zeta_l_pv", "zeta_u_pv", "zeta_l_load", "zeta_u_load"):
            # Independent of the table code: the shipped copy of the paper's Table 3.
            assert (rows[col] == paper_value("3", "robustness_tests", test.test, col)[0]).all()


def test_step_column_all_sixteen(steps):
    # Issue #3: 16/16 within ±0.005 Hz of Table 3 (the paper prints 3 decimals).
    comp = pd.DataFrame(steps.comparison)
    assert len(comp) == 16
    for _, r in comp.iterrows():
        assert r.reproduced == pytest.approx(paper_value("3", "robustness_tests", r.row, "df_max")[0], abs=0.005)
    assert (comp.verdict == "match").all()


def test_box_dominates_step_and_budget_dominates_box(worst):
    for (test, ctrl), g in worst.groupby(["test", "controller"]):
        v = g.set_index("set").peak_hz
        assert v["box"] >= v["step"] and v["budget"] >= v["box"] * (1 - 1e-9), (test, ctrl)


def test_test16_dobc_box_worst_case(worst):
    row = worst[(worst.test == "test16") & (worst.controller == "DOBC") & (worst.set == "box")].iloc[0]
    assert row.peak_hz == pytest.approx(1.370, abs=5e-3)  # REPRODUCTION.md prints 1.370 Hz
    assert row.lp_peak_hz == pytest.approx(row.peak_hz, rel=1e-6)  # LP vs closed form (issue #3)
    assert row.bound_hz >= row.peak_hz
    integral = worst[(worst.test == "test16") & (worst.controller == "Integral") & (worst.set == "box")].iloc[0]
    assert integral.peak_hz == pytest.approx(7.66, abs=0.01)  # REPRODUCTION.md prints 7.66 Hz


def test_settings_are_named():
    assert PAPER_SETTINGS.pv_ramp > 0 and PAPER_SETTINGS.wc_tau == 0.1 and PAPER_SETTINGS.wc_horizon == 20.0
