"""The limited-loop simulator: its split loop is lfc_loop, wide limits give the linear simulator
bit for bit, it converges to an independent continuous-time model (scipy solve_ivp with the
nonlinearity written out) for saturation, rate limit and deadband, and its adjoint gradient
matches finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controllers import (Deadband, LimitError, PiecewiseConstant, RateLimit, Saturation, lfc_dobc, lfc_limited_loop,
                         simulate, simulate_limited)
from controllers.limited import sample_gradient
from plants import APPENDIX_A_LFC

HORIZON = 8.0


def _inputs(batch: bool = False) -> dict:
    amp = np.array([0.08, 0.15]) if batch else 0.1
    return {"dP_L": PiecewiseConstant.step(amp, 1.0, 0.1, HORIZON),
            "dP_pv": PiecewiseConstant(0.1, -0.03 * np.sin(np.arange(80) / 5.0))}


@pytest.mark.parametrize("dobc", [None, lfc_dobc()], ids=["Integral", "DOBC"])
def test_split_loop_is_lfc_loop(dobc):
    loop = lfc_limited_loop(dobc=dobc, dt=0.01)
    lin = simulate(loop.linear, _inputs(), HORIZON)
    split = simulate(loop.split, _inputs(), HORIZON)
    for o in loop.outputs:
        # the same continuous loop assembled from other blocks: agreement to rounding of two ZOHs
        assert np.max(np.abs(lin[o] - split[o])) <= 1e-10 * max(1.0, np.max(np.abs(lin[o])))


@pytest.mark.parametrize("dobc", [None, lfc_dobc()], ids=["Integral", "DOBC"])
@pytest.mark.parametrize("batch", [False, True], ids=["one", "batch"])
def test_wide_limits_equal_the_linear_simulator_bit_for_bit(dobc, batch):
    wide = (Deadband("df_gov", 0.0), Saturation("u", -math.inf, math.inf), RateLimit("dP_DG", math.inf),
            Saturation("dP_DG", -math.inf, math.inf))
    loop = lfc_limited_loop(dobc=dobc, limits=wide, dt=0.01)
    got = simulate_limited(loop, _inputs(batch), HORIZON)
    ref = simulate(loop.linear, _inputs(batch), HORIZON)
    for o in loop.outputs:
        assert np.array_equal(got[o], ref[o])


def _reference(limit: str, value, t_eval: np.ndarray) -> np.ndarray:
    """Δf of the Integral LFC loop with one nonlinearity, in continuous time (written from the equations).

    States: governor, diesel (before the limit), PV inverter, PV filter, Δf, ∫Δf and, for the
    rate limit, its output, which slews at ±rate or follows its input with gain 1e4 1/s.
    """
    p, k_i = APPENDIX_A_LFC, 0.2
    slew_gain = 1e4

    def rhs(t, s):
        x_gov, p_dg, x_vsc, p_inj, df, integ, y_rl = s
        d_l = 0.1 if t >= 1.0 else 0.0
        df_gov = df - np.clip(df, -value / 2, value / 2) if limit == "deadband" else df
        u = -k_i * integ
        if limit == "saturation":
            u = np.clip(u, *value)
        u_gov = u - df_gov / p.R
        p_out = y_rl if limit == "rate" else p_dg
        dy = np.clip(slew_gain * (p_dg - y_rl), -value, value) if limit == "rate" else 0.0
        return [(u_gov - x_gov) / p.T_g, (x_gov - p_dg) / p.T_d, -x_vsc / p.T_vsc, (x_vsc - p_inj) / p.T_lc,
                (p.K_p * (p_out + p_inj - d_l) - df) / p.T_p, df, dy]

    sol = solve_ivp(rhs, (0.0, t_eval[-1]), np.zeros(7), t_eval=t_eval, max_step=2e-4, rtol=1e-9, atol=1e-12,
                    method="LSODA")
    return sol.y[4]


@pytest.mark.parametrize("limit, element, value", [
    ("saturation", Saturation("u", -0.05, 0.05), (-0.05, 0.05)),
    ("rate", RateLimit("dP_DG", 0.05), 0.05),
    ("deadband", Deadband("df_gov", 0.4), 0.4),
])
def test_converges_to_the_continuous_reference(limit, element, value):
    """Sampling the nonlinearity every dt errs by O(dt): within 1.5 % of the peak at dt = 1 ms, and
    halving dt halves the error (first order: a wrong law would converge to something else)."""
    errors = {}
    for dt in (2e-3, 1e-3):
        loop = lfc_limited_loop(limits=(element,), dt=dt)
        step = {"dP_L": PiecewiseConstant.step(0.1, 1.0, 0.1, HORIZON)}
        got = simulate_limited(loop, step, HORIZON, ("df",))
        assert np.any(got.active(element.signal))
        ref = _reference(limit, value, got.t)
        errors[dt] = np.max(np.abs(got["df"][0] - ref))
    lin = simulate(loop.linear, step, HORIZON, ("df",))["df"][0]
    assert errors[1e-3] <= 1.5e-2 * np.max(np.abs(ref)) + 1e-4
    assert 1.6 <= errors[2e-3] / errors[1e-3] <= 2.4
    assert np.max(np.abs(lin - ref)) > 5 * errors[1e-3]  # the limit matters far more than the error


def test_gradient_matches_finite_differences():
    loop = lfc_limited_loop(limits=(Deadband("df_gov", 0.1), RateLimit("dP_DG", 0.5), Saturation("dP_DG", -0.2, 0.2)),
                            dt=0.02)
    rng = np.random.default_rng(5)
    n = 401
    d = rng.uniform(-0.2, 0.2, (2, n))
    d[:, :20] = 0.0
    res = simulate_limited(loop, {"dP_pv": d[0], "dP_L": d[1]}, 8.0, ("df",))
    k = 350
    g = sample_gradient(loop, res, "df", k)
    for ch, j in [(0, 300), (1, 200), (1, 60), (0, k)]:
        step = 1e-7
        e = d.copy()
        e[ch, j] += step
        res2 = simulate_limited(loop, {"dP_pv": e[0], "dP_L": e[1]}, 8.0, ("df",))
        assert all(np.array_equal(a, b) for a, b in zip(res.modes, res2.modes))  # same pieces: exactly linear
        fd = (res2["df"][0, k] - res["df"][0, k]) / step
        assert fd == pytest.approx(g[ch, j], rel=1e-5, abs=1e-7)  # forward-difference rounding ~1e-8/1e-7
    assert np.all(g[:, k + 1:] == 0.0)  # causal


@pytest.mark.parametrize("limits, message", [
    ((Saturation("P_bat", -1.0, 1.0),), "signal='P_bat' is not a limitable signal"),
    ((Saturation("df", -1.0, 1.0),), "signal='df' is not a limitable signal"),
    (("u",), "limit='u' is no LimitElement"),
])
def test_bad_limits_are_named(limits, message):
    with pytest.raises(LimitError, match=message):
        lfc_limited_loop(limits=limits, dt=0.01)


def test_battery_example_limits_power_and_energy():
    """examples.battery_limits: its linear part is the example's microgrid closed by plant_loop, and
    with tight limits the battery power stays in its band and its energy dt·Σ P in its band."""
    from controllers import EnergyLimit, Integral, plant_loop, rename_signals
    from examples.battery_limits import battery_loop
    from examples.pv_diesel_battery import microgrid

    limits = (Saturation("P_battery", -0.03, 0.03), EnergyLimit("P_battery", -0.008, 0.008))
    loop = battery_loop(limits, dt=0.01)
    step = {"dP_L": PiecewiseConstant.step(0.15, 1.0, 0.1, HORIZON)}
    ref = plant_loop(rename_signals(microgrid(), {"dP_pv": "P_solar", "dP_L": "P_load", "df": "freq"}), Integral(0.2),
                     dt=0.01)
    a, b = simulate(loop.linear, step, HORIZON), simulate(ref, step, HORIZON)
    for o in ("df", "P_battery"):  # two assemblies of one continuous loop: rounding of two ZOHs
        assert np.max(np.abs(a[o] - b[o])) <= 1e-10 * np.max(np.abs(b[o]))
    r = simulate_limited(loop, step, HORIZON)
    p_bat = r.limited["P_battery"][0]
    assert np.max(np.abs(a["P_battery"])) > 0.06 and np.any(r.active("P_battery"))
    assert np.max(np.abs(p_bat)) <= 0.03 + 1e-15
    energy = 0.01 * np.cumsum(p_bat)
    assert energy.min() >= -0.008 - 1e-12 and energy.max() <= 0.008 + 1e-12
    assert np.max(np.abs(energy)) >= 0.008 - 1e-12  # the energy limit binds
