"""The MILP certificate: on tiny problems it proves the maximum that brute force over a grid of
the box (vertices included) finds; lower <= upper on drawn loops and sets; with every limit
inactive both bounds are the linear engine's worst case.

Issue 19 asks that "the MILP value equals brute force over vertices on tiny problems". That
holds only where the maximiser is a vertex: a limited loop's output is piecewise linear but
not convex in the disturbance, so its worst case over a box can lie inside an edge, at a kink
where a limit starts to act. :func:`test_the_worst_case_is_not_always_at_a_vertex` is that
counterexample, with the MILP proving the interior maximum; the brute-force tests compare
against a grid of the box that contains the vertices, and assert a vertex only where the grid
shows one is the maximiser."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers import (DIESEL_LIMITS, Backlash, Deadband, PiecewiseConstant, RateLimit, Saturation, lfc_dobc,
                         lfc_limited_loop, simulate_limited)
from worstcase import BudgetSet, JointSet, PeriodGrid, certify, falsify, objective, worst_case
from worstcase.milp import NO_TIME_LEFT
from worstcase.objectives import ObjectiveNotSupportedError

GRID = PeriodGrid(0.5, 2.0, 0.5)
JOINT = JointSet((BudgetSet("dP_L", GRID, 0.0, -0.2, 0.3),))


def _box_grid(joint: JointSet, points: int) -> np.ndarray:
    """Every point of a ``points``-per-axis grid of the set's box (its vertices among them)."""
    lo, hi = joint.deviation_bounds()
    return lo + np.array(list(itertools.product(np.linspace(0.0, 1.0, points), repeat=lo.size))) * (hi - lo)


def _objective_values(loop, joint: JointSet, xs: np.ndarray, name: str = "peak") -> np.ndarray:
    """The objective (maximised sense, t in (t0, horizon] as certify takes it) of each point, by simulation."""
    lead = np.zeros((len(xs), round(joint.grid.t0 / joint.grid.tau)))
    r = simulate_limited(loop, {"dP_L": PiecewiseConstant(joint.grid.tau, np.hstack([lead, xs]))},
                         joint.grid.horizon, ("df",))
    k0 = round(joint.grid.t0 / loop.dt)
    return np.array([objective(name).reduce(y[k0 + 1:], loop.dt)[0] for y in r["df"]])


def _grid_peaks(loop, joint: JointSet, points: int) -> np.ndarray:
    return _objective_values(loop, joint, _box_grid(joint, points))


@pytest.mark.parametrize("limits", [(Saturation("dP_DG", -0.1, 0.12),), (Deadband("df_gov", 0.3),)],
                         ids=["saturation", "deadband"])
def test_milp_equals_brute_force(limits):
    loop = lfc_limited_loop(limits=limits, dt=0.1)
    cert = certify(loop, JOINT, time_limit=60.0)
    peaks = _grid_peaks(loop, JOINT, 21)  # 21³ points, the 8 vertices among them
    assert cert.status == "worst case" and cert.method == "milp" and cert.n_binaries > 0
    # the proved bound covers every grid point (HiGHS tolerances 1e-9 on a few-Hz peak)
    assert peaks.max() <= cert.upper * (1 + 1e-9) + 1e-9
    # here the maximiser is a vertex (not so in general, see the counterexample below): the certificate's point
    # reaches the grid's best exactly
    assert cert.lower == pytest.approx(peaks.max(), rel=1e-9)
    assert cert.gap <= 0.01


# Integral loop, GRC 0.3 p.u./s, two 0.5 s periods of ΔP_L in [−0.2, 0.3]: the worst peak lies inside an edge.
CEX_LOOP = lfc_limited_loop(limits=(RateLimit("dP_DG", 0.3),), dt=0.1)
CEX_JOINT = JointSet((BudgetSet("dP_L", PeriodGrid(0.5, 1.5, 0.5), 0.0, -0.2, 0.3),))


def test_the_worst_case_is_not_always_at_a_vertex():
    cert = certify(CEX_LOOP, CEX_JOINT, time_limit=60.0, gap_target=1e-6)
    lo, hi = CEX_JOINT.deviation_bounds()
    vertices = _objective_values(CEX_LOOP, CEX_JOINT, _box_grid(CEX_JOINT, 2))
    assert cert.status == "worst case" and cert.gap <= 1e-6
    # the proved maximum beats every vertex by 4.7 % (3.7105 vs 3.5453 Hz): no vertex is the worst case
    assert cert.upper == pytest.approx(3.7105, abs=1e-4) and vertices.max() == pytest.approx(3.5453, abs=1e-4)
    assert cert.lower > 1.04 * vertices.max()
    # ... at a point inside the edge ΔP_L[2] = 0.3 (ΔP_L[1] ≈ −0.139, where the rate limit starts to act)
    x = cert.x[0]
    assert x[1] == pytest.approx(hi[1], abs=1e-9) and lo[0] + 0.05 < x[0] < hi[0] - 0.05
    # brute force, a 101² grid of the box and 20 001 points along that edge: never above the proved bound, and
    # within the edge grid's resolution below it (its steepest slope, 15 Hz/p.u., × its 2.5e-5 p.u. step)
    edge = np.column_stack([np.linspace(lo[0], hi[0], 20_001), np.full(20_001, hi[1])])
    brute = np.concatenate([_objective_values(CEX_LOOP, CEX_JOINT, _box_grid(CEX_JOINT, 101)),
                            _objective_values(CEX_LOOP, CEX_JOINT, edge)])
    assert brute.max() <= cert.upper * (1 + 1e-9)
    assert brute.max() == pytest.approx(cert.upper, abs=4e-4)


@pytest.mark.parametrize("name", ["nadir", "rocof"])
def test_other_objectives_equal_brute_force(name):
    # The nadir depth −min Δf and the RoCoF max |ΔΔf|/dt of the counterexample's loop and set.
    cert = certify(CEX_LOOP, CEX_JOINT, objective=name, time_limit=60.0, gap_target=1e-6)
    brute = _objective_values(CEX_LOOP, CEX_JOINT, _box_grid(CEX_JOINT, 101), name)
    assert cert.status == "worst case" and cert.objective == name and cert.n_binaries > 0
    assert brute.max() <= cert.upper * (1 + 1e-9)
    # the grid's best lies within its resolution below the proved maximum (0.005 p.u. steps × slopes ≤ 15 Hz/p.u.
    # for the nadir; the RoCoF's maximiser is a vertex, on the grid)
    assert cert.lower >= brute.max() * (1 - 1e-9) and cert.upper - brute.max() < 0.1
    # the certificate's point reproduces its value by simulation (exact, on the same samples)
    assert _objective_values(CEX_LOOP, CEX_JOINT, cert.x[0][None, :], name)[0] == pytest.approx(cert.lower, rel=1e-12)


def test_an_incumbent_of_another_objective_is_re_evaluated():
    # A falsification of the peak is a point of the set: its RoCoF, re-simulated, is a valid lower bound.
    fal = falsify(CEX_LOOP, CEX_JOINT, seed=0)
    cert = certify(CEX_LOOP, CEX_JOINT, objective="rocof", incumbent=fal, time_limit=60.0)
    rocof_of_fal = _objective_values(CEX_LOOP, CEX_JOINT, CEX_JOINT.stack(fal.x)[None, :], "rocof")[0]
    assert rocof_of_fal <= cert.lower <= cert.upper and cert.warm_start


@pytest.mark.parametrize("name, message", [("ISE", "objective='ISE' is an energy objective"),
                                           ("iae", "objective='iae' is an energy objective"),
                                           ("functional", "objective='functional' is not a peak-type")])
def test_objectives_it_cannot_bound_are_named(name, message):
    with pytest.raises(ObjectiveNotSupportedError, match=message):
        certify(CEX_LOOP, CEX_JOINT, objective=name)


@pytest.mark.parametrize("name", ["peak", "nadir", "rocof"])
@pytest.mark.parametrize("dobc", [None, lfc_dobc()], ids=["Integral", "DOBC"])
def test_inactive_limits_are_the_linear_worst_case(dobc, name):
    wide = (Saturation("u", -math.inf, math.inf), RateLimit("dP_DG", math.inf), Deadband("df_gov", 0.0))
    loop = lfc_limited_loop(dobc=dobc, limits=wide, dt=0.02)
    joint = JointSet((BudgetSet("dP_L", PeriodGrid(1.0, 6.0, 0.1), 0.333, -0.1, 0.4),
                      BudgetSet("dP_pv", PeriodGrid(1.0, 6.0, 0.1), 0.165, -0.3, 0.2)))
    cert = certify(loop, joint, objective=name)
    wc = worst_case(loop.linear, joint, name, "df")
    value = objective(name).sign * wc.value  # the certificate bounds the maximised quantity (nadir: its depth)
    assert cert.method == "linear" and cert.status == "worst case" and value > 0
    assert cert.lower == pytest.approx(value, rel=1e-9) and cert.upper == pytest.approx(value, rel=1e-9)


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


def test_a_time_limit_spent_on_the_build_leaves_the_a_priori_bound():
    # The limit covers bounds, build and solve; with none left HiGHS is not run and the proved ℓ1 ceiling of the
    # objective is the bound: above the proved worst peak 3.7105 Hz (the counterexample's), so never below it.
    cert = certify(CEX_LOOP, CEX_JOINT, time_limit=1e-9)
    assert cert.solver_status == NO_TIME_LEFT and not cert.warm_start
    assert cert.upper > 3.7105 >= cert.lower and cert.status == "lower bound only"


def test_an_open_gap_is_a_lower_bound_only_at_the_time_limit():
    # The Integral loop with the diesel unit's limits over 2 s of the Table 3 box: 136 binaries the solver does not
    # close within 120 s (measured: 6.22–17.85 Hz, gap 65 %), so at 2 s the gap is open and the certificate must not
    # claim a worst case.
    grid = PeriodGrid(1.0, 3.0, 0.1)
    joint = JointSet((BudgetSet("dP_pv", grid, 0.165, 0.099, 0.231, 0.6, 1.4, initial=0.165),
                      BudgetSet("dP_L", grid, 0.333, 0.1998, 0.4662, 0.6, 1.4, initial=0.333)))
    loop = lfc_limited_loop(limits=DIESEL_LIMITS, dt=0.1)
    cert = certify(loop, joint, time_limit=2.0)
    assert cert.solver_status == "Time limit reached" and cert.gap > 0.01 and cert.status == "lower bound only"
    assert joint.contains(joint.stack(cert.x)) and cert.lower < cert.upper
