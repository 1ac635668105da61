"""``[loop]``: sample time, measurement delay, horizon and settling band of every scenario."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from .values import SpecError, build, check_keys, format_bytes, nonnegative, positive, table_of

__all__ = ["LOOP_BYTES_PER_STATE_SQUARED", "MAX_DELAY_STATES", "LoopSpec", "check_delay_states", "delay_states",
           "parse_loop"]

MAX_DELAY_STATES = 1000
"""Most delay registers (delay / dt) a loop may carry. Each is a state of the discrete loop, whose
build (discretisation, eigenvalues) grows with the square to the cube of its states, once per
design and grid point: 806 states took 13 s on the 2-core development machine, so 1000 take
about 20 s per loop. Above it, use a larger ``dt`` or a shorter ``delay``."""
LOOP_BYTES_PER_STATE_SQUARED = 20
"""Memory of building one closed loop, per squared state count (``tracemalloc`` peaks of
``controllers.lfc_loop`` with 206–806 delay states: 17–20 B) [B]."""


def delay_states(delay: float, dt: float) -> int:
    """Delay registers of a loop with measurement delay ``delay`` [s] at sample time ``dt`` [s]:
    ⌈delay/dt⌉ (the interpolated delay keeps one more past sample for a fractional part)."""
    return math.ceil(delay / dt * (1 - 1e-9)) if delay > 0 else 0


def check_delay_states(key: str, delay: float, dt: float) -> int:
    """:func:`delay_states`, refused (``SpecError`` naming ``key``) above :data:`MAX_DELAY_STATES`."""
    n = delay_states(delay, dt)
    if n > MAX_DELAY_STATES:
        raise SpecError(f"needs delay/dt={n:.4g} delay states at dt={dt!r}, more than MAX_DELAY_STATES="
                        f"{MAX_DELAY_STATES} (each loop would need about "
                        f"{format_bytes(LOOP_BYTES_PER_STATE_SQUARED * float(n) ** 2)} of memory to build); "
                        f"use a larger dt or a shorter delay", key=key, value=delay)
    return n

@dataclass(frozen=True, slots=True)
class LoopSpec:
    """Sampling, measurement delay, horizon and settling band shared by every scenario.

    Attributes
    ----------
    dt : float
        Sample time [s].
    delay : float
        Measurement delay τ [s] on the measured output: 0, or at least ``dt`` (any τ ≥ dt, not
        only multiples; the delayed samples are interpolated, see :mod:`controllers.loops`).
    horizon : float
        Simulated (and worst-case analysis) horizon [s]; indices integrate from t = 0.
    settling_band : float
        Settling band as a fraction of the peak (LFC, lab) or the final value (AVR) [-].
    """

    dt: float = 1e-3
    delay: float = 0.0
    horizon: float = 30.0
    settling_band: float = 0.05

    KEYS: ClassVar[tuple[str, ...]] = ("dt", "delay", "horizon", "settling_band")

    def __post_init__(self) -> None:
        object.__setattr__(self, "dt", positive("dt", self.dt))
        object.__setattr__(self, "delay", nonnegative("delay", self.delay))
        object.__setattr__(self, "horizon", positive("horizon", self.horizon))
        band = positive("settling_band", self.settling_band)
        if band >= 1:
            raise SpecError("must be < 1 (a fraction)", key="settling_band", value=self.settling_band)
        object.__setattr__(self, "settling_band", band)
        if 0 < self.delay < self.dt * (1 - 1e-9):
            raise SpecError(f"must be 0 or >= dt={self.dt!r} (a shorter delay needs the next sample)", key="delay",
                            value=self.delay)
        if self.horizon < 10 * self.dt:
            raise SpecError(f"must be at least 10 samples of dt={self.dt!r}", key="horizon", value=self.horizon)
        check_delay_states("delay", self.delay, self.dt)


def parse_loop(raw: dict | None, defaults: dict[str, float]) -> LoopSpec:
    """``[loop]`` on top of the plant's defaults (dt, horizon)."""
    t = dict(table_of("loop", raw if raw is not None else {}))
    check_keys(t, LoopSpec.KEYS, "loop.")
    return build(LoopSpec, {**defaults, **t}, "loop")
