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
