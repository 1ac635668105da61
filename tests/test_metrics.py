"""Metrics against closed forms."""

import numpy as np
import pytest

from controllers import SettlingBand, iae, ise, itae, itse, max_overshoot, nadir, peak_abs, rocof, settling_time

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
], ids=["width0", "mode", "reference"])
def test_bad_band(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        SettlingBand(**kwargs)
