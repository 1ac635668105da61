"""The MILP certificate: on tiny problems it proves the maximum that brute force over a grid of
the box (vertices included) finds; lower <= upper on drawn loops and sets; with every limit
inactive both bounds are the linear engine's worst case."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import (Backlash, Deadband, PiecewiseConstant, RateLimit, Saturation, lfc_dobc, lfc_limited_loop,
                         simulate_limited)
from worstcase import BudgetSet, JointSet, PeriodGrid, certify, worst_peak

GRID = PeriodGrid(0.5, 2.0, 0.5)
JOINT = JointSet((BudgetSet("dP_L", GRID, 0.0, -0.2, 0.3),))


def _grid_peaks(loop, joint: JointSet, points: int) -> np.ndarray:
    lo, hi = joint.deviation_bounds()
    xs = lo + np.array(list(itertools.product(np.linspace(0.0, 1.0, points), repeat=lo.size))) * (hi - lo)
    lead = np.zeros((len(xs), round(joint.grid.t0 / joint.grid.tau)))
    r = simulate_limited(loop, {"dP_L": PiecewiseConstant(joint.grid.tau, np.hstack([lead, xs]))},
                         joint.grid.horizon, ("df",))
    return np.max(np.abs(r["df"]), axis=1)


@pytest.mark.parametrize("limits", [(Saturation("dP_DG", -0.1, 0.12),), (Deadband("df_gov", 0.3),)],
                         ids=["saturation", "deadband"])
def test_milp_equals_brute_force(limits):
    loop = lfc_limited_loop(limits=limits, dt=0.1)
    cert = certify(loop, JOINT, time_limit=60.0)
    peaks = _grid_peaks(loop, JOINT, 21)  # 21³ points, the 8 vertices among them
    assert cert.status == "worst case" and cert.method == "milp" and cert.n_binaries > 0
    # the proved bound covers every grid point (HiGHS tolerances 1e-9 on a few-Hz peak)
    assert peaks.max() <= cert.upper * (1 + 1e-9) + 1e-9
    # here the maximiser is a vertex: the certificate's point reaches the grid's best exactly
    assert cert.lower == pytest.approx(peaks.max(), rel=1e-9)
    assert cert.gap <= 0.01


@pytest.mark.parametrize("dobc", [None, lfc_dobc()], ids=["Integral", "DOBC"])
def test_inactive_limits_are_the_linear_worst_case(dobc):
    wide = (Saturation("u", -math.inf, math.inf), RateLimit("dP_DG", math.inf), Deadband("df_gov", 0.0))
    loop = lfc_limited_loop(dobc=dobc, limits=wide, dt=0.02)
    joint = JointSet((BudgetSet("dP_L", PeriodGrid(1.0, 6.0, 0.1), 0.333, -0.1, 0.4),
                      BudgetSet("dP_pv", PeriodGrid(1.0, 6.0, 0.1), 0.165, -0.3, 0.2)))
    cert = certify(loop, joint)
    wc = worst_peak(loop.linear, joint, "df")
    assert cert.method == "linear" and cert.status == "worst case"
    assert cert.lower == pytest.approx(wc.value, rel=1e-9) and cert.upper == pytest.approx(wc.value, rel=1e-9)


ELEMENTS = st.one_of(
    st.builds(lambda a, b: Saturation("dP_DG", -a, b), st.floats(0.02, 0.3), st.floats(0.02, 0.3)),
    st.builds(lambda r: RateLimit("dP_DG", r), st.floats(0.1, 2.0)),
    st.builds(lambda w: Deadband("df_gov", w), st.floats(0.05, 1.0)),
    st.builds(lambda w: Backlash("x_gov", w), st.floats(0.005, 0.05)),
)


@settings(max_examples=6, deadline=None)
# The box holds the forecast 0 (a BudgetSet refuses a forecast outside its box) and is >= 0.05 p.u. wide.
@given(limits=st.lists(ELEMENTS, min_size=1, max_size=2), lo=st.floats(-0.3, -0.025), hi=st.floats(0.025, 0.3),
       dobc=st.booleans())
def test_lower_never_exceeds_upper(limits, lo, hi, dobc):
    loop = lfc_limited_loop(dobc=lfc_dobc() if dobc else None, limits=limits, dt=0.1)
    joint = JointSet((BudgetSet("dP_L", PeriodGrid(0.5, 1.5, 0.5), 0.0, lo, hi),))
    cert = certify(loop, joint, time_limit=3.0)
    assert cert.lower <= cert.upper
    assert (cert.status == "worst case") == (cert.gap <= 0.01)
    assert joint.contains(joint.stack(cert.x))


@pytest.mark.parametrize("kwargs, message", [({"time_limit": 0.0}, "time_limit=0.0 must be > 0"),
                                             ({"gap_target": 1.5}, "gap_target=1.5 must lie in")])
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        certify(lfc_limited_loop(limits=(Deadband("df_gov", 0.1),), dt=0.1), JOINT, **kwargs)


def test_the_certificate_runs_after_another_highs_model_in_the_process():
    # HiGHS keeps one scheduler per process: an LP on the HiGHS backend first used to make the MILP refuse to run
    # (status "Not Set", no dual bound), so the certificate ended "lower bound only" in a full test run only.
    from worstcase import LinearMaximizer

    LinearMaximizer(JOINT, solver="HIGHS").solve([np.ones(JOINT.size)])
    loop = lfc_limited_loop(limits=(Saturation("dP_DG", -0.05, 0.05),), dt=0.1)
    cert = certify(loop, JOINT, time_limit=30.0)
    assert cert.solver_status == "Optimal" and cert.status == "worst case", cert
