"""Tests for worstcase.linear: closed forms, LP, certified bounds, properties."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import worstcase.linear as linear_mod
from worstcase.linear import (
    LinearMaximizer,
    SolverError,
    maximize_closed_form,
    maximize_lp,
    upper_bound_box,
)
from worstcase.sets import BudgetSet, InfeasibleSetError, JointSet, PeriodGrid

GRID = PeriodGrid(0.0, 2.0, 0.5)  # 4 periods, exact in binary
PAPER_GRID = PeriodGrid(1.0, 20.0, 0.1)  # REPRODUCTION.md: 0.1 s periods from 1 s to 20 s

# LP vs exact: Clarabel stops at ~1e-8 relative gap/feasibility; 1e-6 of the problem scale
# leaves two decades of margin without hiding a wrong formulation (errors there are O(1)).
LP_RTOL = 1e-6
# Clarabel's default absolute gap tolerance (tol_gap_abs); dominates when the scale is tiny.
LP_ATOL = 1e-8
# Closed-form values are sums of exact products: only rounding, ~1e-15 of the scale.
EXACT_RTOL = 1e-12

SETTINGS = settings(max_examples=50, deadline=None)


def _lp_tol(scale: float) -> float:
    """Allowed LP error: relative to the problem scale plus the solver's absolute floor."""
    return LP_RTOL * scale + LP_ATOL


def _scale(joint: JointSet, c: np.ndarray) -> float:
    """Problem scale ``sum |c_i| max(|lo_i|, |hi_i|)``: the size of any attainable c . x."""
    lo, hi = joint.deviation_bounds()
    c = np.concatenate([np.ravel(ci) for ci in c]) if isinstance(c, (list, tuple)) else np.ravel(c)
    return float(np.sum(np.abs(c) * np.maximum(np.abs(lo), np.abs(hi))))


def test_all_names_exist():
    for name in linear_mod.__all__:
        assert hasattr(linear_mod, name), name


# --------------------------------------------------------------------------- strategies

coef = st.floats(-10.0, 10.0).map(lambda v: round(v, 3))  # rounding gives exact zeros and ties


@st.composite
def box_budget_joint(draw, max_channels: int = 2, max_periods: int = 8):
    """A feasible joint set of box + budget channels (no ramp, TV or coupling)."""
    n = draw(st.integers(1, max_periods))
    grid = PeriodGrid(0.0, 0.5 * n, 0.5)
    channels = []
    for k in range(draw(st.integers(1, max_channels))):
        f = np.array(draw(st.lists(st.floats(0.05, 1.0), min_size=n, max_size=n)))
        down = np.array(draw(st.lists(st.floats(0.0, 0.6), min_size=n, max_size=n)))
        up = np.array(draw(st.lists(st.floats(0.0, 0.6), min_size=n, max_size=n)))
        p_min, p_max = f * (1.0 - down), f * (1.0 + up)
        zl = draw(st.one_of(st.none(), st.floats(0.5, 1.3)))
        zu = draw(st.one_of(st.none(), st.floats(0.7, 1.6)))
        if zl is not None and zu is not None and zl > zu:
            zl, zu = zu, zl
        s = f.sum()
        # Keep only non-empty sets (the box must reach the budget band).
        assume(zl is None or p_max.sum() >= zl * s * (1 + 1e-9))
        assume(zu is None or p_min.sum() <= zu * s * (1 - 1e-9))
        channels.append(BudgetSet(f"ch{k}", grid, tuple(f), tuple(p_min), tuple(p_max), zl, zu))
    return JointSet(tuple(channels))


@st.composite
def dynamic_joint(draw):
    """A set with ramp and/or TV limits containing x = 0 (constant forecast, initial = forecast)."""
    n = draw(st.integers(2, 8))
    grid = PeriodGrid(0.0, 0.5 * n, 0.5)
    f = draw(st.floats(0.1, 1.0))
    lo = draw(st.floats(0.05, 0.5)) * f
    hi = draw(st.floats(0.05, 0.5)) * f
    zl = 1.0 - draw(st.floats(0.01, 0.4))
    zu = 1.0 + draw(st.floats(0.01, 0.4))
    ramp = draw(st.one_of(st.none(), st.floats(0.01, 0.5)))
    tv = draw(st.one_of(st.none(), st.floats(0.01, 0.5)))
    assume(ramp is not None or tv is not None)
    ch = BudgetSet("dP_pv", grid, f, f - lo, f + hi, zl, zu, ramp=ramp, total_variation=tv)
    return JointSet((ch,))


def _coefs(draw_fn, joint: JointSet) -> np.ndarray:
    return np.array(draw_fn(st.lists(coef, min_size=joint.size, max_size=joint.size)))


# --------------------------------------------------------------------------- closed forms


@SETTINGS
@given(data=st.data())
def test_pure_box_is_the_l1_solution(data):
    n = data.draw(st.integers(1, 10))
    grid = PeriodGrid(0.0, 0.5 * n, 0.5)
    lo = -np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    hi = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    joint = JointSet((BudgetSet("dP_pv", grid, 0.0, tuple(lo), tuple(hi)),))
    c = _coefs(data.draw, joint)
    expected = math.fsum(np.maximum(c * lo, c * hi).tolist())
    scale = _scale(joint, c)
    cf = maximize_closed_form(joint, c)
    assert_allclose(cf.value, expected, rtol=0, atol=EXACT_RTOL * scale)
    lp = maximize_lp(joint, c)
    assert_allclose(lp.value, expected, rtol=0, atol=_lp_tol(scale))
    assert upper_bound_box(joint, c) >= expected


@SETTINGS
@given(joint=box_budget_joint(max_channels=1), data=st.data())
def test_single_nonzero_coefficient(joint, data):
    ch = joint.channels[0]
    n = ch.n_periods
    j = data.draw(st.integers(0, n - 1))
    alpha = data.draw(st.sampled_from([-3.0, -0.5, 0.5, 2.0]))
    c = np.zeros(n)
    c[j] = alpha
    lo, hi = ch.deviation_bounds()
    L, U = ch.deviation_sum_bounds()
    # x_j alone must fit the budget with the other coordinates as far out as their box allows.
    others_lo, others_hi = lo.sum() - lo[j], hi.sum() - hi[j]
    a, b = max(lo[j], L - others_hi), min(hi[j], U - others_lo)
    expected = max(alpha * a, alpha * b)
    scale = _scale(joint, c)
    # `expected` goes through sums over all periods: allow their rounding, not just c's scale.
    sums = abs(alpha) * (np.abs(lo).sum() + np.abs(hi).sum() + ch.forecast_array.sum())
    assert_allclose(maximize_closed_form(joint, c).value, expected, rtol=0, atol=EXACT_RTOL * sums)
    assert_allclose(maximize_lp(joint, c).value, expected, rtol=0, atol=_lp_tol(scale))


@SETTINGS
@given(joint=box_budget_joint(), data=st.data())
def test_lp_agrees_with_closed_form_and_bounds_are_certified(joint, data):
    c = _coefs(data.draw, joint)
    scale = _scale(joint, c)
    cf = maximize_closed_form(joint, c)
    lp = maximize_lp(joint, c)
    assert joint.contains(cf.x, tol=1e-12)  # exact construction: rounding only
    assert joint.contains(lp.x, tol=1e-7)  # interior-point iterate: ~1e-8 feasibility
    assert_allclose(lp.value, cf.value, rtol=0, atol=_lp_tol(scale))
    # Certified bounds are rigorous: no tolerance against the exact optimum.
    assert cf.bound >= cf.value
    assert lp.bound >= cf.value
    # ... and tight: within 1e-6 of the scale (LP) and of rounding (closed form).
    assert cf.bound - cf.value <= EXACT_RTOL * scale
    assert lp.bound - lp.value <= _lp_tol(scale)
    assert lp.bound >= lp.value - _lp_tol(scale)  # lp.x may sit 1e-8 outside the budget
    assert upper_bound_box(joint, c) >= cf.value
    assert lp.method == "lp" and cf.method == "closed_form"
    # Boxes ~1e-9 wide (no room for an interior point) may end inaccurate; the checks above
    # hold regardless, which is the point of certifying the bound independently.
    assert lp.status in ("optimal", "optimal_inaccurate")


@SETTINGS
@given(joint=box_budget_joint(), data=st.data())
def test_points_of_the_set_never_exceed_the_worst_case(joint, data):
    c = _coefs(data.draw, joint)
    lp = maximize_lp(joint, c)
    # Vertices: exact maximisers of random directions; then a random convex combination.
    vertices = [maximize_closed_form(joint, _coefs(data.draw, joint)).stacked for _ in range(4)]
    w = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4))) + 1e-3
    w /= w.sum()
    mix = sum(wk * v for wk, v in zip(w, vertices))
    scale = _scale(joint, c)
    for point in vertices + [mix]:
        assert joint.contains(point, tol=1e-12)  # convexity; rounding of the combination only
        # Against the certified bound: only the rounding of c . point (1e-12 of the scale).
        assert float(c @ point) <= lp.bound + EXACT_RTOL * scale
        # Against the LP value: the LP optimum is within its 1e-6 tolerance of the maximum.
        assert float(c @ point) <= lp.value + _lp_tol(scale)


@SETTINGS
@given(joint=box_budget_joint(), k=st.floats(0.1, 5.0), data=st.data())
def test_scaling_the_set_scales_the_worst_case(joint, k, data):
    c = _coefs(data.draw, joint)
    base = maximize_closed_form(joint, c).value
    scaled = maximize_closed_form(joint.scaled(k), c).value
    # Rounding only: the scaled set stores absolute powers P_f + k x, so its deviations carry
    # rounding relative to |P_f|, not to |x|.
    f = np.concatenate([ch.forecast_array for ch in joint.channels])
    power_scale = float(np.sum(np.abs(c) * (np.abs(f) + 1.0)))
    assert_allclose(scaled, k * base, rtol=0, atol=EXACT_RTOL * power_scale * (1.0 + k))


def test_closed_form_paper_set_is_bang_bang():
    # Box = budget bounds (REPRODUCTION.md): the budget is implied by the box, so the worst
    # case is the box vertex picked by the sign of c.
    pv = BudgetSet.paper("dP_pv", PAPER_GRID, 0.16, 0.6, 1.4)
    load = BudgetSet.paper("dP_L", PAPER_GRID, 0.33, 0.7, 1.3)
    joint = JointSet((pv, load))
    c = np.sin(np.linspace(0.0, 12.0, joint.size))
    lo, hi = joint.deviation_bounds()
    cf = maximize_closed_form(joint, c)
    assert np.array_equal(cf.stacked, np.where(c >= 0, hi, lo))
    lp = LinearMaximizer(joint).solve([c[:190], c[190:]])
    assert_allclose(lp.value, cf.value, rtol=0, atol=_lp_tol(_scale(joint, c)))


# --------------------------------------------------------------------------- LP with dynamics


@SETTINGS
@given(joint=dynamic_joint(), data=st.data())
def test_lp_dynamic_sets_bound_and_points(joint, data):
    ch = joint.channels[0]
    c = _coefs(data.draw, joint)
    scale = _scale(joint, c)
    lp = maximize_lp(joint, c)
    assert joint.contains(lp.x, tol=1e-7)  # interior-point iterate: ~1e-8 feasibility
    assert lp.bound >= lp.value - _lp_tol(scale) and lp.bound - lp.value <= _lp_tol(scale)
    assert upper_bound_box(joint, c) >= lp.bound  # the LP bound is capped by the box bound
    # Constructed points: bounded steps, shrunk toward x = 0 (which is in the set) until
    # box and budget hold; shrinking keeps ramp and TV since both are norms of Dx.
    u = np.array(data.draw(st.lists(coef, min_size=ch.n_periods, max_size=ch.n_periods))) / 10.0
    if ch.ramp is not None:
        u = u * ch.ramp_step
    if ch.total_variation is not None and np.abs(u).sum() > ch.total_variation:
        u = u * (ch.total_variation / np.abs(u).sum())
    x = np.cumsum(u)
    lo, hi = ch.deviation_bounds()
    lam = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):  # x_t = 0 entries are masked out
        lam = min(lam, np.min(np.where(x > 0, hi / x, np.inf)), np.min(np.where(x < 0, lo / x, np.inf)))
    L, U = ch.deviation_sum_bounds()
    sx = x.sum()
    if sx > 0:
        lam = min(lam, U / sx)
    elif sx < 0:
        lam = min(lam, L / sx)
    point = lam * x
    assert ch.contains(point, tol=1e-12)
    assert float(c @ point) <= lp.bound + EXACT_RTOL * scale
    # LP vertices of random directions and their mixture stay below the worst case too.
    others = [maximize_lp(joint, _coefs(data.draw, joint)).stacked for _ in range(2)]
    mix = 0.5 * (others[0] + others[1])
    assert joint.contains(mix, tol=1e-7)
    assert float(c @ mix) <= lp.bound + _lp_tol(scale)  # mix may sit 1e-8 outside the set


@SETTINGS
@given(k=st.floats(0.2, 4.0), data=st.data())
def test_scaling_dynamic_set_scales_lp_value(k, data):
    ch = BudgetSet("dP_L", GRID, 0.5, 0.3, 0.8, 0.8, 1.2, ramp=0.3, total_variation=0.4, initial=0.45)
    joint = JointSet((ch,))
    c = _coefs(data.draw, joint)
    scale = _scale(joint, c)
    base = maximize_lp(joint, c).value
    scaled = maximize_lp(joint.scaled(k), c).value
    assert_allclose(scaled, k * base, rtol=0, atol=_lp_tol(k * scale))


def test_lp_matches_direct_cvxpy_model_with_coupling():
    # The matrix form and JointSet.constraints() are two encodings of the same set.
    pv = BudgetSet("dP_pv", GRID, (0.2, 0.25, 0.3, 0.3), 0.05, 0.4, 0.7, 1.2, ramp=0.2, initial=0.15)
    load = BudgetSet("dP_L", GRID, 0.5, 0.3, 0.8, 0.8, 1.3, total_variation=0.3)
    A = np.hstack([np.eye(4), -np.eye(4)])  # x_pv - x_L <= 0.1 per period
    joint = JointSet((pv, load), A=A, b=np.full(4, 0.1))
    c = np.array([1.0, -2.0, 3.0, 0.5, 2.0, 1.0, -1.0, 0.25])
    x = cp.Variable(joint.size)
    ref = cp.Problem(cp.Maximize(c @ x), [con for _, con in joint.constraints(x)])
    ref.solve(solver=cp.CLARABEL)
    lp = maximize_lp(joint, c)
    scale = _scale(joint, c)
    assert_allclose(lp.value, ref.value, rtol=0, atol=_lp_tol(scale))
    assert lp.bound >= ref.value - _lp_tol(scale)
    assert joint.contains(lp.x, tol=1e-7)


def test_maximizer_reuse_matches_fresh_solves():
    load = BudgetSet.paper("dP_L", PAPER_GRID, 0.33, 0.7, 1.3, ramp=0.5, total_variation=1.0)
    pv = BudgetSet.paper("dP_pv", PAPER_GRID, 0.16, 0.6, 1.4)
    joint = JointSet((pv, load))
    lm = LinearMaximizer(joint)
    rng = np.random.default_rng(1)
    for _ in range(3):
        c = rng.normal(size=joint.size)
        again, fresh = lm.solve(c), maximize_lp(joint, c)
        # Same LP, same solver: values agree to the solver tolerance.
        assert_allclose(again.value, fresh.value, rtol=0, atol=_lp_tol(_scale(joint, c)))
        assert again.bound >= again.value - _lp_tol(_scale(joint, c))
        assert again.solve_time > 0.0


def test_fixed_variables_are_presolved():
    # A channel pinned to its forecast (p_min = p_max) and a zero ramp leave no interior;
    # the maximizer substitutes them and must still solve to optimality.
    pinned = BudgetSet("dP_pv", GRID, 0.2, 0.2, 0.2, 1.0, 1.0, ramp=0.0)
    load = BudgetSet("dP_L", GRID, 0.5, 0.3, 0.8, 0.8, 1.2, total_variation=0.3)
    joint = JointSet((pinned, load))
    c = np.array([5.0, -1.0, 2.0, 3.0, 1.0, -2.0, 0.5, 1.5])
    lp = maximize_lp(joint, c)
    assert lp.status == "optimal"
    assert np.array_equal(lp.x[0], np.zeros(4))
    assert lp.dual.shape == (joint.inequality_form().G.shape[0],)  # full row order kept
    alone = maximize_lp(JointSet((load,)), c[4:])
    scale = _scale(joint, c)
    assert_allclose(lp.value, alone.value, rtol=0, atol=_lp_tol(scale))
    assert lp.bound >= lp.value - _lp_tol(scale) and lp.bound - lp.value <= _lp_tol(scale)
    # Every variable fixed: no LP at all, the single point is the answer.
    point = maximize_lp(JointSet((pinned,)), c[:4])
    assert point.value == 0.0 and point.bound >= 0.0 and point.status == "optimal"


# --------------------------------------------------------------------------- errors


CLOSED_FORM_REJECTS = [
    pytest.param(dict(ramp=0.1), "dP_pv: ramp=0.1", id="ramp"),
    pytest.param(dict(total_variation=0.5), "dP_pv: total_variation=0.5", id="tv"),
]


@pytest.mark.parametrize(("kwargs", "text"), CLOSED_FORM_REJECTS)
def test_closed_form_rejects_dynamics(kwargs, text):
    ch = BudgetSet("dP_pv", GRID, 1.0, 0.5, 1.5, 0.9, 1.1, **kwargs)
    with pytest.raises(ValueError, match=text):
        maximize_closed_form(JointSet((ch,)), np.ones(4))


def test_closed_form_rejects_coupling():
    ch = BudgetSet("dP_pv", GRID, 1.0, 0.5, 1.5, 0.9, 1.1)
    joint = JointSet((ch,), A=np.ones((1, 4)), b=np.ones(1))
    with pytest.raises(ValueError, match=r"joint: linear \(A.shape=\(1, 4\)\)"):
        maximize_closed_form(joint, np.ones(4))


def test_infeasible_set_raises_named_error_from_both_methods():
    boxy = BudgetSet("dP_pv", GRID, 1.0, 0.5, 1.0, 1.05, 1.1)
    with pytest.raises(InfeasibleSetError, match="dP_pv: box vs budget_lower"):
        maximize_closed_form(JointSet((boxy,)), np.ones(4))
    tv = BudgetSet("dP_pv", GRID, 1.0, 0.5, 2.0, 1.2, 1.3, total_variation=0.05)
    with pytest.raises(InfeasibleSetError, match="dP_pv: budget_lower vs total_variation"):
        maximize_lp(JointSet((tv,)), np.ones(4))


BAD_COEFFICIENTS = [
    pytest.param(np.ones(7), r"shape=\(7,\)", id="too-short"),
    pytest.param(np.ones((2, 3)), r"shape=\(2, 3\)", id="wrong-2d"),
    pytest.param([np.ones(4), np.ones(3)], r"c=", id="ragged"),
    pytest.param(np.r_[np.ones(7), np.nan], r"indices=\[7\]", id="nan"),
]


@pytest.mark.parametrize(("c", "text"), BAD_COEFFICIENTS)
def test_bad_coefficients(c, text):
    joint = JointSet(
        (BudgetSet("dP_pv", GRID, 1.0, 0.5, 1.5), BudgetSet("dP_L", GRID, 1.0, 0.5, 1.5))
    )
    for fn in (maximize_lp, maximize_closed_form, upper_bound_box):
        with pytest.raises(ValueError, match=text):
            fn(joint, c)


def test_solver_error_names_solver_and_status():
    joint = JointSet((BudgetSet("dP_pv", GRID, 1.0, 0.5, 1.5),))
    lm = LinearMaximizer(joint)

    class _Stalled:
        """Stands in for the cvxpy problem: returns a status the maximizer must reject."""

        status = "user_limit"

        def solve(self, **kwargs):
            return None

    lm._problem = _Stalled()
    with pytest.raises(SolverError, match=r"solver='CLARABEL' status='user_limit'"):
        lm.solve(np.ones(4))


def test_highs_and_clarabel_agree_and_certify():
    # The same LP through both backends: values agree to Clarabel's tolerances, both bounds certify.
    pv = BudgetSet.paper("dP_pv", PAPER_GRID, 0.16, 0.6, 1.4, ramp=0.05)
    load = BudgetSet.paper("dP_L", PAPER_GRID, 0.33, 0.7, 1.3, total_variation=0.2)
    joint = JointSet((pv, load))
    c = np.sin(np.linspace(0.0, 12.0, joint.size))
    hs = LinearMaximizer(joint, "HIGHS").solve(c)
    cl = LinearMaximizer(joint).solve(c)
    assert hs.solver == "HIGHS" and cl.solver == "CLARABEL"
    assert_allclose(hs.value, cl.value, rtol=0, atol=_lp_tol(_scale(joint, c)))
    assert hs.value <= hs.bound <= hs.value + _lp_tol(_scale(joint, c))
    assert joint.contains(hs.x, tol=1e-7)  # simplex vertex within HiGHS's 1e-7 feasibility tolerance
    with pytest.raises(ValueError, match="solver='GLPK'"):
        LinearMaximizer(joint, "GLPK")


def test_highs_stalled_warm_solve_is_solved_again():
    # A warm solve that ends "unknown" (seen at 1e-10 tolerances) is re-solved from scratch:
    # the result is the same LP maximum as an undisturbed solve (simplex vertex, 1e-9 relative).
    import highspy

    joint = JointSet((BudgetSet.paper("dP_pv", GRID, 0.16, 0.6, 1.4, ramp=0.05),))
    c = np.array([1.0, -2.0, 3.0, 0.5])
    ref = LinearMaximizer(joint, "HIGHS").solve(c)
    lm = LinearMaximizer(joint, "HIGHS")
    real = lm._highs._h
    seen = []

    class Stalling:
        def __getattr__(self, name):
            return getattr(real, name)

        def getModelStatus(self):
            seen.append(1)
            return highspy.HighsModelStatus.kUnknown if len(seen) == 1 else real.getModelStatus()

    lm._highs._h = Stalling()
    res = lm.solve(c)
    assert len(seen) >= 2 and res.status == "optimal"
    assert_allclose(res.value, ref.value, rtol=1e-9)
