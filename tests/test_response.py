"""Toeplitz pulse responses: every operation against the dense matrix built column by column
from simulated unit pulses (an independent second method)."""

import numpy as np
import pytest

from controllers import lfc_dobc, lfc_loop, simulate
from worstcase import BudgetSet, JointSet, PeriodGrid, pulse_response, to_inputs

DT = 0.01  # coarse: the algebra is the same at dt = 1 ms


@pytest.fixture(scope="module")
def loop():
    return lfc_loop(dobc=lfc_dobc(), dt=DT)


def _joint(grid):
    f = np.linspace(0.1, 0.3, grid.n_periods)
    return JointSet((BudgetSet("dP_pv", grid, 0.165, 0.1, 0.25),
                     BudgetSet("dP_L", grid, list(f), list(0.5 * f), list(1.7 * f))))


def _dense(loop, joint, horizon):
    # Column (c, i): simulate a unit deviation on period i of channel c alone.
    k0 = round(joint.grid.t0 / DT)
    cols = []
    for j in range(joint.size):
        e = np.zeros(joint.size)
        e[j] = 1.0
        cols.append(simulate(loop, to_inputs(joint, e), horizon, ("df",))["df"][0, k0 + 1:])
    return np.array(cols).T


CASES = [(PeriodGrid(1.0, 3.0, 0.1), 3.0), (PeriodGrid(1.0, 2.0, 0.1), 4.0), (PeriodGrid(0.0, 1.0, 0.01), 1.5)]


@pytest.mark.parametrize("grid,horizon", CASES, ids=["grid", "beyond", "tau=dt"])
def test_operations_match_dense_matrix(loop, grid, horizon):
    joint = _joint(grid)
    pr = pulse_response(loop, joint, horizon=horizon)
    M = _dense(loop, joint, horizon)
    scale = np.max(np.abs(M))
    # Rows: the same LTI system two ways, round-off only (1e-12 of the largest entry).
    np.testing.assert_allclose(pr.matrix, M, rtol=0, atol=1e-12 * scale)
    rng = np.random.default_rng(7)
    x = rng.normal(size=joint.size)
    w = rng.normal(size=pr.n_rows)
    np.testing.assert_allclose(pr.apply(x), M @ x, rtol=0, atol=1e-11 * scale * np.sum(np.abs(x)))
    np.testing.assert_allclose(pr.rmatvec(w), M.T @ w, rtol=0, atol=1e-11 * scale * np.sum(np.abs(w)))
    n = grid.n_periods
    lo, hi = joint.deviation_bounds()
    for c in range(2):
        Mc = M[:, c * n:(c + 1) * n]
        l, h = lo[c * n:(c + 1) * n], hi[c * n:(c + 1) * n]
        center, spread, err = pr.center_and_spread(l, h, c)
        tol = 1e-11 * scale * np.sum(h - l) + err
        np.testing.assert_allclose(center, Mc @ ((l + h) / 2), rtol=0, atol=tol)
        np.testing.assert_allclose(spread, np.abs(Mc) @ ((h - l) / 2), rtol=0, atol=tol)
        tails = np.cumsum(Mc[:, ::-1], axis=1)[:, ::-1]  # Σ_{t ≥ s} r_t: increments form
        phi = rng.normal(size=n)
        lin, total, peak, e = pr.step_terms(c, phi)
        np.testing.assert_allclose(lin, tails @ phi, rtol=0, atol=1e-10 * scale * n + e)
        np.testing.assert_allclose(total, np.abs(tails).sum(axis=1), rtol=0, atol=1e-10 * scale * n + e)
        np.testing.assert_allclose(peak, np.abs(tails).max(axis=1), rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(pr.derivative(DT).matrix, np.diff(M, axis=0) / DT, rtol=0, atol=1e-9 * scale / DT)


def test_constant_and_varying_weights_agree(loop):
    # Constant half-widths use the cumulative-sum path, varying ones the FFT: same spread.
    grid = PeriodGrid(1.0, 3.0, 0.1)
    joint = _joint(grid)
    pr = pulse_response(loop, joint)
    n = grid.n_periods
    lo = -0.1 * np.ones(n)
    hi = 0.1 * np.ones(n)
    hi_var = hi.copy()
    hi_var[-1] += 1e-3  # one period wider: FFT path
    a = pr.center_and_spread(lo, hi, 0)[1]
    b = pr.center_and_spread(lo, hi_var, 0)[1]
    last = np.abs(pr.matrix[:, n - 1]) * 0.5e-3
    np.testing.assert_allclose(b - a, last, rtol=0, atol=1e-12)


def test_memory_is_kernels_only(loop):
    # O(samples + periods): the cached object holds step responses, no (samples × periods) matrix.
    grid = PeriodGrid(1.0, 20.0, 0.01)
    pr = pulse_response(loop, _joint(grid))
    assert pr.kernels.shape == (2, round(19.0 / DT) + 1)
    assert pr.shape == (1900, 2 * 1900)


@pytest.mark.parametrize("n_kernel, period", [(10, 3), (5, 5), (3, 5)])
def test_abs_pulse_is_the_step_minus_its_shift(n_kernel, period):
    # |g(j) − g(j − p)| with g = 0 before the step, against the shifted copy written out.
    from worstcase.response import PulseResponse

    g = np.random.default_rng(n_kernel).normal(size=(1, n_kernel))
    pr = PulseResponse(np.arange(n_kernel) * 1.0, g, 1, 0, period, 2, "y")
    shifted = np.concatenate([np.zeros(min(period, n_kernel)), g[0, :max(n_kernel - period, 0)]])
    np.testing.assert_array_equal(pr.abs_pulse(0), np.abs(g[0] - shifted))  # same subtractions: exact


def test_many_channels_rows_match_simulated_pulses():
    # 12 inputs exceed the 10-sample block of a 0.1 s period at dt = 0.01 s, so the step
    # responses come from the output side (C A^k rows); the rows must still be the simulated
    # unit pulses, to round-off of the 1-norm of the kernels (1e-12 absolute here).
    import control as ct
    from controllers import ClosedLoop

    rng = np.random.default_rng(12)
    A = -np.diag(rng.uniform(0.5, 3.0, 6)) + 0.3 * rng.standard_normal((6, 6))
    names = [f"w{i}" for i in range(12)]
    sys_ = ct.ss(A, rng.standard_normal((6, 12)), rng.standard_normal((1, 6)), 0.0, inputs=names, outputs=["df"])
    many = ClosedLoop("many", sys_, DT)
    assert many.stable
    grid = PeriodGrid(0.5, 1.5, 0.1)
    joint = JointSet(tuple(BudgetSet(nm, grid, 0.0, -1.0, 1.0) for nm in names))
    pr = pulse_response(many, joint, "df")
    np.testing.assert_allclose(pr.matrix, _dense(many, joint, 1.5), rtol=0, atol=1e-12)
