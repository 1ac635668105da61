"""Power and state-of-charge limits of the battery in :mod:`examples.pv_diesel_battery`.

The battery there injects the virtual-inertia power P_battery = −K_VI/(1 + s·T_VI)·dΔf/dt at
the power balance. A real storage unit caps that power at its inverter rating and stops when
its state of charge reaches a bound. :func:`battery_loop` builds the same microgrid as a
:class:`controllers.LimitedLoop` whose signal ``P_battery`` can carry a
:class:`controllers.Saturation` (power) and a :class:`controllers.EnergyLimit` (energy drawn,
the integral of P_battery), besides the diesel limits on the LFC signals.

The two presets are named choices for a small storage unit (the example's source, Kerdphol et
al. 2017, was not consulted for ratings): an inverter rated 10 % of the diesel set and an
energy headroom of 1 p.u.·s either way (one second at the diesel's rating, 1/36 of a minute at
the inverter's).
"""

from __future__ import annotations

from collections.abc import Sequence

import control as ct

from controllers import (DIESEL_LIMITS, DOBC, LFC_LIMIT_SIGNALS, EnergyLimit, Integral, LimitedLoop, LimitElement,
                         QFilter, Saturation, limited_loop)
from controllers.limited import lfc_blocks
from plants import APPENDIX_A_LFC

from .pv_diesel_battery import K_VI, T_VI, nominal

__all__ = ["BATTERY_POWER_LIMIT", "BATTERY_ENERGY_LIMIT", "BATTERY_LIMITS", "battery_loop", "battery_dobc"]

BATTERY_POWER_LIMIT = Saturation("P_battery", -0.1, 0.1)
"""Inverter rating ±0.1 p.u. of the diesel set (a named choice, module docstring)."""
BATTERY_ENERGY_LIMIT = EnergyLimit("P_battery", -1.0, 1.0)
"""Energy headroom ±1 p.u.·s about the operating state of charge (a named choice, module docstring)."""
BATTERY_LIMITS = (BATTERY_POWER_LIMIT, BATTERY_ENERGY_LIMIT)
"""Both battery limits, power first."""


def battery_dobc(K_vi: float = K_VI, T_vi: float = T_VI) -> DOBC:
    """The paper's LFC DOBC, Q = 1/(0.01s+1)³, on this microgrid's nominal model."""
    return DOBC(QFilter(3, 0.01), nominal(K_vi=K_vi, T_vi=T_vi))


def battery_loop(limits: Sequence[LimitElement] = BATTERY_LIMITS + DIESEL_LIMITS, *, K_vi: float = K_VI,
                 T_vi: float = T_VI, base: Integral = Integral(0.2), dobc: DOBC | None = None,
                 dt: float = 0.01) -> LimitedLoop:
    """The PV–diesel–battery microgrid closed by the paper's controllers, with limits.

    Inputs ``dP_pv``, ``dP_L`` [p.u.]; outputs ``df`` [Hz], ``u``, ``dP_DG``, ``d_actual``, ``P_battery`` [p.u.];
    limitable signals those of :data:`controllers.LFC_LIMIT_SIGNALS` and ``P_battery``.
    """
    p = APPENDIX_A_LFC
    blocks = lfc_blocks(p, base, dobc, extra_power=("P_battery",))
    blocks.append(ct.ss(ct.tf([-K_vi, 0.0], [T_vi, 1.0]), inputs=["df"], outputs=["P_battery"], name="ess"))
    name = "PV-diesel-battery " + ("DOBC" if dobc else "Integral")
    return limited_loop(blocks, ["dP_pv", "dP_L"], ["df", "u", "dP_DG", "d_actual", "P_battery"],
                        LFC_LIMIT_SIGNALS + ("P_battery",), limits, name=name, dt=dt)
