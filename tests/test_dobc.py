"""DOBC: order check against relative degree, estimate converges to the lumped disturbance."""

import control as ct
import numpy as np
import pytest

from controllers import DOBC, ControllerError, FilterOrderError, QFilter, relative_degree
from plants import APPENDIX_A_LFC, lfc_nominal_model


def test_relative_degree_of_nominal_lfc():
    assert relative_degree(lfc_nominal_model()) == 3


def test_order_below_relative_degree_names_both_numbers():
    with pytest.raises(FilterOrderError, match=r"order=2 .*relative degree=3"):
        DOBC(QFilter(2, 0.01), lfc_nominal_model())


def test_non_minimum_phase_nominal_rejected():
    with pytest.raises(ControllerError, match="zero at"):
        DOBC(QFilter(2, 0.01), ct.tf([-1.0, 1.0], [1.0, 3.0, 2.0]))


def test_q_inverse_dc_gain_is_inverse_of_nominal():
    # Q(0) = 1, so (Q·G_n⁻¹)(0) = 1/G_n(0) exactly.
    d = DOBC(QFilter(3, 0.01), lfc_nominal_model())
    assert ct.dcgain(d.q_inverse()) == pytest.approx(1 / ct.dcgain(lfc_nominal_model()), rel=1e-9)


def test_estimate_of_exact_model_equals_q_times_disturbance():
    # With G = G_n, d̂ = Q·d (paper Eqs. 10-11): compare the observer driven by y = G(u + d).
    g = lfc_nominal_model(APPENDIX_A_LFC)
    dob = DOBC(QFilter(3, 0.05), g)
    t = np.linspace(0, 5, 5001)
    u = np.sin(2 * t)
    d = (t > 1).astype(float)
    y = ct.forced_response(g, t, u + d).outputs
    dhat = ct.forced_response(dob.observer(), t, np.vstack([y, u])).outputs[0]
    qd = ct.forced_response(QFilter(3, 0.05).tf(), t, d).outputs
    # forced_response interpolates inputs linearly between samples, and the observer sees the
    # sampled y of a first simulation: the two paths differ at O(dt) on the step edge (2.5e-5 seen).
    np.testing.assert_allclose(dhat, qd, atol=1e-4)


def test_bad_dobc_arguments():
    with pytest.raises(ControllerError, match="q="):
        DOBC("Q", lfc_nominal_model())
    with pytest.raises(ControllerError, match="nominal="):
        DOBC(QFilter(3, 0.01), ct.ss(lfc_nominal_model()))


@pytest.mark.parametrize("g", ["x", None, ct.tf([[[1.0], [1.0]]], [[[1.0, 1.0], [1.0, 2.0]]])],
                         ids=["str", "None", "MIMO"])
def test_relative_degree_refuses_what_is_not_a_siso_transfer_function(g):
    with pytest.raises(ControllerError, match="^relative_degree: g=.*: must be a SISO control.TransferFunction"):
        relative_degree(g)
