"""The stress campaign on a reduced grid: worst cases, unstable points, and margins checked by re-solving."""

from __future__ import annotations

import math
from dataclasses import replace

import pandas as pd
import pytest

from campaigns.runner import run_campaign
from campaigns.kinds.scenarios import closed_loop, plan, worst_case_set
from campaigns.spec import GridSpec, resolve_spec
from campaigns.kinds.margins import MARGIN_COLUMNS, margin
from worstcase import worst_peak


@pytest.fixture(scope="module")
def reduced():
    """The shipped stress spec on H ∈ {0.5, 1} s, no delay, budgets test1 and test16."""
    spec = resolve_spec("stress")
    grid = GridSpec(cartesian=(("plant.H", (0.5, 1.0)), ("sources.worst.budget", ("test1", "test16"))))
    return replace(spec, grid=grid)


@pytest.fixture(scope="module")
def run(reduced, tmp_path_factory):
    out = tmp_path_factory.mktemp("stress")
    run_campaign(reduced, out, workers=1)
    return (pd.read_csv(out / "results.csv"), pd.read_csv(out / "margins.csv"))


def test_margins_file_layout(run):
    _, margins = run
    assert tuple(margins.columns) == MARGIN_COLUMNS
    assert len(margins) == 8
    assert margins[["H", "D", "delay"]].drop_duplicates().values.tolist() == [[0.5, 0.0067, 0.0], [1.0, 0.0067, 0.0]]
    assert set(margins["test"]) == {"test1", "test16"}


def test_unstable_points_are_reported_not_solved(run):
    results, margins = run
    bad = results[results["plant.H"] == 0.5]
    assert len(bad) == 4 and not bad["stable"].any()
    assert bad["df_max"].isna().all() and bad["margin"].isna().all() and (bad["status"] == "unstable").all()
    assert margins[margins.H == 0.5][["margin", "worst_df"]].isna().all().all()


def test_worst_cases_match_the_reproduction_notes(run):
    results, _ = run
    ok = results[results["plant.H"] == 1.0].set_index(["budget", "controller"])
    assert ok["stable"].all() and (ok["method"] == "closed_form").all()
    # REPRODUCTION.md: test 16, box = budget bounds, 0.1 s periods from 1 s to 20 s: DOBC 1.370 Hz,
    # Integral 7.66 Hz (printed to 3 digits; the bang-bang optimum is exact otherwise).
    assert ok.loc[("test16", "DOBC"), "df_max"] == pytest.approx(1.370, abs=2e-3)
    assert ok.loc[("test16", "Integral"), "df_max"] == pytest.approx(7.66, abs=1e-2)
    assert (ok["bound"] >= ok["df_max"] * (1 - 1e-9)).all()
    for test in ("test1", "test16"):
        assert ok.loc[(test, "DOBC"), "margin"] > 4 * ok.loc[(test, "Integral"), "margin"]


def test_margin_is_the_limit_over_the_unit_worst_case(run, reduced):
    results, margins = run
    ok = results[results["plant.H"] == 1.0]
    for r in ok.itertuples():
        assert r.margin == pytest.approx(0.5 / r.df_max, rel=1e-9)
    joined = margins.dropna().merge(ok, left_on=["controller", "test"], right_on=["controller", "budget"])
    assert (joined["margin_x"] == joined["margin_y"]).all()


def test_resolving_at_the_margin_gives_the_limit(run, reduced):
    """The margin comes from linearity (one solve); re-solving at k = margin must hit the limit."""
    results, _ = run
    item = next(it for it in plan(reduced).items
                if it.design.name == "DOBC" and it.scenario.plant.params().H == 1.0
                and it.scenario.source.budget == "test16")
    row = results[results["item"] == item.id].iloc[0]
    loop = closed_loop(*item.loop_key)
    scaled = replace(item.scenario.source, scale=float(row["margin"]))
    wc = worst_peak(loop, worst_case_set(scaled), output="df", horizon=item.scenario.loop.horizon)
    # 1e-8: the margin was read back from results.csv, written with 10 significant digits.
    assert wc.value == pytest.approx(reduced.stress.limit, rel=1e-8)
    assert scaled.zetas()["zeta_l_pv"] == pytest.approx(1 - row["margin"] * 0.4, rel=1e-12)


def test_margin_function_edges():
    assert margin(2.0, 0.5) == 0.25
    assert margin(1.0, 0.5, scale=2.0) == 1.0  # worst 1 Hz at k = 2 -> 0.5 Hz at k = 1
    assert margin(0.0, 0.5) == math.inf
    assert math.isnan(margin(math.nan, 0.5))


def test_margins_keep_several_worstcase_sources_apart(reduced):
    results = pd.DataFrame({
        "controller": ["DOBC", "DOBC"], "case": ["box", "budget"], "set": ["box", "budget"],
        "source": ["worstcase"] * 2, "delay": [0.0, 0.0], "budget": ["test16", "test16"],
        "margin": [0.3, 0.36], "df_max": [1.6, 1.37], "plant.H": [1.0, 1.0]})
    from campaigns.kinds.margins import margins_table

    m = margins_table(results, reduced)
    assert list(m.columns) == ["controller", "case", "set", "H", "D", "delay", "test", "margin", "worst_df"]
    assert m["D"].tolist() == [0.0067, 0.0067]  # not gridded: the plant's value
