"""The headline of a report: the result the campaign exists for, before anything else.

For a paper campaign with worst cases: per loop, the paper's step beside the
exact worst case in each set, the ratio and how the value is certified, and
one sentence per set saying what it allows.  For a campaign with a |Δf| limit
(stress): the row counts as the CLI prints them and, per loop, what passes
and what fails.  A campaign whose worst-case rows are on a loop with limits: per loop, the
bracket [lower, upper] of its worst case, the gap and the status.  Any other campaign: counts
and the worst row per controller.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from .campaign import CampaignData
from .limits import limit_quantity, limited_rows
from .robustness import (as_float, certificate, fmt, horizon_caveat, horizon_verdict, ordered_sets,
                         peak_at_horizon_end, set_horizon, set_sentences, worst_per_set)
from .stress import (frequency_limit, grid_columns, limit_table, limit_verdicts, point_name, row_counts,
                     source_set_sentence, stable_rows, worst_source)
from .tables import Cell, Row, Table, verdict_class
from .tune_summary import read_tune, tune_lead
from .units import SIGNAL_NAMES, manifest_unit

__all__ = ["Headline", "build_headline", "headline_table"]

# The set a lead sentence quotes: the paper's own set (box = budget bounds + budget).
_LEAD_SET = "box"


@dataclass(frozen=True, slots=True)
class Headline:
    """What the top of the report says.

    Attributes
    ----------
    lead : tuple of str
        Sentences with the main numbers.
    table : Table or None
        Per loop and set: step, worst case, ratio, certificate.
    sets : tuple of tuple of str
        ``(set name, what it allows)`` pairs.
    notes : tuple of str
        Smaller print: counts, the reproduction summary.
    """

    lead: tuple[str, ...]
    table: Table | None = None
    sets: tuple[tuple[str, str], ...] = ()
    notes: tuple[str, ...] = ()


def headline_table(best: pd.DataFrame, horizon: tuple[float | None, float | None]) -> Table:
    """Per loop and set: the test with the largest worst case, its step, the ratio, the certificate.

    Parameters
    ----------
    best : pandas.DataFrame
        :func:`reports.robustness.worst_per_set`.
    horizon : tuple
        Set horizon end and period [s], to flag peaks at the horizon end.

    Returns
    -------
    Table
        A worst case peaking in the last period shows its value over the doubled horizon
        beside it (``peak_long_hz``), and whether the two agree to 1 %.
    """
    body = []
    long_col = "peak_long_hz" in best.columns
    for controller in dict.fromkeys(best["controller"]):
        mine = best[best["controller"] == controller]
        for i, rec in enumerate(mine.to_dict("records")):
            cert = certificate(rec)
            if caveat := horizon_caveat(rec, *horizon):
                cert += f"; {caveat}"
            ratio = as_float(rec["ratio"])
            cells = [Cell(str(controller), rowspan=len(mine))] if i == 0 else []
            cells += [Cell(str(rec["set"])), Cell(str(rec["test"])),
                      Cell(fmt(rec["step_hz"]), numeric=True), Cell(fmt(rec["peak_hz"]), numeric=True)]
            if long_col:
                at_end = peak_at_horizon_end(rec.get("t_peak_s"), *horizon)
                cells.append(Cell(fmt(rec.get("peak_long_hz")) if at_end else "not at the end", numeric=at_end))
            cells += [Cell("—" if ratio is None else f"×{ratio:.3g}", numeric=True), Cell(cert)]
            body.append(Row(tuple(cells)))
    end = fmt(2 * horizon[0]) if horizon[0] is not None else "2×"
    labels = ("loop", "set", "test", "paper's step [Hz]", "worst case [Hz]",
              *((f"over {end} s [Hz]",) if long_col else ()), "worst / step", "certificate")
    caption = ("Peak |Δf|: the paper's step vs. the exact worst case inside each set (largest test per set)"
               + ("; a peak in the horizon's last period beside its value over the doubled horizon" if long_col else ""))
    return Table(caption, (tuple(Cell(t) for t in labels),), tuple(body), css="headline",
                 source="worstcase.csv")


def _exact_clause(rec: Mapping[str, Any], horizon: tuple[float | None, float | None]) -> str:
    """"exact over the paper's 20 s" only when the horizon caveat is answered (see
    :func:`reports.robustness.horizon_verdict`)."""
    verdict = horizon_verdict(rec, *horizon)
    end = fmt(horizon[0])
    if verdict is None:
        return f"; it peaks at the end of the {end} s horizon and may still grow with a longer one"
    if not verdict:
        return (f"; it peaks at the end of the {end} s horizon and grows to {fmt(rec.get('peak_long_hz'))} Hz "
                f"over {fmt(rec.get('long_horizon_s'))} s")
    if peak_at_horizon_end(rec.get("t_peak_s"), *horizon):
        return (f"; exact over the paper's {end} s, and within 1 % of its value over "
                f"{fmt(rec.get('long_horizon_s'))} s ({fmt(rec.get('peak_long_hz'))} Hz)")
    return f"; exact over the paper's {end} s (its peak, at {fmt(rec.get('t_peak_s'))} s, is inside the horizon)"


def _lead(best: pd.DataFrame, horizon: tuple[float | None, float | None]) -> list[str]:
    out = []
    for controller in dict.fromkeys(best["controller"]):
        mine = best[best["controller"] == controller]
        pick = mine[mine["set"] == _LEAD_SET]
        rec = (pick if not pick.empty else mine).iloc[0]
        ratio = as_float(rec["ratio"])
        times = f", ×{ratio:.3g} the {fmt(rec['step_hz'])} Hz of the paper's step" if ratio is not None else ""
        out.append(f"{controller}: worst peak |Δf| {fmt(rec['peak_hz'])} Hz inside the paper's own {rec['set']} set "
                   f"of {rec['test']}{times}{_exact_clause(rec, horizon)}.")
    return out


_BUDGETS = ("zeta_l_pv", "zeta_u_pv", "zeta_l_load", "zeta_u_load")


def _with_budgets(sentences: dict[str, str], best: pd.DataFrame, wc: pd.DataFrame) -> dict[str, str]:
    """Each set's sentence with the budget bounds ζˡ, ζᵘ of the tests the headline quotes for it
    (``worstcase.csv`` columns ``zeta_*``; sentences are left as they are without them)."""
    if not set(_BUDGETS) <= set(wc.columns):
        return sentences
    out = dict(sentences)
    for wset in out:
        tests = list(dict.fromkeys(best.loc[best["set"] == wset, "test"])) if wset != "step" else []
        parts = []
        for test in tests:
            z = [fmt(v) for v in wc.loc[wc["test"] == test, list(_BUDGETS)].iloc[0]]
            parts.append(f"{test}: ζˡ, ζᵘ = {z[0]}, {z[1]} (PV) and {z[2]}, {z[3]} (load)")
        if parts:
            out[wset] += " Here " + "; ".join(parts) + "."
    return out


def _paper_note(paper: pd.DataFrame | None) -> list[str]:
    if paper is None or paper.empty:
        return []
    counts = paper["verdict"].map(lambda v: verdict_class(v) or "other").value_counts()
    parts = [f"{int(counts[k])} {k}" for k in ("match", "mismatch", "unavailable", "other") if k in counts]
    return [f"Paper vs. reproduction: {len(paper)} printed numbers, {', '.join(parts)} (details below)."]


def _counts_note(results: pd.DataFrame) -> str:
    return f"results.csv: {row_counts(results).sentence()}"


#: Value columns of a sweep's rows, in order of preference: the worst |Δf| of a PV/load set or
#: a step, the worst |output| of an input's set.
_VALUE_COLUMNS = ("df_max", "peak")


def _value_column(results: pd.DataFrame) -> str | None:
    return next((c for c in _VALUE_COLUMNS if c in results and pd.to_numeric(results[c], errors="coerce").notna().any()),
                None)


def _quantity(results: pd.DataFrame, column: str) -> str:
    """What a value column measures: ``peak |Δf|``, or ``peak |ΔV_t|`` for an input set's ``output``."""
    if column == "peak" and "output" in results:
        outputs = [o for o in dict.fromkeys(results["output"].dropna().astype(str)) if o]
        names = [SIGNAL_NAMES.get(o, o) for o in outputs]
        return f"peak |{', '.join(names)}|" if names else "peak"
    return "peak |Δf|"


def _worst_rows(data: CampaignData) -> tuple[list[str], Table | None]:
    """Per controller, the worst row named by its grid values (or case and set), with its unit."""
    results = data.results
    column = _value_column(results)
    if column is None:
        return [], None
    unit = manifest_unit(data.manifest, column)
    grid = grid_columns(data.manifest, results)
    rows = stable_rows(results)
    quantity = _quantity(results, column)
    lead, body = [], []
    for controller in dict.fromkeys(results["controller"]):
        peak = pd.to_numeric(rows[rows["controller"] == controller][column], errors="coerce")
        if not peak.notna().any():
            continue
        rec = rows.loc[peak.idxmax()]
        where = point_name(rec, grid)
        bound = as_float(rec.get("bound"))
        cert = "" if bound is None else (f", exact (certified bound {fmt(bound)} {unit})" if math.isclose(
            bound, float(peak.max()), rel_tol=1e-4) else f", certified bound {fmt(bound)} {unit}")
        lead.append(f"{controller}: largest {quantity} {fmt(peak.max())} {unit} at {where}{cert}.")
        body.append(Row((Cell(str(controller)), Cell(where), Cell(fmt(peak.max()), numeric=True),
                         Cell(fmt(bound), numeric=bound is not None))))
    header = (tuple(Cell(t) for t in ("loop", "worst row", f"{quantity} [{unit}]", f"certified bound [{unit}]")),)
    table = Table(f"The worst row of each loop ({quantity} [{unit}])", header, tuple(body), css="headline",
                  source="results.csv") if body else None
    return lead, table


def _limited_bounds(data: CampaignData) -> tuple[list[str], Table | None]:
    """Per bounded quantity and loop, the limited worst-case row with the largest lower bound: its
    bracket [lower, upper], gap and status (a lower bound is never called a worst case)."""
    groups = limited_rows(stable_rows(data.results))
    if not groups:
        return [], None
    grid = grid_columns(data.manifest, data.results)
    lead, body = [], []
    for rows, stem in groups:
        unit, what = manifest_unit(data.manifest, f"{stem}_lower"), limit_quantity(stem)
        for controller in dict.fromkeys(rows["controller"]):
            mine = rows[rows["controller"] == controller]
            rec = mine.loc[pd.to_numeric(mine[f"{stem}_lower"], errors="coerce").idxmax()]
            lower, upper, gap = (as_float(rec.get(c)) for c in (f"{stem}_lower", f"{stem}_upper", "gap"))
            where, status = point_name(rec, grid), str(rec.get("status", ""))
            bracket = (f"lies in [{fmt(lower)}, {fmt(upper)}] {unit}" if upper is not None
                       else f"is at least {fmt(lower)} {unit} (no MILP bound)")
            gap_text = "—" if gap is None else f"{100 * gap:.2g} %"
            lead.append(f"{controller}: with limits the worst {what} {bracket}"
                        f"{'' if gap is None else f', gap {gap_text}'}, {status}, at {where}.")
            body.append(Row((Cell(str(controller)), Cell(what), Cell(where), Cell(fmt(lower), numeric=True),
                             Cell(fmt(upper), numeric=upper is not None), Cell(unit), Cell(gap_text, numeric=True),
                             Cell(status))))
    header = (tuple(Cell(t) for t in ("loop", "bounded quantity", "worst row", "lower bound", "upper bound", "unit",
                                      "gap", "status")),)
    return lead, Table("With limits: the bracket of each loop's worst case (falsified lower bound, MILP upper bound; "
                       "'certified' only where the gap closed)", header, tuple(body), css="headline",
                       source="results.csv")


def _set_where(data: CampaignData, source: str) -> str:
    """``the box set of Table 3 test16``: a tune source in words, from the manifest parameters."""
    params = data.manifest.get("parameters") if isinstance(data.manifest.get("parameters"), Mapping) else {}
    wset, budget = params.get(f"sources.{source}.set"), params.get(f"sources.{source}.budget")
    if wset is None:
        return f"source {source}"
    return f"the {wset} set" + (f" of Table 3 {budget}" if budget else f" of source {source}")


def build_headline(data: CampaignData) -> Headline:
    """The headline of one campaign folder (see the module docstring).

    Parameters
    ----------
    data : CampaignData
        Loaded campaign folder.

    Returns
    -------
    Headline
        Always holds at least one sentence.
    """
    params = data.manifest.get("parameters") if isinstance(data.manifest.get("parameters"), Mapping) else {}
    wc = data.worstcase
    if wc is not None and not wc.empty and (wc["set"] != "step").any():
        best = worst_per_set(wc)
        horizon = set_horizon(params)
        sets = ordered_sets(wc["set"])
        sentences = _with_budgets(set_sentences(params, sets), best, wc)
        return Headline(tuple(_lead(best, horizon)), headline_table(best, horizon),
                        tuple((s, sentences[s]) for s in sets), tuple(_paper_note(data.paper)))
    results = data.results
    notes = (_counts_note(results),) if not results.empty else ()
    if (tune := read_tune(data)) is not None:
        where = str((tune.summary.get("best") or {}).get("where", "")).removeprefix("source=")
        return Headline(tuple(tune_lead(tune, _set_where(data, where) if where else "")), None, (), notes)
    limit = frequency_limit(data.manifest)
    if limit is not None and "df_max" in results and not results.empty:
        grid = grid_columns(data.manifest, results)
        source = worst_source(params)
        sets = () if source is None else ((str(source.get("set", "")), source_set_sentence(source)),)
        lead = (f"Limit |Δf| ≤ {fmt(limit)} Hz on the exact worst case of every grid point.",
                *limit_verdicts(results, grid, limit))
        return Headline(lead, limit_table(results, grid, limit), sets, notes)
    bounds_lead, bounds_table = _limited_bounds(data)
    lead, table = _worst_rows(data)
    if bounds_lead:  # step rows of a limited plant (df_max) follow the bounds the campaign exists for
        lead, table = bounds_lead + lead, bounds_table
    if not lead:
        lead = [f"Campaign {data.manifest.get('campaign', data.folder.name)}: no worst case or peak was recorded."]
    return Headline(tuple(lead), table, (), notes + tuple(_paper_note(data.paper)))
