"""Automatic voltage regulator (AVR) loop of the diesel generator (paper Fig. AVR, Eq. 15).

G(s) = K_a/(1+sT_a) · K_e/(1+sT_e) · K_g/(1+sT_g) · K_r/(1+sT_r). With Appendix A values
G(s) = 10/(1 + 1.51s + 0.555s² + 0.0454s³ + 0.0004s⁴); the paper prints 0.004 s⁴,
a typo (docs/reproduction.md).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control as ct

from ._validate import ParameterError, require_parameters, require_positive

__all__ = ["AVRParameters", "APPENDIX_A_AVR", "avr_forward", "avr_sensor", "avr_open_loop"]


@dataclass(frozen=True, slots=True)
class AVRParameters:
    """Amplifier, exciter, generator and sensor of the AVR loop.

    Attributes
    ----------
    K_a, T_a : float
        Amplifier gain [-] and time constant [s].
    K_e, T_e : float
        Exciter gain [-] and time constant [s].
    K_g, T_g : float
        Generator gain [-] and time constant [s].
    K_r, T_r : float
        Sensor gain [-] and time constant [s].
    """

    K_a: float = 10.0
    T_a: float = 0.1
    K_e: float = 1.0
    T_e: float = 0.4
    K_g: float = 1.0
    T_g: float = 1.0
    K_r: float = 1.0
    T_r: float = 0.01

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            require_positive("AVRParameters", name, getattr(self, name))

    def with_(self, **changes: float) -> "AVRParameters":
        """Return a copy with some parameters replaced (validated again)."""
        unknown = set(changes) - set(self.__dataclass_fields__)
        if unknown:
            raise ParameterError(f"AVRParameters: unknown parameter(s) {sorted(unknown)}")
        return replace(self, **changes)


APPENDIX_A_AVR = AVRParameters()
"""Appendix A: K_a=10, T_a=0.1 s, K_e=1, T_e=0.4 s, K_g=1, T_g=1 s, K_r=1, T_r=0.01 s."""


def avr_forward(p: AVRParameters = APPENDIX_A_AVR) -> ct.StateSpace:
    """Amplifier·exciter·generator, input ``u`` (exciter command) → output ``Vt`` [p.u.]."""
    require_parameters("avr_forward", p, AVRParameters)
    g = ct.tf([p.K_a], [p.T_a, 1]) * ct.tf([p.K_e], [p.T_e, 1]) * ct.tf([p.K_g], [p.T_g, 1])
    return ct.ss(g, inputs=["u"], outputs=["Vt"], name="avr_forward")


def avr_sensor(p: AVRParameters = APPENDIX_A_AVR) -> ct.StateSpace:
    """Voltage sensor K_r/(1+sT_r), input ``Vt`` → output ``Vs`` [p.u.]."""
    require_parameters("avr_sensor", p, AVRParameters)
    return ct.ss(ct.tf([p.K_r], [p.T_r, 1]), inputs=["Vt"], outputs=["Vs"], name="avr_sensor")


def avr_open_loop(p: AVRParameters = APPENDIX_A_AVR) -> ct.TransferFunction:
    """G(s) of Eq. 15: u → sensed voltage V_s (the DOBC nominal model for the AVR)."""
    require_parameters("avr_open_loop", p, AVRParameters)
    # Multiplied as transfer functions: converting the state space back would leave
    # 1e-12 round-off numerator terms that break relative-degree checks.
    factors = [(p.K_a, p.T_a), (p.K_e, p.T_e), (p.K_g, p.T_g), (p.K_r, p.T_r)]
    g = ct.tf([1.0], [1.0])
    for k, t in factors:
        g = g * ct.tf([k], [t, 1.0])
    return g
