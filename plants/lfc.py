"""Islanded PV-diesel load-frequency (LFC) model (paper Fig. LFC, Eqs. 4-5).

Blocks: governor 1/(1+sT_g), diesel 1/(1+sT_d), PV path 1/(1+sT_VSC)·1/(1+sT_LC),
power system K_p/(1+sT_p) with K_p = 1/D and T_p = 2H/(f°D) (Elgerd; the paper
prints T_p = 2HD/f°, a typo, see docs/reproduction.md). PV and DG power add, load
subtracts, at the power-system input. The droop 1/R is *not* closed here: it acts
on the measured frequency, which may be delayed, so the loop assembly closes it
(:mod:`controllers.loops`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control as ct

from ._validate import ParameterError, require_parameters, require_positive

__all__ = ["LFCParameters", "APPENDIX_A_LFC", "lfc_plant", "lfc_nominal_model"]


@dataclass(frozen=True, slots=True)
class LFCParameters:
    """Parameters of the islanded LFC loop.

    Attributes
    ----------
    R : float
        Droop coefficient [Hz/p.u.].
    T_g : float
        Governor time constant [s].
    T_d : float
        Diesel engine time constant [s].
    f0 : float
        Nominal frequency [Hz].
    H : float
        Inertia constant [s].
    D : float
        Damping factor [p.u./Hz]; K_p = 1/D [Hz/p.u.].
    T_vsc : float
        PV voltage-source converter time constant [s].
    T_lc : float
        PV L-C filter time constant [s].
    """

    R: float = 2.4
    T_g: float = 0.0728
    T_d: float = 0.273
    f0: float = 50.0
    H: float = 1.0
    D: float = 0.0067
    T_vsc: float = 0.04
    T_lc: float = 0.004

    def __post_init__(self) -> None:
        for name in ("R", "T_g", "T_d", "f0", "H", "D", "T_vsc", "T_lc"):
            require_positive("LFCParameters", name, getattr(self, name))

    @property
    def K_p(self) -> float:
        """Power-system gain K_p = 1/D [Hz/p.u.] (paper Eq. 4)."""
        return 1.0 / self.D

    @property
    def T_p(self) -> float:
        """Power-system time constant T_p = 2H/(f°D) [s] (paper Eq. 5, corrected)."""
        return 2.0 * self.H / (self.f0 * self.D)

    def with_(self, **changes: float) -> "LFCParameters":
        """Return a copy with some parameters replaced (validated again)."""
        unknown = set(changes) - set(self.__dataclass_fields__)
        if unknown:
            raise ParameterError(f"LFCParameters: unknown parameter(s) {sorted(unknown)}")
        return replace(self, **changes)


APPENDIX_A_LFC = LFCParameters()
"""Appendix A of the paper: R=2.4, T_g=0.0728 s, T_d=0.273 s, f°=50 Hz, H=1 s, D=0.0067."""


def _lag(T: float, inp: str, out: str, name: str, gain: float = 1.0) -> ct.StateSpace:
    return ct.ss(ct.tf([gain], [T, 1.0]), inputs=[inp], outputs=[out], name=name)


def lfc_plant(p: LFCParameters = APPENDIX_A_LFC) -> ct.StateSpace:
    """Open LFC plant without droop.

    Inputs ``u_gov`` (governor set-point [p.u.]), ``dP_pv`` (PV power change at the
    array [p.u.]) and ``dP_L`` (load change [p.u.]); outputs ``df`` [Hz], ``dP_DG``
    (diesel power [p.u.]) and ``dP_pv_inj`` (PV power after VSC and filter [p.u.]).
    """
    require_parameters("lfc_plant", p, LFCParameters)
    gov = _lag(p.T_g, "u_gov", "x_gov", "governor")
    dsl = _lag(p.T_d, "x_gov", "dP_DG", "diesel")
    vsc = _lag(p.T_vsc, "dP_pv", "x_vsc", "vsc")
    lcf = _lag(p.T_lc, "x_vsc", "dP_pv_inj", "lc_filter")
    ps = _lag(p.T_p, "dP_net", "df", "power_system", gain=p.K_p)
    net = ct.summing_junction(["dP_DG", "dP_pv_inj", "-dP_L"], "dP_net", name="node")
    return ct.interconnect(
        [gov, dsl, vsc, lcf, ps, net],
        inputs=["u_gov", "dP_pv", "dP_L"],
        outputs=["df", "dP_DG", "dP_pv_inj"],
        name="lfc_plant",
    )


def lfc_nominal_model(p: LFCParameters = APPENDIX_A_LFC) -> ct.TransferFunction:
    """Nominal model G_n: u → Δf with the droop 1/R closed (relative degree 3).

    This is the DOBC nominal model of docs/reproduction.md; with it, Q = 1/(0.01s+1)³
    reproduces Table 3.
    """
    require_parameters("lfc_nominal_model", p, LFCParameters)
    chain = ct.tf([1.0], [p.T_g, 1.0]) * ct.tf([1.0], [p.T_d, 1.0]) * ct.tf([p.K_p], [p.T_p, 1.0])
    return ct.feedback(chain, 1.0 / p.R)
