"""The paper's campaigns: Tables 1, 2, 4 and the laboratory case, with every setting named.

Each ``table*`` function takes a :class:`PaperSettings` and returns a :class:`TableOutput`
(results rows, paper-comparison rows, traces). The settings that the paper leaves out are
fields here, documented with their source (docs/reproduction.md), never constants in the code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from controllers import (AVR_PID_SETS, AVR_PID_UNAVAILABLE, ClosedLoop, Integral, PiecewiseConstant, QFilter,
                         SettlingBand, avr_dobc, avr_loop, iae, ise, itae, itse, lab_dobc, lab_loop,
                         lfc_dobc, lfc_loop, max_overshoot, nadir, peak_abs, peak_time, rocof,
                         settling_time, simulate)
from plants import LFCParameters

from ..spec.settings import PAPER_SETTINGS, STEP_PERIOD, PaperSettings
from .reference import Tolerance, calibrated, compare, compare_at_most, paper_value, printed_resolution, unavailable

__all__ = ["PaperSettings", "PAPER_SETTINGS", "SettingsError", "TableOutput", "table1", "table2", "table4", "lab",
           "check_loops", "lfc_controllers", "TABLE1_LAMBDAS", "lfc_metrics"]

TABLE1_LAMBDAS = (5.0, 4.0, 3.0, 2.0, 1.0, 0.5, 0.2, 0.15, 0.1, 0.05, 0.01)
"""The λ values of Table 1 [s]."""


@dataclass(slots=True)
class TableOutput:
    """What one paper campaign produces."""

    results: list[dict] = field(default_factory=list)
    comparison: list[dict] = field(default_factory=list)
    traces: dict[str, pd.DataFrame] = field(default_factory=dict)
    extra: dict[str, pd.DataFrame] = field(default_factory=dict)

    def extend(self, other: "TableOutput") -> None:
        self.results += other.results
        self.comparison += other.comparison
        self.traces.update(other.traces)
        self.extra.update(other.extra)


def _trace_frame(t: np.ndarray, columns: dict[str, np.ndarray], every: int) -> pd.DataFrame:
    # Traces are for plots: keep every 10 ms so the report stays small.
    data = {"t": np.round(t[::every], 9)} | {k: v[::every] for k, v in columns.items()}
    return pd.DataFrame(data)


# ---------------------------------------------------------------- Table 1

def _t1_tol(lam: float, metric: str) -> Tolerance:
    # Our values are exact closed forms, so the only slack is the paper's rounding.
    half = printed_resolution("1", "filter_q4", f"lambda={lam:g}", metric)
    return Tolerance(abs=half, why="half a unit in the paper's last printed digit")


def _table1_reason(lam: float, metric: str) -> str:
    if metric == "cutoff":
        return ("no common cut-off definition reproduces the paper's column; the −3 dB cut-off of "
                "1/(λs+1)⁴ is 0.435/λ rad/s")
    if lam == 0.15:
        return "the paper repeats the λ = 0.2 values for λ = 0.15"
    if lam in (0.1, 0.05, 0.01):
        return "the paper repeats one value for λ = 0.1, 0.05 and 0.01"
    return "the paper's value does not follow from Q(s) = 1/(λs+1)⁴ at 0.1 rad/s"


def table1(settings: PaperSettings = PAPER_SETTINGS) -> TableOutput:
    """Table 1: gain [dB] and phase [deg] of Q = 1/(λs+1)⁴ at 0.1 rad/s, −3 dB cut-off [rad/s]."""
    out = TableOutput()
    omega = np.logspace(-3, 3, 241)
    bode = []
    for lam in TABLE1_LAMBDAS:
        q = QFilter(4, lam)
        values = {"gain_at_0.1rad_s": float(q.gain_db(0.1)), "phase_at_0.1rad_s": float(q.phase_deg(0.1)),
                  "cutoff": q.cutoff(-3.0)}
        out.results.append({"campaign": "table1", "case": "filter_q4", "scenario": f"lambda={lam:g}",
                            "controller": "Q4", **values})
        for metric in ("gain_at_0.1rad_s", "phase_at_0.1rad_s", "cutoff"):
            out.comparison.append(compare("1", "filter_q4", f"lambda={lam:g}", metric, values[metric],
                                          _t1_tol(lam, metric), _table1_reason(lam, metric)))
        bode.append(pd.DataFrame({"lambda": lam, "omega": omega, "gain_db": q.gain_db(omega),
                                  "phase_deg": q.phase_deg(omega)}))
    out.extra["qfilter_bode"] = pd.concat(bode, ignore_index=True)
    return out


# ---------------------------------------------------------------- LFC (Table 4)

def lfc_controllers(settings: PaperSettings, delay: float = 0.0,
                    lfc: LFCParameters | None = None) -> dict[str, ClosedLoop]:
    """The Integral and DOBC LFC loops of the paper under ``settings``."""
    p = settings.lfc if lfc is None else lfc
    base = Integral(settings.K_i)
    return {
        "Integral": lfc_loop(p, base, None, delay=delay, dt=settings.dt),
        "DOBC": lfc_loop(p, base, lfc_dobc(p, settings.q_order, settings.q_lambda), delay=delay, dt=settings.dt),
    }


def lfc_metrics(t: np.ndarray, df: np.ndarray, band: SettlingBand) -> dict[str, np.ndarray]:
    """Every LFC index of one or a batch of Δf responses [Hz]."""
    return {"ISE": ise(t, df), "ITSE": itse(t, df), "IAE": iae(t, df), "ITAE": itae(t, df),
            "df_max": peak_abs(df), "peak_time": peak_time(t, df), "nadir": nadir(df),
            "rocof": rocof(t, df), "settling_time": settling_time(t, df, band)}


_T4_PEAK = Tolerance(rel=0.05, why="issue target for peaks")
_T4_INDEX = Tolerance(rel=0.15, why="issue target for ISE/IAE; horizon and solver of the paper unknown")
_T4_REASONS = {
    ("C", "Integral"): ("Case C Integral indices stay off (also with a Padé delay, docs/reproduction.md): "
                        "the loop is lightly damped and the paper's delay implementation and horizon "
                        "are not stated; the peak matches"),
    ("settling", "DOBC"): ("the DOBC response rings on the lightly damped droop mode (≈0.89 Hz, "
                           "−0.41 ± j5.59 rad/s), so with a band relative to its small peak it settles late; "
                           "no band tried reproduces 3.97 s"),
}


def _t4_reason(case: str, controller: str, metric: str) -> str:
    if metric == "settling_time" and controller == "DOBC":
        return _T4_REASONS[("settling", "DOBC")]
    if case == "C" and controller == "Integral":
        return _T4_REASONS[("C", "Integral")]
    if case == "D":
        return "Case D noise power and seed are not stated; they are parameters here"
    return ""


def _t4_inputs(settings: PaperSettings, case: str) -> dict:
    h = settings.lfc_horizon
    if case != "D":
        return {"dP_pv": PiecewiseConstant.step(settings.dP_pv, settings.t_step, STEP_PERIOD, h),
                "dP_L": PiecewiseConstant.step(settings.dP_L, settings.t_step, STEP_PERIOD, h)}
    ts = settings.noise_sample_time
    pv = PiecewiseConstant.step(settings.dP_pv, settings.t_step, ts, h)
    load = PiecewiseConstant.step(settings.dP_L, settings.t_step, ts, h).values
    rng = np.random.default_rng(settings.noise_seed)
    noise = rng.normal(0.0, math.sqrt(settings.noise_power / ts), size=load.shape)
    return {"dP_pv": pv, "dP_L": PiecewiseConstant(ts, load + noise)}


def table4(settings: PaperSettings = PAPER_SETTINGS) -> TableOutput:
    """Table 4: Integral vs DOBC LFC under the worst step (B), with delay (C), with load noise (D)."""
    out = TableOutput()
    band = SettlingBand(settings.settling_band, "relative", "peak")
    every = max(1, round(0.01 / settings.dt))
    for case in ("B", "C", "D"):
        loops = lfc_controllers(settings, delay=settings.delay if case == "C" else 0.0)
        traces = {}
        for name, loop in loops.items():
            outs = ("df", "d_hat", "d_actual") if name == "DOBC" else ("df",)
            r = simulate(loop, _t4_inputs(settings, case), settings.lfc_horizon, outs)
            m = {k: float(v[0]) for k, v in lfc_metrics(r.t, r["df"], band).items()}
            out.results.append({"campaign": "table4", "case": case, "scenario": f"case_{case}",
                                "controller": name, **m, "settling_band": band.describe(),
                                "stable": loop.stable, "delay": loop.delay})
            traces |= {f"{name}:{o}": r[o][0] for o in outs}
            for metric in ("ISE", "ITSE", "IAE", "ITAE", "df_max", "settling_time"):
                tol = _T4_PEAK if metric == "df_max" else _T4_INDEX
                reason = _t4_reason(case, name, metric)
                if metric == "settling_time":
                    reason = f"band {band.describe()}; " + (reason or "outside tolerance")
                out.comparison.append(compare("4", case, name, metric, m[metric], tol, reason))
        out.traces[f"table4_{case}"] = _trace_frame(r.t, traces, every)
    return out


# ---------------------------------------------------------------- Table 2 (AVR)

# One band (±10 % of the paper) for every Table 2 row, each with the reason it is the band of that row.
_T2_TOL = {
    "TLBO": Tolerance(rel=0.10, why="the TLBO gains are published (Chatterjee & Mukherjee 2016), so only the "
                                    "paper's unstated simulation details separate the values; ±10 % is the "
                                    "issue's acceptance target"),
    "ABC": Tolerance(rel=0.10, why="the TLBO row's band, for comparison only: these ABC gains are not the paper's, "
                                   "so a match is not expected"),
    "DOBC": Tolerance(rel=0.10, why="the TLBO row's band, for comparison only: the paper's AVR DOBC structure is "
                                    "not stated and this one is the closest found"),
}
_T2_REASONS = {
    "ABC": "the ABC gains of Gozde & Taplamacioglu (2011) are not the paper's (it cites Soliman & Ali 2021)",
    "DOBC": ("the paper does not state its AVR DOBC structure; this is the closest found "
             "(TLBO PID + inverse-model feed-forward Q·G_n⁻¹·V_ref), not a match"),
    "TLBO": "TLBO gains of Chatterjee & Mukherjee (2016)",
}


def _avr_controllers(settings: PaperSettings, delay: float) -> dict[str, ClosedLoop]:
    loops = {name: avr_loop(settings.avr, s.pid, delay=delay, dt=settings.dt) for name, s in AVR_PID_SETS.items()}
    loops["DOBC"] = avr_loop(settings.avr, AVR_PID_SETS["TLBO"].pid,
                             avr_dobc(settings.avr, settings.avr_q_order, settings.avr_q_lambda),
                             structure=settings.avr_dobc_structure, delay=delay, dt=settings.dt)
    return loops


def table2(settings: PaperSettings = PAPER_SETTINGS) -> TableOutput:
    """Table 2: AVR unit step in V_ref without (A) and with (B) a sensed-voltage delay.

    Indices use the controller's error V_ref − V_s (the paper's V_error); MO is the peak V_t.
    """
    out = TableOutput()
    band = SettlingBand(settings.settling_band, "relative", "final")
    every = max(1, round(0.01 / settings.dt))
    for case, delay in (("A", 0.0), ("B", settings.avr_delay)):
        traces = {}
        for name, loop in _avr_controllers(settings, delay).items():
            r = simulate(loop, {"V_ref": PiecewiseConstant.step(1.0, 0.0, 0.1, settings.avr_horizon)},
                         settings.avr_horizon, ("Vt", "Vs"))
            t, vt, e = r.t, r["Vt"][0], 1.0 - r["Vs"][0]
            m = {"ISE": float(ise(t, e)), "ITSE": float(itse(t, e)), "IAE": float(iae(t, e)),
                 "ITAE": float(itae(t, e)), "MO": float(max_overshoot(vt)),
                 "settling_time": float(settling_time(t, vt, band, final=1.0))}
            gains = AVR_PID_SETS["TLBO" if name == "DOBC" else name].pid
            out.results.append({"campaign": "table2", "case": case, "scenario": f"case_{case}", "controller": name,
                                **m, "settling_band": band.describe(), "stable": loop.stable, "delay": delay,
                                "K_p": gains.K_p, "K_i": gains.K_i, "K_d": gains.K_d,
                                "source": AVR_PID_SETS[name].citation if name in AVR_PID_SETS
                                else _T2_REASONS["DOBC"]})
            traces[f"{name}:Vt"] = vt
            if name in ("PSO", "ZN"):
                continue  # literature sets not in the paper's table
            for metric, val in m.items():
                reason = _T2_REASONS.get(name, "") if name != "TLBO" else ""
                if metric == "settling_time":
                    reason = f"band {band.describe()}; " + (reason or "outside tolerance")
                out.comparison.append(compare("2", case, name, metric, val, _T2_TOL[name], reason))
        for name, why in AVR_PID_UNAVAILABLE.items():
            for metric in ("ISE", "ITSE", "IAE", "ITAE", "MO", "settling_time"):
                out.comparison.append(unavailable("2", case, name, metric, why))
        out.traces[f"table2_{case}"] = _trace_frame(t, traces, every)
    return out


# ---------------------------------------------------------------- Laboratory case

def _lab_controllers(settings: PaperSettings) -> dict[str, ClosedLoop]:
    base = Integral(settings.lab_K_i)
    return {"Integral": lab_loop(base=base, dt=settings.lab_dt),
            "DOBC": lab_loop(base=base, dobc=lab_dobc(order=settings.lab_q_order, lam=settings.lab_q_lambda),
                             dt=settings.lab_dt)}


def lab(settings: PaperSettings = PAPER_SETTINGS) -> TableOutput:
    """Lab case: input-disturbance step on the identified plant, Integral vs DOBC.

    Recovery time = settling into ±band of the peak, measured from the step.
    """
    out = TableOutput()
    band = SettlingBand(settings.settling_band, "relative", "peak")
    loops = _lab_controllers(settings)
    step = PiecewiseConstant.step(1.0, settings.t_step, STEP_PERIOD, settings.lab_horizon)
    unit = {n: simulate(lp, {"d": step}, settings.lab_horizon, ("y_out",)) for n, lp in loops.items()}
    scale = settings.lab_integral_peak / float(peak_abs(unit["Integral"]["y_out"][0]))
    traces, peaks = {}, {}
    for name, r in unit.items():
        y = scale * r["y_out"][0]
        peaks[name] = float(peak_abs(y))
        rec = float(settling_time(r.t, y, band)) - settings.t_step
        out.results.append({"campaign": "lab", "case": "hardware", "scenario": "lab_step", "controller": name,
                            "df_max": peaks[name], "recovery_time": rec, "peak_time": float(peak_time(r.t, y)),
                            "settling_band": band.describe(), "disturbance": scale, "stable": loops[name].stable})
        traces[f"{name}:df"] = y
        if name == "Integral":
            out.comparison.append(calibrated("hw", "hardware", name, "df_max", peaks[name],
                                             "the disturbance is scaled so this equals lab_integral_peak "
                                             "(the rig's input units are unknown)"))
            out.comparison.append(compare("hw", "hardware", name, "recovery_time", rec,
                                          Tolerance(rel=0.2, why="paper says 'around 4.5 s'")))
        else:
            ratio = peaks["DOBC"] / peaks["Integral"]
            paper_ratio = paper_value("hw", "hardware", "DOBC", "df_max")[0] / paper_value(
                "hw", "hardware", "Integral", "df_max")[0]
            out.comparison.append(compare("hw", "hardware", name, "df_max", peaks[name], Tolerance(rel=0.05),
                                          f"identified 2nd-order model vs physical rig: reproduced peak ratio "
                                          f"DOBC/Integral = {ratio:.3f} vs paper {paper_ratio:.3f}"))
            out.comparison.append(compare_at_most("hw", "hardware", name, "recovery_time", rec,
                                                  "paper says 'less than a second'"))
    out.traces["lab"] = _trace_frame(unit["Integral"].t, traces, max(1, round(0.01 / settings.lab_dt)))
    return out


# ---------------------------------------------------------------- checks before a run

class SettingsError(ValueError):
    """A paper setting makes the loops of a table impossible to build (``name=value: what``)."""

    def __init__(self, name: str, value: object, what: str) -> None:
        self.name, self.value, self.what = name, value, what
        super().__init__(f"{name}={value!r}: {what}")


_TABLE_LOOPS = {
    "table2": (("avr_q_order", "avr_q_lambda", "avr_dobc_structure", "avr_delay", "dt", "avr"),
               lambda s: (_avr_controllers(s, 0.0), _avr_controllers(s, s.avr_delay))),
    "table3": (("K_i", "q_order", "q_lambda", "dt", "lfc"), lambda s: lfc_controllers(s)),
    "table4": (("K_i", "q_order", "q_lambda", "delay", "dt", "lfc"),
               lambda s: (lfc_controllers(s), lfc_controllers(s, delay=s.delay))),
    "lab": (("lab_K_i", "lab_q_order", "lab_q_lambda", "lab_dt"), _lab_controllers),
}
"""Per table: the settings its closed loops depend on, and how they are built."""


def check_loops(settings: PaperSettings, tables: tuple[str, ...]) -> None:
    """Build the closed loops of ``tables``, as their run does first (``validate`` runs this too).

    Raises
    ------
    SettingsError
        Naming the first of the failing loop's settings that differs from the paper's (or
        the first of them when none does), e.g. ``K_i=1e+30`` for a gain that overflows the
        discretisation.
    """
    for table in tables:
        if table not in _TABLE_LOOPS:
            continue
        names, build = _TABLE_LOOPS[table]
        try:
            with np.errstate(all="ignore"):  # an overflow is reported below, in one line, not as warnings
                build(settings)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            changed = [n for n in names if getattr(settings, n) != getattr(PAPER_SETTINGS, n)]
            name = (changed or list(names))[0]
            raise SettingsError(name, getattr(settings, name), f"the {table} loops cannot be built: {exc}") from None
