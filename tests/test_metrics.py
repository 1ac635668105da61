"""Metrics against closed forms."""

import numpy as np
import pytest

from controllers import (MetricError, SettlingBand, iae, ise, itae, itse, max_overshoot, nadir, peak_abs, peak_time,
                         rocof, settling_time)

T = np.linspace(0.0, 40.0, 400001)
E = np.exp(-T)  # e(t) = e^{-t}: closed-form integrals


def test_integrals_of_exponential():
    # ∫e^{-2t} = 1/2, ∫t e^{-2t} = 1/4, ∫e^{-t} = 1, ∫t e^{-t} = 1; trapezoid error O(h²) ≈ 1e-9.
    assert ise(T, E) == pytest.approx(0.5, abs=1e-7)
    assert itse(T, E) == pytest.approx(0.25, abs=1e-7)
    assert iae(T, E) == pytest.approx(1.0, abs=1e-7)
    assert itae(T, E) == pytest.approx(1.0, abs=1e-7)


def test_peaks_and_rocof():
    y = -np.sin(T) * np.exp(-0.1 * T)
    assert peak_abs(y) == pytest.approx(np.max(np.abs(y)))
    assert nadir(y) == pytest.approx(y.min())
    assert max_overshoot(1 - E) == pytest.approx(1 - E[-1])
    assert rocof(T, E) == pytest.approx(1.0, abs=1e-4)  # |d/dt e^{-t}| max at t=0, first difference


def test_settling_time_closed_form():
    # e^{-t} enters ±5 % of its peak (1) at t = ln 20.
    assert settling_time(T, E, SettlingBand(0.05)) == pytest.approx(np.log(20), abs=2e-4)
    assert settling_time(T, E, SettlingBand(0.01, "absolute")) == pytest.approx(np.log(100), abs=2e-4)
    v = 1 - E
    assert settling_time(T, v, SettlingBand(0.02, "relative", "final"), final=1.0) == pytest.approx(np.log(50), abs=2e-4)


def test_unsettled_is_nan_and_batches():
    y = np.vstack([E, np.sin(T)])
    ts = settling_time(T, y)
    assert ts[0] == pytest.approx(np.log(20), abs=2e-4) and np.isnan(ts[1])


@pytest.mark.parametrize("kwargs,needle", [
    ({"width": 0.0}, "width=0.0"),
    ({"mode": "percent"}, "mode='percent'"),
    ({"reference": "start"}, "reference='start'"),
    ({"width": 2.0}, "width=2.0"),
    ({"width": 1.0}, "width=1.0"),
    ({"width": float("nan")}, "width=nan"),
    ({"width": "0.05"}, "width='0.05'"),
    ({"width": True}, "width=True"),
], ids=["width0", "mode", "reference", "relative-width2", "relative-width1", "width-nan", "width-str", "width-bool"])
def test_bad_band(kwargs, needle):
    with pytest.raises(MetricError, match=needle):
        SettlingBand(**kwargs)


def test_an_absolute_band_may_be_wider_than_one():
    # The < 1 limit is on fractions only: an absolute band is in the response's unit.
    assert SettlingBand(2.0, mode="absolute").width == 2.0


_T = np.array([0.0, 0.1, 0.2, 0.3])
_E = np.array([1.0, 0.5, 0.25, 0.125])
BAD_METRIC_CALLS = [
    pytest.param(ise, (_T[::-1], _E), "must be finite and strictly increasing", id="ise-decreasing"),
    pytest.param(iae, (np.array([0.0, 0.1, 0.1, 0.2]), _E), "strictly increasing", id="iae-repeated"),
    pytest.param(itse, (np.array([0.0, np.nan, 0.2, 0.3]), _E), "finite", id="itse-nan"),
    pytest.param(itae, (_T[:3], _E), r"t shape=\(3,\) must be \(4,\)", id="itae-length"),
    pytest.param(peak_time, (_T[::-1], _E), "strictly increasing", id="peak_time-decreasing"),
    pytest.param(rocof, (_T[:1], _E[:1]), "at least 2 samples", id="rocof-one-sample"),
    pytest.param(ise, (_T[:0], _E[:0]), "n >= 1", id="ise-empty"),
    pytest.param(settling_time, (_T[::-1], _E), "strictly increasing", id="settling-decreasing"),
    pytest.param(lambda t, e: settling_time(t, e, band=0.05), (_T, _E), "band=0.05", id="settling-band-float"),
    pytest.param(lambda t, e: settling_time(t, e, final=np.inf), (_T, _E), "final=inf", id="settling-final-inf"),
]


@pytest.mark.parametrize(("metric", "args", "needle"), BAD_METRIC_CALLS)
def test_bad_metric_calls(metric, args, needle):
    with pytest.raises(MetricError, match=needle):
        metric(*args)
