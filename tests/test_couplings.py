"""Couplings across named channels: their rows, their worst cases, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from worstcase import (BudgetSet, JointSet, MoveTogether, PeriodGrid, SetDefinitionError, SumLimit, coupled,
                       maximize_lp)

GRID = PeriodGrid(0.0, 0.4, 0.1)  # 4 periods
NAMES = ("pv1", "pv2", "load")


def _channels(half=0.5):
    return [BudgetSet(nm, GRID, 0.0, -half, half) for nm in NAMES]


def test_sum_limit_rows_per_period_and_total():
    A, b = SumLimit(("pv1", "load"), lower=-0.2, upper=0.3).rows(NAMES, 4)
    # Upper rows first: x_pv1,t + x_load,t ≤ 0.3 at each t, then −(…) ≤ 0.2.
    expect = np.zeros((4, 12))
    for t in range(4):
        expect[t, [t, 8 + t]] = 1.0
    np.testing.assert_array_equal(A, np.vstack([expect, -expect]))
    np.testing.assert_array_equal(b, [0.3] * 4 + [0.2] * 4)
    A, b = SumLimit(NAMES, upper=1.0, per_period=False).rows(NAMES, 4)
    np.testing.assert_array_equal(A, np.ones((1, 12)))
    np.testing.assert_array_equal(b, [1.0])


def test_move_together_rows():
    A, b = MoveTogether(("pv2", "pv1"), 0.1).rows(NAMES, 2)
    # pv2 is column block 1, pv1 block 0: x_pv2 − x_pv1 ≤ 0.1 then x_pv1 − x_pv2 ≤ 0.1, per period.
    expect = np.array([[-1, 0, 1, 0, 0, 0], [0, -1, 0, 1, 0, 0], [1, 0, -1, 0, 0, 0], [0, 1, 0, -1, 0, 0]], float)
    np.testing.assert_array_equal(A, expect)
    np.testing.assert_array_equal(b, [0.1] * 4)


def test_coupled_worst_case_closed_forms():
    # max c·x over boxes ±0.5 with |Σ_c x_c,t| ≤ 0.6 per period, every c > 0 (a fractional
    # knapsack per period): from the vertex x = +0.5 (Σ = 1.5) the cheapest channel gives back
    # the excess 0.9, so the value is 0.5 Σ_c c_c,t − 0.9 min_c c_c,t per period.
    c = np.array([[3.0, 1.0, 2.0, 1.0], [2.0, 2.0, 1.0, 3.0], [1.0, 3.0, 3.0, 2.0]])
    joint = coupled(_channels(), [SumLimit(NAMES, -0.6, 0.6)])
    exact = float(np.sum(0.5 * c.sum(axis=0) - 0.9 * c.min(axis=0)))
    res = maximize_lp(joint, c)
    np.testing.assert_allclose(res.value, exact, rtol=1e-7)  # interior-point LP, 1e-8 tolerances
    # Channels moving together within 0: pv1 = pv2, so the pair acts as one channel of gain c1 + c2.
    joint = coupled(_channels(), [MoveTogether(("pv1", "pv2"), 0.0)])
    exact = float(np.sum(0.5 * np.abs(c[0] + c[1]) + 0.5 * np.abs(c[2])))
    np.testing.assert_allclose(maximize_lp(joint, c).value, exact, rtol=1e-7)


def test_coupled_without_couplings_is_the_plain_joint_set():
    joint = coupled(_channels())
    assert joint.A is None and joint.names == NAMES


@pytest.mark.parametrize("make, needle", [
    (lambda: SumLimit(("pv1",)), "give at least one limit"),
    (lambda: SumLimit(("pv1",), lower=1.0, upper=0.0), "lower=1.0 > upper=0.0"),
    (lambda: SumLimit((), upper=1.0), "non-empty sequence"),
    (lambda: SumLimit(("pv1", "pv1"), upper=1.0), "channels[1]='pv1' is a duplicate"),
    (lambda: SumLimit(("pv1",), upper=float("inf")), "upper=inf must be a finite"),
    (lambda: SumLimit(("pv1",), upper=1.0, per_period=1), "per_period=1 must be True or False"),
    (lambda: MoveTogether(("pv1",), 0.1), "at least two channels"),
    (lambda: MoveTogether(("pv1", "pv2"), -0.1), "spread=-0.1 must be a finite number >= 0"),
    (lambda: coupled(_channels(), [SumLimit(("pv1", "pv3"), upper=1.0)]),
     "SumLimit: channel='pv3' is not in the set's channels ['pv1', 'pv2', 'load']; did you mean 'pv2'?"),
    (lambda: coupled(_channels(), ["total <= 1"]), "couplings[0]='total <= 1' must be a Coupling"),
], ids=["no-limit", "lower>upper", "empty", "duplicate", "inf", "per-period-int", "one-channel", "negative-spread",
        "missing-channel", "not-a-coupling"])
def test_bad_couplings(make, needle):
    with pytest.raises(SetDefinitionError) as err:
        make()
    assert needle in str(err.value)


def test_coupled_set_is_a_joint_set_with_named_rows():
    joint = coupled(_channels(), [SumLimit(NAMES, upper=0.6), MoveTogether(("pv1", "pv2"), 0.2)])
    assert isinstance(joint, JointSet)
    assert joint.A.shape == (4 + 2 * 4, 12)
    assert joint.contains(np.zeros(12)) and not joint.contains(np.full(12, 0.3))  # Σ = 0.9 > 0.6


def _band_and_pairs(k, seed, spread=0.15, n=3):
    # Boxes of different, time-varying widths, so that the band's bounds L_t and min hi_t vary.
    rng = np.random.default_rng(seed)
    grid = PeriodGrid(0.0, 0.1 * n, 0.1)
    chans = [BudgetSet(f"pv{i}", grid, 0.0, tuple(-rng.uniform(0.1, 0.5, n)), tuple(rng.uniform(0.1, 0.5, n)))
             for i in range(k)]
    names = tuple(ch.name for ch in chans)
    together = MoveTogether(names, spread)
    band = coupled(chans, [SumLimit(names[:2], upper=0.3), together])
    A, b = together.rows(names, n)
    sA, sb = SumLimit(names[:2], upper=0.3).rows(names, n)
    pairs = JointSet(tuple(chans), np.vstack([sA, A]), np.concatenate([sb, b]))
    return band, pairs, rng


@pytest.mark.parametrize("k", [4, 6])
def test_move_together_band_equals_the_pairs(k):
    # The band (2k rows, one auxiliary per period) and the k(k-1) pair rows are the same set:
    # equal LP maxima over random objectives (both Clarabel at 1e-10 tolerances: 1e-7 relative)
    # and equal membership of random points.
    band, pairs, rng = _band_and_pairs(k, seed=k)
    n = band.n_periods
    assert band.n_aux == n and band.A.shape == (n + 2 * k * n, k * n + n)
    assert pairs.A.shape[0] == n + k * (k - 1) * n
    for _ in range(5):
        c = rng.standard_normal(band.size)
        assert maximize_lp(band, c).value == pytest.approx(maximize_lp(pairs, c).value, rel=1e-7, abs=1e-9)
    # The cvxpy constraints (auxiliaries as a variable of their own) give the same maximum.
    import cvxpy as cp

    values = []
    for joint in (band, pairs):
        x = cp.Variable(joint.size)
        problem = cp.Problem(cp.Maximize(c @ x), [con for _, con in joint.constraints(x)])
        problem.solve(solver=cp.CLARABEL)
        values.append(problem.value)
    assert values[0] == pytest.approx(values[1], rel=1e-7)  # Clarabel's default 1e-8 tolerances
    lo, hi = band.deviation_bounds()
    inside = 0
    for _ in range(200):
        # Near the band: a common level per period plus a spread of up to 0.18 (> 0.15).
        x = np.clip(np.tile(rng.uniform(-0.1, 0.1, n), k) + rng.uniform(0.0, 0.18, band.size), lo, hi)
        assert band.contains(x) == pairs.contains(x)
        inside += pairs.contains(x)
    assert 0 < inside < 200  # both answers occur: the test can fail
    scaled = band.scaled(0.5)
    x = np.zeros(band.size)
    x[:n] = 0.6 * band.channels[0].deviation_bounds()[1]  # channel 0 alone: spread 0.6·hi vs 0.075
    assert scaled.contains(0.5 * x) == pairs.scaled(0.5).contains(0.5 * x)


def test_move_together_few_channels_keep_the_pair_rows():
    # k ≤ 3: the pairs (k(k-1) ≤ 2k rows per period) and no auxiliaries.
    joint = coupled(_channels(), [MoveTogether(NAMES, 0.1)])
    assert joint.n_aux == 0 and joint.A.shape == (6 * 4, 12)

