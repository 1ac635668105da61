"""A PV–diesel–battery islanded microgrid in which the battery provides virtual inertia.

Structure
---------
The seed paper's islanded PV–diesel load-frequency model (:mod:`plants.lfc`: governor
1/(1+sT_g), diesel 1/(1+sT_d), PV inverter and filter 1/(1+sT_VSC)·1/(1+sT_LC), power system
K_p/(1+sT_p), droop 1/R) plus a battery energy storage system (ESS) under virtual inertia
control, the structure of

    T. Kerdphol, F. S. Rahman, Y. Mitani, K. Hongesombut, S. Küfeoğlu, "Virtual inertia
    control-based model predictive control for microgrid frequency stabilization considering
    high renewable energy integration", Sustainability 9(5), 773, 2017.
    doi:10.3390/su9050773

there: the ESS injects the inertia power ΔP_VI = −K_VI/(1 + s·T_VI) · dΔf/dt at the power
balance (a derivative of the frequency deviation through the first-order lag of the
storage and its inverter), ΔP_net = ΔP_DG + ΔP_PV + ΔP_VI − ΔP_L.

Where the numbers come from
---------------------------
* R, T_g, T_d, f°, H, D, T_VSC, T_LC: the seed paper's Appendix A
  (:data:`plants.APPENDIX_A_LFC`), so that ``K_vi = 0`` is exactly the paper's microgrid.
* Only the structure of the ESS block is taken from Kerdphol et al.; its two numbers were
  not taken from that paper (its parameter table was not consulted here) and are named
  choices: K_VI = 2·H/f° = 0.04 p.u./(Hz/s) makes the battery emulate as much inertia as the
  diesel set has (H_VI = K_VI·f°/2 = H = 1 s), and T_VI = T_VSC = 0.04 s gives the battery
  inverter the PV inverter's time constant. Both are keyword arguments (gridable in a spec
  as ``plant.parameters.K_vi``, ``plant.parameters.T_vi``).

Use
---
``examples/pv_diesel_battery.toml`` loads :func:`microgrid` with
``model = "examples.pv_diesel_battery:microgrid"`` and closes its control input ``u`` with
the paper's integral controller and DOBC (whose nominal model is :func:`nominal`, attached
as ``microgrid.nominal``; the signals' units are ``microgrid.units``).
"""

from __future__ import annotations

import control as ct

from plants import APPENDIX_A_LFC, LFCParameters

__all__ = ["K_VI", "T_VI", "microgrid", "nominal"]

K_VI = 2.0 * APPENDIX_A_LFC.H / APPENDIX_A_LFC.f0
"""Virtual inertia gain [p.u./(Hz/s)]: H_VI = K_VI·f°/2 equals the diesel set's H (a choice, see above)."""
T_VI = APPENDIX_A_LFC.T_vsc
"""ESS (battery inverter) time constant [s]: the PV inverter's T_VSC (a choice, see above)."""


def _params(H: float, D: float, R: float) -> LFCParameters:
    return APPENDIX_A_LFC.with_(H=H, D=D, R=R)


def _check(K_vi: float, T_vi: float) -> None:
    if not K_vi >= 0:
        raise ValueError(f"K_vi={K_vi!r} must be >= 0 [p.u./(Hz/s)]")
    if not T_vi > 0:
        raise ValueError(f"T_vi={T_vi!r} must be > 0 [s]")


def microgrid(H: float = APPENDIX_A_LFC.H, D: float = APPENDIX_A_LFC.D, R: float = APPENDIX_A_LFC.R,
              K_vi: float = K_VI, T_vi: float = T_VI) -> ct.StateSpace:
    """Open plant: inputs ``u`` (governor set-point), ``P_solar``, ``P_load`` [p.u.]; output ``freq`` [Hz].

    The droop 1/R acts on the frequency inside the plant; ``P_battery`` [p.u.] (the inertia
    power) is a second output. The signal names are the user's own: the spec maps them to
    the harness's (``dP_pv``, ``dP_L``, ``df``) in ``[plant.signals]``.
    """
    _check(K_vi, T_vi)
    p = _params(H, D, R)
    ps = ct.tf([p.K_p], [p.T_p, 1.0])
    blocks = [
        ct.ss(ct.tf([1.0], [p.T_g, 1.0]) * ct.tf([1.0], [p.T_d, 1.0]), inputs=["u_gov"], outputs=["dP_DG"],
              name="governor_diesel"),
        ct.ss(ct.tf([1.0], [p.T_vsc, 1.0]) * ct.tf([1.0], [p.T_lc, 1.0]), inputs=["P_solar"], outputs=["dP_pv_inj"],
              name="pv"),
        ct.ss(ps, inputs=["dP_net"], outputs=["freq"], name="power_system"),
        ct.ss(ct.tf([-K_vi, 0.0], [T_vi, 1.0]), inputs=["freq"], outputs=["P_battery"], name="ess_virtual_inertia"),
        ct.summing_junction(["dP_DG", "dP_pv_inj", "P_battery", "-P_load"], "dP_net", name="balance"),
        ct.summing_junction(["u", "-droop"], "u_gov", name="governor_input"),
        ct.ss([], [], [], [[1.0 / p.R]], inputs=["freq"], outputs=["droop"], name="droop"),
    ]
    return ct.interconnect(blocks, inputs=["u", "P_solar", "P_load"], outputs=["freq", "P_battery"],
                           name="pv_diesel_battery")


def nominal(H: float = APPENDIX_A_LFC.H, D: float = APPENDIX_A_LFC.D, R: float = APPENDIX_A_LFC.R,
            K_vi: float = K_VI, T_vi: float = T_VI) -> ct.TransferFunction:
    """DOBC nominal model u → Δf with droop and virtual inertia closed (relative degree 3)."""
    _check(K_vi, T_vi)
    p = _params(H, D, R)
    ps = ct.feedback(ct.tf([p.K_p], [p.T_p, 1.0]), ct.tf([K_vi, 0.0], [T_vi, 1.0]))
    chain = ct.tf([1.0], [p.T_g, 1.0]) * ct.tf([1.0], [p.T_d, 1.0]) * ps
    return ct.feedback(chain, 1.0 / p.R)


microgrid.nominal = nominal
# The units of the model's own signals: the report labels every value by them.
microgrid.units = {"freq": "Hz", "P_solar": "p.u.", "P_load": "p.u.", "P_battery": "p.u.", "u": "p.u."}
