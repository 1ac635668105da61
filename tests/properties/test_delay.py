"""A measurement delay and the integral loop's exact worst case: where it grows, and where not.

The delay sits on the frequency measurement that feeds droop and integral action (Case C of
the paper; the delay is τ: the delayed measurement is interpolated linearly between samples).

"A delay never makes the exact worst case smaller" is **false**, on a short horizon (issue 6:
0.14 % lower at 0.05 s, the response still rising when the grid ends) and also when the peak is
followed until the response settles (issue 10: a ramp-limited load ramp, 0.24 % lower with a
0.01 s delay; and 0.01 s → 0.02 s). Each counterexample is a fixed test below. What holds for
every drawn plant and set is the weaker statement of the property test: the delayed worst case
is at least the delayed loop's response to the undelayed worst disturbance. On the paper's own
set the Case C delay nearly triples the worst case.
"""

from __future__ import annotations

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from campaigns.kinds.paper import PAPER_SETTINGS, lfc_controllers
from campaigns.kinds.table3 import TABLE3_TESTS, table3_sets
from controllers import Integral, lfc_loop, peak_abs, simulate
from plants import LFCParameters
from worstcase import BudgetSet, JointSet, PeriodGrid, worst_peak
from worstcase.strategies import joint_sets, lfc_loops, lfc_parameters

SLOW = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
DELAYS = (0.01, 0.02, 0.03, 0.05, 0.1)
SETTLE = 15.0
"""Time [s] the response is followed past the end of the grid (the slowest droop modes of the
drawn plants decay within a few seconds)."""
CLARABEL_TOL = 1e-8
"""Clarabel's default tol_gap_rel and tol_feas: the accuracy an LP-certified bound can promise."""
TAIL = 2.0
"""Time [s] past the grid in the property test: a statement true on every horizon needs no
settled response, and 15 s of it made the property the suite's second slowest test."""


@SLOW
@given(params=lfc_parameters(), K_i=st.floats(0.05, 1.0), delay=st.sampled_from(DELAYS), data=st.data())
def test_delayed_worst_case_is_at_least_the_delayed_response_to_the_undelayed_worst(params, K_i, delay, data):
    """The true weaker statement: the delayed loop's worst case is at least its response to the
    undelayed loop's worst disturbance (that disturbance is in the set, and the delayed worst
    case is a maximum over the set), whenever both loops are stable. It holds on any horizon;
    TAIL seconds past the grid keep part of the response after the last period in every draw.
    Re-simulation is independent of the worst-case engine.

    "worst(delay) >= worst(0)" itself is false: see the counterexamples below.
    """
    fast = data.draw(lfc_loops(params, controller="integral", K_i=K_i), label="no delay")
    slow = data.draw(lfc_loops(params, controller="integral", K_i=K_i, delay=delay), label="delayed")
    assume(fast.stable and slow.stable)
    joint = data.draw(joint_sets(total_variation=False, coupling=None), label="joint")
    horizon = joint.grid.horizon + TAIL
    w0, wd = worst_peak(fast, joint, horizon=horizon), worst_peak(slow, joint, horizon=horizon)
    delayed_response = float(peak_abs(simulate(slow, w0.inputs, horizon, ("df",))["df"][0]))
    # An LP-certified bound is exact only to Clarabel's default relative duality-gap and
    # feasibility tolerances (tol_gap_rel = tol_feas = 1e-8); a drawn ramp set failed at 1e-9
    # (bound 0.0066877953411 vs response 0.0066877953510, 1.5e-9 relative). 1e-12 is the
    # absolute floor for sets that are one point (peak 0).
    assert wd.bound >= delayed_response * (1 - CLARABEL_TOL) - 1e-12, (w0.value, delayed_response, wd.value,
                                                                       wd.bound)


def test_documented_counterexample_a_delay_lowers_a_settled_worst_case():
    """Counterexample found by the ci profile (issue 10) to "worst(delay) >= worst(0), peaks taken
    until the response settles", shrunk: R = 3 Hz/p.u., T_g = 0.0625 s, T_d = 0.25 s, H = 2 s,
    D = 0.015625 p.u./Hz, K_i = 0.1875, dt = 10 ms; PV fixed at 0.5 p.u.; load forecast 0.5 p.u.,
    box [0.5, 0.75] p.u. on four 0.5 s periods from t = 0, ramp limit 0.125 p.u./s from 0.5 p.u.;
    peak over (0, 17] s. The worst disturbance of both loops is the load ramp at its limit
    (+0.0625 p.u. per period); exact worst |Δf| 0.496918 Hz without delay and 0.495702 Hz with
    0.01 s (peak at t ≈ 1.83 s): the delay lowers it by 0.24 %.
    """
    p = LFCParameters(R=3.0, T_g=0.0625, T_d=0.25, H=2.0, D=0.015625)
    grid = PeriodGrid(0.0, 2.0, 0.5)
    joint = JointSet((BudgetSet("dP_pv", grid, 0.5, 0.5, 0.5, ramp=0.5),
                      BudgetSet("dP_L", grid, 0.5, 0.5, 0.75, ramp=0.125)))
    w = {d: worst_peak(lfc_loop(p, Integral(0.1875), delay=d, dt=0.01), joint, horizon=2.0 + SETTLE)
         for d in (0.0, 0.01)}
    assert w[0.01].bound < w[0.0].value
    assert round(w[0.0].value, 6) == 0.496918 and round(w[0.01].value, 6) == 0.495702


def test_documented_counterexample_more_delay_lowers_a_settled_worst_case():
    """Counterexample found by the ci profile to "worst(d1 + δ) ≥ worst(d1), peaks taken until
    the response settles", so that property is not asserted: R = 1 Hz/p.u., T_g = 0.125 s,
    T_d = 1 s, H = 4 s, D = 0.015625, K_i = 0.2, dt = 10 ms; PV fixed at 0.5 p.u.; load forecast
    0.5 p.u. on three 0.1 s periods from t = 0, box [0.375, 0.5], [0.5, 1.0], [0.5, 0.5], budget
    ζ ∈ [1.0, 1.1]; peak over (0, 15.3] s. Exact worst |Δf|: 0.095722 Hz with a 0.01 s delay and
    0.095633 Hz with 0.02 s — the early peak (t ≈ 0.28 s) is slightly lower with more delay.
    """
    p = LFCParameters(R=1.0, T_g=0.125, T_d=1.0, H=4.0, D=0.015625)
    grid = PeriodGrid(0.0, 0.3, 0.1)
    joint = JointSet((BudgetSet("dP_pv", grid, 0.5, 0.5, 0.5),
                      BudgetSet("dP_L", grid, 0.5, (0.375, 0.5, 0.5), (0.5, 1.0, 0.5), zeta_l=1.0, zeta_u=1.1)))
    w = {d: worst_peak(lfc_loop(p, Integral(0.2), delay=d, dt=0.01), joint, horizon=0.3 + SETTLE)
         for d in (0.01, 0.02)}
    assert w[0.02].bound < w[0.01].value
    assert round(w[0.01].value, 5) == 0.09572 and round(w[0.02].value, 5) == 0.09563


def test_documented_counterexample_a_delay_lowers_a_short_horizon_worst_case():
    """Counterexample found by hypothesis (shrunk): H = 6 s, D = 0.015625 p.u./Hz, R = 2 Hz/p.u.,
    T_g = 0.25 s, T_d = 1 s, K_i = 0.2; PV fixed at its forecast, load box [0.5, 1.0], 0.5, 0.5,
    [0, 0.5] p.u. on four 0.5 s periods from t = 0; peak over (0, 2] s, dt = 1 ms.

    Exact worst |Δf|: no delay 1.46555 Hz, 0.04 s 1.46500 Hz, 0.05 s 1.46360 Hz (the worst
    disturbance: load +0.5 in the first period, −0.5 in the last; peak at t = 2 s). Followed
    to 17 s, the same set gives 2.811 Hz without delay and 2.989 Hz with 0.05 s.
    """
    p = LFCParameters(R=2.0, T_g=0.25, T_d=1.0, H=6.0, D=0.015625)
    grid = PeriodGrid(0.0, 2.0, 0.5)
    joint = JointSet((BudgetSet("dP_pv", grid, 0.5, 0.5, 0.5),
                      BudgetSet("dP_L", grid, 0.5, (0.5, 0.5, 0.5, 0.0), (1.0, 0.5, 0.5, 0.5))))
    loops = {d: lfc_loop(p, Integral(0.2), delay=d, dt=1e-3) for d in (0.0, 0.05)}
    short = {d: worst_peak(loop, joint) for d, loop in loops.items()}
    assert short[0.05].bound < short[0.0].value
    assert round(short[0.0].value, 4) == 1.4656 and round(short[0.05].value, 4) == 1.4636
    settled = {d: worst_peak(loop, joint, horizon=17.0) for d, loop in loops.items()}
    assert settled[0.05].value > settled[0.0].bound


def test_case_c_delay_on_the_papers_set():
    """Paper settings (dt = 1 ms), Table 3 test16 box set: the Case C delay of 0.02 s raises the
    integral loop's worst |Δf| from 7.67 Hz to 22.5 Hz, ×2.94 (DOBC's goes from 1.37 to 1.56 Hz)."""
    joint = table3_sets(TABLE3_TESTS[-1])["box"]
    plain = lfc_controllers(PAPER_SETTINGS)["Integral"]
    delayed = lfc_controllers(PAPER_SETTINGS, delay=PAPER_SETTINGS.delay)["Integral"]
    w0, wd = worst_peak(plain, joint), worst_peak(delayed, joint)
    assert wd.value > 2.9 * w0.bound
    assert (round(w0.value, 2), round(wd.value, 1)) == (7.67, 22.5)
