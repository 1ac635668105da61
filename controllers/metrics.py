"""Performance indices of a time response (paper Tables 2 and 4).

All functions take sample times ``t`` [s] of shape (n,), finite and strictly increasing, and
responses of shape (n,) or (batch, n), and reduce over the last axis (:class:`MetricError`
otherwise). Integrals use the trapezoidal rule from t = 0 over
the whole simulated horizon; ITSE/ITAE weight by absolute time (docs/reproduction.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import trapezoid

__all__ = [
    "MetricError", "ise", "itse", "iae", "itae", "peak_abs", "peak_time", "nadir", "max_overshoot",
    "rocof", "SettlingBand", "settling_time",
]


class MetricError(ValueError):
    """A metric's input is invalid (sample times not increasing, shapes that do not match, a bad band)."""


def _e(e: np.ndarray) -> np.ndarray:
    e = np.asarray(e, dtype=float)
    if e.ndim == 0 or e.shape[-1] == 0:
        raise MetricError(f"response shape={e.shape} must be (..., n) with n >= 1 samples")
    return e


def _te(t: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample times and response, checked against each other."""
    e = _e(e)
    t = np.asarray(t, dtype=float)
    if t.shape != e.shape[-1:]:
        raise MetricError(f"t shape={t.shape} must be ({e.shape[-1]},), the response's last axis")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise MetricError(f"t={_preview(t)} must be finite and strictly increasing [s]")
    return t, e


def _preview(t: np.ndarray) -> str:
    return np.array2string(t, threshold=6, precision=4)


def ise(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of squared error ∫ e² dt [unit²·s]."""
    t, e = _te(t, e)
    return trapezoid(e ** 2, t, axis=-1)


def itse(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of time-weighted squared error ∫ t·e² dt [unit²·s²]."""
    t, e = _te(t, e)
    return trapezoid(t * e ** 2, t, axis=-1)


def iae(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of absolute error ∫ |e| dt [unit·s]."""
    t, e = _te(t, e)
    return trapezoid(np.abs(e), t, axis=-1)


def itae(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Integral of time-weighted absolute error ∫ t·|e| dt [unit·s²]."""
    t, e = _te(t, e)
    return trapezoid(t * np.abs(e), t, axis=-1)


def peak_abs(e: np.ndarray) -> np.ndarray:
    """Peak absolute deviation max |e| (Δf_max of Tables 3 and 4)."""
    return np.max(np.abs(_e(e)), axis=-1)


def peak_time(t: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Time [s] of the peak absolute deviation."""
    t, e = _te(t, e)
    return t[np.argmax(np.abs(e), axis=-1)]


def nadir(y: np.ndarray) -> np.ndarray:
    """Lowest value of the response (frequency nadir, negative for a drop)."""
    return np.min(_e(y), axis=-1)


def max_overshoot(y: np.ndarray) -> np.ndarray:
    """Maximum value of the response (MO of Table 2: the peak V_t in p.u., not a percentage)."""
    return np.max(_e(y), axis=-1)


def rocof(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Peak rate of change of the response, max |dy/dt| by first differences [unit/s] (n >= 2)."""
    t, y = _te(t, y)
    if t.size < 2:
        raise MetricError(f"rocof: t={_preview(t)} needs at least 2 samples")
    return np.max(np.abs(np.diff(y, axis=-1)) / np.diff(t), axis=-1)


@dataclass(frozen=True, slots=True)
class SettlingBand:
    """Tolerance band of a settling time.

    Attributes
    ----------
    width : float
        Half-width of the band, > 0: a fraction of the reference, < 1 (``mode="relative"``,
        e.g. 0.05 for ±5 %), or an absolute value in the response's unit (``mode="absolute"``).
    mode : str
        ``"relative"`` (to ``reference``), or ``"absolute"``.
    reference : str
        For relative bands: ``"peak"`` (the peak |y − final|, LFC) or ``"final"`` (the final
        value, AVR step responses).
    """

    width: float = 0.05
    mode: str = "relative"
    reference: str = "peak"

    def __post_init__(self) -> None:
        if (isinstance(self.width, bool) or not isinstance(self.width, (int, float, np.floating))
                or not (np.isfinite(self.width) and self.width > 0)):
            raise MetricError(f"SettlingBand: width={self.width!r} must be a finite number > 0")
        if self.mode not in ("relative", "absolute"):
            raise MetricError(f"SettlingBand: mode={self.mode!r} must be 'relative' or 'absolute'")
        if self.reference not in ("peak", "final"):
            raise MetricError(f"SettlingBand: reference={self.reference!r} must be 'peak' or 'final'")
        if self.mode == "relative" and self.width >= 1:
            raise MetricError(f"SettlingBand: width={self.width!r} must be < 1 (a fraction of the reference) "
                              "with mode='relative'")

    def describe(self) -> str:
        """Short text such as ``±5 % of peak`` for reports."""
        if self.mode == "absolute":
            return f"±{self.width:g} (absolute)"
        return f"±{100 * self.width:g} % of {self.reference}"


def settling_time(t: np.ndarray, y: np.ndarray, band: SettlingBand = SettlingBand(),
                  final: float = 0.0) -> np.ndarray:
    """Time [s] after which |y − final| stays inside the band (absolute time from t = 0).

    Returns NaN where the response has not settled by the end of the horizon, 0 where it
    never leaves the band.
    """
    if not isinstance(band, SettlingBand):
        raise MetricError(f"settling_time: band={band!r} must be a SettlingBand")
    if isinstance(final, bool) or not isinstance(final, (int, float, np.floating)) or not np.isfinite(final):
        raise MetricError(f"settling_time: final={final!r} must be a finite number")
    t, y = _te(t, y)
    dev = np.abs(y - final)
    if band.mode == "absolute":
        tol = np.full(dev.shape[:-1], band.width)
    elif band.reference == "peak":
        tol = band.width * np.max(dev, axis=-1)
    else:
        if final == 0:
            raise MetricError("settling_time: final=0.0: reference='final' needs final != 0")
        tol = np.full(dev.shape[:-1], band.width * abs(final))
    outside = dev > np.asarray(tol)[..., None]
    last = dev.shape[-1] - 1 - np.argmax(outside[..., ::-1], axis=-1)
    result = np.where(outside.any(axis=-1), t[np.minimum(last + 1, t.size - 1)], 0.0)
    return np.where(outside[..., -1], np.nan, result)
