"""examples.andes_grid: ANDES cases linearised and replayed (skipped without the optional ANDES install).

Reference values come from ANDES itself: its ``EIG`` eigenvalues, its residual equations, its
``Line`` flow equation and its nonlinear time-domain simulation (TDS).
"""

import sys

import numpy as np
import pytest
import scipy.linalg as sla

pytest.importorskip("andes")

import control as ct  # noqa: E402

from controllers import ClosedLoop  # noqa: E402
from examples import andes_grid as ag  # noqa: E402
from worstcase import BudgetSet, JointSet, PeriodGrid, worst_case  # noqa: E402

# ANDES generates its code once (~74 s) and loads a case in ~2.5 s; its own pandas deprecations are not ours.
pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore:::andes")]

KUNDUR, IEEE39 = ag.CASES
KUNDUR_OUT = ("df_coi", "speeds", "dP_Line_4")  # Line_4: one of the three 7-8 tie lines
DT = 0.01  # [s] loop sample time = TDS step


@pytest.fixture(scope="session")
def kundur():
    op = ag.operating_point(KUNDUR)
    return op, ag.linearise(op, KUNDUR_OUT, case=KUNDUR), ag.linearise(op, KUNDUR_OUT, case=KUNDUR,
                                                                       keep_zero_mode=True)


@pytest.fixture(scope="session")
def ieee39():
    # Generator 39 (a PV) shares bus 39 with a load: its channel must be exactly minus that load's.
    op = ag.operating_point(IEEE39, generators_as_loads=(_gen_at(IEEE39, 39),))
    return op, ag.linearise(op, ("df_coi", "speeds"), case=IEEE39)


def _gen_at(case, bus):
    import andes

    ss = andes.load(andes.get_case(case), default_config=True, no_output=True, setup=False)
    (gen,) = [i for m in (ss.PV, ss.Slack) for i, b in zip(m.idx.v, m.bus.v) if b == bus]
    return gen


def _zoh(values_by_name, names, t):
    return np.array([values_by_name.get(n, np.zeros_like(t)) for n in names])


def _nearest_distance(a, b):
    return max(np.min(np.abs(b - x)) for x in a)


def test_kundur_sizes_and_names(kundur):
    op, sys_, full = kundur
    assert op.channels == ("dP_PQ_0", "dP_PQ_1")
    assert sys_.output_labels == ["df_coi", "df_GENROU_1", "df_GENROU_2", "df_GENROU_3", "df_GENROU_4", "dP_Line_4"]
    assert (full.nstates, sys_.nstates) == (52, 51)  # ANDES's 52 states, minus the angle reference
    assert [ag.signal_units(n) for n in ("df_coi", "dP_Line_4", "dP_PQ_0")] == ["Hz", "p.u.", "p.u."]


def test_kundur_modes_equal_andes_eig(kundur):
    op, _, full = kundur
    op.system.EIG.run()
    mu = np.asarray(op.system.EIG.mu)
    poles = full.poles()
    assert mu.size == poles.size
    # Two computations of the same 52 eigenvalues (ANDES: Schur complement; here: pencil separation);
    # measured agreement 1.2e-8 rad/s on modes up to ~60 rad/s.
    assert _nearest_distance(mu, poles) < 1e-7
    assert _nearest_distance(poles, mu) < 1e-7


def test_zero_mode_removal_keeps_the_transfer_function(kundur):
    op, sys_, full = kundur
    E, J, B, C, _ = ag.descriptor(op, KUNDUR_OUT)
    assert np.min(np.abs(full.poles())) < ag.ZERO_MODE_TOL
    assert np.min(np.abs(sys_.poles())) > 1e-3  # the zero mode is gone, nothing else near it
    for w in (0.1, 1.0, 7.0, 40.0):
        s = 1j * w
        descriptor = C @ np.linalg.solve(s * E - J, B)  # the DAE's own transfer function
        # Exact realisations of the same G(s): round-off only (measured 4e-12 relative).
        np.testing.assert_allclose(sys_(s), descriptor, rtol=1e-8, atol=1e-10 * np.abs(descriptor).max())
        np.testing.assert_allclose(full(s), descriptor, rtol=1e-8, atol=1e-10 * np.abs(descriptor).max())


def test_input_matrix_is_the_residual_derivative(kundur):
    op, _, _ = kundur
    ss = op.system
    _, _, B, _, _ = ag.descriptor(op, KUNDUR_OUT)
    n = ss.dae.n
    for j, load in enumerate(op.loads):
        k = ss.PQ.idx.v.index(load)
        res = []
        for h in (1e-4, -1e-4):
            ss.PQ.Ppf.v[k] = op.base[j] + h
            ss.TDS.fg_update(ss.exist.pflow_tds)
            res.append(np.r_[np.asarray(ss.dae.f), np.asarray(ss.dae.g)].copy())
        ss.PQ.Ppf.v[k] = op.base[j]
        ss.TDS.fg_update(ss.exist.pflow_tds)
        fd = (res[0] - res[1]) / 2e-4
        # The residual is affine in Ppf (constant power): the central difference is exact to round-off.
        np.testing.assert_allclose(fd, B[:, j], rtol=0, atol=1e-9)
        assert B[n + ss.PQ.a.a[k], j] == 1.0  # more load: +1 in its bus's active-power balance


def test_line_flow_is_andes_line_equation(kundur):
    op, _, _ = kundur
    ss = op.system
    ss.TDS.fg_update(ss.exist.pflow_tds)
    y = np.asarray(ss.dae.y).copy()
    p, grads = ag.line_flow(ss.Line, y, grad=True)
    np.testing.assert_allclose(p, ss.Line.a1.e, rtol=1e-12, atol=1e-12)  # same formula, same numbers
    for var, g in grads.items():
        for k in range(ss.Line.n):  # one line at a time: parallel lines share their buses' variables
            yp, ym = y.copy(), y.copy()
            yp[var.a[k]] += 1e-6
            ym[var.a[k]] -= 1e-6
            fd = (ag.line_flow(ss.Line, yp)[k] - ag.line_flow(ss.Line, ym)[k]) / 2e-6
            assert g[k] == pytest.approx(fd, rel=1e-6, abs=1e-8)  # central difference: error O(h²) = 1e-12


def test_margin_refuses_with_the_modes_named(kundur):
    op, sys_, _ = kundur
    slowest = float(np.max(sys_.poles().real))  # -0.1416 1/s: the governor mode
    with pytest.raises(ag.UnstableCaseError, match=r"5 mode\(s\) with real part > -0.2: -0\.1416\+0j \(\w+ \w+ \d+\)"):
        ag.linearise(op, KUNDUR_OUT, case=KUNDUR, margin=-0.2)
    assert -0.2 < slowest < -0.1


def test_ieee39_is_stable_and_matches_its_pencil(ieee39):
    # ANDES 2.0's EIG reports modes near +1.00 1/s for this case; the pencil (J, E) of the same
    # Jacobians has none: 150 finite modes, the slowest non-zero one at -0.160 1/s.
    op, sys_ = ieee39
    assert sys_.ninputs == 20 and sys_.noutputs == 11
    E, J, B, C, _ = ag.descriptor(op, ("df_coi",))
    w = sla.eigvals(J, E)
    finite = w[np.isfinite(w) & (np.abs(w) < 1e6)]
    assert finite.size == sys_.nstates + 1 == 150
    nonzero = finite[np.abs(finite) > ag.ZERO_MODE_TOL]
    assert _nearest_distance(sys_.poles(), nonzero) < 1e-6 * np.abs(nonzero).max()
    assert np.max(sys_.poles().real) < -0.15


def test_ieee39_generator_is_a_negative_load(ieee39):
    op, sys_ = ieee39
    gen, load = op.channels[-1], next(c for c, ld in zip(op.channels, op.loads) if _bus(op, ld) == 39)
    np.testing.assert_allclose(sys_.B[:, op.channels.index(gen)], -sys_.B[:, op.channels.index(load)],
                               rtol=0, atol=1e-12)  # the same bus row of ∂g/∂p, opposite sign


def _bus(op, load):
    return op.system.PQ.bus.v[op.system.PQ.idx.v.index(load)]


def test_ieee39_small_load_step_in_tds_does_not_grow(ieee39):
    # The modes near +1 1/s of ANDES's EIG would grow e^4 ≈ 55× over this run; TDS follows the linear model.
    op, sys_ = ieee39
    t = np.arange(0.0, 5.0 + DT / 2, DT)
    step = np.where(t >= 1.0, 0.01 * op.base[0], 0.0)  # 1 % of the first load
    rep = ag.simulate(op, t, {op.channels[0]: step}, ("df_coi",))["df_coi"]
    lin = ct.forced_response(ct.c2d(sys_, DT), T=t, U=_zoh({op.channels[0]: step}, sys_.input_labels, t)
                             ).outputs[0]
    # Trapezoidal TDS with a step at a sample applies it half a step late: 2 % of the peak covers it.
    assert np.max(np.abs(rep)) == pytest.approx(np.max(np.abs(lin)), rel=0.02)
    assert np.abs(rep[-1]) < 1.2 * np.max(np.abs(rep[t < 3.0]))


def test_replay_without_input_stays_at_the_operating_point(kundur):
    op, _, _ = kundur
    t = np.arange(0.0, 3.0 + DT / 2, DT)  # past the case's own line trip at t = 2 s, which is disabled
    out = ag.simulate(op, t, {}, KUNDUR_OUT)
    assert max(np.max(np.abs(y)) for y in out.values()) < 1e-6


def test_replay_of_a_small_worst_case_agrees_with_the_linear_peak(kundur):
    op, sys_, _ = kundur
    grid = PeriodGrid(0.5, 5.0, 0.5)
    # A box of ±10 % of each load per period, scaled to 1 %: ±0.1 % of the load.
    joint = JointSet(tuple(BudgetSet(c, grid, 0.0, -0.001 * b, 0.001 * b) for c, b in zip(op.channels, op.base)))
    wc = worst_case(ClosedLoop.from_system(sys_, DT), joint, "peak", "df_coi")
    t = np.arange(0.0, grid.horizon + DT / 2, DT)
    rep = ag.simulate(op, t, ag.held(wc.inputs, t), ("df_coi",))["df_coi"]
    # The target: 2 % at 1 % of the set's amplitude (measured 0.01 %).
    assert np.max(np.abs(rep)) == pytest.approx(wc.value, rel=0.02)


def test_replay_reports_a_voltage_collapse(kundur):
    # Both Kundur loads +10 % at constant power: bus voltages fall from ~0.97 to ~0.73 p.u. within
    # 0.22 s and ANDES's Newton diverges (measured: stops at t = 1.22 s). The linear model cannot show it.
    op, _, _ = kundur
    t = np.arange(0.0, 2.0 + DT / 2, DT)
    traj = {c: np.where(t >= 1.0, 0.1 * b, 0.0) for c, b in zip(op.channels, op.base)}
    with pytest.raises(ag.ReplayError, match=r"stopped at t=1\.\d+ s before t=2 s .*v_min=0\.[5-8]\d+ p\.u\."):
        ag.replay(t=t, trajectories=traj, case=KUNDUR, outputs=["df_coi"])  # the campaigns' call


@pytest.mark.parametrize("kwargs, match", [
    ({"case": "nosuch/case.xlsx"}, r"case='nosuch/case.xlsx' is neither a file nor a bundled"),
    ({"loads": "some"}, r"loads='some' must be 'all'"),
    ({"loads": ("PQ_9",)}, r"loads: 'PQ_9' is not a PQ load"),
    ({"generators_as_loads": (99,)}, r"generators_as_loads: 99 is not a static generator"),
    ({"outputs": ("df_nosuch",)}, r"outputs: 'df_nosuch' is not"),
], ids=["case", "loads-str", "load", "generator", "output"])
def test_linearised_bad_input(kwargs, match):
    with pytest.raises(ag.AndesCaseError, match=match):
        ag.linearised(**{"case": KUNDUR, **kwargs})


@pytest.mark.parametrize("t, traj, match", [
    (np.array([0.0, 0.01, 0.03]), {}, r"equally spaced"),
    (np.array([0.0]), {}, r"at least 2"),
    (np.arange(0, 1, DT), {"dP_nosuch": np.zeros(100)}, r"'dP_nosuch' is not a channel"),
    (np.arange(0, 1, DT), {"dP_PQ_0": np.zeros(5)}, r"shape \(5,\) must be finite and match t \(100,\)"),
], ids=["uneven", "short", "channel", "shape"])
def test_replay_bad_input(kundur, t, traj, match):
    with pytest.raises(ValueError, match=match):
        ag.simulate(kundur[0], t, traj, KUNDUR_OUT)


def test_without_andes_the_error_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "andes", None)  # import andes now raises ImportError
    with pytest.raises(ag.AndesUnavailableError, match=r"pip install 'wc-dobc\[andes\]'") as err:
        ag.linearised()
    assert isinstance(err.value, ValueError)  # one line and exit 2 through the campaigns' model loader


def test_replay_of_an_input_from_the_first_sample(kundur):
    # ANDES stores its history from the first step on: the t = 0 sample and the reference must be
    # the operating point, so that a load change on [0, dt) shows as a response, not as the reference.
    op, sys_, _ = kundur
    t = np.arange(0.0, 1.0 + DT / 2, DT)
    u = np.full_like(t, 0.001 * op.base[0])  # 0.1 % of load PQ_0 from t = 0
    rep = ag.simulate(op, t, {op.channels[0]: u}, ("df_coi",))["df_coi"]
    lin = ct.forced_response(ct.c2d(sys_, DT), T=t, U=_zoh({op.channels[0]: u}, sys_.input_labels, t)).outputs[0]
    assert rep[0] == 0.0
    # Half a TDS step of lag at the step (trapezoid): 1 % of the value reached at 1 s covers it.
    np.testing.assert_allclose(rep, lin, rtol=0, atol=0.01 * np.abs(lin[-1]))


def test_generator_channel_replays_as_more_generation():
    # Kundur's generator 2 (a PV) as a negative load: +0.05 p.u. of generation raises the frequency,
    # in the linear model and in TDS alike (the replay drives its bus load with the opposite sign).
    op = ag.operating_point(KUNDUR, loads=(), generators_as_loads=(2,))
    sys_ = ag.linearise(op, ("df_coi",), case=KUNDUR)
    assert op.channels == ("dP_PV_2",) and op.base.tolist() == [0.0]
    t = np.arange(0.0, 1.5 + DT / 2, DT)
    u = np.where(t >= 0.5, 0.05, 0.0)
    rep = ag.simulate(op, t, {"dP_PV_2": u}, ("df_coi",))["df_coi"]
    lin = ct.forced_response(ct.c2d(sys_, DT), T=t, U=u[None, :]).outputs
    assert lin[-1] > 0
    # Half a TDS step of lag at the step (trapezoid) and 0.05 p.u. of nonlinearity: 2 % of the final value.
    np.testing.assert_allclose(rep, lin, rtol=0, atol=0.02 * lin[-1])
