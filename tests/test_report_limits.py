"""The report's limits section: bounds beside the linear worst case, status words, shaded trajectories."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from campaigns import cli
from campaigns.spec import parse_spec, to_toml
from reports.limits import active_spans, limited_rows

SPEC = {"campaign": {"name": "rl", "kind": "sweep"},
        "plant": {"preset": "APPENDIX_A_LFC",
                  "limits": [{"type": "deadband", "signal": "df_gov", "width": 0.3},
                             {"type": "saturation", "signal": "dP_DG", "lower": -0.05, "upper": 0.06}]},
        "loop": {"dt": 0.1, "horizon": 2.0},
        "controllers": [{"name": "Integral", "type": "integral", "K_i": 0.2}],
        "sources": [{"name": "worst", "type": "worstcase", "set": "box", "budget": "test16", "t0": 0.5, "tau": 0.5,
                     "set_horizon": 2.0, "milp_time_limit": 60.0}],
        "output": {"traces": True, "trace_every": 0.1}}


def test_active_spans_cover_each_run_of_samples_to_the_next_sample():
    t = np.arange(6) * 0.1
    spans = active_spans(t, np.array([0, 1, 1, 0, 1, 1]))
    # each active sample covers [t_k, t_k + 0.1): a run ending at the last sample ends one step after it
    np.testing.assert_allclose(spans, [(0.1, 0.2), (0.4, 0.2)], rtol=0, atol=1e-12)
    assert active_spans(t, np.zeros(6)) == []


def test_limited_rows_are_found_by_their_lower_bound_column():
    res = pd.DataFrame({"controller": ["I", "I", "I"], "df_max_lower": [np.nan, 1.0, np.nan],
                        "df_max_upper": [np.nan, 1.1, np.nan], "rocof_max_lower": [np.nan, np.nan, 3.0],
                        "rocof_max_upper": [np.nan, np.nan, 3.2], "budget_lower": [1, 2, 3]})
    groups = limited_rows(res)
    # one group per stem with both bounds, in column order; budget_lower has no upper: no group
    assert [(stem, list(rows.index)) for rows, stem in groups] == [("df_max", [1]), ("rocof_max", [2])]
    assert limited_rows(pd.DataFrame({"df_max": [1.0]})) == []


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[str, pd.DataFrame]:
    folder = tmp_path_factory.mktemp("rl")
    spec = folder / "rl.toml"
    parse_spec(SPEC)  # valid as written
    spec.write_text(to_toml(SPEC))
    out = folder / "out"
    assert cli.main(["run", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    return (out / "report.html").read_text(encoding="utf-8"), pd.read_csv(out / "results.csv")


def test_the_section_shows_the_bounds_beside_the_linear_worst_case(report):
    html, results = report
    section = html[html.index('id="limits"'):]
    text = re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", section.split("<svg", 1)[0]))
    for header in ("df_max_linear [Hz]", "df_max_lower [Hz]", "df_max_upper [Hz]", "gap [-]", "status"):
        assert header in text
    row = results.iloc[0]
    assert row["status"] == "certified"
    # four significant digits, as every report table (reports.tables.format_value)
    for col in ("df_max_linear", "df_max_lower", "df_max_upper"):
        assert f"{row[col]:.4g}" in text
    assert f"the worst peak |Δf| lies in [{row['df_max_lower']:.4g}, {row['df_max_upper']:.4g}]" in text


def test_the_trajectory_figure_has_a_lane_per_limit(report):
    html, _ = report
    section = html[html.index('id="limits"'):]
    figure = section[section.index("<svg"):section.index("</svg>")]
    assert "saturation(dP_DG)" in figure and "deadband(df_gov)" in figure


def test_the_headline_brackets_the_worst_case_instead_of_naming_no_peak(report):
    html, results = report
    head = re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html[:html.index('id="limits"')]))
    row = results.iloc[0]
    assert "no worst case or peak was recorded" not in head
    assert (f"Integral: with limits the worst peak |Δf| lies in [{row['df_max_lower']:.4g}, {row['df_max_upper']:.4g}] "
            f"Hz, gap {100 * row['gap']:.2g} %, certified") in head


OBJECTIVE_SPEC = SPEC | {"campaign": {"name": "rl_rocof", "kind": "sweep"},
                         "sources": [SPEC["sources"][0] | {"name": "steep", "objective": "rocof"}]}


@pytest.fixture(scope="module")
def rocof_report(tmp_path_factory) -> tuple[str, pd.DataFrame, dict]:
    folder = tmp_path_factory.mktemp("rl_rocof")
    spec = folder / "rl.toml"
    spec.write_text(to_toml(OBJECTIVE_SPEC))
    out = folder / "out"
    assert cli.main(["run", str(spec), "--out", str(out), "--quiet", "--workers", "1"]) == 0
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    return (out / "report.html").read_text(encoding="utf-8"), pd.read_csv(out / "results.csv"), manifest


def test_a_rocof_row_is_bracketed_in_its_own_columns_and_unit(rocof_report):
    html, results, manifest = rocof_report
    row = results.iloc[0]
    # the registry's column (rocof_max) names the bounds; its unit is Hz/s, the output's per second
    assert {"rocof_max_lower", "rocof_max_upper", "rocof_max_linear", "rocof_max_bound_linear"} <= set(results.columns)
    assert "df_max_lower" not in results.columns
    assert all(manifest["units"][c] == "Hz/s" for c in ("rocof_max_lower", "rocof_max_upper", "rocof_max_linear"))
    section = html[html.index('id="limits"'):]
    text = re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", section.split("<svg", 1)[0]))
    for header in ("rocof_max_linear [Hz/s]", "rocof_max_lower [Hz/s]", "rocof_max_upper [Hz/s]"):
        assert header in text
    assert f"the worst RoCoF max |Δf(t_k+1) − Δf(t_k)|/dt {'lies in' if pd.notna(row['rocof_max_upper']) else 'is at least'}" \
        f" {'[' if pd.notna(row['rocof_max_upper']) else ''}{row['rocof_max_lower']:.4g}" in text


def test_the_headline_of_a_rocof_sweep_brackets_it_in_hz_per_s(rocof_report):
    html, results, _ = rocof_report
    head = re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", html[:html.index('id="limits"')]))
    row = results.iloc[0]
    bracket = (f"lies in [{row['rocof_max_lower']:.4g}, {row['rocof_max_upper']:.4g}] Hz/s"
               if pd.notna(row["rocof_max_upper"]) else f"is at least {row['rocof_max_lower']:.4g} Hz/s (no MILP bound)")
    assert f"Integral: with limits the worst RoCoF max |Δf(t_k+1) − Δf(t_k)|/dt {bracket}" in head
    assert f", {row['status']}, at " in head and "no worst case or peak was recorded" not in head
