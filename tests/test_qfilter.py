"""Q-filter: frequency response in closed form vs python-control."""

import control as ct
import numpy as np
import pytest

from controllers import ControllerError, QFilter


@pytest.mark.parametrize("order,lam", [(4, 0.2), (4, 5.0), (3, 0.01), (2, 0.02)])
def test_gain_phase_match_python_control(order, lam):
    q = QFilter(order, lam)
    w = np.array([0.01, 0.1, 1.0, 10.0])
    mag, phase, _ = ct.frequency_response(q.tf(), w)
    # Two independent evaluations of the same rational function: agree to round-off.
    np.testing.assert_allclose(q.gain_db(w), 20 * np.log10(mag), atol=1e-9)
    wrapped = (q.phase_deg(w) - np.degrees(phase) + 180) % 360 - 180  # python-control wraps phase
    np.testing.assert_allclose(wrapped, 0, atol=1e-7)
    np.testing.assert_allclose(q.response(w), mag * np.exp(1j * phase), rtol=1e-9)


def test_cutoff_is_minus_3db():
    q = QFilter(4, 1.0)
    assert q.cutoff() == pytest.approx(0.435, abs=1e-3)  # REPRODUCTION prints 0.435/λ, three digits
    assert q.gain_db(q.cutoff()) == pytest.approx(-3.0, abs=1e-9)


def test_reproduction_values_lambda_02_05():
    # REPRODUCTION.md prints −0.0069 dB / −4.58° (λ=0.2) and −0.043 dB / −11.45° (λ=0.5).
    assert QFilter(4, 0.2).gain_db(0.1) == pytest.approx(-0.0069, abs=5e-5)
    assert QFilter(4, 0.2).phase_deg(0.1) == pytest.approx(-4.58, abs=5e-3)
    assert QFilter(4, 0.5).gain_db(0.1) == pytest.approx(-0.043, abs=5e-4)
    assert QFilter(4, 0.5).phase_deg(0.1) == pytest.approx(-11.45, abs=5e-3)


@pytest.mark.parametrize("kwargs,needle", [
    ({"order": 0, "lam": 0.1}, "order=0"),
    ({"order": 2.5, "lam": 0.1}, "order=2.5"),
    ({"order": True, "lam": 0.1}, "order=True"),
    ({"order": 3, "lam": 0.0}, "lam=0.0"),
    ({"order": 3, "lam": -1.0}, "lam=-1.0"),
    ({"order": 3, "lam": float("inf")}, "lam=inf"),
    ({"order": 11, "lam": 0.1}, "order=11"),
], ids=["order0", "orderfloat", "orderbool", "lam0", "lamneg", "laminf", "order_above_max"])
def test_bad_qfilter(kwargs, needle):
    with pytest.raises(ControllerError, match=needle):
        QFilter(**kwargs)
