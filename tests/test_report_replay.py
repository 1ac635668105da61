"""reports/replay.py: the replay section states the differences in peak and time of peak.

Independent values: peaks and times of hand-made series (cosines and a known offset).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from reports.replay import peak_comparison, replay_svg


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
