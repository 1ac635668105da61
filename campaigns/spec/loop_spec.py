"""``[loop]``: sample time, measurement delay, horizon and settling band of every scenario."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ._values import SpecError, build, check_keys, nonnegative, positive, table_of

__all__ = ["LoopSpec", "parse_loop"]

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




def parse_loop(raw: dict | None, defaults: dict[str, float]) -> LoopSpec:
    """``[loop]`` on top of the plant's defaults (dt, horizon)."""
    t = dict(table_of("loop", raw if raw is not None else {}))
    check_keys(t, LoopSpec.KEYS, "loop.")
    return build(LoopSpec, {**defaults, **t}, "loop")
