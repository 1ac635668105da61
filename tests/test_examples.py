"""The shipped examples run from `wc-campaign list` and give consistent certified numbers."""

import pandas as pd
import pytest

from campaigns import cli
from campaigns.runner import run_campaign
from campaigns.spec import resolve_spec
from controllers import PID, PiecewiseConstant, avr_loop, max_overshoot, simulate


def test_examples_are_listed(capsys):
    assert cli.main(["list"]) == 0
    names = {line.split()[0] for line in capsys.readouterr().out.splitlines()}
    assert {"avr_reference", "pv_diesel_battery"} <= names


def test_avr_reference_worst_cases_shrink_as_constraints_are_added(tmp_path):
    run_campaign(resolve_spec("avr_reference"), tmp_path / "out", workers=1)
    rows = pd.read_csv(tmp_path / "out" / "results.csv")
    wc = rows[rows.source == "worstcase_input"].set_index(["controller", "set"])
    for c in ("PID", "DOBC"):
        # box ⊇ box+sum budget ⊇ box+sum budget+ramp: the worst peak cannot grow (certified bounds too).
        assert wc.loc[(c, "box"), "peak"] >= wc.loc[(c, "sum_budget"), "peak"] - 1e-9
        assert wc.loc[(c, "sum_budget"), "peak"] >= wc.loc[(c, "ramp"), "peak"] - 1e-9
        assert (wc.loc[c, "bound"] >= wc.loc[c, "peak"] - 1e-9).all()
    # The Table 2 step row is the loop's own unit-step overshoot (a direct simulation).
    step = rows[(rows.case == "table2_step") & (rows.controller == "PID")].iloc[0]
    r = simulate(avr_loop(base=PID(0.5302, 0.4001, 0.1787)), {"V_ref": PiecewiseConstant.step(1.0, 1.0, 0.1, 10.0)},
                 10.0, ("Vt",))
    assert step.MO == pytest.approx(max_overshoot(r["Vt"])[0], rel=1e-7)  # results.csv keeps 9 digits
