"""Worst-case engine: closed forms, LP vs closed form, certificates, re-simulation, bad input."""

import numpy as np
import pytest

from controllers import UnstableLoopError, lfc_dobc, lfc_loop, simulate
from plants import APPENDIX_A_LFC
from worstcase import (BudgetSet, JointSet, PeriodGrid, maximize_rows, pulse_response, to_inputs,
                       worst_functional, worst_nadir, worst_peak, worst_rocof)
from worstcase.response import GridMismatchError

# A coarse loop keeps these tests fast; the algebra is the same at dt = 1 ms.
DT = 0.01


@pytest.fixture(scope="module")
def loop():
    return lfc_loop(dobc=lfc_dobc(), dt=DT)


def _box(grid, zl=0.6, zu=1.4, **kw):
    return JointSet((BudgetSet.paper("dP_pv", grid, 0.165, zl, zu, **kw),
                     BudgetSet.paper("dP_L", grid, 0.333, zl, zu)))


def test_pulse_response_matches_simulation(loop):
    # y = R·x must equal simulating x itself: one LTI system, two evaluations (round-off only).
    grid = PeriodGrid(1.0, 4.0, 0.1)
    joint = _box(grid)
    rng = np.random.default_rng(3)
    lo, hi = joint.deviation_bounds()
    x = lo + (hi - lo) * rng.random(joint.size)
    pr = pulse_response(loop, joint)
    y = simulate(loop, to_inputs(joint, x), 4.0, ("df",))["df"][0, 101:]
    np.testing.assert_allclose(pr.matrix @ x, y, atol=1e-12)


def test_single_period_pulse_closed_form(loop):
    # One period, box only: the worst peak is max_t |pulse response(t)| · max(|lo|, |hi|).
    grid = PeriodGrid(1.0, 1.1, 0.1)
    joint = JointSet((BudgetSet("dP_L", grid, 0.3, 0.2, 0.5),))
    wc = worst_peak(loop, joint, horizon=6.0)
    pr = pulse_response(loop, joint, horizon=6.0)
    assert wc.value == pytest.approx(np.max(np.abs(pr.matrix[:, 0])) * 0.2, rel=1e-12)


def test_pure_box_is_l1_norm_of_pulse_response(loop):
    # Box symmetric about the forecast, no binding budget: max_t Σ|R(t, i)|·half-width (ℓ1 solution).
    grid = PeriodGrid(1.0, 5.0, 0.1)
    joint = _box(grid)
    pr = pulse_response(loop, joint)
    hw = (joint.deviation_bounds()[1] - joint.deviation_bounds()[0]) / 2
    expected = np.max(np.abs(pr.matrix) @ hw)
    wc = worst_peak(loop, joint)
    assert wc.value == pytest.approx(expected, rel=1e-12)
    assert wc.bound >= wc.value and wc.bound == pytest.approx(wc.value, rel=1e-9)


@pytest.mark.parametrize("kw", [{}, {"ramp": 0.05}, {"total_variation": 0.1}], ids=["box", "ramp", "tv"])
def test_lp_agrees_with_closed_form_or_bounds(loop, kw):
    # Box: LP and closed form agree to 1e-6 (issue #3). Ramp/TV: LP value ≤ box worst case ≤ ...
    grid = PeriodGrid(1.0, 4.0, 0.1)
    box = worst_peak(loop, _box(grid))
    lp = worst_peak(loop, _box(grid, **kw), method="lp")
    assert lp.bound >= lp.value - 1e-9
    if not kw:
        assert lp.value == pytest.approx(box.value, rel=1e-6)
    else:
        assert lp.value <= box.value * (1 + 1e-9)  # a subset cannot have a larger worst case


def test_budget_binds_when_box_is_wider(loop):
    grid = PeriodGrid(1.0, 4.0, 0.1)
    tight = _box(grid)
    wide = JointSet((BudgetSet.paper("dP_pv", grid, 0.165, 0.6, 1.4, p_min=0.0, p_max=1.4 * 0.165),
                     BudgetSet.paper("dP_L", grid, 0.333, 0.6, 1.4, p_min=0.6 * 0.333, p_max=2 * 0.333)))
    a, b = worst_peak(loop, tight), worst_peak(loop, wide, method="lp")
    c = worst_peak(loop, wide)
    assert b.value >= a.value and c.value == pytest.approx(b.value, rel=1e-6)


def test_nadir_rocof_functional_consistent(loop):
    grid = PeriodGrid(1.0, 3.0, 0.1)
    joint = _box(grid)
    peak, nadir, rocof = worst_peak(loop, joint), worst_nadir(loop, joint), worst_rocof(loop, joint)
    assert nadir.value < 0 and -nadir.value <= peak.value * (1 + 1e-12)
    assert rocof.value > 0
    f = worst_functional(loop, joint, t=peak.t_peak, weight=np.sign(simulate(
        loop, peak.inputs, 3.0, ("df",))["df"][0, round(peak.t_peak / DT)]))
    assert f.value == pytest.approx(peak.value, rel=1e-6)  # the peak is the functional at its time


def test_unstable_loop_rejected():
    loop = lfc_loop(APPENDIX_A_LFC.with_(H=0.5), dt=DT)
    with pytest.raises(UnstableLoopError, match="unstable"):
        worst_peak(loop, _box(PeriodGrid(1.0, 2.0, 0.1)))


@pytest.mark.parametrize("grid,needle", [
    (PeriodGrid(1.005, 2.005, 0.1), "t0=1.005"),
    (PeriodGrid(1.0, 2.0, 0.005), "tau=0.005"),
], ids=["t0", "tau"])
def test_grid_must_fit_dt(loop, grid, needle):
    with pytest.raises(GridMismatchError, match=needle):
        worst_peak(loop, _box(grid))


def test_bad_method_and_gap(loop):
    grid = PeriodGrid(1.0, 2.0, 0.1)
    joint = _box(grid, ramp=0.1)
    rows = pulse_response(loop, joint).matrix
    with pytest.raises(ValueError, match="method='closed_form' needs"):
        maximize_rows(joint, rows, "closed_form")
    with pytest.raises(ValueError, match="method='simplex'"):
        maximize_rows(joint, rows, "simplex")
    with pytest.raises(ValueError, match="gap_rtol=2"):
        maximize_rows(joint, rows, gap_rtol=2)


def test_to_frame_is_tidy(loop):
    grid = PeriodGrid(1.0, 2.0, 0.1)
    wc = worst_peak(loop, _box(grid))
    df = wc.to_frame()
    assert list(df.columns) == ["channel", "period", "t_start_s", "t_end_s", "deviation_pu"]
    assert len(df) == 2 * grid.n_periods
    np.testing.assert_array_equal(df[df.channel == "dP_L"].deviation_pu.to_numpy(), wc.x[1])
    assert df.attrs["value"] == wc.value and df.attrs["bound"] == wc.bound and df.attrs["method"] == "closed_form"
    assert df.t_start_s.iloc[0] == pytest.approx(1.0) and df.t_end_s.iloc[grid.n_periods - 1] == pytest.approx(2.0)


def test_tv_certificate_tight_and_equal_to_lp_scan(loop):
    # TV set: the per-row Lagrangian closes every sample time; the value must equal an
    # independent LP scan over all rows (both signs) and the certificate sit within 1e-4.
    from worstcase import maximize_lp
    grid = PeriodGrid(1.0, 3.0, 0.1)
    joint = _box(grid, total_variation=0.05)
    wc = worst_peak(loop, joint, horizon=3.0)
    R = pulse_response(loop, joint, horizon=3.0).matrix
    scan = max(maximize_lp(joint, s * r).value for r in R[::2] for s in (1.0, -1.0))
    assert wc.status == "optimal"
    assert wc.value >= scan * (1 - 1e-6)  # the scan visits every second row only
    assert (wc.bound - wc.value) <= 1e-4 * wc.value


def _two_output_loop(loop):
    """The LFC loop with a second output 2·Δf (an output whose worst case is known exactly)."""
    import control as ct
    from controllers import ClosedLoop

    sys_ = loop.system
    i = loop.outputs.index("df")
    C = np.vstack([np.asarray(sys_.C), 2.0 * np.asarray(sys_.C)[i]])
    D = np.vstack([np.asarray(sys_.D), 2.0 * np.asarray(sys_.D)[i]])
    two = ct.ss(sys_.A, sys_.B, C, D, sys_.dt, inputs=list(loop.inputs), outputs=list(loop.outputs) + ["df2"])
    return ClosedLoop("two outputs", two, loop.dt)


@pytest.mark.parametrize("fn", [worst_peak, worst_nadir, worst_rocof], ids=["peak", "nadir", "rocof"])
def test_worst_over_outputs_is_the_worst_output(loop, fn):
    # Output df2 = 2·df: its worst case is exactly twice df's (linearity), so it wins, and the
    # result over both equals its own single-output result bit for bit (same search).
    two = _two_output_loop(loop)
    joint = _box(PeriodGrid(1.0, 3.0, 0.1))
    one = fn(two, joint, "df")
    both = fn(two, joint, ("df", "df2"))
    alone = fn(two, joint, "df2")
    assert both.output == "df2" and both.value == alone.value and both.x[0].tolist() == alone.x[0].tolist()
    assert alone.value == pytest.approx(2.0 * one.value, rel=1e-9)  # rounding of the scaled kernels
    assert [name for name, _, _ in both.by_output] == ["df", "df2"]
    assert both.by_output[0][1] == one.value and both.bound == alone.bound


def test_unknown_output_names_the_closest(loop):
    from controllers import SimulationError

    joint = _box(PeriodGrid(1.0, 2.0, 0.1))
    with pytest.raises(SimulationError, match=r"output='dff' is not an output of loop .*did you mean 'df'\?"):
        worst_peak(loop, joint, ("df", "dff"))
    with pytest.raises(SimulationError, match=r"output\[1\]='df' is a duplicate"):
        worst_peak(loop, joint, ("df", "df"))
    with pytest.raises(SimulationError, match="non-empty sequence"):
        worst_peak(loop, joint, ())


def test_coupled_set_closes_exactly_with_highs(loop):
    # A per-period budget across both channels: HiGHS by default, searched until the gap closes;
    # Clarabel on the same rows must agree to its 1e-8 tolerances.
    from worstcase import SumLimit, coupled

    joint = coupled(_box(PeriodGrid(1.0, 2.5, 0.1)).channels, [SumLimit(("dP_pv", "dP_L"), -0.05, 0.05)])
    wc = worst_peak(loop, joint, lp_budget=None, gap_rtol=1e-9)
    assert wc.solver == "HIGHS" and wc.status == "optimal"
    assert wc.bound - wc.value <= 1e-9 * wc.value + 1e-12
    ref = worst_peak(loop, joint, lp_budget=None, gap_rtol=1e-9, lp_solver="CLARABEL")
    assert ref.solver == "CLARABEL" and wc.value == pytest.approx(ref.value, rel=1e-7)
    with pytest.raises(ValueError, match="lp_solver='GLPK'"):
        worst_peak(loop, joint, lp_solver="GLPK")
    with pytest.raises(ValueError, match="lp_budget=0"):
        worst_peak(loop, joint, lp_budget=0)


def test_auto_settings_close_time_varying_tv_sets(loop):
    # Time-varying boxes with a TV budget lie outside the per-row Lagrangian: "auto" gives them
    # HiGHS without an LP cap, and the value must equal an LP at every sample and sign (scipy's
    # HiGHS, an independent solve of the same inequality form; 1e-6: its 1e-7 absolute tolerances
    # on values ~0.01). The paper's constant-box TV set keeps Clarabel and the 80-LP cap.
    from scipy.optimize import linprog

    from worstcase.peak import LP_BUDGET, lp_budget_for, lp_solver_for

    grid = PeriodGrid(1.0, 2.0, 0.1)
    widths = 0.01 * np.linspace(0.3, 1.0, grid.n_periods)
    joint = JointSet(tuple(BudgetSet(nm, grid, 0.0, tuple(-widths), tuple(widths), total_variation=0.02)
                           for nm in ("dP_pv", "dP_L")))
    assert (lp_solver_for(joint), lp_budget_for(joint)) == ("HIGHS", None)
    paper_tv = _box(grid, total_variation=0.1)
    assert (lp_solver_for(paper_tv), lp_budget_for(paper_tv)) == ("CLARABEL", LP_BUDGET)
    wc = worst_peak(loop, joint, gap_rtol=1e-9)
    assert wc.solver == "HIGHS" and wc.status == "optimal" and wc.gap <= 1e-9 * wc.value + 1e-12
    form = joint.inequality_form()
    pad = np.zeros(form.n_z - form.n_x)
    brute = max(-linprog(-sg * np.concatenate([r, pad]), form.G, form.h, bounds=list(zip(form.lo, form.hi)),
                         method="highs").fun for r in pulse_response(loop, joint).matrix for sg in (1.0, -1.0))
    assert wc.value == pytest.approx(brute, rel=1e-6)


def test_period_shift_maps_per_period_rows():
    # |x_1,t + x_2,t| ≤ 0.05 on 4 periods: rows 0..3 (upper), 4..7 (lower). Moving a multiplier one
    # period later sends row t to t + 1 within each side; the last period's has no image and drops.
    from worstcase import PeriodShift, SumLimit, coupled

    grid = PeriodGrid(1.0, 1.4, 0.1)
    joint = coupled([BudgetSet(nm, grid, 0.0, -0.1, 0.1) for nm in ("dP_pv", "dP_L")],
                    [SumLimit(("dP_pv", "dP_L"), -0.05, 0.05)])
    shift = PeriodShift(joint.inequality_form(), joint.n_periods)
    np.testing.assert_array_equal(shift.later, [1, 2, 3, -1, 5, 6, 7, -1])
    y = np.arange(1.0, 9.0)
    np.testing.assert_array_equal(shift.moved(y, 1), [0, 1, 2, 3, 0, 5, 6, 7])
    np.testing.assert_array_equal(shift.moved(y, -1), [2, 3, 4, 0, 6, 7, 8, 0])


def test_period_shift_moves_the_band_auxiliaries():
    # MoveTogether over 4 channels on 3 periods: a band of 2·4 blocks of 3 rows on the deviations
    # and one auxiliary per period (the last 3 columns). Constant boxes give every period the
    # same right-hand side, so each block's row t moves to t + 1, the last period's drops.
    from worstcase import MoveTogether, PeriodShift, coupled

    grid = PeriodGrid(1.0, 1.3, 0.1)
    names = ("a", "b", "c", "d")
    joint = coupled([BudgetSet(nm, grid, 0.0, -0.1, 0.1) for nm in names], [MoveTogether(names, 0.05)])
    form = joint.inequality_form()
    assert form.n_z == 4 * 3 + 3
    shift = PeriodShift(form, joint.n_periods)
    np.testing.assert_array_equal(shift.later, np.ravel([[3 * j + 1, 3 * j + 2, -1] for j in range(8)]))


@pytest.mark.parametrize("entry", ["worst_case", "worst_functional", "pulse_response", "worst_energy"])
def test_a_plain_state_space_is_refused_by_name(entry, loop):
    import control as ct

    import worstcase
    from controllers import NotALoopError

    grid = PeriodGrid(1.0, 1.3, 0.1)
    system = ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], loop.dt, inputs=["dP_L"], outputs=["df"])
    args = (system, _box(grid), 2.0) if entry == "worst_functional" else (system, _box(grid))
    with pytest.raises(NotALoopError, match=rf"^{entry}: loop=StateSpace: must be a controllers.ClosedLoop"):
        getattr(worstcase, entry)(*args)
