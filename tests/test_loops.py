"""Closed-loop assembly: poles, steady states, delay, stability flags."""

import math

import control as ct
import numpy as np
import pytest

from controllers import (PID, ClosedLoop, ControllerError, Integral, PiecewiseConstant, UnstableLoopError, ise, lfc_dobc,
                         lfc_loop, peak_abs, simulate)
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


@pytest.mark.parametrize(("delay", "dt", "text"), [
    (-0.1, 1e-3, "delay=-0.1"),
    (0.0005, 1e-3, "below one sample"),
    (math.inf, 1e-3, "delay=inf"),
    (0.02, 0.0, "dt=0.0"),
])
def test_bad_delays_are_refused_naming_the_value(delay, dt, text):
    with pytest.raises(ControllerError, match=text):
        lfc_loop(delay=delay, dt=dt)


def _pade_reference(loop, tau: float, dt_fine: float = 1e-4, horizon: float = 30.0):
    """Peak |Δf| and ISE of the continuous loop closed through a 6th-order Padé delay (independent
    of the sampled-data closure), Table 4 steps, simulated by exact ZOH at a 10× finer dt."""
    num, den = ct.pade(tau, 6)  # order 6: higher orders lose digits in python-control's tf → ss
    delay = ct.ss(ct.tf(num, den), inputs=["y"], outputs=["m"])
    cl = ct.interconnect([loop.open_loop, delay], inputs=["dP_pv", "dP_L"], outputs=["df"], check_unused=False)
    t = np.arange(0.0, horizon + dt_fine / 2, dt_fine)
    u = np.zeros((2, t.size))
    u[0, t >= 1.0 - 1e-12], u[1, t >= 1.0 - 1e-12] = -0.066, 0.133
    y = ct.forced_response(ct.c2d(ct.ss(cl.A, cl.B, cl.C, cl.D), dt_fine, "zoh"), t, u).outputs
    return peak_abs(y[None])[0], ise(t, y[None])[0]


def _table4_step(loop, horizon: float = 30.0):
    r = simulate(loop, {"dP_pv": PiecewiseConstant.step(-0.066, 1, 0.1, horizon),
                        "dP_L": PiecewiseConstant.step(0.133, 1, 0.1, horizon)}, horizon, ("df",))
    return peak_abs(r["df"])[0], ise(r.t, r["df"])[0]


CASES = [(dobc, tau) for dobc in (False, True) for tau in (0.01, 0.02, 0.03) if dobc or tau < 0.03]


@pytest.mark.parametrize(("dobc", "tau"), CASES)
def test_delay_is_tau_against_a_continuous_reference(dobc, tau):
    # Issue #12 tolerances: at dt = 1 ms peak within 0.3 % and ISE within 0.5 %; at dt = 10 ms peak
    # within 3 %. Measured: ≤ 0.003 % at 1 ms, ≤ 0.36 % at 10 ms; the old held delayed sample
    # (τ + dt/2) was 2.1 % off in ISE at 1 ms.
    d = lfc_dobc() if dobc else None
    fine = lfc_loop(base=Integral(0.2), dobc=d, delay=tau, dt=1e-3)
    ref_peak, ref_ise = _pade_reference(fine, tau)
    peak, ise_ = _table4_step(fine)
    assert peak == pytest.approx(ref_peak, rel=3e-3)
    assert ise_ == pytest.approx(ref_ise, rel=5e-3)
    coarse = lfc_loop(base=Integral(0.2), dobc=d, delay=tau, dt=1e-2)
    assert _table4_step(coarse)[0] == pytest.approx(ref_peak, rel=3e-2)


def test_integral_loop_with_30ms_delay_is_unstable_in_both_forms():
    # The Padé loop has a right-half-plane pair, and the sampled-data loop a pole outside |z| = 1.
    loop = lfc_loop(base=Integral(0.2), delay=0.03, dt=1e-3)
    num, den = ct.pade(0.03, 6)
    cl = ct.interconnect([loop.open_loop, ct.ss(ct.tf(num, den), inputs=["y"], outputs=["m"])],
                         inputs=["dP_pv", "dP_L"], outputs=["df"], check_unused=False)
    assert np.max(np.real(cl.poles())) > 0 and not loop.stable


def test_fractional_delay_lies_between_its_neighbours():
    # τ = 20.5 samples: the peak is between those of 20 and 21 samples (monotone in τ here).
    peaks = [_table4_step(lfc_loop(dobc=lfc_dobc(), delay=tau), 20.0)[0] for tau in (0.020, 0.0205, 0.021)]
    assert peaks[0] < peaks[1] < peaks[2]


# --------------------------------------------------------------------------- ClosedLoop.from_system

def _worst(loop):
    from campaigns.kinds.scenarios import worst_case_set
    from campaigns.spec.sources import WorstCaseSource
    from worstcase import worst_peak

    return worst_peak(loop, worst_case_set(WorstCaseSource(budget="test1")), output="df", horizon=30.0).value


def test_continuous_and_discrete_forms_give_the_same_worst_case():
    # ZOH is exact for piecewise-constant inputs: the two forms are one loop (to 1e-9, round-off).
    cont = lfc_loop(dobc=lfc_dobc()).continuous
    a = ClosedLoop.from_system(cont, 1e-3)
    b = ClosedLoop.from_system(ct.c2d(cont, 1e-3, method="zoh"), 1e-3)
    assert _worst(a) == pytest.approx(_worst(b), rel=1e-9)
    assert _worst(a) == pytest.approx(_worst(lfc_loop(dobc=lfc_dobc())), rel=1e-9)


def test_a_stable_continuous_system_is_judged_stable():
    # Issue #12: a continuous StateSpace was read as discrete ("unstable, spectral radius=3.21").
    cont = lfc_loop(dobc=lfc_dobc()).continuous
    loop = ClosedLoop("user", cont, 1e-3)
    assert loop.stable and loop.spectral_radius < 1
    assert np.max(loop.poles.real) == pytest.approx(np.max(cont.poles().real), rel=1e-9)


def test_user_signal_names_map_to_the_harness():
    cont = lfc_loop().continuous
    renamed = ct.ss(cont.A, cont.B, cont.C, cont.D, inputs=["P_solar", "P_load"],
                    outputs=["freq"] + list(cont.output_labels[1:]))
    loop = ClosedLoop.from_system(renamed, 1e-3, signals={"dP_pv": "P_solar", "dP_L": "P_load", "df": "freq"})
    assert loop.inputs == ("dP_pv", "dP_L") and loop.outputs[0] == "df"
    with pytest.raises(ControllerError, match="signals.df='frq'"):
        ClosedLoop.from_system(renamed, 1e-3, signals={"df": "frq"})


def test_discrete_system_with_another_dt_is_refused():
    disc = ct.c2d(lfc_loop().continuous, 1e-2)
    with pytest.raises(ControllerError, match="dt=0.01 differs from dt=0.001"):
        ClosedLoop.from_system(disc, 1e-3)


def test_open_loop_with_the_cut_closes_through_the_delay():
    built = lfc_loop(dobc=lfc_dobc(), delay=0.02)
    again = ClosedLoop.from_system(built.open_loop, 1e-3, delay=0.02)
    assert np.array_equal(again.system.A, built.system.A) and np.array_equal(again.system.C, built.system.C)
    with pytest.raises(ControllerError, match="needs a measurement cut"):
        ClosedLoop.from_system(lfc_loop().continuous, 1e-3, delay=0.02)


def test_a_delay_too_big_for_the_machine_is_refused_before_allocating():
    # 1e6 s at dt = 1 ms: 1e9 delay states, 20·(1e9)² B ≈ 1.9e10 GiB; it used to loop over 1e9 registers.
    with pytest.raises(ControllerError, match=r"delay=1000000.0: 1000000006 states at dt=0.001 need about 1.86e\+10 GiB"):
        lfc_loop(delay=1e6)
