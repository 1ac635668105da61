"""Laboratory microgrid plant identified by the paper (Sec. Plant Model Identification).

G(s) = b0/(s² + a1 s + a0) with b0 = 2.68e5, a1 = 303.4, a0 = 4661: duty cycle of the
armature buck converter → frequency deviation [Hz] (MATLAB system identification, 98.3 % fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct

from ._validate import require_parameters, require_positive

__all__ = ["LabParameters", "PAPER_LAB", "lab_plant"]


@dataclass(frozen=True, slots=True)
class LabParameters:
    """Second-order identified lab plant b0/(s² + a1 s + a0).

    Attributes
    ----------
    b0 : float
        Numerator gain [Hz/s²].
    a1 : float
        First-order denominator coefficient [1/s].
    a0 : float
        Zeroth-order denominator coefficient [1/s²].
    """

    b0: float = 2.68e5
    a1: float = 303.4
    a0: float = 4661.0

    def __post_init__(self) -> None:
        for name in ("b0", "a1", "a0"):
            require_positive("LabParameters", name, getattr(self, name))


PAPER_LAB = LabParameters()
"""The paper's identified plant 2.68e5/(s² + 303.4s + 4661)."""


def lab_plant(p: LabParameters = PAPER_LAB) -> ct.TransferFunction:
    """The identified lab plant as a transfer function (input ``u``, output ``y``)."""
    require_parameters("lab_plant", p, LabParameters)
    return ct.tf([p.b0], [1.0, p.a1, p.a0], inputs=["u"], outputs=["y"], name="lab_plant")
