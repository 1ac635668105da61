"""Pulse responses of a linear closed loop over a period grid, never as a matrix.

Time invariance: the response to a unit pulse on period i is the response to a unit step
at t = 0 shifted by the period's start, minus the same shifted by its end. One simulated
step response per input channel therefore defines the whole linear map y = R·x from the
per-period deviations x to the output at every sample: R is block Toeplitz,

.. math::  R[k, (c, i)] = g_c(k - s_i) - g_c(k - s_i - p), \\qquad s_i = k_0 + i\\,p,

with ``g_c`` channel c's step response (zero before the step), ``p`` the samples per
period, and the last column a step (its value holds after the grid). :class:`PulseResponse`
keeps only the kernels, O(samples + periods) memory, and supplies what the worst-case
search needs in O(samples · log samples): products R·x and Rᵀ·w (FFT convolutions of the
increments), the box bound Σ_i |R[k, i]|·w_i at every sample (a convolution of |pulse|
with the weights; a per-phase difference of cumulative sums when the weights are
constant), and single rows on demand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import fft as sfft
from scipy.ndimage import maximum_filter1d

from controllers import ClosedLoop, PiecewiseConstant, require_loop, step_responses

from .sets import JointSet, PeriodGrid

__all__ = ["PulseResponse", "pulse_response", "to_inputs", "GridMismatchError"]

_EPS = float(np.finfo(float).eps)
# Direct (sparse) convolution when a weight sequence has at most this many nonzeros; FFT above.
_SPARSE_TERMS = 8
# FFT convolution error: ||fl(a * w) − a * w||_∞ ≤ c·log2(L)·eps·||a||_2·||w||_2 (e.g. Higham,
# "Accuracy and Stability of Numerical Algorithms", §24.1, c ≈ 5 for radix-2); 16 is conservative.
_FFT_ERROR_C = 16.0


class GridMismatchError(ValueError):
    """The period grid does not fit the loop's sample time or the horizon."""


@dataclass(frozen=True, slots=True, eq=False)
class PulseResponse:
    """The Toeplitz map y = R·x of one output, held as per-channel step-response kernels.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s] of the rows (t0 < t ≤ horizon), shape (n_rows,).
    kernels : numpy.ndarray
        Shape (n_channels, n_kernel): g_c(j), the response at j samples after a unit step
        [output unit / p.u.]; j ≥ n_kernel is never needed.
    first : int
        Absolute sample index of row 0.
    k0, period, n_periods : int
        Sample index of the grid start, samples per period, number of periods.
    output : str
        The loop output.
    """

    t: np.ndarray
    kernels: np.ndarray
    first: int
    k0: int
    period: int
    n_periods: int
    output: str
    _padded: np.ndarray = field(init=False, repr=False)
    _pulses: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Index −1 of the padded kernels is a zero column: lags before the step gather zeros.
        padded = np.concatenate([self.kernels, np.zeros((self.kernels.shape[0], 1))], axis=1)
        padded.setflags(write=False)
        object.__setattr__(self, "_padded", padded)
        # n·p zeros, then g(j) − g(j − p): a row of R is a stride −p slice of this (see rows).
        g, p = self.kernels, self.period
        pulses = np.zeros((g.shape[0], self.n_periods * p + g.shape[1]))
        body = pulses[:, self.n_periods * p:]
        body[:] = g
        body[:, p:] -= g[:, :-p] if p < g.shape[1] else 0.0
        pulses.setflags(write=False)
        object.__setattr__(self, "_pulses", pulses)

    # ------------------------------------------------------------------ shape

    @property
    def n_rows(self) -> int:
        """Number of sample times (rows of R)."""
        return self.t.size

    @property
    def n_channels(self) -> int:
        return self.kernels.shape[0]

    @property
    def size(self) -> int:
        """Columns of R: n_channels · n_periods."""
        return self.n_channels * self.n_periods

    @property
    def shape(self) -> tuple[int, int]:
        return self.n_rows, self.size

    @property
    def matrix(self) -> np.ndarray:
        """R materialised, (n_rows, size): for small grids and tests only; the worst-case
        search never builds it."""
        return self.rows(np.arange(self.n_rows))

    def derivative(self, dt: float) -> PulseResponse:
        """The map x → (y(t_{k+1}) − y(t_k))/dt, rows at the earlier sample times (RoCoF)."""
        g = self.kernels
        d = np.diff(g, axis=1, prepend=0.0) / dt  # ∇g(j) = g(j) − g(j−1), causal
        return PulseResponse(self.t[:-1], d, self.first + 1, self.k0, self.period, self.n_periods, self.output)

    # ------------------------------------------------------------------ rows on demand

    def _kernel_at(self, j: np.ndarray) -> np.ndarray:
        """g_c(j) for an integer array j (any shape), zero for j < 0: shape (n_channels, *j.shape)."""
        return self._padded[:, np.clip(j, -1, self.kernels.shape[1] - 1)]

    def rows(self, idx: np.ndarray) -> np.ndarray:
        """Rows ``idx`` of R, shape (len(idx), size): differences of the step response.

        Row k holds pulse(m − i p) over the periods i (m = k − k0), a slice of the padded
        pulses with stride −p: one strided copy per row, no index arithmetic per entry. The
        pulses are g(j) − g(j − p) as computed once, so the entries are those of the explicit
        difference bit for bit."""
        idx = np.asarray(idx, dtype=np.int64)
        n, p, n_ch = self.n_periods, self.period, self.n_channels
        m = self.first - self.k0 + idx
        out = np.empty((idx.size, n_ch, n))
        if idx.size:
            a = self._pulses
            # view[c, r, i] = a[c, n p + r − i p] for every lag r ≥ 0 (r − (n−1) p ≥ −(n−1) p ≥ −n p).
            view = np.lib.stride_tricks.as_strided(a[:, n * p:], shape=(n_ch, a.shape[1] - n * p, n),
                                                   strides=(a.strides[0], a.strides[1], -p * a.strides[1]),
                                                   writeable=False)
            out[:] = view[:, m, :].transpose(1, 0, 2)
            out[:, :, -1] = self._kernel_at(m - (n - 1) * p).T  # the last value holds: a step
        return out.reshape(idx.size, n_ch * n)

    # ------------------------------------------------------------------ products

    def _upsampled_conv(self, kernel: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, float]:
        """(kernel ⊛ w)(k − k0) at every row, w[i·p] = weights[i]; and an error bound."""
        out0 = self.first - self.k0  # the rows are the consecutive lags out0 … n_out − 1
        n_out = out0 + self.n_rows if self.n_rows else 0
        nz = np.flatnonzero(weights)
        if nz.size <= _SPARSE_TERMS:
            y = np.zeros(n_out)
            for i in nz:
                s = int(i) * self.period
                if s < n_out:
                    m = min(n_out - s, kernel.size)
                    y[s:s + m] += weights[i] * kernel[:m]
            err = (nz.size + 1) * _EPS * float(np.sum(np.abs(weights))) * float(np.max(np.abs(kernel), initial=0.0))
            return y[out0:], err
        w = np.zeros(min(n_out, (self.n_periods - 1) * self.period + 1))
        nw = min(self.n_periods, (w.size - 1) // self.period + 1)
        w[::self.period] = weights[:nw]
        a = kernel[:n_out]
        L = sfft.next_fast_len(a.size + w.size - 1, real=True)
        y = sfft.irfft(sfft.rfft(a, L) * sfft.rfft(w, L), L)[:n_out]
        err = _FFT_ERROR_C * math.log2(L) * _EPS * float(np.linalg.norm(a)) * float(np.linalg.norm(w))
        return y[out0:], err

    def _comb_sum(self, kernel: np.ndarray, weight: float) -> tuple[np.ndarray, float]:
        """Σ_i weight·kernel(k − s_i) over the n periods, every row: a difference of per-phase
        cumulative sums (O(samples)) for a constant weight.

        With m = k − k0, C(m) = Σ_{m' ≤ m, m' ≡ m (mod p)} kernel(m') is a cumulative sum over
        the rows of kernel reshaped to (·, p); the window of n periods is C(m) − C(m − n p),
        and the rows are consecutive m, so both terms are slices."""
        out0 = self.first - self.k0
        n_out = out0 + self.n_rows
        p, n = self.period, self.n_periods
        q_rows = -(-n_out // p)
        a = np.zeros(q_rows * p)
        m = min(kernel.size, a.size)
        a[:m] = kernel[:m]
        err = 2.0 * (q_rows + 1) * _EPS * float(np.sum(np.abs(a)))
        c = np.cumsum(a.reshape(q_rows, p), axis=0, out=a.reshape(q_rows, p)).reshape(-1)  # in place
        s = c[out0:n_out].copy()
        lag = out0 - n * p  # C(m − n p) for the first row; zero where m − n p < 0
        lo = max(0, -lag)
        if lo < self.n_rows:
            s[lo:] -= c[lag + lo:lag + self.n_rows]
        s *= weight
        return s, abs(weight) * err

    def _weighted(self, kernel: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, float]:
        if weights.size and np.all(weights == weights[0]) and weights[0] != 0.0:
            return self._comb_sum(kernel, float(weights[0]))
        return self._upsampled_conv(kernel, weights)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """R·x [output unit] at every row, for a stacked x of shape (size,)."""
        x = np.asarray(x, dtype=float).reshape(self.n_channels, self.n_periods)
        d = np.diff(x, axis=1, prepend=0.0)  # y(k) = Σ_i d_i g(k − s_i): increments of x
        return sum(self._upsampled_conv(g, di)[0] for g, di in zip(self.kernels, d))

    def rmatvec(self, w: np.ndarray) -> np.ndarray:
        """Rᵀ·w, shape (size,), for w of shape (n_rows,)."""
        w = np.asarray(w, dtype=float)
        n_out = self.first - self.k0 + self.n_rows
        full = np.zeros(n_out)
        full[self.first - self.k0:] = w
        out = []
        for g in self.kernels:
            # c(j) = Σ_k w(k) g(k − k0 − j): the correlation of w with g.
            a = g[:n_out]
            L = sfft.next_fast_len(a.size + n_out - 1, real=True)
            corr = sfft.irfft(sfft.rfft(full[::-1], L) * sfft.rfft(a, L), L)[:n_out][::-1]
            tails = corr[self.period * np.arange(self.n_periods)]  # Σ_k w(k) g(k − s_i)
            out.append(tails - np.append(tails[1:], 0.0))
        return np.concatenate(out)

    # ------------------------------------------------------------------ bounds at every row

    def abs_pulse(self, channel: int) -> np.ndarray:
        """|g(j) − g(j − p)| for every lag j: the magnitude of one channel's unit-pulse response
        (g(j) = 0 for j < 0), one pass without a shifted copy."""
        g, p = self.kernels[channel], self.period
        out = np.empty_like(g)
        np.abs(g[:p], out=out[:p])
        np.subtract(g[p:], g[:-p] if p < g.size else g[:0], out=out[p:])
        np.abs(out[p:], out=out[p:])
        return out

    def center_and_spread(self, lo: np.ndarray, hi: np.ndarray, channel: int) -> tuple[np.ndarray, np.ndarray, float]:
        """One channel's R_c·c and Σ_i |R_c[k, i]|·w_i at every row (c, w: box centre and
        half-width of that channel), and an absolute error bound of both; the maximum over
        the box of ±R_c[k]·x_c is ±(R_c c)[k] + spread[k]."""
        g = self.kernels[channel]
        c, w = (lo + hi) / 2, (hi - lo) / 2
        y, e1 = self._upsampled_conv(g, np.diff(c, prepend=0.0))
        pulse = self.abs_pulse(channel)
        s, e2 = self._weighted(pulse, w)
        # The last column is a step: swap its |pulse| term for |step|.
        j0 = self.first - (self.k0 + (self.n_periods - 1) * self.period)
        last = w[-1] * (np.abs(self._lagged(g, j0)) - self._lagged(pulse, j0))
        err = e1 + e2 + 4 * _EPS * (np.max(np.abs(s), initial=0.0) + np.max(np.abs(last), initial=0.0))
        return y, s + last, err

    def _lagged(self, a: np.ndarray, j0: int) -> np.ndarray:
        """a(j0 + r) for every row r (zero for negative lags): a slice, no gather."""
        out = np.zeros(self.n_rows)
        lo = max(0, -j0)
        if lo < self.n_rows:
            out[lo:] = a[j0 + lo:j0 + self.n_rows]
        return out

    def step_terms(self, channel: int, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """For x written as increments d (x_i = Σ_{s ≤ i} d_s), R[k]·x = Σ_s d_s T_s(k) with
        T_s(k) = g(k − s_s): returns Σ_s φ_s T_s(k), Σ_s |T_s(k)|, max_s |T_s(k)| at every
        row for one channel, and an absolute error bound (ramp and TV relaxation bounds)."""
        g = self.kernels[channel]
        lin, e1 = self._upsampled_conv(g, phi)
        total, e2 = self._comb_sum(np.abs(g), 1.0)
        return lin, total, self._window_max(np.abs(g)), e1 + e2

    def _window_max(self, a: np.ndarray) -> np.ndarray:
        """max_s a(k − s_s) over the n periods (a(j) = 0 for j < 0), every row: a sliding
        maximum per phase."""
        out = self.first - self.k0 + np.arange(self.n_rows)
        n_out = int(out[-1]) + 1 if out.size else 0
        p, n = self.period, self.n_periods
        q_rows = -(-n_out // p)
        b = np.zeros(q_rows * p)
        m = min(a.size, b.size)
        b[:m] = a[:m]
        b = b.reshape(q_rows, p)
        # Window of the n most recent phases m ∈ [q − n + 1, q]: pad n − 1 zeros in front.
        padded = np.concatenate([np.zeros((n - 1, p)), b], axis=0)
        # A centred filter's window at i is [i − n//2, i − n//2 + n − 1]; the trailing window of
        # original phase q is padded rows [q, q + n − 1], i.e. centre q + n//2.
        mx = maximum_filter1d(padded, size=n, axis=0, mode="constant") if n > 1 else padded
        q, r = out // p, out % p
        return mx[q + n // 2, r]


def _samples(value: float, dt: float, what: str) -> int:
    k = round(value / dt)
    if abs(k * dt - value) > 1e-9 * max(1.0, abs(value)):
        raise GridMismatchError(f"{what}={value!r} is not an integer multiple of dt={dt!r}")
    return k


def pulse_response(loop: ClosedLoop, joint: JointSet, output: str = "df",
                   horizon: float | None = None) -> PulseResponse:
    """The map y = R·x for ``output`` over (grid.t0, horizon] (default the grid's horizon).

    The last period's value holds after the grid ends (as :class:`PiecewiseConstant` does),
    so a horizon beyond the grid sees the last deviation as a step. The result is cached on
    the loop (O(samples) memory): sets on one grid (the 16 budgets of Table 3) share it.
    """
    require_loop(loop, "pulse_response")
    h = joint.grid.horizon if horizon is None else horizon
    g = joint.grid
    key = ("pulse", joint.names, g.t0, g.tau, g.n_periods, output, h)
    if key not in loop._cache:
        loop._cache[key] = _pulse_response(loop, joint, output, h)
    return loop._cache[key]


def _pulse_response(loop: ClosedLoop, joint: JointSet, output: str, horizon: float) -> PulseResponse:
    grid = joint.grid
    if horizon < grid.horizon - 1e-12:
        raise GridMismatchError(f"horizon={horizon!r} is before the grid's horizon={grid.horizon!r}")
    dt = loop.dt
    k0 = _samples(grid.t0, dt, "t0")
    kp = _samples(grid.tau, dt, "tau")
    kh = _samples(horizon, dt, "horizon")
    names = joint.names
    unknown = [n for n in names if n not in loop.inputs]
    if unknown:
        raise GridMismatchError(f"set channels={unknown} are not loop inputs {list(loop.inputs)}")
    # A unit step at t = 0 per channel, up to the latest lag any row needs: kh − k0. Blocks of
    # the grid's period, so the simulator's lifted matrices are those the re-simulation of
    # the worst trajectory uses too (computed once per loop).
    every = step_responses(loop, output, (kh - k0) * dt, grid.tau)
    steps = np.ascontiguousarray(every[[loop.inputs.index(n) for n in names]])
    steps.setflags(write=False)  # shared through the loop's cache
    k = np.arange(k0 + 1, kh + 1)
    return PulseResponse(k * dt, steps, k0 + 1, k0, kp, grid.n_periods, output)


def to_inputs(joint: JointSet, x: tuple[np.ndarray, ...] | np.ndarray) -> dict[str, PiecewiseConstant]:
    """Per-channel deviations on the grid → loop inputs (zero before t0, last value held)."""
    grid: PeriodGrid = joint.grid
    lead = round(grid.t0 / grid.tau)
    if abs(lead * grid.tau - grid.t0) > 1e-9:
        raise GridMismatchError(f"t0={grid.t0!r} is not a multiple of tau={grid.tau!r}")
    parts = joint.split(x)
    return {n: PiecewiseConstant(grid.tau, np.concatenate([np.zeros(lead), p])) for n, p in zip(joint.names, parts)}
