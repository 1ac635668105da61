"""Worst-case sources: the objective key, end to end through the CLI, and its bad inputs."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from campaigns import cli
from campaigns.kinds.scenarios import worst_case_set
from campaigns.spec.sources import InputWorstCase, WorstCaseSource
from campaigns.spec.values import SpecError
from controllers import lfc_dobc, lfc_loop
from plants import APPENDIX_A_LFC
from reports.units import metric_unit
from worstcase import worst_case
from _specs import PAPER_CONTROLLERS

SPEC = ("""\
[campaign]
name = "wc_objective"
kind = "sweep"
description = "worst objective over a short box set"
seed = 1

[plant]
preset = "APPENDIX_A_LFC"

[loop]
dt = 0.01
horizon = 4.0

""" + PAPER_CONTROLLERS + """
[[sources]]
name = "worst"
type = "worstcase"
set = "box"
budget = "test16"
tau = 0.1
t0 = 1.0
set_horizon = 3.0
objective = "OBJECTIVE"

[grid]
plant.H = [2.0]

[output]
chunk_size = 1
""")


def _run(tmp_path: Path, name: str) -> pd.Series:
    path = tmp_path / f"{name}.toml"
    path.write_text(SPEC.replace("OBJECTIVE", name), encoding="utf-8")
    out = tmp_path / name
    assert cli.main(["run", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    rows = pd.read_csv(out / "results.csv")
    return rows[rows["controller"] == "DOBC"].iloc[0]


@pytest.mark.parametrize(("name", "column"), [("rocof", "rocof_max"), ("nadir", "df_nadir")])
def test_objective_runs_through_the_cli(tmp_path, name, column):
    # Second method: the LP search on the same set and loop (the campaign takes the closed form);
    # both are exact, so they agree to the LP tolerance (1e-6 relative).
    row = _run(tmp_path, name)
    loop = lfc_loop(APPENDIX_A_LFC.with_(H=2.0), dobc=lfc_dobc(APPENDIX_A_LFC.with_(H=2.0)), dt=0.01)
    src = WorstCaseSource(name="worst", set="box", budget="test16", t0=1.0, set_horizon=3.0, objective=name)
    lp = worst_case(loop, worst_case_set(src), name, horizon=4.0, method="lp")
    assert row["method"] == "closed_form" and row["status"] == "optimal"
    assert row[column] == pytest.approx(lp.value, rel=1e-6)
    assert row[f"{column}_bound"] == pytest.approx(row[column], rel=1e-9)
    assert "df_max" not in row and "bound" not in row  # one unit per column
    assert (row[column] < 0) == (name == "nadir")


def test_objective_columns_carry_their_units():
    assert metric_unit("rocof_max") == metric_unit("rocof_max_bound") == "Hz/s"
    assert metric_unit("df_nadir") == metric_unit("df_nadir_bound") == "Hz"


OBJECTIVE_BAD = [
    pytest.param(WorstCaseSource, {}, "rocoff", "did you mean 'rocof'", id="typo"),
    pytest.param(WorstCaseSource, {}, "ISE", "must be one of", id="not-peak-type"),
    pytest.param(WorstCaseSource, {}, "functional", "must be one of", id="functional"),
    pytest.param(InputWorstCase, {"input": "V_ref", "output": "dVt"}, 3, "objective=3", id="not-a-string"),
]


@pytest.mark.parametrize(("cls", "kw", "value", "needle"), OBJECTIVE_BAD)
def test_objective_bad_input(cls, kw, value, needle):
    base = {"budget": "test1"} if cls is WorstCaseSource else {}
    with pytest.raises(SpecError) as info:
        cls(objective=value, **base, **kw)
    assert needle in str(info.value) and "objective" in str(info.value) and "\n" not in str(info.value)
