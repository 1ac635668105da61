"""Batched simulator vs control.forced_response and closed forms."""

import control as ct
import numpy as np
import pytest

from controllers import (NotALoopError, PiecewiseConstant, SimulationError, lfc_dobc, lfc_loop, close_loop, simulate,
                         step_input, step_responses)


@pytest.fixture(scope="module")
def dobc_loop():
    return lfc_loop(dobc=lfc_dobc())


def test_arbitrary_inputs_match_forced_response(dobc_loop):
    # Same discrete recursion evaluated two ways: agree to round-off (1e-10 of a 0.1 Hz signal).
    rng = np.random.default_rng(1)
    horizon = 3.0
    n = int(round(horizon / dobc_loop.dt)) + 1
    u = rng.normal(size=(3, 2, n)) * 0.05
    r = simulate(dobc_loop, {"dP_pv": u[:, 0], "dP_L": u[:, 1]}, horizon)
    t = np.arange(n) * dobc_loop.dt
    for b in range(3):
        ref = ct.forced_response(dobc_loop.system, T=t, U=u[b])
        for i, name in enumerate(dobc_loop.outputs):
            np.testing.assert_allclose(r[name][b], ref.outputs[i], atol=1e-10)


def test_piecewise_and_per_sample_paths_agree(dobc_loop):
    pc = PiecewiseConstant(0.1, np.array([[0, 0.1, -0.05, 0.2, 0.0], [0.1, 0.1, 0.1, 0.0, 0.3]]))
    r1 = simulate(dobc_loop, {"dP_L": pc}, 2.0, ("df",))
    r2 = simulate(dobc_loop, {"dP_L": pc.samples(dobc_loop.dt, 2001)}, 2.0, ("df",))
    np.testing.assert_allclose(r1["df"], r2["df"], atol=1e-12)  # two algebraic forms of one recursion


def _lag_loop():
    """A first-order lag 2/(0.5 s + 1) closed by unity feedback, output ``yo``."""
    lag = ct.ss(ct.tf([2.0], [0.5, 1.0]), inputs=["e"], outputs=["y_p"])
    err = ct.summing_junction(["r", "-m"], "e")
    out = ct.ss([], [], [], [[1.0]], inputs=["y_p"], outputs=["y"])
    outp = ct.ss([], [], [], [[1.0]], inputs=["y_p"], outputs=["yo"])
    open_sys = ct.interconnect([lag, err, out, outp], inputs=["r", "m"], outputs=["yo", "y"])
    return close_loop(open_sys, ["r"], ["yo"], name="lag", dt=1e-3, delay=0.0)


def test_first_order_step_closed_form():
    # A first-order lag closed by unity feedback: y = K/(1+K)·(1 − e^{−(1+K)t/T}); ZOH is exact for a step.
    loop = _lag_loop()
    r = simulate(loop, {"r": 1.0}, 2.0)
    expected = 2 / 3 * (1 - np.exp(-3 * r.t / 0.5))
    np.testing.assert_allclose(r["yo"][0], expected, atol=1e-12)


@pytest.mark.parametrize("horizon, period", [(19.0, 0.1), (7.3, 0.1), (0.05, 0.1), (2.0, None), (3.0, 0.004)])
def test_step_responses_match_forced_response(dobc_loop, horizon, period):
    # The doubling recursion vs control's sample-by-sample one: same discrete system, so they
    # agree to round-off (1e-12 of a response of order 0.1 Hz/p.u.), whatever the block length.
    g = step_responses(dobc_loop, "df", horizon, period)
    n = int(round(horizon / dobc_loop.dt)) + 1
    t = np.arange(n) * dobc_loop.dt
    i = dobc_loop.outputs.index("df")
    for c in range(len(dobc_loop.inputs)):
        u = np.zeros((len(dobc_loop.inputs), n))
        u[c] = 1.0
        ref = ct.forced_response(dobc_loop.system, T=t, U=u).outputs[i]
        np.testing.assert_allclose(g[c], ref, rtol=1e-10, atol=1e-12)


def test_step_responses_first_order_closed_form():
    # y = K/(1+K)·(1 − e^{−(1+K)t/T}) for the unity-feedback first-order lag (ZOH exact for a step).
    g = step_responses(_lag_loop(), "yo", 2.0)
    t = np.arange(2001) * 1e-3
    np.testing.assert_allclose(g[0], 2 / 3 * (1 - np.exp(-3 * t / 0.5)), atol=1e-12)


_BARE = ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3, inputs=["dP_L"], outputs=["df"])
STEP_RESPONSES_BAD = [
    pytest.param({"output": "nope"}, SimulationError, "output='nope'", id="output"),
    pytest.param({"period": 0.0015}, SimulationError, "period=0.0015", id="period-off-grid"),
    pytest.param({"horizon": -1.0}, SimulationError, "horizon=-1.0", id="horizon-negative"),
    pytest.param({"horizon": float("nan")}, SimulationError, "horizon=nan", id="horizon-nan"),
    pytest.param({"horizon": "1"}, SimulationError, "horizon='1'", id="horizon-str"),
    pytest.param({"loop": _BARE}, NotALoopError, "loop=StateSpace: must be a controllers.ClosedLoop",
                 id="bare-statespace"),
]


@pytest.mark.parametrize(("kwargs", "err", "needle"), STEP_RESPONSES_BAD)
def test_step_responses_bad_input(dobc_loop, kwargs, err, needle):
    args = {"loop": dobc_loop, "output": "df", "horizon": 1.0} | kwargs
    with pytest.raises(err, match=needle):
        step_responses(**args)


SIMULATE_BAD = [
    pytest.param({"horizon": float("inf")}, SimulationError, "horizon=inf", id="horizon-inf"),
    pytest.param({"horizon": -0.5}, SimulationError, "horizon=-0.5", id="horizon-negative"),
    pytest.param({"loop": _BARE}, NotALoopError, "simulate: loop=StateSpace", id="bare-statespace"),
    pytest.param({"loop": "LFC"}, NotALoopError, "simulate: loop=str", id="string"),
]


@pytest.mark.parametrize(("kwargs", "err", "needle"), SIMULATE_BAD)
def test_simulate_bad_call(dobc_loop, kwargs, err, needle):
    args = {"loop": dobc_loop, "inputs": {"dP_L": 0.1}, "horizon": 1.0} | kwargs
    with pytest.raises(err, match=needle):
        simulate(**args)


def test_superposition_and_shift(dobc_loop):
    a = PiecewiseConstant.step(0.1, 1.0, 0.1, 5.0)
    b = PiecewiseConstant.step(-0.2, 2.0, 0.1, 5.0)
    both = PiecewiseConstant(0.1, a.values + b.values)
    ra, rb, rab = (simulate(dobc_loop, {"dP_L": x}, 5.0, ("df",))["df"][0] for x in (a, b, both))
    np.testing.assert_allclose(rab, ra + rb, atol=1e-12)  # linearity, round-off only
    np.testing.assert_allclose(rb[1000:], -2 * ra[:-1000], atol=1e-12)  # time invariance: 1 s shift


def test_step_input_hits_sample_exactly():
    t = np.arange(2001) * 1e-3
    s = step_input(t, [1.0, 2.0], 1.0)
    assert s.shape == (2, 2001) and s[0, 999] == 0 and s[0, 1000] == 1 and s[1, -1] == 2


@pytest.mark.parametrize("inputs,needle", [
    ({"dP_x": 0.1}, "dP_x"),
    ({"dP_L": np.zeros((2, 7))}, "shape=(2, 7)"),
    ({"dP_L": np.full(1001, np.nan)}, "non-finite"),
    ({"dP_L": np.zeros((2, 1001)), "dP_pv": np.zeros((3, 1001))}, "batch=3"),
], ids=["unknown", "shape", "nan", "batch"])
def test_bad_simulation_inputs(dobc_loop, inputs, needle):
    with pytest.raises(SimulationError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        simulate(dobc_loop, inputs, 1.0)


def test_unknown_output(dobc_loop):
    with pytest.raises(SimulationError, match="outputs=\\['dF'\\]"):
        simulate(dobc_loop, {}, 1.0, ("dF",))


@pytest.mark.parametrize("kwargs,needle", [
    ({"period": 0.0, "values": [1.0]}, "period=0.0"),
    ({"period": 0.1, "values": []}, "shape"),
    ({"period": 0.1, "values": [np.inf]}, "finite"),
], ids=["period0", "empty", "inf"])
def test_bad_piecewise(kwargs, needle):
    with pytest.raises(SimulationError, match=needle):
        PiecewiseConstant(**kwargs)


@pytest.mark.parametrize("kwargs,needle", [
    ({"t_step": -1.0}, "t_step=-1.0"),
    ({"horizon": -5.0}, "horizon=-5.0"),
    ({"horizon": float("nan")}, "horizon=nan"),
    ({"period": 0.0}, "period=0.0"),
    ({"t_step": 1.05}, "t_step=1.05"),
], ids=["t_step-negative", "horizon-negative", "horizon-nan", "period0", "t_step-off-grid"])
def test_bad_piecewise_step(kwargs, needle):
    args = {"amplitude": 0.1, "t_step": 1.0, "period": 0.1, "horizon": 5.0} | kwargs
    with pytest.raises(SimulationError, match=needle):
        PiecewiseConstant.step(**args)


@pytest.mark.parametrize("kwargs,needle", [
    ({"t": np.array([1.0, 0.0])}, "strictly increasing"),
    ({"t": np.array([0.0, np.inf])}, "finite"),
    ({"t": np.zeros((2, 2))}, "shape"),
    ({"amplitude": np.nan}, "amplitude=nan"),
    ({"amplitude": np.ones((2, 2))}, "one per scenario"),
    ({"t_step": -1.0}, "t_step=-1.0"),
], ids=["t-decreasing", "t-inf", "t-2d", "amplitude-nan", "amplitude-2d", "t_step-negative"])
def test_bad_step_input(kwargs, needle):
    args = {"t": np.arange(3) * 0.5, "amplitude": 1.0, "t_step": 1.0} | kwargs
    with pytest.raises(SimulationError, match=needle):
        step_input(**args)
