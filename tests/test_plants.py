"""Plants: closed forms (DC gains, droop steady state) and bad parameters."""

import re

import control as ct
import numpy as np
import pytest

from plants import (APPENDIX_A_AVR, APPENDIX_A_LFC, AVRParameters, LabParameters, LFCParameters, ParameterError,
                    avr_forward, avr_open_loop, avr_sensor, lab_plant, lfc_nominal_model, lfc_plant)


def test_power_system_constants_follow_elgerd():
    # K_p = 1/D and T_p = 2H/(f°D): 149.25 Hz/p.u. and 5.97 s with Appendix A (REPRODUCTION.md).
    assert APPENDIX_A_LFC.K_p == pytest.approx(1 / 0.0067, rel=1e-12)
    assert APPENDIX_A_LFC.T_p == pytest.approx(2 * 1.0 / (50 * 0.0067), rel=1e-12)
    assert APPENDIX_A_LFC.T_p == pytest.approx(5.97, abs=5e-3)  # REPRODUCTION prints 3 digits


def test_open_plant_dc_gains():
    # Every block is a unit-gain lag except K_p, so DC gains are ±K_p (rounding only).
    g = ct.dcgain(lfc_plant())
    kp = APPENDIX_A_LFC.K_p
    np.testing.assert_allclose(g[0], [kp, kp, -kp], rtol=1e-9)
    np.testing.assert_allclose(g[1], [1, 0, 0], atol=1e-12)


def test_nominal_model_droop_steady_state():
    # Δf/u at DC with droop closed = K_p/(1 + K_p/R): closed form of the droop steady state.
    p = APPENDIX_A_LFC
    assert ct.dcgain(lfc_nominal_model(p)) == pytest.approx(p.K_p / (1 + p.K_p / p.R), rel=1e-10)


def test_avr_polynomial_matches_corrected_eq15():
    # 10/(1 + 1.51s + 0.555s² + 0.0454s³ + 0.0004s⁴): the paper's 0.004 s⁴ is a typo.
    g = avr_open_loop(APPENDIX_A_AVR)
    den = np.asarray(g.den[0][0]) / g.num[0][0][-1] * 10
    np.testing.assert_allclose(den[::-1], [1, 1.51, 0.555, 0.0454, 0.0004], rtol=1e-12)


def test_lab_plant_dc_gain():
    assert ct.dcgain(lab_plant()) == pytest.approx(2.68e5 / 4661, rel=1e-12)


@pytest.mark.parametrize("cls,kwargs,needle", [
    (LFCParameters, {"R": 0.0}, "R=0.0"),
    (LFCParameters, {"T_g": -0.1}, "T_g=-0.1"),
    (LFCParameters, {"H": float("nan")}, "H=nan"),
    (LFCParameters, {"D": "0.1"}, "D='0.1'"),
    (AVRParameters, {"T_r": 0.0}, "T_r=0.0"),
    (AVRParameters, {"K_a": -1.0}, "K_a=-1.0"),
    (LabParameters, {"a0": -4661.0}, "a0=-4661.0"),
    (LFCParameters, {"H": 1e308}, "H=1e+308 must be in"),
    (LFCParameters, {"T_lc": 1e-308}, "T_lc=1e-308 must be in"),
    (AVRParameters, {"K_a": 1e13}, "K_a=10000000000000.0 must be in"),
    (LabParameters, {"b0": 1e-13}, "b0=1e-13 must be in"),
], ids=["R0", "negTg", "nanH", "strD", "Tr0", "negKa", "nega0", "H-huge", "Tlc-tiny", "Ka-above-max", "b0-below-min"])
def test_bad_parameters(cls, kwargs, needle):
    with pytest.raises(ParameterError, match=re.escape(needle)):
        cls(**kwargs)


@pytest.mark.parametrize("builder,cls", [
    (lfc_plant, "LFCParameters"), (lfc_nominal_model, "LFCParameters"), (avr_open_loop, "AVRParameters"),
    (avr_forward, "AVRParameters"), (avr_sensor, "AVRParameters"), (lab_plant, "LabParameters"),
], ids=["lfc_plant", "lfc_nominal_model", "avr_open_loop", "avr_forward", "avr_sensor", "lab_plant"])
@pytest.mark.parametrize("bad", ["x", None, APPENDIX_A_LFC.H], ids=["str", "none", "float"])
def test_builders_name_a_wrong_parameter_set(builder, cls, bad):
    # It used to be an AttributeError from deep inside the builder.
    with pytest.raises(ParameterError, match=re.escape(f"{builder.__name__}: p={bad!r} must be a {cls}")):
        builder(bad)


def test_with_rejects_unknown_name():
    with pytest.raises(ParameterError, match="Hh"):
        APPENDIX_A_LFC.with_(Hh=2.0)
    assert APPENDIX_A_LFC.with_(H=2.0).T_p == pytest.approx(2 * APPENDIX_A_LFC.T_p)
