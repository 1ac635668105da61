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
from datetime import datetime
from pathlib import Path
from typing import Any

import pandas as pd
from jinja2 import Environment, FileSystemLoader, StrictUndefined

from . import figures, tables, tidy
from ._paths import safe_child, safe_name
from .campaign import CampaignData, load_campaign
from .headline import build_headline
from .paper import PAPER_TABLES
from .sections import (Block, Progress, Section, SectionBuilder, draw_figures, make_section, register_section,
                       registered_sections, text_block)
from .stress import is_stress

__all__ = ["render_report", "build_sections", "Section", "Block", "Progress", "REPORT_NAME", "PAPER_TABLES"]

#: File name of the report inside the campaign folder.
REPORT_NAME = "report.html"

_TEMPLATES = Path(__file__).with_name("templates")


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


def _provenance(b: SectionBuilder) -> Section | None:
    m = b.data.manifest
    run = {k: m[k] for k in ("campaign", "description", "spec_hash", "seed", "started", "finished") if k in m}
    if (dur := _duration(m)) is not None:
        run["duration"] = dur
    blocks: list[Block | None] = [Block("table", tables.mapping_table(run, "Run", "field"))]
    for key, caption in (("versions", "Package versions"), ("parameters", "Named settings of the campaign")):
        if isinstance(m.get(key), dict) and m[key]:
            blocks.append(Block("table", tables.mapping_table(m[key], caption)))
    blocks.append(Block("table", tables.frame_table(_file_rows(b.data), "Input files (sha256 prefix)")))
    return make_section("provenance", "Provenance", blocks)


def _results_summary(b: SectionBuilder) -> Section | None:
    if b.data.paper is not None or b.data.results.empty or is_stress(b):
        return None
    summaries = tables.controller_summary_tables(b.data.results, b.max_rows)
    blocks: list[Block | None] = [Block("table", t) for t in summaries]
    return make_section("summary", "Results per controller", blocks)


def _worst_scenarios(b: SectionBuilder) -> Section | None:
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
    return make_section("worst-scenarios", "Worst scenarios", blocks)


def _benchmarks(b: SectionBuilder) -> Section | None:
    bench = b.data.benchmarks
    if bench is None or bench.empty:
        return None
    return make_section("benchmarks", "Benchmarks", [Block("table", tables.benchmarks_table(bench))])


def _other_traces(b: SectionBuilder, limit: int = 6) -> Section | None:
    rest = [stem for stem in b.data.traces if stem not in b.used]
    blocks: list[Block | None] = []
    for stem in rest[:limit]:
        frame = b.data.traces[stem]
        blocks.append(b.figure(figures.traces_svg, frame, stem, caption=f"Trace {stem}."))
    if len(rest) > limit:
        blocks.append(text_block(f"{len(rest) - limit} more trace files are in traces/ and not shown."))
    return make_section("other-traces", "Other traces", blocks)


def _all_results(b: SectionBuilder) -> Section | None:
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
    return make_section("all-results", "All results", blocks, collapsed=True)


def _single_units(manifest: dict) -> dict[str, str] | None:
    """The manifest's column units that hold for every campaign of the file (a per-campaign split
    such as ``Hz²·s (table4) | p.u.²·s (table2)`` is left to :mod:`reports.units`)."""
    units = manifest.get("units")
    return {k: v for k, v in units.items() if " | " not in str(v)} if isinstance(units, dict) else None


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
    b = SectionBuilder(data, max_rows, worst_scenarios)
    made = (r.make(b) for r in registered_sections())
    return draw_figures([s for s in made if s is not None], progress)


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


# The sections this module makes; the kinds' section modules register theirs between them:
# reports.paper 10-80, reports.stress 100-120, reports.tune 135.
for _name, _make, _position in (("summary", _results_summary, 90), ("worst-scenarios", _worst_scenarios, 130),
                                ("benchmarks", _benchmarks, 140), ("other-traces", _other_traces, 150),
                                ("all-results", _all_results, 160), ("provenance", _provenance, 170)):
    register_section(_name, _make, _position)
