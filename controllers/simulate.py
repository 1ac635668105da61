"""Batched simulation of a discretised closed loop by block lifting.

The recursion x[k+1] = A x[k] + B w[k], y[k] = C x[k] + D w[k] is evaluated L samples at a
time: one block is two matrix products over the whole batch,
``Y = X·Oᵀ + W·Tᵀ`` and ``X⁺ = X·(A^L)ᵀ + W·Γᵀ`` with the observability stack O, the
block-Toeplitz impulse matrix T and the reachability row Γ. This is the same arithmetic as
the recursion (linearity and time invariance), but Python touches each block, not each sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from ._errors import UnstableLoopError
from .loops import ClosedLoop, require_loop

__all__ = ["Response", "PiecewiseConstant", "simulate", "step_input", "step_responses", "SimulationError"]


class SimulationError(ValueError):
    """The simulation request is inconsistent (unknown signal, wrong shape)."""


@dataclass(frozen=True, slots=True, eq=False)
class Response:
    """Batched time response.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s], shape (n_samples,).
    outputs : dict[str, numpy.ndarray]
        Output name → array of shape (batch, n_samples).
    inputs : dict
        Input name → the applied input: an array (batch, n_samples) or a
        :class:`PiecewiseConstant`.
    """

    t: np.ndarray
    outputs: dict[str, np.ndarray]
    inputs: dict[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.outputs[name]
        except KeyError:
            raise SimulationError(f"output={name!r} not in {sorted(self.outputs)}") from None

    @property
    def batch(self) -> int:
        return next(iter(self.outputs.values())).shape[0]


@dataclass(frozen=True, slots=True, eq=False)
class PiecewiseConstant:
    """An input held constant over periods: the cheap representation of steps and of the
    worst-case trajectories.

    Attributes
    ----------
    period : float
        Period length [s], an integer multiple of the loop's dt.
    values : numpy.ndarray
        Shape (batch, n_periods) or (n_periods,); value k holds on [k·period, (k+1)·period),
        the last value holds to the end of the horizon.
    """

    period: float
    values: np.ndarray

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=float)
        v = v[None, :] if v.ndim == 1 else v
        if v.ndim != 2 or v.shape[1] == 0 or not np.all(np.isfinite(v)):
            raise SimulationError(f"PiecewiseConstant: values shape={v.shape} must be finite (batch, n_periods)")
        if not (np.isfinite(self.period) and self.period > 0):
            raise SimulationError(f"PiecewiseConstant: period={self.period!r} must be > 0 [s]")
        object.__setattr__(self, "values", v)

    @classmethod
    def step(cls, amplitude: float | np.ndarray, t_step: float, period: float, horizon: float) -> "PiecewiseConstant":
        """Step of ``amplitude`` (scalar or per scenario) at ``t_step`` >= 0 [s], on a ``period`` grid,
        to ``horizon`` > 0 [s]."""
        _check_time("step: t_step", t_step)
        _check_time("step: horizon", horizon)
        if not (np.isfinite(period) and period > 0):
            raise SimulationError(f"step: period={period!r} must be > 0 [s]")
        k = round(t_step / period)
        if abs(k * period - t_step) > 1e-9:
            raise SimulationError(f"step: t_step={t_step!r} is not on the period={period!r} grid")
        n = max(int(np.ceil(horizon / period - 1e-9)), k + 1)
        amp = np.atleast_1d(np.asarray(amplitude, dtype=float))
        v = np.zeros((amp.size, n))
        v[:, k:] = amp[:, None]
        return cls(period, v)

    def samples(self, dt: float, n_samples: int) -> np.ndarray:
        """Per-sample array of shape (batch, n_samples)."""
        idx = np.minimum(np.arange(n_samples) // _period_samples(self.period, dt), self.values.shape[1] - 1)
        return self.values[:, idx]


def _check_time(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not value >= 0 \
            or not np.isfinite(value):
        raise SimulationError(f"{name}={value!r} must be a finite number >= 0 [s]")


def _check_horizon(horizon: float) -> None:
    _check_time("horizon", horizon)


def _period_samples(period: float, dt: float) -> int:
    q = round(period / dt)
    if q < 1 or abs(q * dt - period) > 1e-9 * max(1.0, period):
        raise SimulationError(f"period={period!r} must be an integer multiple of dt={dt!r}")
    return q


def step_input(t: np.ndarray, amplitude: float | np.ndarray, t_step: float = 1.0) -> np.ndarray:
    """Step of ``amplitude`` (scalar or per-scenario array) applied at ``t_step`` [s].

    Returns shape (batch, n_samples); the step is on the first sample with t ≥ t_step
    (tolerance 1e-9 s so that 1.0 on a 1 ms grid is hit exactly). ``t`` [s] is finite and
    increasing, ``amplitude`` finite, ``t_step`` >= 0.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise SimulationError(f"step_input: t={np.array2string(t, threshold=6)} must be finite and strictly "
                              "increasing, shape (n_samples,) [s]")
    _check_time("step_input: t_step", t_step)
    amp = np.atleast_1d(np.asarray(amplitude, dtype=float))
    if amp.ndim != 1 or not np.all(np.isfinite(amp)):
        raise SimulationError(f"step_input: amplitude={amplitude!r} must be finite, a scalar or one per scenario")
    on = (t >= t_step - 1e-9).astype(float)
    return amp[:, None] * on[None, :]


_BLOCK = 100
"""Block length [samples]. Inputs that only change on block boundaries (steps on a 0.1 s grid
at dt = 1 ms) take the constant-input path, whose cost per sample is p·(n + m) flops."""


@dataclass(frozen=True, slots=True, eq=False)
class _Lifted:
    obs: np.ndarray      # (L·p, n)   C A^k
    toe: np.ndarray | None  # (L·p, L·m) block-Toeplitz of Markov parameters
    steps: np.ndarray    # (L·p, m)   D + C Σ_{i<k} A^i B (response to a constant input)
    a_l: np.ndarray      # (n, n)     A^L
    reach: np.ndarray | None  # (n, L·m) [A^{L-1}B … B]
    reach_sum: np.ndarray  # (n, m)   Σ_{i<L} A^i B


def _powers(A: np.ndarray, count: int) -> np.ndarray:
    """A^0 … A^{count−1}, shape (count, n, n): A^{k+j} = A^k A^j fills each doubling at once."""
    out = np.empty((count, A.shape[0], A.shape[0]))
    out[0] = np.eye(A.shape[0])
    k, ak = 1, A
    while k < count:
        span = min(k, count - k)
        np.matmul(ak, out[:span], out=out[k:k + span])
        ak, k = ak @ ak, 2 * k
    return out


def _lift(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, length: int, toeplitz: bool) -> _Lifted:
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    powers = _powers(A, length + 1)  # A^0 … A^length, by doubling (log2(length) products)
    ak = powers[length]
    powers_b = powers[:length] @ B  # A^k B
    obs = C @ powers[:length]
    markov = np.concatenate([D[None], np.einsum("pn,knm->kpm", C, powers_b[:-1])], axis=0)
    steps = np.cumsum(markov, axis=0)
    toe = reach = None
    if toeplitz:  # only per-sample inputs need the (L·p × L·m) Toeplitz block
        toe = np.zeros((length, p, length, m))
        for i in range(length):
            toe[i, :, : i + 1, :] = markov[i::-1].transpose(1, 0, 2)
        toe = toe.reshape(length * p, length * m)
        reach = powers_b[::-1].transpose(1, 0, 2).reshape(n, length * m)
    return _Lifted(obs.reshape(length * p, n), toe, steps.reshape(length * p, m), ak, reach, powers_b.sum(axis=0))


def _lifted_for(loop: ClosedLoop, rows: tuple[int, ...], length: int, toeplitz: bool) -> _Lifted:
    key = ("lift", rows, length, toeplitz)
    cache = loop._cache
    if key not in cache:
        sys = loop.system
        cache[key] = _lift(np.asarray(sys.A, float), np.asarray(sys.B, float),
                                 np.asarray(sys.C, float)[list(rows)], np.asarray(sys.D, float)[list(rows)],
                                 length, toeplitz)
    return cache[key]


def _as_batch(name: str, value, n_samples: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full((1, n_samples), float(arr))
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n_samples:
        raise SimulationError(f"input {name!r}: shape={arr.shape} must be (batch, {n_samples}) or ({n_samples},)")
    if not np.all(np.isfinite(arr)):
        raise SimulationError(f"input {name!r} contains non-finite values")
    return arr


def simulate(loop: ClosedLoop, inputs: Mapping[str, object], horizon: float,
             outputs: tuple[str, ...] | None = None, *, allow_unstable: bool = False) -> Response:
    """Simulate a batch of scenarios through ``loop`` from rest.

    Parameters
    ----------
    loop : ClosedLoop
        The discretised closed loop.
    inputs : mapping
        Input name → scalar, :class:`PiecewiseConstant`, or (n_samples,) / (batch, n_samples)
        array held per sample (ZOH). Missing inputs are zero; batches of 1 broadcast.
        When every input is a scalar or a PiecewiseConstant of one period, blocks of one
        period are propagated at once (p·(n+m) flops per sample, no per-sample input arrays).
    horizon : float
        Final time [s]; samples are t = 0, dt, …, horizon.
    outputs : tuple of str, optional
        Outputs to compute (default all); fewer outputs is proportionally faster.
    allow_unstable : bool
        Simulate an unstable loop anyway (default: raise :class:`UnstableLoopError`).

    Returns
    -------
    Response
    """
    require_loop(loop, "simulate")
    _check_horizon(horizon)
    if not allow_unstable and not loop.stable:
        raise UnstableLoopError(
            f"loop {loop.name!r} is unstable: spectral radius={loop.spectral_radius:.6f}, "
            f"slowest pole={loop.slowest_pole:.4g} rad/s"
        )
    n_samples = int(round(horizon / loop.dt)) + 1
    t = np.arange(n_samples) * loop.dt
    unknown = set(inputs) - set(loop.inputs)
    if unknown:
        raise SimulationError(f"inputs={sorted(unknown)} not in loop inputs {list(loop.inputs)}")
    outs = tuple(loop.outputs) if outputs is None else tuple(outputs)
    bad = [o for o in outs if o not in loop.outputs]
    if bad:
        raise SimulationError(f"outputs={bad} not in loop outputs {list(loop.outputs)}")
    raw = {k: inputs.get(k, 0.0) for k in loop.inputs}
    periods = {v.period for v in raw.values() if isinstance(v, PiecewiseConstant)}
    if len(periods) == 1 and all(isinstance(v, PiecewiseConstant) or np.ndim(v) == 0 for v in raw.values()):
        period = periods.pop()
        blocks = {k: v.values if isinstance(v, PiecewiseConstant) else np.full((1, 1), float(v))
                  for k, v in raw.items()}
        batch = _common_batch({k: b.shape[0] for k, b in blocks.items()})
        y = _run_blocks(loop, blocks, outs, batch, n_samples, _period_samples(period, loop.dt))
        applied = {k: v for k, v in raw.items()}
    else:
        arrays = {k: v.samples(loop.dt, n_samples) if isinstance(v, PiecewiseConstant)
                  else _as_batch(k, v, n_samples) for k, v in raw.items()}
        batch = _common_batch({k: a.shape[0] for k, a in arrays.items()})
        arrays = {k: np.broadcast_to(a, (batch, n_samples)) for k, a in arrays.items()}
        y = _run(loop, arrays, outs, batch, n_samples)
        applied = arrays
    return Response(t, {o: y[:, i, :].T for i, o in enumerate(outs)}, applied)


def step_responses(loop: ClosedLoop, output: str, horizon: float, period: float | None = None) -> np.ndarray:
    """Response of ``output`` to a unit step at t = 0 on each input, from rest.

    Equal to ``simulate`` of unit-step inputs (up to rounding, ~1e-15 relative) but without
    its loop over blocks: with a constant input the block-start states obey
    x_{j+k} = A^{kL} x_j + x_k, so all of them follow from log2(n_blocks) doublings.

    Parameters
    ----------
    loop : ClosedLoop
        The discretised closed loop (stable, or the states grow without bound).
    output : str
        The output.
    horizon : float
        Final time [s]; samples are t = 0, dt, …, horizon.
    period : float, optional
        A period [s] whose block length (a divisor of it, at most :data:`_BLOCK` samples) is
        used, so that a later ``simulate`` with inputs on that period reuses the lifted
        matrices (cached on the loop). Default: blocks of :data:`_BLOCK` samples.

    Returns
    -------
    numpy.ndarray
        Shape (n_inputs, n_samples) [output unit per input unit], in ``loop.inputs`` order.
    """
    require_loop(loop, "step_responses")
    _check_horizon(horizon)
    if output not in loop.outputs:
        raise SimulationError(f"output={output!r} not in loop outputs {list(loop.outputs)}")
    if not loop.stable:
        raise UnstableLoopError(f"loop {loop.name!r} is unstable: spectral radius={loop.spectral_radius:.6f}")
    n_samples = int(round(horizon / loop.dt)) + 1
    q = _BLOCK if period is None else _period_samples(period, loop.dt)
    length = _divisor_at_most(q, _BLOCK)
    lift = _lifted_for(loop, (loop.outputs.index(output),), length, False)
    n_blocks = -(-n_samples // length)
    n, m = lift.a_l.shape[0], lift.reach_sum.shape[1]
    if m > length:
        return _adjoint_steps(loop, lift, output, n_blocks, length)[:, :n_samples]
    x = np.zeros((n_blocks, n, m))  # block-start states, one column per input channel
    power, k = lift.a_l, 1
    while k < n_blocks:
        x_k = lift.a_l @ x[k - 1] + lift.reach_sum
        span = min(k, n_blocks - k)
        x[k:k + span] = np.matmul(power, x[:span]) + x_k
        power, k = power @ power, 2 * k
    y = np.matmul(lift.obs, x) + lift.steps  # (n_blocks, length, m) for the single output row
    return y.reshape(n_blocks * length, m)[:n_samples].T


def _adjoint_steps(loop: ClosedLoop, lift: _Lifted, output: str, n_blocks: int, length: int) -> np.ndarray:
    """Step responses of one output to every input from the output side: the rows C A^k of
    block j are those of block j − 1 times A^L, then Markov parameters C A^k B and their
    cumulative sum. n_blocks·L·n² + samples·n·m flops, against n_blocks·n²·m for the block
    states of all m inputs: used when m exceeds the block length L."""
    sys = loop.system
    i = loop.outputs.index(output)
    B = np.asarray(sys.B, float)
    rows = np.empty((n_blocks, length, B.shape[0]))
    rows[0] = lift.obs  # C A^k, k < L
    for j in range(1, n_blocks):
        np.matmul(rows[j - 1], lift.a_l, out=rows[j])
    markov = rows.reshape(n_blocks * length, -1)[:-1] @ B  # C A^k B for k = 0 … N − 2
    out = np.empty((n_blocks * length, B.shape[1]))
    out[0] = np.asarray(sys.D, float)[i]
    np.cumsum(markov, axis=0, out=out[1:])
    out[1:] += out[0]
    return out.T


def _common_batch(sizes: dict[str, int]) -> int:
    batch = max(sizes.values())
    for k, b in sizes.items():
        if b not in (1, batch):
            raise SimulationError(f"input {k!r}: batch={b} does not match batch={batch}")
    return batch


def _run(loop: ClosedLoop, arrays: dict, outs: tuple, batch: int, n_samples: int) -> np.ndarray:
    """Return outputs as an array (n_samples, p, batch); batch-last keeps every store contiguous."""
    rows = tuple(loop.outputs.index(o) for o in outs)
    length = min(_BLOCK, n_samples)
    lift = _lifted_for(loop, rows, length, True)
    n_blocks = -(-n_samples // length)
    m, p = len(loop.inputs), len(rows)
    w = np.zeros((n_blocks * length, m, batch))
    for i, k in enumerate(loop.inputs):
        w[:n_samples, i, :] = arrays[k].T
    w = w.reshape(n_blocks, length, m, batch)
    y = np.empty((n_blocks, length * p, batch))
    x = np.zeros((lift.a_l.shape[0], batch))
    wf = w.reshape(n_blocks, length * m, batch)
    for j in range(n_blocks):
        np.matmul(lift.obs, x, out=y[j])
        y[j] += lift.toe @ wf[j]
        x = lift.a_l @ x + lift.reach @ wf[j]
    return y.reshape(n_blocks * length, p, batch)[:n_samples]


def _divisor_at_most(n: int, cap: int) -> int:
    return max(d for d in range(1, min(n, cap) + 1) if n % d == 0)


def _run_blocks(loop: ClosedLoop, blocks: dict, outs: tuple, batch: int, n_samples: int,
                period: int) -> np.ndarray:
    """Constant-per-period inputs: blocks[k] has shape (1 or batch, n_periods).

    A block is a divisor of the period (at most :data:`_BLOCK` samples), so long periods
    do not make long lifted matrices.
    """
    rows = tuple(loop.outputs.index(o) for o in outs)
    length = _divisor_at_most(period, _BLOCK)
    per = period // length
    lift = _lifted_for(loop, rows, length, False)
    n_blocks = -(-n_samples // length)
    m, p = len(loop.inputs), len(rows)
    wb = np.empty((n_blocks, m, batch))
    for i, k in enumerate(loop.inputs):
        v = blocks[k]
        idx = np.minimum(np.arange(n_blocks) // per, v.shape[1] - 1)
        wb[:, i, :] = v[:, idx].T
    y = np.empty((n_blocks, length * p, batch))
    x = np.zeros((lift.a_l.shape[0], batch))
    for j in range(n_blocks):
        np.matmul(lift.obs, x, out=y[j])
        y[j] += lift.steps @ wb[j]
        x = lift.a_l @ x + lift.reach_sum @ wb[j]
    return y.reshape(n_blocks * length, p, batch)[:n_samples]
