"""DOBC's exact worst case is not above the integral loop's on the paper's sets, and where not.

The paper's claim (Table 3) is that DOBC + integral LFC rejects the PV/load disturbances of
its own budgets far better than the integral loop. Here the claim is checked against the
*exact* worst case inside each Table 3 set (``campaigns.kinds.table3.table3_sets``: box, budget,
ramp, total variation), with the comparison made certificate against attained value:
``worst(DOBC).bound <= worst(Integral).value``.

It holds with a margin (DOBC/Integral ≈ 0.15–0.2). It is a property of the design, not of
DOBC as such: with a slow Q-filter (λ ≥ 0.07 s instead of the paper's 0.01 s) DOBC's worst
case is *above* the integral loop's on the same sets (documented below).
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

from hypothesis import HealthCheck, Phase, assume, example, given, settings
from hypothesis import strategies as st

from campaigns.kinds.paper import PAPER_SETTINGS, lfc_controllers
from campaigns.kinds.table3 import TABLE3_TESTS, table3_sets
from controllers import Integral, lfc_dobc, lfc_loop
from plants import APPENDIX_A_LFC
from worstcase import worst_peak
from worstcase.strategies import joint_sets, lfc_loops, lfc_parameters

TESTS = {t.test: t for t in TABLE3_TESTS}
SETS = ("box", "budget", "ramp", "tv")
DEEP = settings.default.max_examples >= 100  # the ci profile
SLOW = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow, HealthCheck.filter_too_much]}
COARSE = replace(PAPER_SETTINGS, dt=0.01)
"""The paper's settings at dt = 10 ms. Without delay the loops are discretised exactly (ZOH of
the continuous loop, inputs constant on 0.1 s periods), so only the sampling of the peak
differs from dt = 1 ms: test16 box gives 1.3707 / 7.6687 Hz here vs 1.3712 / 7.6687 Hz."""


@lru_cache(maxsize=2)
def _loops(dt: float):
    return lfc_controllers(replace(PAPER_SETTINGS, dt=dt))


def _compare(test: str, set_name: str, dt: float) -> tuple[float, float]:
    s = replace(PAPER_SETTINGS, dt=dt)
    joint = table3_sets(TESTS[test], s)[set_name]
    loops = _loops(dt)
    dobc, integral = worst_peak(loops["DOBC"], joint), worst_peak(loops["Integral"], joint)
    assert dobc.bound <= integral.value, (test, set_name, dobc.bound, integral.value)
    return dobc.value, integral.value


@settings(max_examples=80 if DEEP else 10, **SLOW)  # 80 draws exhaust the 64 pairs
@given(test=st.sampled_from(tuple(TESTS)), set_name=st.sampled_from(SETS))
@example(test="test16", set_name="box")
def test_dobc_not_above_integral_on_table3_sets(test, set_name):
    """For every Table 3 test and set: certified worst |Δf| of DOBC ≤ attained worst of Integral
    (paper settings at dt = 10 ms; dev draws some of the 64 pairs, ci all of them)."""
    _compare(test, set_name, COARSE.dt)


@settings(max_examples=10 if DEEP else 1, phases=tuple(Phase) if DEEP else (Phase.explicit,), **SLOW)
@given(test=st.sampled_from(tuple(TESTS)), set_name=st.sampled_from(SETS))
@example(test="test16", set_name="box")
def test_dobc_not_above_integral_at_the_papers_dt(test, set_name):
    """The same at the paper's dt = 1 ms (test16 box in dev, REPRODUCTION.md: 1.370 vs 7.66 Hz;
    ten random pairs more in ci)."""
    dobc, integral = _compare(test, set_name, PAPER_SETTINGS.dt)
    if (test, set_name) == ("test16", "box"):
        assert round(dobc, 2) == 1.37 and round(integral, 2) == 7.67


@settings(**SLOW)
@given(params=lfc_parameters(), data=st.data())
def test_dobc_not_above_integral_on_random_plants_and_sets(params, data):
    """With the paper's design (K_i = 0.2, Q = 1/(0.01s+1)³, no delay) on any plant in the
    physical ranges where both loops are stable, and any small joint set: DOBC ≤ Integral."""
    integral = data.draw(lfc_loops(params, controller="integral"), label="integral")
    dobc = data.draw(lfc_loops(params, controller="dobc"), label="dobc")
    assume(integral.stable and dobc.stable)
    joint = data.draw(joint_sets(coupling=None), label="joint")
    d, i = worst_peak(dobc, joint), worst_peak(integral, joint)
    # 2e-9: certificates carry a 1e-9 absolute slack (a set that is one point has bound 1e-9).
    assert d.bound <= i.value + 2e-9, (d.bound, i.value)


def test_documented_where_not_a_slow_q_filter():
    """Counterexample (issue 6): DOBC is above Integral on the paper's own sets when λ ≥ ~0.07 s.

    Table 3 test16 at dt = 10 ms (Appendix A plant, K_i = 0.2, no delay), exact worst |Δf|:

    =====  =========  ==========  ==========
    set    Integral   λ = 0.01    λ = 0.1
    =====  =========  ==========  ==========
    box    7.669 Hz   1.371 Hz    9.183 Hz
    budget 13.42 Hz   2.399 Hz    16.07 Hz
    ramp   5.302 Hz   0.948 Hz    6.331 Hz
    =====  =========  ==========  ==========

    On the box set the two cross at λ ≈ 0.0699 s. The worst disturbance is bang-bang at the
    lightly damped droop mode (~0.9 Hz); a slow Q-filter leaves that band to the integral
    loop and adds its own lag. So "DOBC beats Integral" is a property of λ = 0.01 s.
    """
    p = APPENDIX_A_LFC
    integral = lfc_loop(p, Integral(0.2), dt=0.01)
    dobc = {lam: lfc_loop(p, Integral(0.2), lfc_dobc(p, 3, lam), dt=0.01) for lam in (0.065, 0.075, 0.1)}
    sets = table3_sets(TESTS["test16"], COARSE)
    for set_name in ("box", "budget", "ramp"):
        i = worst_peak(integral, sets[set_name])
        slow = worst_peak(dobc[0.1], sets[set_name])
        assert slow.value > 1.15 * i.bound, set_name
    i = worst_peak(integral, sets["box"])
    assert worst_peak(dobc[0.065], sets["box"]).bound < i.value < worst_peak(dobc[0.075], sets["box"]).value
