"""The worst-case rows as a referee reads them: what each set allows, how each value is certified.

Works on ``worstcase.csv`` rows (``test, controller, set, peak_hz, t_peak_s,
bound_hz, method, status, ...``) and the manifest's ``parameters``.  Every
function returns plain text or frames; :mod:`reports.tables` and
:mod:`reports.headline` lay them out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from .campaign import WORSTCASE_SETS, natural_key

__all__ = [
    "BOUND_RTOL",
    "HORIZON_END_PERIODS",
    "HORIZON_RTOL",
    "horizon_verdict",
    "horizon_caveat",
    "SET_PARAMETERS",
    "as_float",
    "fmt",
    "certificate",
    "set_horizon",
    "peak_at_horizon_end",
    "set_sentences",
    "ordered_sets",
    "worst_per_set",
    "worst_disturbance",
    "worst_disturbances",
]

#: Relative excess of a certified bound over the attained peak below which the two agree to the
#: printed digits and the value is called exact (the LP search stops at a gap of 1e-4).
BOUND_RTOL = 1e-4

#: A peak within this many disturbance periods of the set's last instant "sits at the horizon
#: end": the worst case may still be growing, so a longer horizon could give a larger value.
HORIZON_END_PERIODS = 1.0

#: A worst case at the horizon end is "exact over its horizon and settled" when the value over
#: the doubled horizon (``peak_long_hz``) exceeds it by at most this fraction.
HORIZON_RTOL = 0.01

#: Manifest ``parameters`` the set sentences use, with their meaning and unit.
SET_PARAMETERS: dict[str, str] = {
    "wc_t0": "first period start [s]",
    "wc_horizon": "end of the last period [s]",
    "wc_tau": "period length [s]",
    "pv_forecast": "PV forecast P_f [p.u.]",
    "load_forecast": "load forecast P_f [p.u.]",
    "pv_ramp": "PV ramp limit of the ramp set [p.u./s]",
    "tv_swings": "total-variation budget of the tv set [full swings]",
    "budget_load_max": "upper load bound of the sum_budget set [× forecast]",
}


def as_float(value: Any) -> float | None:
    """Finite float of a number or numeric string, ``None`` otherwise."""
    if value is None or isinstance(value, bool):
        return None
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def fmt(value: Any, digits: int = 4) -> str:
    """A number with ``digits`` significant digits, ``—`` when missing."""
    x = as_float(value)
    return "—" if x is None else f"{x:.{digits}g}"


def certificate(rec: Mapping[str, Any]) -> str:
    """How one worst-case value is known, in a few words.

    Parameters
    ----------
    rec : Mapping
        One ``worstcase.csv`` row.

    Returns
    -------
    str
        ``"simulated step"``; ``"exact: closed form, LP agrees to 3e-10"``;
        ``"exact: LP bound 1.372 Hz"``; or, when the search stopped with a
        gap, ``"≤ 2.22 Hz certified (gap 21 %, 40 LPs)"``.
    """
    if str(rec.get("set", "")) == "step":
        return "simulated step"
    peak, bound = as_float(rec.get("peak_hz")), as_float(rec.get("bound_hz"))
    method = str(rec.get("method", "") or "")
    if peak is None:
        return "no finite worst case"
    if bound is not None and bound > peak * (1 + BOUND_RTOL):
        gap = 100 * (bound - peak) / peak
        solved = as_float(rec.get("n_solved"))
        lps = f", {int(solved)} LPs" if solved is not None else ""
        return f"≤ {fmt(bound)} Hz certified (gap {gap:.0f} %{lps})"
    rel = as_float(rec.get("lp_rel_diff"))
    if method == "closed_form" and rel is not None:
        return f"exact: closed form, LP agrees to {rel:.0e}"
    if method == "closed_form":
        return "exact: closed form"
    if bound is not None:
        return f"exact: {'LP' if method in ('', 'lp') else method} bound {fmt(bound)} Hz"
    return f"attained ({method})" if method else "attained"


def set_horizon(parameters: Mapping[str, Any]) -> tuple[float | None, float | None]:
    """End of the worst-case horizon [s] and the period [s] from manifest parameters."""
    return as_float(parameters.get("wc_horizon")), as_float(parameters.get("wc_tau"))


def peak_at_horizon_end(t_peak: Any, horizon: float | None, tau: float | None) -> bool:
    """Whether a peak time lies within :data:`HORIZON_END_PERIODS` periods of the horizon end.

    Parameters
    ----------
    t_peak : Any
        Time of the peak [s].
    horizon : float or None
        End of the set's horizon [s]; ``None`` means unknown (never flagged).
    tau : float or None
        Period length [s]; when unknown, 1 % of the horizon is used.

    Returns
    -------
    bool
    """
    t = as_float(t_peak)
    if t is None or horizon is None:
        return False
    window = HORIZON_END_PERIODS * tau if tau is not None else 0.01 * horizon
    return t >= horizon - window


def horizon_verdict(rec: Mapping[str, Any], horizon: float | None, tau: float | None) -> bool | None:
    """Whether a worst case is settled within its horizon.

    Parameters
    ----------
    rec : Mapping
        One ``worstcase.csv`` row (``peak_hz``, ``t_peak_s`` and, for a peak in the last
        period, ``peak_long_hz``: the worst case over the doubled horizon).
    horizon, tau : float or None
        Set horizon end and period [s].

    Returns
    -------
    bool or None
        True when the peak is not at the horizon end, or the doubled-horizon value is within
        :data:`HORIZON_RTOL` of it; False when it grows by more; None when it peaks at the end
        and no longer-horizon value is recorded.
    """
    if not peak_at_horizon_end(rec.get("t_peak_s"), horizon, tau):
        return True
    peak, long = as_float(rec.get("peak_hz")), as_float(rec.get("peak_long_hz"))
    if peak is None or long is None:
        return None
    return long <= peak * (1 + HORIZON_RTOL)


def horizon_caveat(rec: Mapping[str, Any], horizon: float | None, tau: float | None, unit: str = "Hz") -> str:
    """The horizon caveat of one worst case in words ("" when it peaks before the last period).

    Gives the value over the doubled horizon beside the value, says whether they agree to
    :data:`HORIZON_RTOL`, and adds the ℓ1 ceiling (``l1_bound_hz``, any horizon) when recorded.
    """
    if not peak_at_horizon_end(rec.get("t_peak_s"), horizon, tau):
        return ""
    peak, long = as_float(rec.get("peak_hz")), as_float(rec.get("peak_long_hz"))
    text = f"peak at t = {fmt(rec.get('t_peak_s'))} s, in the last period of the {fmt(horizon)} s horizon"
    if long is None or peak is None:
        return text + "; the value over a longer horizon is not recorded, so it may still grow"
    grow = 100 * (long - peak) / peak
    within = "within" if horizon_verdict(rec, horizon, tau) else "not within"
    text += (f"; over {fmt(rec.get('long_horizon_s'))} s it is {fmt(long)} {unit} (+{grow:.2g} %): the "
             f"{fmt(horizon)} s value is {within} {100 * HORIZON_RTOL:g} % of it")
    ceiling = as_float(rec.get("l1_bound_hz"))
    if ceiling is not None:
        text += f"; ℓ1 ceiling for any horizon and period {fmt(ceiling)} {unit}"
    return text


def set_sentences(parameters: Mapping[str, Any], sets: list[str] | None = None) -> dict[str, str]:
    """One sentence per disturbance set saying what it allows, with its numbers.

    Parameters
    ----------
    parameters : Mapping
        Manifest ``parameters`` (names in :data:`SET_PARAMETERS`); a missing
        number is written as "—", never guessed.
    sets : list of str, optional
        Sets to describe, in order; default :data:`~reports.campaign.WORSTCASE_SETS`.

    Returns
    -------
    dict of str to str
        Set name -> sentence.  Unknown set names get a sentence saying
        that the campaign did not describe them.
    """
    p = {k: fmt(parameters.get(k)) for k in SET_PARAMETERS}
    tau = as_float(parameters.get("wc_tau"))
    ramp = as_float(parameters.get("pv_ramp"))
    per_period = fmt(ramp * tau) if ramp is not None and tau is not None else "—"
    window = (f"ΔP_PV and ΔP_L piecewise constant on {p['wc_tau']} s periods from "
              f"{p['wc_t0']} s to {p['wc_horizon']} s")
    known = {
        "step": (f"the paper's test itself: one step of the printed ΔP_PV and ΔP_L at "
                 f"{p['wc_t0']} s, held to {p['wc_horizon']} s."),
        "box": (f"{window}, each period anywhere between the test's budget bounds ζˡ·P_f and ζᵘ·P_f "
                f"(P_f = {p['pv_forecast']} p.u. PV, {p['load_forecast']} p.u. load); the budget on the sums "
                "is then met automatically."),
        "ramp": (f"the box set, with the PV power changing by at most {p['pv_ramp']} p.u./s "
                 f"({per_period} p.u. per period, starting from the forecast)."),
        "tv": (f"the box set, with each channel's total variation Σ|P_t − P_t−1| at most "
               f"{p['tv_swings']} full swing(s) (ζᵘ − ζˡ)·P_f."),
        "sum_budget": (f"{window}, each period of PV anywhere in [0, ζᵘ·P_f] and of load in "
                   f"[ζˡ·P_f, {p['budget_load_max']}·P_f], with the paper's budget ζˡ ≤ ΣP/ΣP_f ≤ ζᵘ on the sums "
                   "(Eqs. 17–18), so that the budget binds."),
    }
    names = list(WORSTCASE_SETS) if sets is None else sets
    return {s: known.get(s, "a set the campaign did not describe in its manifest.") for s in names}


def ordered_sets(sets: Any) -> list[str]:
    """Set names in display order: the known sets first, others sorted."""
    present = set(map(str, sets))
    return [s for s in WORSTCASE_SETS if s in present] + sorted(present.difference(WORSTCASE_SETS))


def worst_per_set(worstcase: pd.DataFrame) -> pd.DataFrame:
    """Per controller and set, the test with the largest worst case beside that test's step.

    Parameters
    ----------
    worstcase : pandas.DataFrame
        ``worstcase.csv``.

    Returns
    -------
    pandas.DataFrame
        Columns ``controller, set, test, step_hz, peak_hz, ratio`` plus the
        chosen row's ``bound_hz, t_peak_s, method, status, n_solved,
        lp_rel_diff`` where present; ``ratio = peak_hz / step_hz`` (NaN
        without a step).  Sets other than ``step``, in display order;
        controllers in order of appearance.  Rows without a finite peak are
        skipped.
    """
    wc = worstcase.assign(_peak=pd.to_numeric(worstcase["peak_hz"], errors="coerce"))
    steps = wc[wc["set"] == "step"].set_index(["controller", "test"])["_peak"]
    steps = steps[~steps.index.duplicated()]
    extra = [c for c in ("bound_hz", "t_peak_s", "method", "status", "n_solved", "lp_rel_diff", "peak_long_hz",
                         "t_peak_long_s", "long_horizon_s", "l1_bound_hz") if c in wc]
    rows = []
    for controller in dict.fromkeys(wc["controller"]):
        mine = wc[(wc["controller"] == controller) & wc["_peak"].notna()]
        for wset in ordered_sets(mine["set"]):
            if wset == "step":
                continue
            part = mine[mine["set"] == wset]
            # Ties go to the later test in natural order (the larger budget in Table 3).
            part = part.iloc[sorted(range(len(part)), key=lambda i: natural_key(part["test"].iloc[i]))]
            rec = part.loc[part["_peak"][::-1].idxmax()]
            step = steps.get((controller, rec["test"]), math.nan)
            rows.append({"controller": controller, "set": wset, "test": rec["test"], "step_hz": step,
                         "peak_hz": rec["_peak"], "ratio": rec["_peak"] / step if step else math.nan,
                         **{c: rec[c] for c in extra}})
    return pd.DataFrame(rows, columns=["controller", "set", "test", "step_hz", "peak_hz", "ratio", *extra])


def worst_disturbance(trajectories: pd.DataFrame | None, test: str, controller: str,
                      wset: str) -> tuple[list[float], dict[str, list[float]]] | None:
    """One worst case's disturbance from ``worstcase_trajectories.csv``, per channel.

    Parameters
    ----------
    trajectories : pandas.DataFrame or None
        ``test, controller, set, channel, period_start_s, deviation_pu`` rows.
    test, controller, wset : str
        Which worst case.

    Returns
    -------
    tuple or None
        ``(period starts [s], {channel: deviation from the forecast [p.u.]})``
        in time order, or ``None`` when the file or the worst case is absent.
    """
    if trajectories is None:
        return None
    mine = trajectories[(trajectories["test"] == test) & (trajectories["controller"] == controller)
                        & (trajectories["set"] == wset)]
    return None if mine.empty else _per_channel(mine)


def worst_disturbances(trajectories: pd.DataFrame | None) -> dict[tuple[str, str, str],
                                                                  tuple[list[float], dict[str, list[float]]]]:
    """Every worst case's disturbance at once: :func:`worst_disturbance` for each key, in one pass.

    Parameters
    ----------
    trajectories : pandas.DataFrame or None
        ``test, controller, set, channel, period_start_s, deviation_pu`` rows.

    Returns
    -------
    dict
        ``(test, controller, set)`` (as str) -> what :func:`worst_disturbance` returns for it;
        empty when the file is absent.
    """
    if trajectories is None or trajectories.empty:
        return {}
    groups = trajectories.groupby(["test", "controller", "set"], sort=False, dropna=False)
    return {tuple(map(str, key)): _per_channel(group) for key, group in groups}


def _per_channel(rows: pd.DataFrame) -> tuple[list[float], dict[str, list[float]]]:
    wide = rows.pivot_table(index="period_start_s", columns="channel", values="deviation_pu",
                            aggfunc="first").sort_index()
    return wide.index.to_list(), {str(ch): wide[ch].to_list() for ch in wide.columns}
