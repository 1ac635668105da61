"""reports/replay.py: the replay section states the differences in peak and time of peak.

Independent values: peaks and times of hand-made series (cosines and a known offset).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from reports.replay import REPLAY_OK, peak_comparison, replay_sentence, replay_svg


def _frame() -> pd.DataFrame:
    t = np.round(np.arange(0, 2.0 + 1e-9, 0.01), 9)
    lin = -0.02 * np.sin(np.pi * t)  # peak −0.02 at t = 0.5
    rep = -0.0203 * np.sin(np.pi * (t - 0.02))  # peak −0.0203 at t = 0.52
    flow = 0.5 * np.cos(np.pi * t)  # peak +0.5 at t = 0 (the first of t = 0 and 2)
    parts = [pd.DataFrame({"scenario": "s1", "controller": "model", "item": "i1", "case": "speeds", "output": "df_1",
                           "unit": "Hz", "t": t, "linear": lin, "replay": rep}),
             pd.DataFrame({"scenario": "s1", "controller": "model", "item": "i1", "case": "speeds", "output": "df_2",
                           "unit": "Hz", "t": t, "linear": np.zeros_like(t), "replay": 1e-6 * np.ones_like(t)}),
             pd.DataFrame({"scenario": "s2", "controller": "model", "item": "i2", "case": "tie", "output": "dP_l",
                           "unit": "p.u.", "t": t, "linear": flow, "replay": flow})]
    return pd.concat(parts, ignore_index=True)


def test_peak_comparison_states_peaks_times_and_differences():
    cmp = peak_comparison(_frame())
    assert list(cmp.output) == ["df_1", "df_2", "dP_l"]
    first = cmp.iloc[0]
    # Exact on the sample grid: sin peaks at t = 0.5 and 0.52 are samples.
    assert (first.linear_peak, first.linear_t_s) == (pytest.approx(-0.02, rel=1e-12), pytest.approx(0.5))
    assert (first.replay_peak, first.replay_t_s) == (pytest.approx(-0.0203, rel=1e-12), pytest.approx(0.52))
    assert first.peak_diff_pct == pytest.approx(1.5, rel=1e-9) and first.t_diff_s == pytest.approx(0.02)
    assert math.isnan(cmp.iloc[1].peak_diff_pct)  # a zero linear peak has no relative difference
    last = cmp.iloc[2]
    assert last.unit == "p.u." and last.peak_diff_pct == 0.0 and last.linear_t_s == 0.0 and last.t_diff_s == 0.0


def test_the_figure_overlays_both_series():
    g = _frame()
    svg = replay_svg(g[g.output == "df_1"], "speeds: df_1", "k1")
    assert svg.startswith("<svg") and "linear prediction" in svg and "replay" in svg
    assert replay_svg(g.iloc[:0], "none", "k2") is None


def test_a_failed_replay_keeps_its_linear_peak_and_states_the_reason():
    frame = _frame().assign(replay_status="ok")
    first = frame.output == "df_1"
    # The replay stopped at t = 0.4 s, before its peak: its peak is over the samples it gave.
    frame.loc[first & (frame.t >= 0.4), "replay"] = np.nan
    frame.loc[first, "replay_status"] = "failed: ReplayError: TDS stopped at t=0.4 s"
    frame.loc[frame.output == "df_2", "replay"] = np.nan
    frame.loc[frame.output == "df_2", "replay_status"] = "failed: RuntimeError: collapse"
    cmp = peak_comparison(frame)
    row = cmp.iloc[0]
    assert row.linear_peak == pytest.approx(-0.02, rel=1e-12) and row.replay_status.startswith("failed: ReplayError")
    # The largest |replay| before 0.4 s: the sample t = 0.39, -0.0203·sin(0.37π) (closed form, round-off only).
    assert row.replay_t_s == pytest.approx(0.39) and row.replay_peak == pytest.approx(
        -0.0203 * math.sin(math.pi * 0.37), rel=1e-12)
    assert math.isnan(cmp.iloc[1].replay_peak) and math.isnan(cmp.iloc[1].replay_t_s)
    text = replay_sentence(cmp)
    assert "2 of 3 replayed outputs failed (first: df_1, speeds / model: failed: ReplayError" in text
    assert "The largest difference in peak is +0 % (dP_l" in text  # the only replay that reached the end


def test_a_replay_file_without_a_status_column_is_all_replayed():
    assert set(peak_comparison(_frame()).replay_status) == {"ok"}


def test_the_report_and_the_campaign_name_a_full_replay_alike():
    from campaigns.kinds.replay import REPLAY_OK as CAMPAIGN_OK

    assert REPLAY_OK == CAMPAIGN_OK
