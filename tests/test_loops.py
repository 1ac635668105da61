"""Closed-loop assembly: poles, steady states, delay, stability flags."""

import control as ct
import numpy as np
import pytest

from controllers import (PID, ControllerError, PiecewiseConstant, UnstableLoopError, lfc_dobc, lfc_loop,
                         simulate)
from plants import APPENDIX_A_LFC


def test_slowest_mode_matches_reproduction():
    # REPRODUCTION.md: slowest mode −0.41 ± j·2π·0.89 rad/s (two printed digits).
    p = lfc_loop(dobc=lfc_dobc()).slowest_pole
    assert p.real == pytest.approx(-0.41, abs=5e-3)
    assert abs(p.imag) / (2 * np.pi) == pytest.approx(0.89, abs=5e-3)


def test_dobc_loop_has_twelve_states_and_delay_adds_register():
    assert lfc_loop(dobc=lfc_dobc()).system.nstates == 12
    assert lfc_loop(dobc=lfc_dobc(), delay=0.02).system.nstates == 12 + 20


def test_droop_only_steady_state_closed_form():
    # Without integral action, Δf settles to −ΔP·K_p/(1 + K_p/R) (droop steady state); a
    # proportional gain of 1e-15 stands in for "no secondary controller" (shifts it by 1e-13).
    loop = lfc_loop(base=PID(1e-15, 0.0, 0.0))
    p = APPENDIX_A_LFC
    g = ct.dcgain(loop.continuous)
    assert g[0, 1] == pytest.approx(-p.K_p / (1 + p.K_p / p.R), rel=1e-6)


def test_integral_action_removes_steady_state_error():
    loop = lfc_loop()
    r = simulate(loop, {"dP_L": PiecewiseConstant.step(0.1, 1.0, 0.1, 200.0)}, 200.0, ("df", "dP_DG"))
    assert abs(r["df"][0, -1]) < 1e-6  # slowest mode e^{-0.41·199} ≈ 1e-35: zero to round-off
    assert r["dP_DG"][0, -1] == pytest.approx(0.1, abs=1e-6)  # the diesel picks up the load


def test_unstable_loop_is_flagged_not_simulated():
    # REPRODUCTION.md: with H = 0.5 s the droop loop itself is unstable.
    loop = lfc_loop(APPENDIX_A_LFC.with_(H=0.5))
    assert not loop.stable and loop.spectral_radius > 1
    with pytest.raises(UnstableLoopError, match="spectral radius="):
        simulate(loop, {"dP_L": 0.1}, 1.0)


def test_delay_must_be_multiple_of_dt():
    with pytest.raises(ControllerError, match="delay=0.0205"):
        lfc_loop(delay=0.0205)
    with pytest.raises(ControllerError, match="delay=-0.1"):
        lfc_loop(delay=-0.1)


def _delayed_peak(dt):
    loop = lfc_loop(dobc=lfc_dobc(), delay=0.02, dt=dt)
    r = simulate(loop, {"dP_pv": PiecewiseConstant.step(-0.066, 1, 0.1, 20), "dP_L":
                        PiecewiseConstant.step(0.133, 1, 0.1, 20)}, 20.0, ("df",))
    return np.max(np.abs(r["df"]))


def test_exact_delay_converges_to_continuous_delay():
    # The delay is exact; only the ZOH sampling of the delayed measurement differs from a
    # continuous delay, an O(dt) error: halving dt halves the distance to the continuous-delay
    # peak 0.1887 Hz (REPRODUCTION.md, 6th-order Padé), and at dt = 1 ms it is within 1.5 %.
    ref = 0.1887
    e1, e2 = abs(_delayed_peak(1e-3) - ref), abs(_delayed_peak(5e-4) - ref)
    assert e1 < 0.015 * ref
    assert e2 == pytest.approx(e1 / 2, rel=0.2)  # first order; 0.2 covers the Padé value's 4 digits
