"""Sampled-data closure of a measurement cut through a continuous delay τ ≥ dt (fractional allowed).

The open continuous system has inputs ``d`` (disturbances, held constant over each sample:
ZOH, exact) and ``m`` (the delayed measurement) and output ``y`` (the measurement, no
feedthrough). The loop is closed by m(t) = ŷ(t − τ), where ŷ interpolates the samples
y_j = y(j·dt) linearly (a first-order, triangle hold). Unlike a zero-order hold of the
delayed sample, which lags by a further dt/2 on average, the interpolated measurement is
delayed by exactly τ; its reconstruction error is O(dt²·ÿ).

With τ = N·dt + ε (N ≥ 1, 0 ≤ ε < dt), on [k·dt, k·dt + ε) the measurement runs between the
knots y_{k−N−1} and y_{k−N}, and on [k·dt + ε, (k+1)·dt) between y_{k−N} and y_{k−N+1}. Each
piece is affine in time, so the state update over each sub-interval is exact (the block
exponential of [[A, B, 0], [0, 0, I], [0, 0, 0]] gives the value and slope gains; the
modified-z split of the sample interval at ε). The discrete state is x_k plus a register
of the N (ε = 0) or N + 1 past samples of y.

The loop's matrices grow with the square of its states: a delay whose closure would need more
than half the machine's memory is refused before anything is allocated (``ControllerError``
naming the delay, its states and the memory).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from ._errors import ControllerError
from .memory import default_max_memory

__all__ = ["CLOSURE_BYTES_PER_STATE_SQUARED", "delay_split", "delayed_closure"]

CLOSURE_BYTES_PER_STATE_SQUARED = 20
"""Memory of one closure and its loop per squared state count (``tracemalloc`` peaks of
``lfc_loop`` with 206–806 delay states: 17–20 B) [B]."""


def delay_split(delay: float, dt: float) -> tuple[int, float]:
    """(N, ε) with τ = N·dt + ε, 0 ≤ ε < dt; ε snapped to 0 within 1e-9 relative."""
    if not (isinstance(delay, (int, float)) and math.isfinite(delay) and delay >= 0):
        raise ControllerError(f"delay={delay!r} must be a finite number >= 0 [s]")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ControllerError(f"dt={dt!r} must be a finite number > 0 [s]")
    n = round(delay / dt)
    if abs(n * dt - delay) <= 1e-9 * max(1.0, delay):
        return n, 0.0
    n = math.floor(delay / dt)
    return n, delay - n * dt


def _hold_gains(a: np.ndarray, b: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Φ(t), Γ0(t) = ∫₀ᵗ e^{A(t−s)} B ds and Γ1(t) = ∫₀ᵗ e^{A(t−s)} B s ds."""
    n, m = a.shape[0], b.shape[1]
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n], big[:n, n:n + m], big[n:n + m, n + m:] = a, b, np.eye(m)
    e = expm(big * t)
    return e[:n, :n], e[:n, n:n + m], e[:n, n + m:]


def delayed_closure(a, b_d, b_m, c_y, c_out, d_out_d, d_out_m, dt: float, delay: float):
    """Discrete (A, B, C, D) of the loop closed through the interpolated delay (module docstring).

    Parameters
    ----------
    a, b_d, b_m : ndarray
        Continuous open system: x' = A x + B_d d + B_m m.
    c_y : ndarray
        Measurement y = C_y x (p rows, p = number of measured channels = columns of B_m).
    c_out, d_out_d, d_out_m : ndarray
        Reported outputs C x + D_d d + D_m m, sampled at the instants k·dt.
    dt, delay : float
        Sample time and delay τ [s]; τ ≥ dt.
    """
    n_delay, eps = delay_split(delay, dt)
    if n_delay < 1:
        raise ControllerError(f"delay={delay!r}: a delay below one sample dt={dt!r} needs the next sample; "
                              "use delay=0, a delay >= dt, or a smaller dt")
    n, p = a.shape[0], c_y.shape[0]
    regs = n_delay + (1 if eps > 0 else 0)  # past samples y_{k-1} … y_{k-regs}
    size = n + regs * p
    need = CLOSURE_BYTES_PER_STATE_SQUARED * float(size) ** 2
    limit = default_max_memory()
    if need > limit:
        raise ControllerError(f"delay={delay!r}: {size} states at dt={dt!r} need about {need / 2**30:.3g} GiB "
                              f"to build the loop, more than half the machine's memory ({limit / 2**30:.3g} GiB)")

    def sample(i: int) -> np.ndarray:  # y_{k-i} as a row block of the state z_k
        s = np.zeros((p, size))
        if i == 0:
            s[:, :n] = c_y
        elif i <= regs:
            s[:, n + (i - 1) * p:n + i * p] = np.eye(p)
        return s

    old, mid, new = sample(n_delay + 1), sample(n_delay), sample(n_delay - 1)
    a1, b1 = old + (mid - old) * (dt - eps) / dt, (mid - old) / dt   # value at k·dt and slope on [0, ε)
    a2, b2 = mid, (new - mid) / dt                                   # value at k·dt + ε and slope after
    b = np.hstack([b_d, b_m])
    nd = b_d.shape[1]
    phi1, g01, g11 = _hold_gains(a, b, eps)
    phi2, g02, g12 = _hold_gains(a, b, dt - eps)
    lift = np.zeros((n, size))
    lift[:, :n] = np.eye(n)
    x_next = (phi2 @ (phi1 @ lift + g01[:, nd:] @ a1 + g11[:, nd:] @ b1) + g02[:, nd:] @ a2 + g12[:, nd:] @ b2)
    ad = np.zeros((size, size))
    ad[:n] = x_next
    for i in range(regs):  # the register shifts: y_{k-i} becomes y_{(k+1)-(i+1)}
        ad[n + i * p:n + (i + 1) * p] = sample(i)
    bd = np.zeros((size, nd))
    bd[:n] = phi2 @ g01[:, :nd] + g02[:, :nd]  # the full-interval ZOH of the disturbances
    cd = c_out @ lift + d_out_m @ a1
    return ad, bd, cd, np.asarray(d_out_d, dtype=float)
