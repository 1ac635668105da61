"""The paper's settings: every value that reproduces its tables, named and documented.

:class:`PaperSettings` is the ``[settings]`` table of a ``kind = "paper"`` campaign; the
values the paper leaves out carry their source (docs/reproduction.md), never constants in code.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields, replace

from controllers import avr_dobc, lab_dobc, lfc_dobc
from plants import APPENDIX_A_AVR, APPENDIX_A_LFC, AVRParameters, LFCParameters

from .values import SpecError, boolean, check_keys, integer, number, string, table_of
from .loop_spec import MAX_DELAY_STATES, delay_states

__all__ = ["PaperSettings", "PAPER_SETTINGS", "AVR_DOBC_STRUCTURES", "STEP_PERIOD", "parse_settings"]

AVR_DOBC_STRUCTURES = ("feedforward", "observer")
"""DOBC structures of the AVR loop (:func:`controllers.avr_loop`)."""
STEP_PERIOD = 0.1
"""Hold period [s] of the disturbance steps of Table 4 and the lab case (t_step lies on it)."""


@dataclass(frozen=True, slots=True)
class PaperSettings:
    """Every setting that reproduces the paper's tables (docs/reproduction.md gives the sources).

    Attributes
    ----------
    lfc : LFCParameters
        LFC plant (Appendix A).
    avr : AVRParameters
        AVR plant (Appendix A).
    dt : float
        Sample time [s] of the LFC and AVR loops.
    t_step : float
        Time of the disturbance steps [s] (1 s, not 0).
    lfc_horizon : float
        Horizon [s] over which LFC indices are integrated from t = 0.
    K_i : float
        LFC integral gain [p.u./(Hz·s)], not in the paper; 0.2 reproduces Table 4 Integral.
    q_order, q_lambda : int, float
        LFC DOBC Q-filter 1/(λs+1)ⁿ: n = 3, λ = 0.01 s reproduce Tables 3 and 4.
    dP_pv, dP_L : float
        Table 4 disturbance steps [p.u.] (printed: −0.066 and +0.133).
    delay : float
        Communication delay on the frequency measurement in Case C [s].
    noise_power : float
        Case D load white-noise power [p.u.²·s], as Simulink's band-limited white noise
        (not in the paper; its Case D indices move < 2 % from Case B, so it is small:
        1e-9 gives a sample standard deviation of 3.2e-4 p.u.).
    noise_sample_time : float
        Case D noise sample (hold) time [s]; sample variance = power / sample time.
    noise_seed : int
        Seed of the Case D noise.
    settling_band : float
        Settling band, fraction of the peak |Δf| (LFC) or of the final value (AVR).
    avr_horizon : float
        Horizon [s] of the AVR step responses.
    avr_dobc_structure : str
        ``"feedforward"`` (closest structure found) or ``"observer"`` (textbook DOB).
    avr_q_order, avr_q_lambda : int, float
        AVR Q-filter (paper Eq. 16: n = 4, λ = 0.01 s).
    avr_delay : float
        Table 2 Case B delay on the sensed voltage [s].
    lab_K_i, lab_q_order, lab_q_lambda : float, int, float
        Lab loop: integral 0.01, Q = 1/(0.02s+1)² (paper Sec. plant identification).
    lab_dt, lab_horizon : float
        Lab sample time and horizon [s].
    lab_integral_peak : float
        The lab disturbance is scaled so that the integral loop's peak equals this [Hz]
        (the rig's input units are unknown; only ratios are compared).
    pv_forecast, load_forecast : float
        Forecasts P_f [p.u.] implied by Table 3's printed steps (0.165, 0.333).
    wc_t0, wc_horizon, wc_tau : float
        Worst-case period grid [s]: ΔP piecewise constant on τ = 0.1 s from 1 s to 20 s.
    pv_ramp : float
        PV ramp limit of the ``ramp`` sets [p.u./s]: 10 % of the PV forecast per second,
        the order of cloud-edge irradiance ramps (~100 W/m²/s on a 1000 W/m² array).
    tv_swings : float
        Total-variation budget of the ``tv`` sets, in full swings (P_max − P_min) per channel.
    budget_load_max : float
        Upper per-period load bound of the ``budget`` sets, in multiples of the forecast
        (PV may go anywhere in [0, ζᵘ·P_f]); wider than the budget so that it binds.
    wc_lp_budget : int
        Most LPs per worst-case search of the ramp and tv sets; beyond it the result is
        reported with its certified gap (status ``gap_limited``).
    """

    lfc: LFCParameters = APPENDIX_A_LFC
    avr: AVRParameters = APPENDIX_A_AVR
    dt: float = 1e-3
    t_step: float = 1.0
    lfc_horizon: float = 30.0
    K_i: float = 0.2
    q_order: int = 3
    q_lambda: float = 0.01
    dP_pv: float = -0.066
    dP_L: float = 0.133
    delay: float = 0.02
    noise_power: float = 1e-9
    noise_sample_time: float = 0.01
    noise_seed: int = 2023
    settling_band: float = 0.05
    avr_horizon: float = 10.0
    avr_dobc_structure: str = "feedforward"
    avr_q_order: int = 4
    avr_q_lambda: float = 0.01
    avr_delay: float = 0.02
    lab_K_i: float = 0.01
    lab_q_order: int = 2
    lab_q_lambda: float = 0.02
    lab_dt: float = 1e-4
    lab_horizon: float = 10.0
    lab_integral_peak: float = 2.4
    pv_forecast: float = 0.165
    load_forecast: float = 0.333
    wc_t0: float = 1.0
    wc_horizon: float = 20.0
    wc_tau: float = 0.1
    pv_ramp: float = 0.0165
    tv_swings: float = 1.0
    budget_load_max: float = 2.0
    wc_lp_budget: int = 80

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"PaperSettings: {f.name}={v!r} must be finite")
        for name in ("dt", "lfc_horizon", "avr_horizon", "noise_sample_time", "lab_dt", "lab_horizon",
                     "settling_band", "lab_integral_peak", "K_i", "q_lambda", "avr_q_lambda", "lab_q_lambda",
                     "pv_forecast", "load_forecast", "wc_horizon", "wc_tau", "pv_ramp", "tv_swings",
                     "budget_load_max"):
            if getattr(self, name) <= 0:
                raise ValueError(f"PaperSettings: {name}={getattr(self, name)!r} must be > 0")
        for name in ("delay", "avr_delay", "noise_power", "t_step", "wc_t0"):
            if getattr(self, name) < 0:
                raise ValueError(f"PaperSettings: {name}={getattr(self, name)!r} must be >= 0")
        self._check_consistency()

    def _check_consistency(self) -> None:
        # Everything the tables would reject later, rejected here: `validate` runs these too.
        for name in ("q_order", "avr_q_order", "lab_q_order", "wc_lp_budget", "noise_seed"):
            v, least = getattr(self, name), 0 if name == "noise_seed" else 1
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                raise ValueError(f"PaperSettings: {name}={v!r} must be an integer >= {least}")
        if self.avr_dobc_structure not in AVR_DOBC_STRUCTURES:
            raise ValueError(f"PaperSettings: avr_dobc_structure={self.avr_dobc_structure!r} must be one of "
                             f"{', '.join(map(repr, AVR_DOBC_STRUCTURES))}")
        if self.settling_band >= 1:
            raise ValueError(f"PaperSettings: settling_band={self.settling_band!r} must be < 1 (a fraction)")
        for name in ("delay", "avr_delay"):  # τ is interpolated (any τ >= dt), but τ < dt needs the next sample
            if 0 < getattr(self, name) < self.dt * (1 - 1e-9):
                raise ValueError(f"PaperSettings: {name}={getattr(self, name)!r} must be 0 or >= dt={self.dt!r} "
                                 "(a shorter delay needs the next sample)")
            if delay_states(getattr(self, name), self.dt) > MAX_DELAY_STATES:
                raise ValueError(f"PaperSettings: {name}={getattr(self, name)!r} needs more than MAX_DELAY_STATES="
                                 f"{MAX_DELAY_STATES} delay states at dt={self.dt!r}; use a larger dt or a shorter delay")
        for name, grid, period in (("noise_sample_time", "dt", self.dt), ("wc_tau", "dt", self.dt),
                                   ("t_step", f"the {STEP_PERIOD:g} s step grid", STEP_PERIOD),
                                   ("t_step", "noise_sample_time", self.noise_sample_time)):
            v = getattr(self, name)
            if abs(round(v / period) * period - v) > 1e-9 * max(1.0, v):
                raise ValueError(f"PaperSettings: {name}={v!r} must be an integer multiple of {grid}={period!r}")
        for name, dt in (("lfc_horizon", self.dt), ("avr_horizon", self.dt), ("lab_horizon", self.lab_dt)):
            if getattr(self, name) < 10 * dt:
                raise ValueError(f"PaperSettings: {name}={getattr(self, name)!r} must be at least 10 samples of {dt!r}")
        for name in ("lfc_horizon", "lab_horizon"):
            if self.t_step >= getattr(self, name):
                raise ValueError(f"PaperSettings: t_step={self.t_step!r} must be < {name}={getattr(self, name)!r}")
        if not self.wc_t0 < self.wc_horizon <= self.lfc_horizon:
            raise ValueError(f"PaperSettings: wc_horizon={self.wc_horizon!r} must be > wc_t0={self.wc_t0!r} and "
                             f"<= lfc_horizon={self.lfc_horizon!r}")
        ratio = (self.wc_horizon - self.wc_t0) / self.wc_tau
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(f"PaperSettings: wc_tau={self.wc_tau!r} must divide wc_horizon - wc_t0")
        for name, build in (("q_order", lambda: lfc_dobc(self.lfc, self.q_order, self.q_lambda)),
                            ("avr_q_order", lambda: avr_dobc(self.avr, self.avr_q_order, self.avr_q_lambda)),
                            ("lab_q_order", lambda: lab_dobc(order=self.lab_q_order, lam=self.lab_q_lambda))):
            try:
                build()
            except ValueError as exc:
                raise ValueError(f"PaperSettings: {name}={getattr(self, name)!r}: {exc}") from None

    def as_dict(self) -> dict:
        """Flat dict of every setting (plant parameters prefixed ``lfc.``/``avr.``) for provenance."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (LFCParameters, AVRParameters)):
                out.update({f"{f.name}.{g.name}": getattr(v, g.name) for g in fields(v)})
            else:
                out[f.name] = v
        return out


PAPER_SETTINGS = PaperSettings()
"""The settings that reproduce the paper (docs/reproduction.md)."""


_SETTINGS_PLANTS = {"lfc": LFCParameters, "avr": AVRParameters}


def parse_settings(raw: dict | None, seed: object) -> PaperSettings:
    """``[settings]`` (and ``campaign.seed``, the noise seed) on top of :data:`PAPER_SETTINGS`."""
    t = dict(table_of("settings", raw if raw is not None else {}))
    names = [f.name for f in fields(PaperSettings)]
    check_keys(t, names, "settings.")
    kwargs: dict[str, object] = {}
    for name, value in t.items():
        key = f"settings.{name}"
        default = getattr(PAPER_SETTINGS, name)
        if name in _SETTINGS_PLANTS:
            sub = table_of(key, value)
            pnames = [f.name for f in fields(_SETTINGS_PLANTS[name])]
            check_keys(sub, pnames, f"{key}.")
            try:
                kwargs[name] = replace(default, **{k: number(f"{key}.{k}", v) for k, v in sub.items()})
            except SpecError:
                raise
            except ValueError as exc:
                bad = next((k for k in sub if f"{k}=" in str(exc)), next(iter(sub)))
                raise SpecError(str(exc), key=f"{key}.{bad}", value=sub[bad]) from None
        elif isinstance(default, bool):
            kwargs[name] = boolean(key, value)
        elif isinstance(default, int):
            kwargs[name] = integer(key, value)
        elif isinstance(default, float):
            kwargs[name] = number(key, value)
        else:
            kwargs[name] = string(key, value)
    if seed is not None:
        seed = integer("campaign.seed", seed, 0)
        if "noise_seed" in kwargs and kwargs["noise_seed"] != seed:
            raise SpecError(f"conflicts with settings.noise_seed={kwargs['noise_seed']!r}", key="campaign.seed",
                            value=seed)
        kwargs["noise_seed"] = seed
    try:
        return replace(PAPER_SETTINGS, **kwargs)
    except ValueError as exc:
        bad = next((k for k in kwargs if re.search(rf"(?<![\w.]){k}=", str(exc))), next(iter(kwargs)))
        raise SpecError(str(exc), key=f"settings.{bad}", value=kwargs[bad]) from None
