"""Machine-readable results: a tidy long-form table and a JSON document of the worst cases.

Pure functions of the campaign files (through :class:`~reports.campaign.CampaignData`
or plain frames); they write nothing.  The campaign side calls them to write
``results_long.csv`` and to answer ``show-results --format json``, so a
script that reads results never has to parse the report.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from ._paths import safe_name
from .campaign import CampaignData, natural_key
from .robustness import worst_disturbance
from .units import campaign_signal_unit, metric_unit

__all__ = [
    "ID_COLUMNS",
    "BOOKKEEPING_COLUMNS",
    "LONG_COLUMNS",
    "WORSTCASE_DOCUMENT_VERSION",
    "results_long",
    "column_units",
    "worstcase_document",
]

#: Columns that name a row of ``results.csv`` rather than measure it.
ID_COLUMNS: tuple[str, ...] = ("campaign", "case", "scenario", "controller")

#: Bookkeeping columns of the campaign store (row sequence number), neither id nor metric.
BOOKKEEPING_COLUMNS: tuple[str, ...] = ("seq",)

#: Columns of the tidy frame, in order.
LONG_COLUMNS: tuple[str, ...] = (*ID_COLUMNS, "metric", "value", "unit")

#: Version of the layout of :func:`worstcase_document`; bumped on any change.
WORSTCASE_DOCUMENT_VERSION = 1


def _value_columns(results: pd.DataFrame) -> list[str]:
    """Columns holding numbers or booleans (text columns such as a citation are labels)."""
    out = []
    for col in results.columns:
        if col in ID_COLUMNS or col in BOOKKEEPING_COLUMNS:
            continue
        series = results[col]
        if pd.api.types.is_bool_dtype(series) or pd.api.types.is_numeric_dtype(series):
            out.append(col)
        elif series.dropna().map(lambda v: isinstance(v, (bool, np.bool_))).all() and series.notna().any():
            out.append(col)  # a bool column with gaps is read as object
    return out


def _unit(metric: str, campaign: str, overrides: Mapping[str, str] | None, signal_unit: str | None = None,
          signal_units: Mapping[str, str] | None = None) -> str:
    if metric == "stable":
        return "bool"
    if overrides and metric in overrides:
        return str(overrides[metric])
    if signal_units and metric in signal_units:
        return str(signal_units[metric])  # a column named after a loop input: a step's amplitude
    return metric_unit(metric, signal_unit or campaign_signal_unit(campaign), overrides)


def _text(value: Any) -> str | None:
    return value.strip() or None if isinstance(value, str) else None


def _row_units(results: pd.DataFrame, signal_unit: str | None,
               signal_units: Mapping[str, str] | None) -> list[str | None]:
    """The unit of the signal each row analyses (its metrics take it); None: the campaign's default.

    A row names its output (``output``: an input's or a channels source's worst case) and, for a
    channels source, that output's unit (``unit``); else it analyses the plant's output.
    """
    n = len(results)
    units, outputs = ([_text(v) for v in results[c].tolist()] if c in results.columns else [None] * n
                      for c in ("unit", "output"))
    known = signal_units or {}
    return [u or known.get(o) or signal_unit for u, o in zip(units, outputs, strict=True)]


def results_long(results: pd.DataFrame, units: Mapping[str, str] | None = None,
                 signal_unit: str | None = None, signal_units: Mapping[str, str] | None = None) -> pd.DataFrame:
    """``results.csv`` as a tidy frame: one row per scenario, controller and metric.

    Parameters
    ----------
    results : pandas.DataFrame
        ``results.csv`` (columns ``campaign, case, scenario, controller`` and
        any number of value columns).
    units : Mapping of str to str, optional
        Units that override the report's table (:mod:`reports.units`), e.g.
        the manifest's ``units``.
    signal_unit : str, optional
        Unit of the analysed output (from the plant or model record); the indices' units
        follow it (ISE of a voltage in p.u.: p.u.²·s). Default: by campaign (Hz, Table 2 p.u.).
    signal_units : Mapping of str to str, optional
        Unit of every signal of the plant (inputs and outputs, from its record). A row that
        names its output (``output`` column: an input's or a channels source's worst case)
        has its metrics in that output's unit (a ``unit`` column, written by channels
        sources, wins); a column named after a signal (a step's amplitude ``dP_L``) is in
        that signal's unit.

    Returns
    -------
    pandas.DataFrame
        Columns :data:`LONG_COLUMNS`, the unit following each row's quantity.  Every numeric or boolean column is a
        metric; booleans become 1.0/0.0 with unit ``bool``; empty cells (a
        metric that does not apply to that row) are left out rather than
        written as NaN.  Text columns (citations, band descriptions) are
        labels and are not part of the long form.  Row order: the file's
        row order, then column order.

    Raises
    ------
    KeyError
        If a column of :data:`ID_COLUMNS` is missing.
    """
    missing = [c for c in ID_COLUMNS if c not in results.columns]
    if missing:
        raise KeyError(f"results lacks columns {missing}")
    metrics = _value_columns(results)
    if not metrics or results.empty:
        return pd.DataFrame(columns=list(LONG_COLUMNS))
    ids = results[list(ID_COLUMNS)].astype(str).reset_index(drop=True)
    values = results[metrics].reset_index(drop=True).astype(object)
    long = pd.concat([ids, values], axis=1).melt(id_vars=list(ID_COLUMNS), value_vars=metrics,
                                                 var_name="metric", value_name="value", ignore_index=False)
    # melt stacks column by column; restore "row, then column" order.
    long["_row"] = long.index
    long["_col"] = long["metric"].map({m: i for i, m in enumerate(metrics)})
    long = long.sort_values(["_row", "_col"], kind="mergesort").drop(columns=["_row", "_col"])
    long = long[long["value"].map(lambda v: v is not None and not (isinstance(v, float) and math.isnan(v)))]
    long["value"] = long["value"].map(float)
    rows = _row_units(results.reset_index(drop=True), signal_unit, signal_units)
    long["unit"] = [_unit(m, c, units, rows[i], signal_units)
                    for m, c, i in zip(long["metric"], long["campaign"], long.index, strict=True)]
    return long[list(LONG_COLUMNS)].reset_index(drop=True)


def column_units(results: pd.DataFrame, units: Mapping[str, str] | None = None,
                 signal_unit: str | None = None, signal_units: Mapping[str, str] | None = None) -> dict[str, str]:
    """Unit of every ``results.csv`` column, for a units row or the manifest.

    Parameters
    ----------
    results : pandas.DataFrame
        ``results.csv``.
    units : Mapping of str to str, optional
        Overrides, as for :func:`results_long`.
    signal_unit, signal_units : optional
        As for :func:`results_long`.

    Returns
    -------
    dict of str to str
        Column -> unit, in column order; ``""`` for labels and columns
        without a known unit.  A column whose unit differs between its rows
        lists each with the campaigns (several in the file) or the cases
        that have it: ISE of Δf [Hz²·s] in Table 4, of a voltage error
        [p.u.²·s] in Table 2 is ``"Hz²·s (table4) | p.u.²·s (table2)"``,
        the bound of a frequency and of a diesel-power worst case
        ``"Hz (freq) | p.u. (diesel)"``; ``results_long.csv`` carries the
        unit of each row.
    """
    value_cols = set(_value_columns(results))
    results = results.reset_index(drop=True)
    campaigns = results["campaign"].astype(str) if "campaign" in results else pd.Series([""] * len(results))
    by = campaigns if campaigns.nunique() > 1 or "case" not in results else results["case"].astype(str)
    rows = _row_units(results, signal_unit, signal_units)
    out: dict[str, str] = {}
    for col in results.columns:
        if col not in value_cols:
            out[col] = ""
            continue
        per: dict[str, list[str]] = {}
        for i in np.flatnonzero(results[col].notna().to_numpy()):
            unit = _unit(col, campaigns[i], units, rows[i], signal_units)
            labels = per.setdefault(unit, [])
            if by[i] not in labels:
                labels.append(by[i])
        if len(per) <= 1:
            out[col] = next(iter(per), None) or _unit(col, "", units, signal_unit, signal_units)
        else:
            out[col] = " | ".join(f"{u} ({', '.join(cs)})" for u, cs in per.items())
    return out


def _json_value(value: Any) -> Any:
    """A JSON-safe scalar: NaN and infinities become ``None`` (strict JSON has neither)."""
    if value is None or value is pd.NA:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return str(value)


def _array(values: Any) -> list:
    return [_json_value(v) for v in np.asarray(values).tolist()]


def _disturbance(trajectories: pd.DataFrame | None, test: str, controller: str, wset: str) -> dict | None:
    found = worst_disturbance(trajectories, test, controller, wset)
    if found is None:
        return None
    starts, channels = found
    return {"period_start_s": _array(starts)} | {ch: _array(v) for ch, v in channels.items()}


def _response(data: CampaignData, test: str, controller: str, wset: str) -> dict | None:
    frame = data.traces.get(f"worstcase_{test}_{safe_name(controller)}_{wset}")
    if frame is None:
        return None
    return {str(col): _array(frame[col].to_numpy()) for col in frame.columns}


def _result_worst_cases(results: pd.DataFrame) -> dict[str, Any]:
    """Worst-case rows of ``results.csv`` (stress campaigns) as document items."""
    if "source" not in results.columns:
        return {"units": {}, "worst_cases": []}
    rows = results[results["source"].astype(str) == "worstcase"]
    units = {col: _unit(col, str(rows["campaign"].iloc[0]) if len(rows) else "", None)
             for col in _value_columns(rows)}
    items = [{str(k): _json_value(v) for k, v in rec.items()} | {"disturbance": None, "response": None}
             for rec in rows.to_dict("records")]
    return {"units": {k: v for k, v in units.items() if v}, "worst_cases": items}


def worstcase_document(data: CampaignData) -> dict[str, Any]:
    """Every worst case of a campaign folder, with its trajectories as arrays.

    Parameters
    ----------
    data : CampaignData
        A loaded campaign folder; uses ``worstcase.csv``,
        ``worstcase_trajectories.csv`` and ``traces/worstcase_*.csv``.

    Returns
    -------
    dict
        JSON-serialisable (``json.dumps(doc, allow_nan=False)`` succeeds)::

            {"version": 1, "campaign": ..., "units": {column: unit},
             "worst_cases": [
                {"test": ..., "controller": ..., "set": ..., "peak_hz": ..., ...,
                 "disturbance": {"period_start_s": [...], "dP_pv": [...], "dP_L": [...]} or null,
                 "response": {"t": [...], "dP_pv": [...], "dP_L": [...], "df": [...]} or null}]}

        ``disturbance`` holds the worst-case deviation from the forecast
        [p.u.] per period (piecewise constant from each start); ``response``
        the simulated trace [s, p.u., Hz] when the campaign wrote it.  Rows
        come in natural test order, then controller and set as in the file.
        Missing numbers are ``null``.  A folder without ``worstcase.csv``
        (a stress campaign) lists its ``results.csv`` rows with
        ``source == "worstcase"`` instead, without trajectories (the
        campaign does not record them); a folder with neither gives an
        empty list.
    """
    wc = data.worstcase
    doc: dict[str, Any] = {"version": WORSTCASE_DOCUMENT_VERSION,
                           "campaign": str(data.manifest.get("campaign", data.folder.name)),
                           "units": {}, "worst_cases": []}
    if wc is None or wc.empty:
        return doc | _result_worst_cases(data.results)
    doc["units"] = {col: metric_unit(col) for col in wc.columns if metric_unit(col)}
    order = sorted(range(len(wc)), key=lambda i: natural_key(wc["test"].iloc[i]))
    for rec in wc.iloc[order].to_dict("records"):
        test, controller, wset = str(rec["test"]), str(rec["controller"]), str(rec["set"])
        item = {str(k): _json_value(v) for k, v in rec.items()}
        item["disturbance"] = _disturbance(data.trajectories, test, controller, wset)
        item["response"] = _response(data, test, controller, wset)
        doc["worst_cases"].append(item)
    return doc
