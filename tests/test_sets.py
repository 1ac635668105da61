"""Tests for worstcase.sets: construction, membership, matrix forms, feasibility."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import worstcase.sets as sets_mod
from worstcase.sets import (
    CHANNEL_GROUPS,
    MAX_PERIODS,
    BudgetSet,
    InfeasibleSetError,
    JointSet,
    PeriodGrid,
    SetDefinitionError,
)

GRID = PeriodGrid(0.0, 2.0, 0.5)  # 4 periods, exact in binary
PAPER_GRID = PeriodGrid(1.0, 20.0, 0.1)  # REPRODUCTION.md: 0.1 s periods from 1 s to 20 s


def _channel(**kw):
    base = dict(name="dP_pv", grid=GRID, forecast=1.0, p_min=0.5, p_max=1.5, zeta_l=0.9, zeta_u=1.1)
    base.update(kw)
    return BudgetSet(**base)


def test_all_names_exist():
    for name in sets_mod.__all__:
        assert hasattr(sets_mod, name), name


# --------------------------------------------------------------------------- bad inputs

PERIOD_GRID_BAD = [
    pytest.param(dict(t0=0.0, horizon=1.0, tau=0.0), "tau", "0.0", id="tau-zero"),
    pytest.param(dict(t0=0.0, horizon=1.0, tau=-0.1), "tau", "-0.1", id="tau-negative"),
    pytest.param(dict(t0=1.0, horizon=1.0, tau=0.1), "horizon", "1.0", id="horizon-equals-t0"),
    pytest.param(dict(t0=2.0, horizon=1.0, tau=0.1), "horizon", "1.0", id="horizon-before-t0"),
    pytest.param(dict(t0=0.0, horizon=1.0, tau=0.3), "tau", "0.3", id="tau-not-divisor"),
    pytest.param(dict(t0=float("nan"), horizon=1.0, tau=0.1), "t0", "nan", id="t0-nan"),
    pytest.param(dict(t0=0.0, horizon=float("inf"), tau=0.1), "horizon", "inf", id="horizon-inf"),
    pytest.param(dict(t0=0.0, horizon=1.0, tau="0.1"), "tau", "'0.1'", id="tau-string"),
    pytest.param(dict(t0=0.0, horizon=1.0, tau=True), "tau", "True", id="tau-bool"),
    pytest.param(dict(t0=-5.0, horizon=1.0, tau=0.1), "t0", "-5.0", id="t0-negative"),
    pytest.param(dict(t0=0.0, horizon=1e12, tau=1.0), "tau", "1.0", id="1e12-periods"),
    pytest.param(dict(t0=0.0, horizon=10.0, tau=5e-7), "tau", "5e-07", id="twice-max-periods"),
]


def test_period_grid_takes_max_periods():
    # The limit itself is admitted (1e-6 s periods over 10 s: 10⁷ periods).
    assert PeriodGrid(0.0, 10.0, 1e-6).n_periods == MAX_PERIODS


@pytest.mark.parametrize(("kwargs", "key", "value"), PERIOD_GRID_BAD)
def test_period_grid_bad_input(kwargs, key, value):
    with pytest.raises(SetDefinitionError) as info:
        PeriodGrid(**kwargs)
    msg = str(info.value)
    assert f"{key}={value}" in msg
    assert "\n" not in msg


def test_period_grid_not_divisor_names_all_three():
    with pytest.raises(SetDefinitionError) as info:
        PeriodGrid(0.0, 1.0, 0.3)
    msg = str(info.value)
    for part in ("tau=0.3", "t0=0.0", "horizon=1.0"):
        assert part in msg


BUDGET_SET_BAD = [
    pytest.param(dict(name=""), "name", "''", id="name-empty"),
    pytest.param(dict(name=3), "name", "3", id="name-not-str"),
    pytest.param(dict(grid=(0.0, 2.0, 0.5)), "grid", "(0.0, 2.0, 0.5)", id="grid-tuple"),
    pytest.param(dict(forecast=float("nan")), "forecast", "nan", id="forecast-nan"),
    pytest.param(dict(forecast="1.0"), "forecast", "'1.0'", id="forecast-string"),
    pytest.param(dict(p_min=(0.5, 0.5, 0.5)), "p_min", "(3,)", id="p_min-wrong-length"),
    pytest.param(dict(p_max=[[1.5] * 4]), "p_max", "(1, 4)", id="p_max-2d"),
    pytest.param(dict(p_max=(1.5, 1.5, float("inf"), 1.5)), "p_max[2]", "inf", id="p_max-inf"),
    pytest.param(dict(p_min=(0.5, 0.5, 1.7, 0.5)), "p_min[2]", "1.7", id="p_min-above-p_max"),
    pytest.param(dict(zeta_l=1.2, zeta_u=1.1), "zeta_l", "1.2", id="zeta_l-above-zeta_u"),
    pytest.param(dict(zeta_u=float("nan")), "zeta_u", "nan", id="zeta_u-nan"),
    pytest.param(dict(ramp=-0.1), "ramp", "-0.1", id="ramp-negative"),
    pytest.param(dict(total_variation=-1.0), "total_variation", "-1.0", id="tv-negative"),
    pytest.param(dict(initial=float("inf")), "initial", "inf", id="initial-inf"),
    pytest.param(dict(forecast=(1.0, 1.0, 2.0, 1.0)), "forecast[2]", "2.0", id="forecast-above-box"),
    pytest.param(dict(forecast=0.1), "forecast[0]", "0.1", id="forecast-below-box"),
    pytest.param(
        dict(forecast=(1.0, -1.0, 1.0, -1.0), p_min=-2.0, p_max=2.0),
        "sum(forecast)",
        "0.0",
        id="budget-with-zero-forecast-sum",
    ),
]


@pytest.mark.parametrize(("kwargs", "key", "value"), BUDGET_SET_BAD)
def test_budget_set_bad_input(kwargs, key, value):
    with pytest.raises(SetDefinitionError) as info:
        _channel(**kwargs)
    msg = str(info.value)
    assert key in msg and value in msg
    assert f"{key}=" in msg or f"{key} has shape={value}" in msg
    assert "\n" not in msg


def _joint_bad_cases():
    pv = _channel()
    load = _channel(name="dP_L")
    other_grid = _channel(name="dP_L", grid=PeriodGrid(0.0, 2.0, 1.0))
    n_x = 2 * GRID.n_periods
    return [
        pytest.param(dict(channels=()), "channels", "()", id="no-channels"),
        pytest.param(dict(channels=(pv, "load")), "channels[1]", "'load'", id="not-a-budget-set"),
        pytest.param(dict(channels=(pv, pv)), "channels[1].name", "'dP_pv'", id="duplicate-name"),
        pytest.param(dict(channels=(pv, other_grid)), "channels[1].grid", "tau=1.0", id="grid-mismatch"),
        pytest.param(dict(channels=(pv, load), A=np.ones((1, n_x))), "b is None", "True", id="A-without-b"),
        pytest.param(
            dict(channels=(pv, load), A=np.ones((1, n_x - 1)), b=np.ones(1)),
            "A.shape",
            f"(1, {n_x - 1})",
            id="A-wrong-columns",
        ),
        pytest.param(
            dict(channels=(pv, load), A=np.ones((2, n_x)), b=np.ones(3)),
            "b.shape",
            "(3,)",
            id="b-wrong-length",
        ),
        pytest.param(
            dict(channels=(pv, load), A=np.full((1, n_x), np.nan), b=np.ones(1)),
            "A=",
            "nan",
            id="A-nan",
        ),
    ]


@pytest.mark.parametrize(("kwargs", "key", "value"), _joint_bad_cases())
def test_joint_set_bad_input(kwargs, key, value):
    with pytest.raises(SetDefinitionError) as info:
        JointSet(**kwargs)
    msg = str(info.value)
    assert key in msg and value in msg
    assert "\n" not in msg


def test_paper_rejects_unknown_keyword_with_closest_name():
    with pytest.raises(TypeError, match=r"rmap=0\.1.*'ramp'"):
        BudgetSet.paper("dP_pv", GRID, 1.0, 0.9, 1.1, rmap=0.1)


# --------------------------------------------------------------------------- construction


def test_period_grid_paper_grid():
    assert PAPER_GRID.n_periods == 190
    # starts are t0 + k tau; 1e-12 [s] covers the rounding of k * 0.1.
    assert_allclose(PAPER_GRID.starts[[0, 1, -1]], [1.0, 1.1, 19.9], rtol=0, atol=1e-12)
    assert_allclose(PAPER_GRID.ends[-1], 20.0, rtol=0, atol=1e-12)


def test_budget_set_normalises_and_is_hashable():
    ch = _channel(forecast=np.float64(1.0))
    assert ch.forecast == (1.0,) * 4 and all(type(v) is float for v in ch.forecast)
    assert ch.initial == 1.0  # defaults to the first period's forecast
    assert hash(ch) == hash(_channel())
    assert ch == _channel()


def test_paper_box_defaults_to_budget_bounds():
    f = (0.1, 0.2, 0.3, 0.4)
    ch = BudgetSet.paper("dP_pv", GRID, f, 0.7, 1.3, ramp=0.2)
    # Exact products of the inputs: 1e-15 [p.u.] is rounding only.
    assert_allclose(ch.p_min_array, 0.7 * np.array(f), rtol=0, atol=1e-15)
    assert_allclose(ch.p_max_array, 1.3 * np.array(f), rtol=0, atol=1e-15)
    assert ch.ramp == 0.2
    lo, hi = ch.deviation_bounds()
    assert_allclose(lo, -0.3 * np.array(f), rtol=0, atol=1e-15)
    assert_allclose(hi, 0.3 * np.array(f), rtol=0, atol=1e-15)


def test_paper_negative_forecast_orders_the_box():
    ch = BudgetSet.paper("dP_L", GRID, -1.0, 0.8, 1.2)
    assert np.all(ch.p_min_array == -1.2) and np.all(ch.p_max_array == -0.8)
    L, U = ch.deviation_sum_bounds()
    # sum P / sum P_f in [0.8, 1.2] with sum P_f = -4: sum x in [-0.8, 0.8]; rounding only.
    assert_allclose([L, U], [-0.8, 0.8], rtol=0, atol=1e-12)


def test_deviation_sum_bounds_one_sided():
    ch = _channel(zeta_l=None, zeta_u=1.05)
    L, U = ch.deviation_sum_bounds()
    assert L == -math.inf
    assert_allclose(U, 0.2, rtol=0, atol=1e-12)  # (1.05 - 1) * 4, rounding only


# --------------------------------------------------------------------------- membership


def test_contains_each_group():
    ch = _channel(ramp=0.4, total_variation=0.5)  # ramp step 0.2 per 0.5 s period
    assert ch.contains(np.zeros(4))
    assert ch.contains(np.array([0.1, 0.1, 0.0, 0.0]))
    assert not ch.contains(np.array([0.6, 0.0, 0.0, 0.0]))  # box
    assert not ch.contains(np.array([0.2, 0.2, 0.2, 0.2]))  # budget_upper (ratio 1.2) and TV ok
    assert not ch.contains(np.array([-0.2, -0.2, -0.2, -0.2]))  # budget_lower
    assert not ch.contains(np.array([0.0, 0.3, 0.0, 0.0]))  # ramp
    assert not ch.contains(np.array([0.2, 0.0, 0.2, 0.0]))  # total variation 0.8 > 0.5
    with pytest.raises(ValueError, match=r"x_deviation.shape=\(3,\)"):
        ch.contains(np.zeros(3))


def test_contains_uses_initial_for_first_increment():
    # P^{-1} = 0.5 and steps of at most 0.2 per period: starting at the forecast 1.0 is a
    # step of 0.5, while P = (0.7, 0.9, 1.0, 1.0) climbs within the limit.
    ch = _channel(ramp=0.4, initial=0.5, zeta_l=0.85)
    assert not ch.contains(np.zeros(4))
    assert ch.contains(np.array([-0.3, -0.1, 0.0, 0.0]))


def test_constraints_agree_with_contains():
    ch = _channel(ramp=0.4, total_variation=0.7)
    x = cp.Variable(4)
    cons = ch.constraints(x)
    assert {g for g, _ in cons} == set(CHANNEL_GROUPS)
    x.value = np.array([0.1, 0.1, 0.0, 0.0])
    assert all(c.value() for _, c in cons) and ch.contains(x.value)
    x.value = np.array([0.0, 0.3, 0.0, 0.0])
    assert {g for g, c in cons if not c.value()} == {"ramp"}
    assert not ch.contains(x.value)


def _ambiguous(member, x) -> bool:
    """Whether ``x`` lies within 1e-9 of a face, where rounding may flip a membership test."""
    return member.contains(x, tol=-1e-9) != member.contains(x, tol=1e-9)


@settings(max_examples=50, deadline=None)
@given(
    k=st.floats(0.1, 5.0),
    steps=st.lists(st.floats(-0.25, 0.25), min_size=4, max_size=4),
)
def test_scaled_membership_equivalence(k, steps):
    ch = _channel(ramp=0.4, total_variation=0.7, initial=0.9)
    # Trajectories built from bounded steps, so that about half of them lie in the set.
    x = (ch.initial - 1.0) + np.cumsum(steps)
    if not _ambiguous(ch, x):
        # Away from faces (1e-9 margin, scaled by k >= 0.1 still far above rounding).
        assert ch.scaled(k).contains(k * x, tol=0.0) is ch.contains(x, tol=0.0)


def test_scaled_rejects_ramp_with_varying_forecast():
    ch = _channel(forecast=(1.0, 1.1, 1.2, 1.3), ramp=0.4)
    with pytest.raises(ValueError, match="constant forecast"):
        ch.scaled(2.0)
    with pytest.raises(ValueError, match=r"k=-1\.0"):
        _channel().scaled(-1.0)


# --------------------------------------------------------------------------- matrix form


@settings(max_examples=50, deadline=None)
@given(x=st.lists(st.floats(-0.3, 0.3), min_size=8, max_size=8))
def test_inequality_form_matches_contains(x):
    pv = _channel(ramp=0.4, total_variation=0.7)
    load = _channel(name="dP_L", forecast=0.5, p_min=0.2, p_max=0.9)
    A = np.concatenate([np.ones(4), -np.ones(4)])[None, :]
    joint = JointSet((pv, load), A=A, b=np.array([0.3]))
    form = joint.inequality_form()
    x = np.array(x)
    # z = [x; s] with s = |increments| of the TV channel (the tightest auxiliary choice).
    z = np.concatenate([x, np.abs(pv.increments(x[:4]))])
    in_form = bool(np.all(form.G @ z <= form.h + 1e-9) and np.all(z >= form.lo - 1e-9) and np.all(z <= form.hi + 1e-9))
    # Same 1e-9 slack on both sides; points within 1e-9 of a face are skipped as ambiguous.
    if not _ambiguous(joint, x):
        assert in_form is joint.contains(x, tol=1e-9)


def test_inequality_form_group_labels():
    joint = JointSet((_channel(ramp=0.4), _channel(name="dP_L", total_variation=1.0)), A=np.ones((1, 8)), b=np.ones(1))
    form = joint.inequality_form()
    labels = [(c, g) for c, g, _ in form.row_groups]
    assert labels == [
        ("dP_pv", "budget_lower"),
        ("dP_pv", "budget_upper"),
        ("dP_pv", "ramp"),
        ("dP_L", "budget_lower"),
        ("dP_L", "budget_upper"),
        ("dP_L", "total_variation"),
        ("joint", "linear"),
    ]
    assert form.n_x == 8 and form.n_z == 12  # 4 TV auxiliaries for dP_L
    assert np.all(np.isfinite(form.lo)) and np.all(np.isfinite(form.hi))


# --------------------------------------------------------------------------- feasibility


def test_paper_set_is_feasible():
    pv = BudgetSet.paper("dP_pv", PAPER_GRID, 0.16, 0.6, 1.4)
    load = BudgetSet.paper("dP_L", PAPER_GRID, 0.33, 0.7, 1.3, ramp=0.5, total_variation=1.0)
    assert JointSet((pv, load)).feasibility() is None


def test_single_point_set_is_feasible():
    # zeta_l = zeta_u = 1 and a box of width 0: the set is {forecast}; zero slack.
    ch = _channel(p_min=1.0, p_max=1.0, zeta_l=1.0, zeta_u=1.0, ramp=0.0, total_variation=0.0)
    assert JointSet((ch,)).feasibility() is None


INFEASIBLE = [
    pytest.param(
        dict(p_max=1.0, zeta_l=1.05, zeta_u=1.1), {"dP_pv: box", "dP_pv: budget_lower"}, id="box-vs-budget_lower"
    ),
    pytest.param(
        dict(p_min=1.0, zeta_l=0.8, zeta_u=0.95), {"dP_pv: box", "dP_pv: budget_upper"}, id="box-vs-budget_upper"
    ),
    pytest.param(
        # From P^{-1} = 0 with steps of 0.05 the power reaches at most 0.05 (t + 1) < 0.9.
        dict(p_min=0.0, p_max=1.1, ramp=0.1, initial=0.0),
        {"dP_pv: ramp", "dP_pv: budget_lower"},
        id="ramp-vs-budget-from-initial",
    ),
    pytest.param(dict(p_min=0.9, ramp=0.1, initial=0.0), {"dP_pv: box", "dP_pv: ramp"}, id="box-vs-ramp-from-initial"),
    pytest.param(
        dict(p_max=2.0, zeta_l=1.2, zeta_u=1.3, total_variation=0.05),
        {"dP_pv: total_variation", "dP_pv: budget_lower"},
        id="tv-vs-budget",
    ),
]


@pytest.mark.parametrize(("kwargs", "groups"), INFEASIBLE)
def test_infeasible_sets_name_the_groups(kwargs, groups):
    joint = JointSet((_channel(**kwargs),))
    with pytest.raises(InfeasibleSetError) as info:
        joint.feasibility()
    assert set(info.value.groups) == groups
    msg = str(info.value)
    assert "\n" not in msg
    for g in groups:
        assert g.split(": ")[1] in msg
    assert "dP_pv: " in msg


def test_box_vs_budget_message_from_precheck():
    joint = JointSet((_channel(p_max=1.0, zeta_l=1.05, zeta_u=1.1),))
    with pytest.raises(InfeasibleSetError, match=r"dP_pv: box vs budget_lower: sum\(p_max - forecast\)=0\.0"):
        joint.precheck()


def test_infeasible_joint_coupling_names_channels_and_linear():
    pv = _channel(zeta_l=None, zeta_u=None)
    load = _channel(name="dP_L", zeta_l=None, zeta_u=None)
    # x_pv + x_L >= 5 per period is impossible with deviations <= 0.5 each.
    A = -np.hstack([np.eye(4), np.eye(4)])
    joint = JointSet((pv, load), A=A, b=np.full(4, -5.0))
    with pytest.raises(InfeasibleSetError) as info:
        joint.feasibility()
    assert set(info.value.groups) == {"dP_pv: box", "dP_L: box", "joint: linear"}
    assert "dP_pv: box vs dP_L: box vs joint: linear" in str(info.value)


def test_derived_values_cached_read_only_and_outside_equality():
    # Bounds are computed once per frozen set and shared: callers must not be able to change
    # them, and a set that has computed them still equals (and hashes like) a fresh twin.
    kw = dict(forecast=(1.0, 2.0, 3.0, 4.0), p_min=0.5, p_max=(2.0, 3.0, 4.0, 5.0), zeta_l=0.9, zeta_u=1.1)
    a, b = BudgetSet("pv", GRID, **kw), BudgetSet("pv", GRID, **kw)
    lo, hi = a.deviation_bounds()
    assert a.deviation_bounds()[0] is lo  # computed once
    assert_allclose(lo, [-0.5, -1.5, -2.5, -3.5], rtol=0, atol=0)  # p_min − forecast, exact in binary
    assert_allclose(hi, [1.0, 1.0, 1.0, 1.0], rtol=0, atol=0)
    # (ζ − 1)·Σ forecast = ∓0.1·10: 0.9 − 1 is not exact in binary, so to a few eps.
    assert_allclose(a.deviation_sum_bounds(), (-1.0, 1.0), rtol=1e-14)
    with pytest.raises(ValueError, match="read-only"):
        lo[0] = 0.0
    assert a == b and hash(a) == hash(b)
    joint = JointSet((a,))
    jlo, _ = joint.deviation_bounds()
    assert joint.deviation_bounds()[0] is jlo and not jlo.flags.writeable
