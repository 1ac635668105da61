"""Coupled and time-varying sets are solved exactly: brute-force per-sample LPs as the reference.

The reference builds everything independently of the engine: the rows from one simulation per
unit pulse (controllers.simulate), the constraints from the set's parameters written out by
hand, and one HiGHS LP (scipy.optimize.linprog) per sample time and sign. The engine's search
(bound-and-prune, lp_budget=None) must reach the same maximum with a closed gap.
"""

from __future__ import annotations

import control as ct
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from controllers import ClosedLoop, PiecewiseConstant, simulate
from worstcase import BudgetSet, PeriodGrid, worst_peak
from worstcase.couplings import MoveTogether, SumLimit, coupled

HEAVY = settings(deadline=None, max_examples=12, suppress_health_check=[HealthCheck.too_slow])

# Both sides are simplex vertices of the same LP, each accurate to HiGHS's feasibility and
# optimality tolerances (1e-7 by default, relative to the data of order 1): 1e-6 relative with a
# 1e-9 floor for worst cases near zero.
RTOL, ATOL = 1e-6, 1e-9
# The engine is asked to close its certified gap to this (the target).
GAP = 1e-6

DT, TAU, T0, N_PERIODS = 0.05, 0.2, 0.2, 6
NAMES = ("a", "b", "c")


def _loop(seed: int) -> ClosedLoop:
    rng = np.random.default_rng(seed)
    n = 3
    A = -np.diag(rng.uniform(0.5, 4.0, n)) + 0.4 * rng.standard_normal((n, n))
    A -= max(0.0, np.max(np.linalg.eigvals(A).real) + 0.3) * np.eye(n)  # stable, margin 0.3 rad/s
    sys_ = ct.ss(A, rng.standard_normal((n, 3)), rng.standard_normal((2, n)), 0.0, inputs=list(NAMES),
                 outputs=["y0", "y1"])
    return ClosedLoop("random", sys_, DT)


def _rows(loop: ClosedLoop, output: str, horizon: float) -> np.ndarray:
    """(n_samples after t0, 3 · N_PERIODS) by simulating each unit pulse (the last period a step)."""
    lead = round(T0 / TAU)
    cols = []
    for name in NAMES:
        for i in range(N_PERIODS):
            v = np.zeros(lead + N_PERIODS)
            v[lead + i] = 1.0
            if i == N_PERIODS - 1:
                v[lead + i:] = 1.0
            y = simulate(loop, {name: PiecewiseConstant(TAU, v)}, horizon, (output,))[output][0]
            cols.append(y[round(T0 / DT) + 1:])
    return np.array(cols).T


def _reference(rows: np.ndarray, lo: np.ndarray, hi: np.ndarray, A: np.ndarray, b: np.ndarray,
               tv: float | None) -> float:
    """max over rows and signs of max r·x, one linprog (HiGHS) each; x stacked per channel.
    A TV budget on channel "a" adds s ≥ |x_t − x_{t−1}| (x_{−1} = 0), Σ s ≤ tv."""
    nx = rows.shape[1]
    n_s = N_PERIODS if tv is not None else 0
    A_ub, b_ub = [np.hstack([A, np.zeros((A.shape[0], n_s))])], [b]
    if tv is not None:
        D = np.eye(N_PERIODS) - np.eye(N_PERIODS, k=-1)
        Dx = np.hstack([D, np.zeros((N_PERIODS, nx - N_PERIODS))])
        A_ub += [np.hstack([Dx, -np.eye(N_PERIODS)]), np.hstack([-Dx, -np.eye(N_PERIODS)]),
                 np.hstack([np.zeros((1, nx)), np.ones((1, N_PERIODS))])]
        b_ub += [np.zeros(N_PERIODS), np.zeros(N_PERIODS), [tv]]
    bounds = list(zip(lo, hi)) + [(0.0, None)] * n_s
    best = -np.inf
    for r in rows:
        for sign in (1.0, -1.0):
            res = linprog(-sign * np.concatenate([r, np.zeros(n_s)]), np.vstack(A_ub), np.concatenate(b_ub),
                          bounds=bounds, method="highs")
            assert res.status == 0, res.message
            best = max(best, -res.fun)
    return best


@st.composite
def cases(draw):
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    half = rng.uniform(0.05, 0.3, (3, N_PERIODS))  # time-varying boxes
    shift = rng.uniform(-0.5, 0.5, (3, N_PERIODS)) * half
    total = draw(st.floats(0.05, 0.6))
    spread = draw(st.floats(0.0, 0.4))
    tv = draw(st.one_of(st.none(), st.floats(0.05, 0.8)))
    return seed, shift - half, shift + half, total, spread, tv


@HEAVY
@given(cases())
def test_coupled_worst_peak_equals_brute_force_lps(case):
    seed, lo, hi, total, spread, tv = case
    loop = _loop(seed)
    grid = PeriodGrid(T0, T0 + N_PERIODS * TAU, TAU)
    channels = [BudgetSet(nm, grid, 0.0, tuple(lo[c]), tuple(hi[c]),
                          total_variation=tv if (nm == "a" and tv is not None) else None)
                for c, nm in enumerate(NAMES)]
    joint = coupled(channels, [SumLimit(NAMES, -total, total), MoveTogether(("a", "b"), spread)])
    wc = worst_peak(loop, joint, ("y0", "y1"), lp_budget=None, gap_rtol=GAP)
    assert wc.status == "optimal" and wc.solver == "HIGHS"
    assert wc.bound - wc.value <= GAP * abs(wc.value) + ATOL
    # The reference coupling rows, written from the definitions: |Σ x_t| ≤ total, |x_a − x_b| ≤ spread.
    eye, zero = np.eye(N_PERIODS), np.zeros((N_PERIODS, N_PERIODS))
    s = np.hstack([eye, eye, eye])
    d = np.hstack([eye, -eye, zero])
    A = np.vstack([s, -s, d, -d])
    b = np.concatenate([np.full(2 * N_PERIODS, total), np.full(2 * N_PERIODS, spread)])
    ref = max(_reference(_rows(loop, o, grid.horizon), lo.reshape(-1), hi.reshape(-1), A, b, tv)
              for o in ("y0", "y1"))
    np.testing.assert_allclose(wc.value, ref, rtol=RTOL, atol=ATOL)
    assert wc.output == max(wc.by_output, key=lambda r: r[1])[0]
