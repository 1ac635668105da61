"""Report tables: pandas frames turned into plain cell models for Jinja.

Nothing here produces HTML.  A :class:`Table` holds text cells plus CSS
class names from a fixed vocabulary; the template escapes every text, so a
scenario named ``<script>`` shows as text.  (``DataFrame.to_html`` would
need ``escape=False`` for the highlighting and is not used for that reason.)
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pandas as pd

from .campaign import METRIC_COLUMNS, natural_key
from .robustness import BOUND_RTOL, HORIZON_RTOL, certificate, ordered_sets, peak_at_horizon_end
from .units import metric_unit

__all__ = [
    "Cell",
    "Row",
    "Table",
    "format_value",
    "verdict_class",
    "frame_table",
    "mapping_table",
    "comparison_table",
    "unavailable_table",
    "verdict_summary_table",
    "table3_step_table",
    "worstcase_tables",
    "tolerance_parts",
    "Footnotes",
    "is_unstable",
    "HORIZON_MARK",
    "controller_summary_tables",
    "benchmarks_table",
    "summary_columns",
    "MISSING",
    "MAX_COLUMNS",
    "fit_columns",
    "HASH_COLUMNS",
]

#: Text shown for an empty, NaN or missing value.
MISSING = "—"

# The only CSS classes a data value can select; anything else maps to "".
_VERDICTS = {"match": "match", "mismatch": "mismatch", "unavailable": "unavailable", "calibrated": "calibrated"}


@dataclass(frozen=True, slots=True)
class Cell:
    """One table cell.

    Attributes
    ----------
    text : str
        Cell text (escaped by the template).
    cls : str
        CSS class from the report's own vocabulary, never from data.
    colspan, rowspan : int
        HTML spans, for grouped headers.
    title : str
        Tooltip text (escaped by the template).
    numeric : bool
        Right-align the cell.
    """

    text: str
    cls: str = ""
    colspan: int = 1
    rowspan: int = 1
    title: str = ""
    numeric: bool = False


@dataclass(frozen=True, slots=True)
class Row:
    """One body row: cells and a row CSS class (e.g. ``"mismatch"``)."""

    cells: tuple[Cell, ...]
    cls: str = ""


@dataclass(frozen=True, slots=True)
class Table:
    """A rendered-ready table.

    Attributes
    ----------
    caption : str
        Caption text.
    header : tuple of tuple of Cell
        Header rows (``<thead>``); several rows for grouped columns.
    rows : tuple of Row
        Body rows (``<tbody>``).
    css : str
        Extra class of the ``<table>`` element.
    note : str
        Text shown under the table, e.g. that rows were cut.
    footnotes : tuple of str
        Numbered notes under the table (see :class:`Footnotes`).
    source : str
        The campaign file the rows come from (path relative to the folder, e.g.
        ``results.csv``), linked under the table; "" for a table of no one file.
    """

    caption: str
    header: tuple[tuple[Cell, ...], ...]
    rows: tuple[Row, ...]
    css: str = ""
    note: str = ""
    footnotes: tuple[str, ...] = ()
    source: str = ""


def _is_missing(value: Any) -> bool:
    if value is None or value is pd.NA or value is pd.NaT:
        return True
    if isinstance(value, float) and math.isnan(value):
        return True
    return isinstance(value, str) and value.strip() == ""


def _as_float(value: Any) -> float | None:
    """Float value of a number or numeric string, ``None`` otherwise."""
    if _is_missing(value) or isinstance(value, bool):
        return None
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(out) else out


def format_value(value: Any, digits: int = 4) -> str:
    """Format a table value compactly and deterministically.

    Parameters
    ----------
    value : Any
        Number, string, bool or missing value.
    digits : int, optional
        Significant digits for floats.

    Returns
    -------
    str
        ``MISSING`` for empty/NaN, ``yes``/``no`` for booleans, ``%g``-style
        numbers, ``∞`` for infinities, and other values as ``str``.
    """
    if _is_missing(value):
        return MISSING
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        if math.isinf(value):
            return "∞" if value > 0 else "−∞"
        return f"{float(value):.{digits}g}"
    return str(value)


def verdict_class(verdict: Any) -> str:
    """CSS class for a verdict string (``match``/``mismatch``/``unavailable``).

    Parameters
    ----------
    verdict : Any
        Verdict value from ``paper_comparison.csv``.

    Returns
    -------
    str
        One of the known classes, or ``""`` for anything else.
    """
    return _VERDICTS.get(str(verdict).strip().lower(), "")


def _header(*labels: str) -> tuple[tuple[Cell, ...], ...]:
    return (tuple(Cell(label) for label in labels),)


def _numeric_cell(value: Any, digits: int = 4) -> Cell:
    return Cell(format_value(value, digits), numeric=_as_float(value) is not None)


def frame_table(
    frame: pd.DataFrame,
    caption: str,
    *,
    columns: Iterable[str] | None = None,
    row_classes: Iterable[str] | None = None,
    max_rows: int | None = None,
    units: Mapping[str, str] | None = None,
    source: str = "",
) -> Table:
    """Turn a DataFrame into a :class:`Table`, one row per frame row.

    Parameters
    ----------
    frame : pandas.DataFrame
        Data to show.
    caption : str
        Table caption.
    columns : iterable of str, optional
        Columns to show, in order; all columns by default.
    row_classes : iterable of str, optional
        CSS class per row (same length as ``frame``).
    max_rows : int, optional
        Show at most this many rows and say how many were left out.
    units : Mapping of str to str, optional
        Unit per column, shown in brackets in the header (``df_max [Hz]``).
    source : str, optional
        The campaign file the frame was read from, linked under the table.

    Returns
    -------
    Table
    """
    cols = list(frame.columns if columns is None else columns)
    classes = list(row_classes) if row_classes is not None else [""] * len(frame)
    shown = frame if max_rows is None else frame.iloc[:max_rows]
    rows = tuple(
        Row(tuple(_numeric_cell(v) for v in values), cls)
        for values, cls in zip(shown[cols].itertuples(index=False, name=None), classes[: len(shown)], strict=True)
    )
    note = ""
    if len(shown) < len(frame):
        note = f"Showing the first {len(shown)} of {len(frame)} rows."
    units = units or {}
    labels = [f"{c} [{units[c]}]" if units.get(c) else str(c) for c in cols]
    return Table(caption, _header(*labels), rows, note=note, source=source)


def _flatten(mapping: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    items: list[tuple[str, Any]] = []
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            items.extend(_flatten(value, f"{name}."))
        elif isinstance(value, (list, tuple, Mapping)):
            items.append((name, json.dumps(value, sort_keys=True, default=str)))
        else:
            items.append((name, value))
    return items


def mapping_table(mapping: Mapping[str, Any], caption: str, key_label: str = "name") -> Table:
    """Two-column table of a (possibly nested) mapping, nested keys dotted.

    Parameters
    ----------
    mapping : Mapping
        E.g. the manifest's ``versions`` or ``parameters``.
    caption : str
        Table caption.
    key_label : str, optional
        Header of the key column.

    Returns
    -------
    Table
    """
    rows = tuple(Row((Cell(name), _numeric_cell(value, 8))) for name, value in _flatten(mapping))
    return Table(caption, _header(key_label, "value"), rows, css="kv")


def _delta(paper: Any, reproduced: Any) -> str:
    p, r = _as_float(paper), _as_float(reproduced)
    return MISSING if p is None or r is None else f"{r - p:+.3g}"


class Footnotes:
    """Numbered notes under a table: a text used by several rows is printed once.

    ``mark(text)`` returns the marker to put in the cell (``"[1]"``), or the
    text itself when it occurs in only one row, so a unique reason stays in
    place and a repeated one ("gains not published …" on 36 rows) is read once.
    """

    __slots__ = ("_counts", "_numbers")

    def __init__(self, texts: Iterable[str]) -> None:
        self._counts: dict[str, int] = {}
        for text in texts:
            if text:
                self._counts[text] = self._counts.get(text, 0) + 1
        self._numbers: dict[str, int] = {}

    def mark(self, text: str) -> str:
        """Cell text for ``text``: itself if unique, else its note marker."""
        if not text or self._counts.get(text, 0) < 2:
            return text
        number = self._numbers.setdefault(text, len(self._numbers) + 1)
        return f"[{number}]"

    def notes(self) -> tuple[str, ...]:
        """The notes in marker order, e.g. ``("[1] gains not published",)``."""
        return tuple(f"[{n}] {text}" for text, n in self._numbers.items())


_TOLERANCE = re.compile(r"^(?P<band>[^(]*?)\s*(?:\((?P<why>.*)\))?$", re.S)


def tolerance_parts(raw: Any, unit: str = "") -> tuple[str, str]:
    """Split a ``paper_comparison.csv`` tolerance into band and reason.

    Parameters
    ----------
    raw : Any
        E.g. ``"rel 10% (issue target for the TLBO row)"`` or
        ``"rel 5% or abs 0.005"`` or ``"<= paper (paper says ...)"``.
    unit : str, optional
        Unit of the quantity, appended to absolute bands.

    Returns
    -------
    tuple of str
        ``("±10 %", "issue target for the TLBO row")``; a missing tolerance
        gives ``("", "")`` and a text in another form is returned as the band.
    """
    if _is_missing(raw):
        return "", ""
    match = _TOLERANCE.match(str(raw).strip())
    band, why = (match["band"], match["why"] or "") if match else (str(raw), "")
    parts = []
    for part in band.split(" or "):
        kind, _, number = part.strip().partition(" ")
        if kind == "rel" and number.endswith("%"):
            parts.append(f"±{number[:-1]} % of paper")
        elif kind == "abs" and _as_float(number) is not None:
            parts.append(f"±{number} {unit}".rstrip())
        elif part.strip().startswith("<="):
            parts.append("≤ paper")
        else:
            parts.append(part.strip())
    return " or ".join(p for p in parts if p), why.strip()


def _tolerance_text(band: str, why: str, notes: Footnotes) -> str:
    """Band with its reason: a note marker when shared, in parentheses when unique to the row."""
    mark = notes.mark(why)
    if not why:
        return band
    return f"{band} {mark}" if mark != why else f"{band} ({why})"


def comparison_table(rows: pd.DataFrame, caption: str) -> Table:
    """Paper value beside the reproduction, with delta, verdict and reason.

    Parameters
    ----------
    rows : pandas.DataFrame
        Rows of ``paper_comparison.csv`` (one paper table/case).
    caption : str
        Table caption.

    Returns
    -------
    Table
        Rows classed by verdict so mismatches stand out; the reason is shown
        for every row that has one, never hidden.  A reason or a tolerance
        reason shared by several rows is a numbered note under the table, so
        each row only carries its marker.
    """
    records = rows.to_dict("records")
    tols = [tolerance_parts(rec["tolerance"], str(rec["unit"])) for rec in records]
    notes = Footnotes([str(r["reason"]) for r in records] + [why for _, why in tols])
    body = []
    for rec, (band, why) in zip(records, tols, strict=True):
        cls = verdict_class(rec["verdict"])
        tolerance = _tolerance_text(band, why, notes)
        cells = (
            Cell(str(rec["row"])),
            Cell(str(rec["metric"])),
            Cell(str(rec["unit"]) or MISSING),
            _numeric_cell(rec["paper"]),
            _numeric_cell(rec["reproduced"]),
            Cell(_delta(rec["paper"], rec["reproduced"]), numeric=True),
            _numeric_cell(rec["rel_err"], 3),
            Cell(tolerance or MISSING),
            Cell(str(rec["verdict"]) or MISSING, cls=f"verdict {cls}".strip()),
            Cell(notes.mark(str(rec["reason"]))),
        )
        body.append(Row(cells, cls))
    header = _header("row", "metric", "unit", "paper", "reproduced", "Δ (repr. − paper)",
                     "rel. err", "tolerance", "verdict", "reason")
    return Table(caption, header, tuple(body), css="comparison", footnotes=notes.notes(), source="paper_comparison.csv")


def unavailable_table(rows: pd.DataFrame, caption: str) -> Table:
    """Printed values that cannot be reproduced, one row per table row, metrics as columns.

    Parameters
    ----------
    rows : pandas.DataFrame
        ``paper_comparison.csv`` rows with verdict ``unavailable`` (one paper
        table and case).
    caption : str
        Table caption.

    Returns
    -------
    Table
        Paper values only (there is nothing to compare them with); the
        reason is given once per distinct text, as a note when shared.
    """
    metrics = list(dict.fromkeys(rows["metric"]))
    units = {m: str(rows.loc[rows["metric"] == m, "unit"].iloc[0]) for m in metrics}
    names = list(dict.fromkeys(rows["row"]))
    reasons = {n: " ".join(dict.fromkeys(r for r in rows.loc[rows["row"] == n, "reason"] if r)) for n in names}
    notes = Footnotes(reasons.values())
    body = []
    for name in names:
        mine = rows[rows["row"] == name]
        cells = [Cell(str(name))]
        cells += [_numeric_cell(_first(mine[mine["metric"] == m], "paper")) for m in metrics]
        cells.append(Cell(notes.mark(reasons[name]) or MISSING))
        body.append(Row(tuple(cells), "unavailable"))
    header = _header("row", *(f"{m} [{units[m]}]" if units[m] else m for m in metrics), "why not reproduced")
    return Table(caption, header, tuple(body), css="unavailable", footnotes=notes.notes(),
                 source="paper_comparison.csv")


def verdict_summary_table(paper: pd.DataFrame, table_names: Mapping[str, str]) -> Table:
    """Count of match / mismatch / unavailable / calibrated per paper table.

    Parameters
    ----------
    paper : pandas.DataFrame
        ``paper_comparison.csv``.
    table_names : Mapping of str to str
        Display name per ``table`` key, in display order.

    Returns
    -------
    Table
    """
    verdicts = paper["verdict"].map(lambda v: verdict_class(v) or "other")
    kinds = [k for k in ("match", "mismatch", "unavailable", "calibrated", "other") if (verdicts == k).any()]
    body = []
    for key, name in table_names.items():
        sel = verdicts[paper["table"] == key]
        counts = [int((sel == k).sum()) for k in kinds]
        cells = [Cell(name)] + [
            Cell(str(c), cls=k if c and k != "match" else "", numeric=True) for c, k in zip(counts, kinds, strict=True)
        ]
        body.append(Row(tuple(cells)))
    return Table("Verdicts per table", _header("table", *kinds), tuple(body), css="summary",
                 source="paper_comparison.csv")


def _first(frame: pd.DataFrame, column: str) -> Any:
    return frame[column].iloc[0] if len(frame) else None


#: Marker appended to a worst-case value whose peak sits at the end of the set's horizon.
HORIZON_MARK = "†"


def _worstcase_cell(part: pd.DataFrame, horizon: tuple[float | None, float | None]) -> Cell:
    if part.empty:
        return Cell(MISSING)
    rec = part.loc[part["peak_hz"].astype(float).fillna(-np.inf).idxmax()]
    text = format_value(rec["peak_hz"])
    peak, bound = _as_float(rec["peak_hz"]), _as_float(rec["bound_hz"])
    if peak is not None and bound is not None and bound > peak * (1 + BOUND_RTOL):
        text += f" (≤ {format_value(bound)})"
    if str(rec["set"]) != "step" and peak_at_horizon_end(rec["t_peak_s"], *horizon):
        text += f" {HORIZON_MARK}"
    title = f"{certificate(rec)}; t_peak = {format_value(rec['t_peak_s'])} s; solve {format_value(rec['solve_s'], 3)} s"
    return Cell(text, title=title, numeric=True)


def table3_step_table(paper: pd.DataFrame | None) -> Table | None:
    """Table 3 as printed: the paper's step peak beside its reproduction, one row per test.

    Parameters
    ----------
    paper : pandas.DataFrame or None
        ``paper_comparison.csv``; its ``table == "3"`` rows with metric
        ``df_max`` (and, if present, the printed steps ``dP_pv``, ``dP_load``).

    Returns
    -------
    Table or None
        ``None`` without Table 3 rows.  Rows in natural test order, classed
        by verdict; shared reasons become notes.
    """
    if paper is None:
        return None
    t3 = paper[paper["table"] == "3"]
    if t3.empty or not (t3["metric"] == "df_max").any():
        return None
    steps = [m for m in ("dP_pv", "dP_load") if (t3["metric"] == m).any()]
    labels = {"dP_pv": "ΔP_PV [p.u.]", "dP_load": "ΔP_L [p.u.]"}
    peaks = t3[t3["metric"] == "df_max"]
    tols = [tolerance_parts(v, "Hz") for v in peaks["tolerance"]]
    notes = Footnotes(list(peaks["reason"]) + [why for _, why in tols])
    body = []
    for test in sorted(dict.fromkeys(t3["row"]), key=natural_key):
        rows = t3[t3["row"] == test]
        rec = rows[rows["metric"] == "df_max"]
        p, r, v = (_first(rec, c) for c in ("paper", "reproduced", "verdict"))
        cls = verdict_class(v) if v is not None else "unavailable"
        band, why = tolerance_parts(_first(rec, "tolerance"), "Hz")
        cells = [Cell(test)] + [_numeric_cell(_first(rows[rows["metric"] == m], "paper")) for m in steps]
        cells += [_numeric_cell(p), _numeric_cell(r), Cell(_delta(p, r), numeric=True),
                  Cell(_tolerance_text(band, why, notes) or MISSING),
                  Cell(MISSING if v is None else str(v), cls=f"verdict {cls}".strip()),
                  Cell(notes.mark(str(_first(rec, "reason") or "")))]
        body.append(Row(tuple(cells), cls))
    header = _header("test", *(labels[m] for m in steps), "paper Δf_max [Hz]", "reproduced [Hz]", "Δ [Hz]",
                     "tolerance", "verdict", "reason")
    caption = "Table 3 as printed: peak |Δf| of the paper's step (DOBC), paper vs. reproduced"
    return Table(caption, header, tuple(body), css="table3", footnotes=notes.notes(), source="paper_comparison.csv")


def worstcase_tables(worstcase: pd.DataFrame | None,
                     horizon: tuple[float | None, float | None] = (None, None)) -> list[Table]:
    """Table 3 rebuilt, one table per loop: each test's step beside the worst case of every set.

    Parameters
    ----------
    worstcase : pandas.DataFrame or None
        ``worstcase.csv``.
    horizon : tuple of float or None
        End of the set horizon [s] and period [s]; a worst case peaking
        within one period of the end is marked with :data:`HORIZON_MARK`.

    Returns
    -------
    list of Table
        One table per controller (order of appearance), one row per test in
        natural order, columns ``test``, one per set, and ``worst / step``
        (the largest set value over the step).  A certified bound above the
        attained value is shown as ``(≤ bound)``; each cell's tooltip gives
        the certificate.
    """
    if worstcase is None or worstcase.empty:
        return []
    sets = ordered_sets(worstcase["set"])
    out = []
    for controller in dict.fromkeys(worstcase["controller"]):
        mine = worstcase[worstcase["controller"] == controller]
        body, marked = [], []
        for test in sorted(dict.fromkeys(mine["test"]), key=natural_key):
            rows = mine[mine["test"] == test]
            cells = [Cell(test)] + [_worstcase_cell(rows[rows["set"] == s], horizon) for s in sets]
            at_end = rows[(rows["set"] != "step") & rows["t_peak_s"].map(lambda t: peak_at_horizon_end(t, *horizon))]
            marked += at_end.to_dict("records")
            peaks = pd.to_numeric(rows["peak_hz"], errors="coerce")
            step = _as_float(_first(rows[rows["set"] == "step"], "peak_hz"))
            others = peaks[rows["set"] != "step"]
            text = MISSING
            if step and others.notna().any():
                top = rows.loc[others.idxmax(), "set"]
                text = f"×{others.max() / step:.3g} ({top})"
            cells.append(Cell(text, numeric=True))
            body.append(Row(tuple(cells)))
        header = _header("test", *(f"{s} [Hz]" for s in sets), "largest set / step")
        notes = [_horizon_note(marked, horizon)] if marked else []
        caption = f"{controller}: peak |Δf| [Hz] of the paper's step and of the exact worst case in each set"
        out.append(Table(caption, header, tuple(body), css="worstcase", footnotes=tuple(notes),
                         source="worstcase.csv"))
    return out


def _horizon_note(marked: list[dict], horizon: tuple[float | None, float | None]) -> str:
    """The footnote of the † cells: how much they grow over the doubled horizon, if recorded."""
    end = format_value(horizon[0])
    text = f"{HORIZON_MARK} the peak sits in the last period of the set's {end} s horizon"
    growth = [(_as_float(r.get("peak_long_hz")), _as_float(r.get("peak_hz"))) for r in marked]
    known = [(long - peak) / peak for long, peak in growth if long is not None and peak]
    if len(known) < len(growth):
        return text + ": the worst case may still grow with a longer horizon (no longer-horizon value recorded)."
    worst = max(known)
    within = "within" if worst <= HORIZON_RTOL else "not within"
    longest = format_value(max(_as_float(r.get("long_horizon_s")) or math.nan for r in marked))
    return (f"{text}; over the doubled {longest} s horizon these values grow by at most {100 * worst:.2g} % "
            f"(worstcase.csv: peak_long_hz), so the {end} s values are {within} {100 * HORIZON_RTOL:g} % "
            "of the longer-horizon worst case.")


def is_unstable(value: Any) -> bool:
    """Whether a ``stable`` cell says the loop is unstable (missing means "not known": no)."""
    if _is_missing(value):
        return False
    if isinstance(value, str):
        return value.strip().lower() in ("false", "0", "no")
    return not bool(value)


def _worst_first(rows: pd.DataFrame) -> pd.DataFrame:
    """Unstable scenarios first (they are the worst), then df_max descending."""
    unstable = rows["stable"].map(is_unstable) if "stable" in rows else pd.Series(False, index=rows.index)
    peak = pd.to_numeric(rows["df_max"], errors="coerce") if "df_max" in rows else pd.Series(np.nan, index=rows.index)
    order = pd.DataFrame({"u": ~unstable, "nan": peak.isna(), "peak": -peak.fillna(0.0)}, index=rows.index)
    # A stable sort keeps the file's order among ties, so output is deterministic.
    return rows.loc[order.sort_values(["u", "nan", "peak"], kind="mergesort").index]


#: ``results.csv`` columns that are content hashes or run bookkeeping (item ids, the row's sequence
#: number): a person names a row by its case and parameters, so tables leave them out. The
#: ``scenario`` column is left out too when it holds hashes (a sweep's), kept when it holds names.
HASH_COLUMNS: tuple[str, ...] = ("item", "seq")
_HASH = r"[0-9a-f]{12,64}"


def summary_columns(results: pd.DataFrame) -> list[str]:
    """Columns of a per-controller summary: case, parameters, metrics (never the hash ids).

    Parameters
    ----------
    results : pandas.DataFrame
        ``results.csv``.

    Returns
    -------
    list of str
        ``scenario`` when it holds names (not hashes), ``case``, the parameter and label
        columns, then the metric columns that hold at least one value; :data:`HASH_COLUMNS`
        are left out.
    """
    base = ["campaign", "case", "scenario", "controller", *HASH_COLUMNS]
    metrics = [m for m in METRIC_COLUMNS if m in results and results[m].notna().any()]
    extra = [c for c in results.columns if c not in base and c not in METRIC_COLUMNS]
    named = "scenario" in results and not results["scenario"].astype(str).str.fullmatch(_HASH).all()
    return [*(["scenario"] if named else []), "case", *extra, *metrics]


def controller_summary_tables(results: pd.DataFrame, max_rows: int = 50,
                              units: Mapping[str, str] | None = None) -> list[Table]:
    """One table per controller, worst scenarios first.

    Parameters
    ----------
    results : pandas.DataFrame
        ``results.csv``.
    max_rows : int, optional
        Rows shown per controller.
    units : Mapping of str to str, optional
        Unit of each column as the campaign recorded it (``manifest.json`` ``units``, from the
        plant or model record); without it, :func:`reports.units.metric_unit` by column name.

    Returns
    -------
    list of Table
        In order of first appearance of each controller.  Unstable rows come
        first and carry the ``unstable`` class; then ``df_max`` descending.
    """
    cols = summary_columns(results)
    tables = []
    for controller in dict.fromkeys(results["controller"]):
        rows = _worst_first(results[results["controller"] == controller])
        classes = ["unstable" if is_unstable(v) else "" for v in rows.get("stable", [None] * len(rows))]
        caption = f"{controller}: {len(rows)} of the {len(results)} rows, worst first"
        shown = {c: (units.get(c, "") if units is not None else metric_unit(c)) for c in cols}
        tables.append(frame_table(rows, caption, columns=cols, row_classes=classes, max_rows=max_rows, units=shown,
                                  source="results.csv"))
    return tables


def benchmarks_table(benchmarks: pd.DataFrame) -> Table:
    """Timing benchmarks: ours vs. a baseline.

    Parameters
    ----------
    benchmarks : pandas.DataFrame
        ``benchmarks.csv``: ``benchmark, case, ours_s, baseline_s, ratio, note``.

    Returns
    -------
    Table
    """
    cols = ["benchmark", "case", "ours_s", "baseline_s", "ratio", "note"]
    caption = "Benchmarks: wall time [s] of ours vs. the baseline, ratio as recorded"
    return frame_table(benchmarks, caption, columns=cols, source="benchmarks.csv")


#: Columns a table may have and still fit the report's text column at 1280 px (1104 px, about
#: 90 px per column of numbers); wider tables are transposed or split by :func:`fit_columns`.
MAX_COLUMNS = 12


def _simple(table: Table) -> bool:
    """One header row and no spans: a table whose columns can be regrouped."""
    cells = [c for row in table.header for c in row] + [c for row in table.rows for c in row.cells]
    return len(table.header) == 1 and all(c.colspan == 1 and c.rowspan == 1 for c in cells)


def fit_columns(table: Table, max_columns: int = MAX_COLUMNS, keep: int = 1) -> list[Table]:
    """A table no wider than ``max_columns`` columns: itself, transposed, or split into parts.

    Parameters
    ----------
    table : Table
        Any table.
    max_columns : int, optional
        Columns that fit the text column.
    keep : int, optional
        Leading columns that identify a row (repeated in every part of a split).

    Returns
    -------
    list of Table
        ``[table]`` when it fits (or has grouped headers, which are laid out by hand); the
        table transposed (one column per row, one row per column) when it has fewer rows
        than ``max_columns``; else parts of at most ``max_columns`` columns, each repeating
        the ``keep`` leading columns.
    """
    width = len(table.header[0]) if table.header else 0
    if width <= max_columns or not _simple(table):
        return [table]
    head = table.header[0]
    if len(table.rows) < max_columns:
        header = (tuple(head[:keep]) + tuple(Cell(r.cells[0].text) for r in table.rows),)
        body = tuple(Row((Cell(head[j].text),) + tuple(r.cells[j] for r in table.rows))
                     for j in range(keep, width))
        return [replace(table, caption=f"{table.caption} (one column per row)", header=header, rows=body, css="")]
    step = max_columns - keep
    starts = range(keep, width, step)
    parts = []
    for n, j in enumerate(starts, 1):
        cols = list(range(keep)) + list(range(j, min(j + step, width)))
        parts.append(replace(table, caption=f"{table.caption} (columns, part {n} of {len(starts)})",
                             header=(tuple(head[c] for c in cols),), css="",
                             rows=tuple(Row(tuple(r.cells[c] for c in cols), r.cls) for r in table.rows),
                             note=table.note if n == len(starts) else "",
                             footnotes=table.footnotes if n == len(starts) else ()))
    return parts
