"""Render a finished campaign folder into one self-contained ``report.html``.

The page has no external resource: CSS is inline, figures are inline SVG,
and there is no script at all.  Output is deterministic (no render time, no
random ids, sorted inputs), so ``wc-campaign report DIR`` reproduces the
HTML written by ``wc-campaign run`` byte for byte.  Each section appears
only when its data exists in the folder.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import pandas as pd
from jinja2 import Environment, FileSystemLoader, StrictUndefined
from markupsafe import Markup

from . import figures, stress, tables, tidy
from ._paths import safe_child, safe_name
from .campaign import CampaignData, load_campaign, natural_key
from .headline import build_headline
from .robustness import certificate, fmt, ordered_sets, peak_at_horizon_end, set_horizon, worst_disturbances
from .units import metric_unit

__all__ = ["render_report", "build_sections", "Section", "Block", "Progress", "REPORT_NAME", "PAPER_TABLES"]

#: Progress callback ``progress(done, total)``: figures drawn and to draw, the protocol of
#: :func:`campaigns.runner.run_campaign`'s ``progress`` (a figure is the unit: one costs 0.1–1 s).
Progress = Callable[[int, int], None]

#: File name of the report inside the campaign folder.
REPORT_NAME = "report.html"

#: Paper tables known to the report: ``table`` key -> (section id, title).
PAPER_TABLES: dict[str, tuple[str, str]] = {
    "1": ("table1", "Table 1: Q-filter performance for different λ"),
    "2": ("table2", "Table 2: AVR terminal-voltage step response"),
    "3": ("table3", "Table 3: robustness tests, step vs. worst case"),
    "4": ("table4", "Table 4: LFC frequency response"),
    "hw": ("hardware", "Laboratory hardware"),
}

_TEMPLATES = Path(__file__).with_name("templates")


@dataclass(frozen=True, slots=True)
class Block:
    """One piece of a section: ``kind`` is ``table``, ``figure`` or ``text``.

    Attributes
    ----------
    kind : str
        Which template macro renders it.
    value : Any
        A :class:`~reports.tables.Table`, SVG :class:`~markupsafe.Markup`
        or text.
    caption : str
        Figure caption (figures only).
    """

    kind: str
    value: Any
    caption: str = ""


@dataclass(frozen=True, slots=True)
class Section:
    """A report section with an anchor id, a title and its blocks."""

    id: str
    title: str
    blocks: tuple[Block, ...]
    collapsed: bool = False


@dataclass(frozen=True, slots=True)
class _PendingFigure:
    """A figure planned while the sections are built and drawn after them, so that progress
    knows how many there are."""

    plot: Callable[..., str | None]
    args: tuple
    kwargs: dict[str, Any]

    def draw(self) -> str | None:
        return self.plot(*self.args, **self.kwargs)


@dataclass(slots=True)
class _Builder:
    """Mutable state while sections are built: figure ids, used traces, disturbances by worst case."""

    data: CampaignData
    max_rows: int
    worst_scenarios: int
    used: set[str] = field(default_factory=set)
    count: int = 0
    _disturbances: dict | None = None

    def figure(self, plot: Callable[..., str | None], *args: Any, caption: str, **kwargs: Any) -> Block:
        """Plan ``plot(*args, key, **kwargs)`` with a fresh key; :func:`build_sections` draws it
        and leaves the block out if it drew nothing."""
        self.count += 1
        return Block("figure", _PendingFigure(plot, (*args, f"fig{self.count}"), kwargs), caption)

    def disturbance(self, test: str, controller: str, wset: str) -> tuple[list[float], dict[str, list[float]]] | None:
        """One worst case's disturbance, see :func:`reports.robustness.worst_disturbances` (grouped once)."""
        if self._disturbances is None:
            self._disturbances = worst_disturbances(self.data.trajectories)
        return self._disturbances.get((str(test), str(controller), str(wset)))

    def traces(self, pattern: str) -> Iterator[tuple[str, str, pd.DataFrame]]:
        """Traces whose stem fully matches ``pattern``, marked as used.

        Yields ``(stem, group, frame)`` where ``group`` is the pattern's
        first group (e.g. the case letter), or ``""``.
        """
        for stem, frame in self.data.traces.items():
            if (match := re.fullmatch(pattern, stem)) is not None:
                self.used.add(stem)
                yield stem, match.group(1) or "", frame


def _text(text: str) -> Block:
    return Block("text", text)


def _section(sid: str, title: str, blocks: list[Block | None], collapsed: bool = False) -> Section | None:
    kept = tuple(b for b in blocks if b is not None)
    return Section(sid, title, kept, collapsed) if kept else None


def _duration(manifest: dict[str, Any]) -> str | None:
    try:
        start = datetime.fromisoformat(str(manifest["started"]))
        end = datetime.fromisoformat(str(manifest["finished"]))
        return str(end - start)
    except (KeyError, TypeError, ValueError):
        return None


def _file_rows(data: CampaignData) -> pd.DataFrame:
    rows = []
    for rel in data.files:
        content = (data.folder / rel).read_bytes()
        rows.append({"file": rel, "bytes": len(content), "sha256": hashlib.sha256(content).hexdigest()[:16]})
    return pd.DataFrame(rows, columns=["file", "bytes", "sha256"])


def _provenance(b: _Builder) -> Section | None:
    m = b.data.manifest
    run = {k: m[k] for k in ("campaign", "description", "spec_hash", "seed", "started", "finished") if k in m}
    if (dur := _duration(m)) is not None:
        run["duration"] = dur
    blocks: list[Block | None] = [Block("table", tables.mapping_table(run, "Run", "field"))]
    for key, caption in (("versions", "Package versions"), ("parameters", "Named settings of the campaign")):
        if isinstance(m.get(key), dict) and m[key]:
            blocks.append(Block("table", tables.mapping_table(m[key], caption)))
    blocks.append(Block("table", tables.frame_table(_file_rows(b.data), "Input files (sha256 prefix)")))
    return _section("provenance", "Provenance", blocks)


def _paper_rows(b: _Builder, key: str) -> pd.DataFrame | None:
    paper = b.data.paper
    if paper is None:
        return None
    rows = paper[paper["table"] == key]
    return rows if not rows.empty else None


def _with_units(rows: pd.DataFrame, key: str) -> pd.DataFrame:
    """Fill units the paper does not print (its integral indices) from :mod:`reports.units`."""
    signal = "p.u." if key == "2" else "Hz"
    missing = rows["unit"].str.strip() == ""
    if not missing.any():
        return rows
    filled = rows["metric"].map(lambda m: metric_unit(str(m), signal))
    return rows.assign(unit=rows["unit"].where(~missing, filled))


def _comparison_blocks(rows: pd.DataFrame | None, title: str, key: str = "") -> list[Block | None]:
    if rows is None:
        return []
    rows = _with_units(rows, key)
    blocks: list[Block | None] = []
    for case in sorted(dict.fromkeys(rows["case"]), key=natural_key):
        part = rows[rows["case"] == case]
        gone = part["verdict"].map(tables.verdict_class) == "unavailable"
        if (~gone).any():
            caption = f"{title}, case {case}: paper vs. reproduced"
            blocks.append(Block("table", tables.comparison_table(part[~gone], caption)))
        if gone.any():
            caption = f"{title}, case {case}: printed values that cannot be reproduced"
            blocks.append(Block("table", tables.unavailable_table(part[gone], caption)))
    return blocks


def _paper_summary(b: _Builder) -> Section | None:
    paper = b.data.paper
    if paper is None or paper.empty:
        return None
    keys = sorted(dict.fromkeys(paper["table"]), key=lambda t: (t not in PAPER_TABLES, natural_key(t)))
    names = {k: PAPER_TABLES.get(k, ("", f"Table {k}"))[1] for k in keys}
    intro = _text(
        "Every printed number of the paper beside its reproduction. Rows marked mismatch are "
        "kept and shown with their reason; unavailable means the paper's setting is unknown."
    )
    summary = Block("table", tables.verdict_summary_table(paper, names))
    return _section("paper-summary", "Paper vs. reproduction", [intro, summary])


def _table1(b: _Builder) -> Section | None:
    sid, title = PAPER_TABLES["1"]
    blocks = _comparison_blocks(_paper_rows(b, "1"), "Table 1", "1")
    if b.data.bode is not None:
        blocks.append(b.figure(figures.qfilter_bode_svg, b.data.bode,
                               caption="Bode diagram of Q(s) for the λ of Table 1; dotted line at 0.1 rad/s."))
    return _section(sid, title, blocks)


def _table2(b: _Builder) -> Section | None:
    sid, title = PAPER_TABLES["2"]
    blocks = _comparison_blocks(_paper_rows(b, "2"), "Table 2", "2")
    for _stem, case, frame in b.traces(r"table2_(.+)"):
        caption = f"Terminal-voltage response to a unit step in V_ref, case {case}."
        blocks.append(b.figure(figures.avr_step_svg, frame, f"AVR step response, case {case}", caption=caption))
    return _section(sid, title, blocks)


def _horizon(b: _Builder) -> tuple[float | None, float | None]:
    params = b.data.manifest.get("parameters")
    return set_horizon(params) if isinstance(params, dict) else (None, None)


def _table3(b: _Builder) -> Section | None:
    sid, title = PAPER_TABLES["3"]
    blocks: list[Block | None] = []
    if (step := tables.table3_step_table(b.data.paper)) is not None:
        blocks.append(Block("table", step))
    wc = b.data.worstcase
    wc_tables = tables.worstcase_tables(wc, _horizon(b))
    if wc_tables:
        blocks.append(_text("The same tests inside the paper's own uncertainty sets (defined in the headline): "
                            "one table per loop, the exact worst case per set beside the step."))
    blocks += [Block("table", t) for t in wc_tables]
    rows = _paper_rows(b, "3")
    if rows is not None:
        off = rows[(rows["metric"] != "df_max") & (rows["verdict"].map(tables.verdict_class) != "match")]
        if not off.empty:
            blocks.append(Block("table", tables.comparison_table(off, "Other Table 3 quantities that do not match")))
    if wc is not None:
        for controller in dict.fromkeys(wc["controller"]):
            caption = (f"{controller}: peak |Δf| per test under the step of Table 3 and the exact worst case "
                       "inside each disturbance set (log scale; a black tick is a certified bound above the "
                       "attained value).")
            blocks.append(b.figure(figures.worstcase_bars_svg, wc, controller, caption=caption))
    return _section(sid, title, blocks)


def _table4(b: _Builder) -> Section | None:
    sid, title = PAPER_TABLES["4"]
    blocks = _comparison_blocks(_paper_rows(b, "4"), "Table 4", "4")
    for _stem, case, frame in b.traces(r"table4_(.+)"):
        blocks.append(b.figure(figures.frequency_response_svg, frame, f"Frequency deviation, case {case}",
                               caption=f"Frequency deviation, integral vs. DOBC, case {case}."))
        blocks.append(b.figure(figures.disturbance_estimate_svg, frame, f"Disturbance estimate, case {case}",
                               caption=f"Actual vs. estimated disturbance, case {case}."))
    return _section(sid, title, blocks)


def _hardware(b: _Builder) -> Section | None:
    sid, title = PAPER_TABLES["hw"]
    blocks = _comparison_blocks(_paper_rows(b, "hw"), "Laboratory", "hw")
    for stem, _rest, frame in b.traces(r"lab(?:_(.+))?"):
        blocks.append(b.figure(figures.traces_svg, frame, f"Laboratory plant ({stem})",
                               caption=f"Laboratory plant simulation ({stem})."))
    return _section(sid, title, blocks)


def _other_paper_tables(b: _Builder) -> Section | None:
    paper = b.data.paper
    if paper is None:
        return None
    blocks: list[Block | None] = []
    for key in sorted(set(paper["table"]).difference(PAPER_TABLES), key=natural_key):
        blocks += _comparison_blocks(_paper_rows(b, key), f"Table {key}", key)
    return _section("paper-other", "Other paper comparisons", blocks)


def _panel_item(rec: dict, at_end: bool) -> str:
    peak, bound = rec.get("peak_hz"), rec.get("bound_hz")
    text = f"{rec['test']} {fmt(peak)} Hz"
    if certificate(rec).startswith("≤"):
        text += f" ≤ {fmt(bound)}"
    return text + (f" {tables.HORIZON_MARK}" if at_end else "")


def _certificate_summary(records: list[dict]) -> str:
    """How the values of one figure are certified, grouped: "closed form, LP agrees to ≤ 1e-10 (16 tests)"."""
    groups: dict[str, list[dict]] = {}
    for rec in records:
        cert = certificate(rec)
        kind = ("gap" if cert.startswith("≤") else "closed form + LP" if "LP agrees" in cert
                else "closed form" if "closed form" in cert else "LP" if "bound" in cert else cert)
        groups.setdefault(kind, []).append(rec)
    parts = []
    for kind, recs in groups.items():
        n = f"{len(recs)} test{'s' if len(recs) != 1 else ''}"
        if kind == "closed form + LP":
            worst = max(float(r["lp_rel_diff"]) for r in recs)
            parts.append(f"exact by the closed form, the LP agrees to ≤ {worst:.0e} ({n})")
        elif kind == "closed form":
            parts.append(f"exact by the closed form ({n})")
        elif kind == "LP":
            parts.append(f"exact by LP, certified bound = value ({n})")
        elif kind == "gap":
            solved = max(int(float(r.get("n_solved") or 0)) for r in recs)
            parts.append(f"LP search stopped after {solved} LPs: attained value ≤ certified bound ({n})")
        else:
            parts.append(f"{kind} ({n})")
    return "; ".join(parts)


def _worstcase_panels(b: _Builder, controller: str, wset: str) -> tuple[list[dict], list[str]]:
    """Panels of one loop and set, and one caption item per test."""
    wc = b.data.worstcase
    horizon, tau = _horizon(b)
    rows = wc[(wc["controller"] == controller) & (wc["set"] == wset)]
    panels, items = [], []
    for rec in sorted(rows.to_dict("records"), key=lambda r: natural_key(r["test"])):
        stem = f"worstcase_{rec['test']}_{safe_name(controller)}_{wset}"
        trace = b.data.traces.get(stem)
        if trace is not None:
            b.used.add(stem)
        found = b.disturbance(rec["test"], controller, wset)
        if found is None and trace is None:
            continue
        if found is None:
            found = trace["t"].to_list(), {c: trace[c].to_list() for c in ("dP_pv", "dP_L") if c in trace}
        starts, channels = found
        end = horizon if horizon is not None else float(max(starts)) + (tau or 0.0)
        at_end = peak_at_horizon_end(rec["t_peak_s"], horizon, tau)
        mark = f" {tables.HORIZON_MARK}" if at_end else ""
        panels.append({"title": f"{rec['test']}: {fmt(rec['peak_hz'])} Hz{mark}", "starts": starts,
                       "channels": channels, "end": end, "trace": trace, "at_end": at_end, "record": rec})
        items.append(_panel_item(rec, at_end))
    return panels, items


def _worstcase_traces(b: _Builder) -> Section | None:
    wc = b.data.worstcase
    if wc is None or wc.empty:
        return None
    horizon = _horizon(b)[0]
    blocks: list[Block | None] = []
    partial = False
    for controller in dict.fromkeys(wc["controller"]):
        for wset in ordered_sets(wc["set"]):
            if wset == "step":
                continue
            panels, items = _worstcase_panels(b, controller, wset)
            if not panels:
                continue
            traced = [p for p in panels if p["trace"] is not None]
            split = bool(traced) and len(traced) < len(panels)
            if split:
                # Δf for only some tests: a grid of disturbances, then the traced tests in full.
                partial = True
                panels = [{**p, "trace": None} for p in panels]
            records = [p["record"] for p in panels]
            ends = sum(p["at_end"] for p in panels)
            what = ("(deviation from the forecast, top) and the Δf it causes (bottom)" if traced and not split
                    else "(deviation from the forecast)")
            caption = (f"{controller}, {wset} set: the worst-case disturbance of each test {what}; peak |Δf| "
                       f"per test: {', '.join(items)}. Certificates: {_certificate_summary(records)}.")
            if ends:
                caption += (f" {tables.HORIZON_MARK} {ends} of {len(panels)} peaks sit at the end of the "
                            f"{fmt(horizon)} s horizon: the worst case may still grow with a longer horizon.")
            blocks.append(b.figure(figures.worstcase_grid_svg, panels, f"Worst cases: {controller}, {wset} set",
                                   caption=caption))
            for p in traced if split else []:
                rec = p["record"]
                blocks.append(b.figure(figures.worstcase_trajectory_svg, p["trace"],
                                       f"Worst case: {rec['test']}, {controller}, {wset} set",
                                       caption=f"{controller}, {wset} set, {rec['test']}: worst-case disturbance "
                                               f"and Δf(t); {_panel_item(rec, p['at_end'])}, {certificate(rec)}."))
    if partial:
        blocks.insert(0, _text("Δf(t) is drawn in full for the tests whose trace the campaign wrote "
                               "(traces/worstcase_<test>_<loop>_<set>.csv); for the others only the worst-case "
                               "disturbance (worstcase_trajectories.csv) is recorded."))
    return _section("worstcase-trajectories", "Worst-case trajectories of every test", blocks)


def _results_summary(b: _Builder) -> Section | None:
    if b.data.paper is not None or b.data.results.empty or _is_stress(b):
        return None
    summaries = tables.controller_summary_tables(b.data.results, b.max_rows)
    blocks: list[Block | None] = [Block("table", t) for t in summaries]
    return _section("summary", "Results per controller", blocks)


def _worst_scenarios(b: _Builder) -> Section | None:
    """Traces of the worst scenarios, looked up by their sanitised names."""
    res = b.data.results
    if b.data.paper is not None or "df_max" not in res or res.empty:
        return None
    peak = pd.to_numeric(res["df_max"], errors="coerce")
    order = res.assign(_peak=peak).sort_values("_peak", ascending=False, kind="mergesort", na_position="last")
    blocks: list[Block | None] = []
    for rec in order.to_dict("records"):
        if len(blocks) >= b.worst_scenarios:
            break
        candidates = (safe_name(str(rec["scenario"])), safe_name(f"{rec['case']}_{rec['scenario']}"))
        stem = next((c for c in candidates if c in b.data.traces and c not in b.used), None)
        if stem is None:
            continue
        b.used.add(stem)
        frame = b.data.traces[stem]
        caption = (f"Scenario {rec['scenario']} (case {rec['case']}): peak |Δf| "
                   f"{tables.format_value(rec['_peak'])} Hz with {rec['controller']}.")
        blocks.append(b.figure(figures.traces_svg, frame, f"Scenario {rec['scenario']}", caption=caption))
    return _section("worst-scenarios", "Worst scenarios", blocks)


def _grid(b: _Builder) -> list[str]:
    return stress.grid_columns(b.data.manifest, b.data.results)


def _is_stress(b: _Builder) -> bool:
    return bool(_grid(b)) and "df_max" in b.data.results


def _grid_labels(grid: list[str]) -> dict[str, str]:
    return {c: stress.grid_label(c) for c in grid}


def _stress_summary(b: _Builder) -> Section | None:
    if not _is_stress(b):
        return None
    res, grid = b.data.results, _grid(b)
    counts = stress.row_counts(res)
    stable = stress.stable_rows(res)
    cols = grid + [c for c in ("df_max", "bound", "margin", "method", "status", "spectral_radius") if c in res]
    blocks: list[Block | None] = [_text(f"results.csv holds {counts.sentence()} Stable rows, worst first; "
                                        "the unstable rows are listed in their own table below.")]
    for controller in dict.fromkeys(res["controller"]):
        mine = stable[stable["controller"] == controller]
        peak = pd.to_numeric(mine["df_max"], errors="coerce")
        mine = mine.assign(_p=peak).sort_values("_p", ascending=False, kind="mergesort", na_position="last")
        total = int((res["controller"] == controller).sum())
        caption = f"{controller}: {len(mine)} stable rows of its {total} (of {counts.rows} in results.csv), worst first"
        table = tables.frame_table(mine, caption, columns=cols, max_rows=b.max_rows)
        header = (tuple(tables.Cell(stress.grid_label(c) if c in grid else _column_label(c)) for c in cols),)
        blocks.append(Block("table", tables.Table(table.caption, header, table.rows, note=table.note)))
    if (unstable := stress.unstable_table(res, grid)) is not None:
        blocks.append(Block("table", unstable))
    return _section("summary", "Results per controller", blocks)


def _column_label(column: str) -> str:
    unit = metric_unit(column)
    return f"{column} [{unit}]" if unit else column


def _stress_heatmap(b: _Builder) -> Section | None:
    if not _is_stress(b):
        return None
    grid = _grid(b)
    numeric = [c for c in grid if pd.api.types.is_numeric_dtype(b.data.results[c])]
    if len(numeric) < 2:
        return None
    x, y = numeric[0], numeric[1]
    panel = numeric[2] if len(numeric) > 2 else None
    rest = [stress.grid_label(c) for c in grid if c not in (x, y, panel)]
    limit = stress.frequency_limit(b.data.manifest)
    over = f" Each cell is the largest worst case over {', '.join(rest)}." if rest else ""
    caption = (f"Worst peak |Δf| per {stress.grid_label(x)} × {stress.grid_label(y)}"
               + (f", one panel per {stress.grid_label(panel)} and loop." if panel else ", one panel per loop.")
               + over + " Grey hatched cells: unstable loop, no finite worst case.")
    fig = b.figure(figures.worstcase_heatmap_svg, b.data.results, x, y, panel, _grid_labels(grid),
                   caption=caption, limit=limit)
    return _section("heatmap", "Worst case over the grid", [fig])


def _margins(b: _Builder) -> Section | None:
    res = b.data.results
    if _is_stress(b) and "margin" in res:
        grid = _grid(b)
        blocks: list[Block | None] = [
            _text("Margin k*: the largest scale of the set's deviations (ζ → 1 ± k·|ζ − 1|) for which the worst "
                  "|Δf| stays within the limit; k* < 1 means the set as given already exceeds it."),
            b.figure(figures.margin_points_svg, res, grid, _grid_labels(grid),
                     caption="Margin of every stable grid point against each grid parameter (unstable rows have "
                             "none and are listed in the unstable table)."),
        ]
        return _section("margins", "Stress margins", blocks)
    margins = b.data.margins
    if margins is None or margins.empty:
        return None
    blocks = [
        _text("Margin: the largest scale of the disturbance budget that keeps |Δf| within the limit."),
        Block("table", tables.frame_table(margins, "Margins", max_rows=b.max_rows,
                                          units={c: metric_unit(c) for c in margins.columns})),
    ]
    return _section("margins", "Stress margins", blocks)


def _tune(b: _Builder) -> Section | None:
    from .tune import tune_section  # builds on the blocks above

    return tune_section(b)


def _limits(b: _Builder) -> Section | None:
    from .limits import limits_section  # builds on the blocks above

    return limits_section(b)


def _benchmarks(b: _Builder) -> Section | None:
    bench = b.data.benchmarks
    if bench is None or bench.empty:
        return None
    return _section("benchmarks", "Benchmarks", [Block("table", tables.benchmarks_table(bench))])


def _other_traces(b: _Builder, limit: int = 6) -> Section | None:
    rest = [stem for stem in b.data.traces if stem not in b.used]
    blocks: list[Block | None] = []
    for stem in rest[:limit]:
        frame = b.data.traces[stem]
        blocks.append(b.figure(figures.traces_svg, frame, stem, caption=f"Trace {stem}."))
    if len(rest) > limit:
        blocks.append(_text(f"{len(rest) - limit} more trace files are in traces/ and not shown."))
    return _section("other-traces", "Other traces", blocks)


def _all_results(b: _Builder) -> Section | None:
    res = b.data.results
    if b.data.paper is None or res.empty:
        return None
    blocks: list[Block | None] = []
    # One table per campaign with only the columns it fills: one table of every column of
    # results.csv is twice the width of the page.
    for campaign in dict.fromkeys(res["campaign"]):
        part = res[res["campaign"] == campaign]
        filled = [c for c in tables.summary_columns(part)[2:] if part[c].notna().any()]
        columns = ["case", "scenario", "controller", *filled]
        table = tables.frame_table(part, f"results.csv, campaign {campaign}", columns=columns,
                                   max_rows=10 * b.max_rows)
        units = tidy.column_units(part, _single_units(b.data.manifest))
        header = (tuple(tables.Cell(f"{c} [{units[c]}]" if units.get(c) else c) for c in columns),)
        css = "wide" if len(columns) > 12 else ""
        blocks.append(Block("table", tables.Table(table.caption, header, table.rows, css=css, note=table.note)))
    return _section("all-results", "All results", blocks, collapsed=True)


def _single_units(manifest: dict) -> dict[str, str] | None:
    """The manifest's column units that hold for every campaign of the file (a per-campaign split
    such as ``Hz²·s (table4) | p.u.²·s (table2)`` is left to :mod:`reports.units`)."""
    units = manifest.get("units")
    return {k: v for k, v in units.items() if " | " not in str(v)} if isinstance(units, dict) else None


def _draw_figures(sections: list[Section], progress: Progress | None) -> list[Section]:
    """Draw every planned figure in report order, calling ``progress`` after each; blocks that drew
    nothing are left out, and so are sections left without a block."""
    total = sum(isinstance(block.value, _PendingFigure) for s in sections for block in s.blocks)
    done = 0
    if progress is not None:
        progress(done, total)
    out = []
    for section in sections:
        blocks = []
        for block in section.blocks:
            if isinstance(block.value, _PendingFigure):
                svg = block.value.draw()
                done += 1
                if progress is not None:
                    progress(done, total)
                if svg is None:
                    continue
                block = Block("figure", Markup(svg), block.caption)
            blocks.append(block)
        if blocks:
            out.append(Section(section.id, section.title, tuple(blocks), section.collapsed))
    return out


def build_sections(data: CampaignData, *, max_rows: int = 50, worst_scenarios: int = 5,
                   progress: Progress | None = None) -> list[Section]:
    """Build the report sections that the folder's data supports.

    Parameters
    ----------
    data : CampaignData
        Loaded campaign folder.
    max_rows : int, optional
        Rows shown per summary table.
    worst_scenarios : int, optional
        Traces of at most this many worst scenarios are plotted (user campaigns).
    progress : callable, optional
        ``progress(done, total)``, figures drawn of all planned: once with ``done = 0`` when the
        tables are built, then after every figure.

    Returns
    -------
    list of Section
        In report order; sections without data are left out.
    """
    b = _Builder(data, max_rows, worst_scenarios)
    makers = (_paper_summary, _table1, _table2, _table3, _table4, _hardware, _other_paper_tables,
              _worstcase_traces, _results_summary, _limits, _stress_summary, _stress_heatmap, _margins,
              _worst_scenarios, _tune, _benchmarks, _other_traces, _all_results, _provenance)
    return _draw_figures([s for s in (make(b) for make in makers) if s is not None], progress)


def _environment() -> Environment:
    # autoescape=True: every data-derived string is escaped; only the SVG that
    # matplotlib generated (it escapes its own text) is passed as Markup.
    return Environment(
        loader=FileSystemLoader(_TEMPLATES),
        autoescape=True,
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


def render_report(folder: Path, *, max_rows: int = 50, worst_scenarios: int = 5,
                  progress: Progress | None = None) -> Path:
    """Write ``folder/report.html`` from the files of a finished campaign.

    Parameters
    ----------
    folder : Path
        Campaign folder (``manifest.json`` and ``results.csv`` required).
    max_rows : int, optional
        Rows shown per summary table; longer tables say how many were cut.
    worst_scenarios : int, optional
        Traces of at most this many worst scenarios are plotted.
    progress : callable, optional
        ``progress(done, total)`` in figures drawn, see :func:`build_sections` (the same
        protocol as a campaign run's progress, so its progress bar can show it).

    Returns
    -------
    Path
        Path of the written report.

    Raises
    ------
    ReportInputError
        If the folder does not follow the campaign file contract.
    """
    folder = Path(folder)
    data = load_campaign(folder)
    sections = build_sections(data, max_rows=max_rows, worst_scenarios=worst_scenarios, progress=progress)
    name = str(data.manifest.get("campaign", folder.name))
    page = _environment().get_template("report.html.j2").render(
        title=f"Campaign {name}",
        campaign=name,
        description=str(data.manifest.get("description", "")),
        headline=build_headline(data),
        sections=sections,
    )
    out = safe_child(folder, REPORT_NAME)
    tmp = safe_child(folder, f".{REPORT_NAME}.{os.getpid()}.tmp")
    # Write then rename, so a reader never sees a half-written report; the temporary is this
    # process's alone (two reports of one folder never share it) and never left behind.
    try:
        tmp.write_text(page, encoding="utf-8", newline="\n")
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out
