"""A measurement delay and the integral loop's exact worst case: where it grows, and where not.

The delay sits on the frequency measurement that feeds droop and integral action (Case C of
the paper, exact as a shift register of ``delay/dt`` samples).

Counterexample (issue 6): "a delay never makes the exact worst case smaller" is **false** as
stated. On a short horizon that ends while the response is still rising, a delay can lower
the worst peak slightly (0.14 % at 0.05 s in the documented case below): the worst
disturbance uses both signs, and a later-acting droop changes how the two halves add up at
the last sample. Followed until it settles (the response simulated 15 s past the grid), the
same case grows with the delay, and hypothesis, steered by ``target`` towards the smallest
ratio, found no counterexample to that (smallest ratio seen ≈ 1.005). On the paper's own
set the Case C delay triples the worst case.

Comparisons are certificate against attained value: ``worst(delayed).bound >= worst(0).value``.
"""

from __future__ import annotations

from hypothesis import HealthCheck, assume, given, settings, target
from hypothesis import strategies as st

from campaigns.paper import PAPER_SETTINGS, lfc_controllers
from campaigns.table3 import TABLE3_TESTS, table3_sets
from controllers import Integral, lfc_loop
from plants import LFCParameters
from worstcase import BudgetSet, JointSet, PeriodGrid, worst_peak
from worstcase.strategies import joint_sets, lfc_loops, lfc_parameters

SLOW = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
DELAYS = (0.01, 0.02, 0.03, 0.05, 0.1)
SETTLE = 15.0
"""Time [s] the response is followed past the end of the grid (the slowest droop modes of the
drawn plants decay within a few seconds)."""


@SLOW
@given(params=lfc_parameters(), K_i=st.floats(0.05, 1.0), delay=st.sampled_from(DELAYS), data=st.data())
def test_delay_never_lowers_the_settled_worst_case(params, K_i, delay, data):
    """worst(delay > 0) ≥ worst(delay = 0) for the integral loop, whenever both loops are stable,
    with the peak taken until the response settles (grid horizon + 15 s)."""
    fast = data.draw(lfc_loops(params, controller="integral", K_i=K_i), label="no delay")
    slow = data.draw(lfc_loops(params, controller="integral", K_i=K_i, delay=delay), label="delayed")
    assume(fast.stable and slow.stable)
    joint = data.draw(joint_sets(total_variation=False, coupling=None), label="joint")
    horizon = joint.grid.horizon + SETTLE
    w0, wd = worst_peak(fast, joint, horizon=horizon), worst_peak(slow, joint, horizon=horizon)
    assume(w0.value > 1e-9)
    target(-wd.bound / w0.value, label="delayed bound / undelayed value")
    assert wd.bound >= w0.value * (1 - 1e-9), (w0.value, wd.value, wd.bound)


def test_documented_counterexample_more_delay_lowers_a_settled_worst_case():
    """Counterexample found by the ci profile to "worst(d1 + δ) ≥ worst(d1), peaks taken until
    the response settles", so that property is not asserted: R = 1 Hz/p.u., T_g = 0.125 s,
    T_d = 1 s, H = 4 s, D = 0.015625, K_i = 0.2, dt = 10 ms; PV fixed at 0.5 p.u.; load forecast
    0.5 p.u. on three 0.1 s periods from t = 0, box [0.375, 0.5], [0.5, 1.0], [0.5, 0.5], budget
    ζ ∈ [1.0, 1.1]; peak over (0, 15.3] s. Exact worst |Δf|: 0.095678 Hz with a 0.01 s delay and
    0.095589 Hz with 0.02 s — the early peak (t ≈ 0.28 s) is slightly lower with more delay.
    """
    p = LFCParameters(R=1.0, T_g=0.125, T_d=1.0, H=4.0, D=0.015625)
    grid = PeriodGrid(0.0, 0.3, 0.1)
    joint = JointSet((BudgetSet("dP_pv", grid, 0.5, 0.5, 0.5),
                      BudgetSet("dP_L", grid, 0.5, (0.375, 0.5, 0.5), (0.5, 1.0, 0.5), zeta_l=1.0, zeta_u=1.1)))
    w = {d: worst_peak(lfc_loop(p, Integral(0.2), delay=d, dt=0.01), joint, horizon=0.3 + SETTLE)
         for d in (0.01, 0.02)}
    assert w[0.02].bound < w[0.01].value
    assert round(w[0.01].value, 5) == 0.09568 and round(w[0.02].value, 5) == 0.09559


def test_documented_counterexample_a_delay_lowers_a_short_horizon_worst_case():
    """Counterexample found by hypothesis (shrunk): H = 6 s, D = 0.015625 p.u./Hz, R = 2 Hz/p.u.,
    T_g = 0.25 s, T_d = 1 s, K_i = 0.2; PV fixed at its forecast, load box [0.5, 1.0], 0.5, 0.5,
    [0, 0.5] p.u. on four 0.5 s periods from t = 0; peak over (0, 2] s, dt = 1 ms.

    Exact worst |Δf|: no delay 1.46555 Hz, 0.04 s 1.46495 Hz, 0.05 s 1.46352 Hz (the worst
    disturbance: load +0.5 in the first period, −0.5 in the last; peak at t = 2 s). Followed
    to 17 s, the same set gives 2.811 Hz without delay and 3.007 Hz with 0.05 s.
    """
    p = LFCParameters(R=2.0, T_g=0.25, T_d=1.0, H=6.0, D=0.015625)
    grid = PeriodGrid(0.0, 2.0, 0.5)
    joint = JointSet((BudgetSet("dP_pv", grid, 0.5, 0.5, 0.5),
                      BudgetSet("dP_L", grid, 0.5, (0.5, 0.5, 0.5, 0.0), (1.0, 0.5, 0.5, 0.5))))
    loops = {d: lfc_loop(p, Integral(0.2), delay=d, dt=1e-3) for d in (0.0, 0.05)}
    short = {d: worst_peak(loop, joint) for d, loop in loops.items()}
    assert short[0.05].bound < short[0.0].value
    assert round(short[0.0].value, 4) == 1.4656 and round(short[0.05].value, 4) == 1.4635
    settled = {d: worst_peak(loop, joint, horizon=17.0) for d, loop in loops.items()}
    assert settled[0.05].value > settled[0.0].bound


def test_case_c_delay_on_the_papers_set():
    """Paper settings (dt = 1 ms), Table 3 test16 box set: the Case C delay of 0.02 s raises the
    integral loop's worst |Δf| from 7.67 Hz to 23.5 Hz (DOBC's goes from 1.37 to 1.57 Hz)."""
    joint = table3_sets(TABLE3_TESTS[-1])["box"]
    plain = lfc_controllers(PAPER_SETTINGS)["Integral"]
    delayed = lfc_controllers(PAPER_SETTINGS, delay=PAPER_SETTINGS.delay)["Integral"]
    w0, wd = worst_peak(plain, joint), worst_peak(delayed, joint)
    assert wd.value > 3 * w0.bound
    assert (round(w0.value, 2), round(wd.value, 1)) == (7.67, 23.5)
