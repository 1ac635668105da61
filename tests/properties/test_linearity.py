"""The closed loops are linear and time invariant, and the simulator computes them exactly.

Every worst-case number rests on these two facts (the pulse-response matrix is built from one
step response by superposition and shifts), so they are tested on the loops themselves:
random LFC plants, integral and DOBC, with and without measurement delay, dt = 0.01 s.
"""

from __future__ import annotations

import sys

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controllers import PiecewiseConstant, lfc_loop, simulate
from plants import LFCParameters
from worstcase import to_inputs
from worstcase.strategies import joint_sets, stable_lfc_loops, trajectories

HEAVY = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
LOOPS = stable_lfc_loops(delay=(0.0, 0.01, 0.02, 0.05))
# Block simulation and a plain recursion add the same terms in another order: ~1e-15 of the
# output scale per step, over a few hundred steps.
ATOL = 1e-10


def _scale(*ys: np.ndarray) -> float:
    return 1.0 + max(float(np.max(np.abs(y))) for y in ys)


def _recursion(loop, w: np.ndarray) -> np.ndarray:
    """x[k+1] = A x[k] + B w[k], y = C x + D w, sample by sample: the definition of the loop."""
    A, B, C, D = (np.asarray(getattr(loop.system, m), dtype=float) for m in "ABCD")
    x = np.zeros(A.shape[0])
    y = np.empty((C.shape[0], w.shape[1]))
    for k in range(w.shape[1]):
        y[:, k] = C @ x + D @ w[:, k]
        x = A @ x + B @ w[:, k]
    return y


def _df(loop, inputs, horizon) -> np.ndarray:
    return simulate(loop, inputs, horizon, ("df",))["df"]


@HEAVY
@given(loop=LOOPS, data=st.data())
def test_simulation_is_the_state_space_recursion(loop, data):
    """simulate() (lifted blocks) equals the sample-by-sample recursion of the loop's (A, B, C, D),
    for piecewise-constant inputs (block path) and for per-sample arrays (Toeplitz path)."""
    joint = data.draw(joint_sets(), label="joint")
    x = data.draw(trajectories(joint), label="x")
    inputs = to_inputs(joint, x)
    horizon = joint.grid.horizon
    n = round(horizon / loop.dt) + 1
    w = np.vstack([inputs[name].samples(loop.dt, n)[0] if name in inputs else np.zeros(n) for name in loop.inputs])
    expected = _recursion(loop, w)[loop.outputs.index("df")]
    blocks = _df(loop, inputs, horizon)[0]
    samples = _df(loop, {name: w[i] for i, name in enumerate(loop.inputs)}, horizon)[0]
    scale = _scale(expected)
    np.testing.assert_allclose(blocks, expected, rtol=0, atol=ATOL * scale)
    np.testing.assert_allclose(samples, expected, rtol=0, atol=ATOL * scale)


@HEAVY
@given(loop=LOOPS, a=st.floats(-3, 3), b=st.floats(-3, 3), data=st.data())
def test_superposition(loop, a, b, data):
    """y(a·x1 + b·x2) = a·y(x1) + b·y(x2), and a batch of two equals two single runs."""
    joint = data.draw(joint_sets(), label="joint")
    x1, x2 = data.draw(trajectories(joint), label="x1"), data.draw(trajectories(joint), label="x2")
    h = joint.grid.horizon
    y1, y2 = _df(loop, to_inputs(joint, x1), h)[0], _df(loop, to_inputs(joint, x2), h)[0]
    y12 = _df(loop, to_inputs(joint, a * x1 + b * x2), h)[0]
    np.testing.assert_allclose(y12, a * y1 + b * y2, rtol=0, atol=ATOL * _scale(a * y1, b * y2))
    i1, i2 = to_inputs(joint, x1), to_inputs(joint, x2)
    both = {k: PiecewiseConstant(i1[k].period, np.vstack([i1[k].values, i2[k].values])) for k in i1}
    batch = _df(loop, both, h)
    np.testing.assert_allclose(batch, np.vstack([y1, y2]), rtol=0, atol=ATOL * _scale(y1, y2))


@HEAVY
@given(loop=LOOPS, shift=st.integers(1, 10), data=st.data())
def test_time_invariance(loop, shift, data):
    """Delaying the input by m periods delays the output by m·τ/dt samples and changes nothing else."""
    joint = data.draw(joint_sets(), label="joint")
    x = data.draw(trajectories(joint), label="x")
    tau, h = joint.grid.tau, joint.grid.horizon
    q = round(tau / loop.dt) * shift
    base = to_inputs(joint, x)
    moved = {k: PiecewiseConstant(tau, np.concatenate([np.zeros((1, shift)), v.values], axis=1))
             for k, v in base.items()}
    y = _df(loop, base, h)[0]
    y_moved = _df(loop, moved, h + shift * tau)[0]
    scale = _scale(y)
    np.testing.assert_allclose(y_moved[q:], y, rtol=0, atol=ATOL * scale)
    np.testing.assert_allclose(y_moved[:q], 0.0, rtol=0, atol=0)


def test_simulation_does_not_use_another_loops_cached_matrices(monkeypatch):
    """Simulating loop B after loop A gives B's response even if B's system reuses A's id().

    Finding (issue 6): ``controllers/simulate.py`` caches the lifted matrices under
    ``id(loop.system)`` without keeping the system alive or checking identity. Once a loop is
    garbage-collected, CPython reuses its address for a new system, which then silently gets
    the old loop's matrices: seen as a 0.04 Hz error on a fresh loop, and as a spurious
    ``VerificationError`` (re-simulation 9e-5 off the worst case) when hypothesis built
    hundreds of loops. The reuse is made deterministic here by giving every object the same
    ``id`` inside that module; any cache keyed by the object itself (or that checks
    ``cached_system is loop.system``) passes.
    """
    sim_module = sys.modules["controllers.simulate"]
    a = lfc_loop(LFCParameters(H=1.0), dt=0.01)
    b = lfc_loop(LFCParameters(H=3.0), dt=0.01)
    u = {"dP_pv": PiecewiseConstant.step(0.1, 1.0, 0.1, 3.0)}
    n = round(3.0 / 0.01) + 1
    expected = _recursion(b, np.vstack([u["dP_pv"].samples(0.01, n)[0], np.zeros(n)]))[0]
    monkeypatch.setattr(sim_module, "id", lambda obj: 0, raising=False)
    _df(a, u, 3.0)
    got = _df(b, u, 3.0)[0]
    np.testing.assert_allclose(got, expected, rtol=0, atol=ATOL * _scale(expected))
