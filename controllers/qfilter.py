"""Q-filter of the disturbance observer, Q(s) = 1/(λs+1)ⁿ (paper Eq. 16)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from ._errors import ControllerError

__all__ = ["MAX_ORDER", "QFilter"]

MAX_ORDER = 10
"""Highest admissible filter order n. The paper uses 2–4; beyond about 12 the realisation of
(λs+1)ⁿ loses every digit (n = 16 at λ = 0.01 s gives a spuriously unstable DOBC loop, n = 32
overflows the discretisation)."""


@dataclass(frozen=True, slots=True)
class QFilter:
    """Low-pass Q-filter 1/(λs+1)ⁿ.

    Attributes
    ----------
    order : int
        Filter order n [-]; must be at least the relative degree of the nominal model.
    lam : float
        Time constant λ [s].
    """

    order: int
    lam: float

    def __post_init__(self) -> None:
        if not isinstance(self.order, (int, np.integer)) or isinstance(self.order, bool) or self.order < 1:
            raise ControllerError(f"QFilter: order={self.order!r} must be an integer >= 1")
        if self.order > MAX_ORDER:
            raise ControllerError(f"QFilter: order={self.order!r} must be <= MAX_ORDER={MAX_ORDER}")
        if not isinstance(self.lam, (int, float)) or not math.isfinite(self.lam) or self.lam <= 0:
            raise ControllerError(f"QFilter: lam={self.lam!r} must be a finite number > 0")

    def tf(self) -> ct.TransferFunction:
        """Q(s) as a python-control transfer function."""
        den = np.poly1d([self.lam, 1.0]) ** int(self.order)
        return ct.tf([1.0], den.coeffs)

    def response(self, omega: float | np.ndarray) -> np.ndarray:
        """Complex frequency response Q(jω), ω [rad/s]."""
        return (1.0 + 1j * self.lam * np.asarray(omega, dtype=float)) ** (-int(self.order))

    def gain_db(self, omega: float | np.ndarray) -> np.ndarray:
        """Gain of Q(jω) [dB] (closed form −10·n·log10(1 + (λω)²))."""
        return -10.0 * self.order * np.log10(1.0 + (self.lam * np.asarray(omega, dtype=float)) ** 2)

    def phase_deg(self, omega: float | np.ndarray) -> np.ndarray:
        """Phase of Q(jω) [deg] (closed form −n·atan(λω), unwrapped)."""
        return -self.order * np.degrees(np.arctan(self.lam * np.asarray(omega, dtype=float)))

    def cutoff(self, level_db: float = -3.0) -> float:
        """Frequency [rad/s] where the gain first reaches ``level_db`` [dB] (default −3 dB).

        Closed form ω_c = sqrt(10^(−level/(10 n)) − 1)/λ; for n = 4 and −3 dB, 0.435/λ.
        """
        if not level_db < 0:
            raise ControllerError(f"QFilter.cutoff: level_db={level_db!r} must be < 0")
        return math.sqrt(10.0 ** (-level_db / (10.0 * self.order)) - 1.0) / self.lam
