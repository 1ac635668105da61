"""Report sections of the paper's tables (``kind = "paper"``): paper vs. reproduction, Tables 1-4, the lab case.

Each registers itself (:func:`reports.sections.register_section`, positions 10-80);
:mod:`reports.html` assembles them with the others.
"""

from __future__ import annotations

import pandas as pd

from . import figures, tables
from ._paths import safe_name
from .campaign import natural_key
from .robustness import certificate, fmt, ordered_sets, peak_at_horizon_end, set_horizon
from .sections import Block, Section, SectionBuilder, make_section, register_section, text_block
from .units import metric_unit

__all__ = ["PAPER_TABLES"]

#: Paper tables known to the report: ``table`` key -> (section id, title).
PAPER_TABLES: dict[str, tuple[str, str]] = {
    "1": ("table1", "Table 1: Q-filter performance for different λ"),
    "2": ("table2", "Table 2: AVR terminal-voltage step response"),
    "3": ("table3", "Table 3: robustness tests, step vs. worst case"),
    "4": ("table4", "Table 4: LFC frequency response"),
    "hw": ("hardware", "Laboratory hardware"),
}


def _paper_rows(b: SectionBuilder, key: str) -> pd.DataFrame | None:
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


def _paper_summary(b: SectionBuilder) -> Section | None:
    paper = b.data.paper
    if paper is None or paper.empty:
        return None
    keys = sorted(dict.fromkeys(paper["table"]), key=lambda t: (t not in PAPER_TABLES, natural_key(t)))
    names = {k: PAPER_TABLES.get(k, ("", f"Table {k}"))[1] for k in keys}
    intro = text_block(
        "Every printed number of the paper beside its reproduction. Rows marked mismatch are "
        "kept and shown with their reason; unavailable means the paper's setting is unknown."
    )
    summary = Block("table", tables.verdict_summary_table(paper, names))
    return make_section("paper-summary", "Paper vs. reproduction", [intro, summary])


def _table1(b: SectionBuilder) -> Section | None:
    sid, title = PAPER_TABLES["1"]
    blocks = _comparison_blocks(_paper_rows(b, "1"), "Table 1", "1")
    if b.data.bode is not None:
        blocks.append(b.figure(figures.qfilter_bode_svg, b.data.bode,
                               caption="Bode diagram of Q(s) for the λ of Table 1; dotted line at 0.1 rad/s."))
    return make_section(sid, title, blocks)


def _table2(b: SectionBuilder) -> Section | None:
    sid, title = PAPER_TABLES["2"]
    blocks = _comparison_blocks(_paper_rows(b, "2"), "Table 2", "2")
    for _stem, case, frame in b.traces(r"table2_(.+)"):
        caption = f"Terminal-voltage response to a unit step in V_ref, case {case}."
        blocks.append(b.figure(figures.avr_step_svg, frame, f"AVR step response, case {case}", caption=caption))
    return make_section(sid, title, blocks)


def _horizon(b: SectionBuilder) -> tuple[float | None, float | None]:
    params = b.data.manifest.get("parameters")
    return set_horizon(params) if isinstance(params, dict) else (None, None)


def _table3(b: SectionBuilder) -> Section | None:
    sid, title = PAPER_TABLES["3"]
    blocks: list[Block | None] = []
    if (step := tables.table3_step_table(b.data.paper)) is not None:
        blocks.append(Block("table", step))
    wc = b.data.worstcase
    wc_tables = tables.worstcase_tables(wc, _horizon(b))
    if wc_tables:
        blocks.append(text_block("The same tests inside the paper's own uncertainty sets (defined in the headline): "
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
    return make_section(sid, title, blocks)


def _table4(b: SectionBuilder) -> Section | None:
    sid, title = PAPER_TABLES["4"]
    blocks = _comparison_blocks(_paper_rows(b, "4"), "Table 4", "4")
    for _stem, case, frame in b.traces(r"table4_(.+)"):
        blocks.append(b.figure(figures.frequency_response_svg, frame, f"Frequency deviation, case {case}",
                               caption=f"Frequency deviation, integral vs. DOBC, case {case}."))
        blocks.append(b.figure(figures.disturbance_estimate_svg, frame, f"Disturbance estimate, case {case}",
                               caption=f"Actual vs. estimated disturbance, case {case}."))
    return make_section(sid, title, blocks)


def _hardware(b: SectionBuilder) -> Section | None:
    sid, title = PAPER_TABLES["hw"]
    blocks = _comparison_blocks(_paper_rows(b, "hw"), "Laboratory", "hw")
    for stem, _rest, frame in b.traces(r"lab(?:_(.+))?"):
        blocks.append(b.figure(figures.traces_svg, frame, f"Laboratory plant ({stem})",
                               caption=f"Laboratory plant simulation ({stem})."))
    return make_section(sid, title, blocks)


def _other_paper_tables(b: SectionBuilder) -> Section | None:
    paper = b.data.paper
    if paper is None:
        return None
    blocks: list[Block | None] = []
    for key in sorted(set(paper["table"]).difference(PAPER_TABLES), key=natural_key):
        blocks += _comparison_blocks(_paper_rows(b, key), f"Table {key}", key)
    return make_section("paper-other", "Other paper comparisons", blocks)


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


def _worstcase_panels(b: SectionBuilder, controller: str, wset: str) -> tuple[list[dict], list[str]]:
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


def _worstcase_traces(b: SectionBuilder) -> Section | None:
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
        blocks.insert(0, text_block("Δf(t) is drawn in full for the tests whose trace the campaign wrote "
                               "(traces/worstcase_<test>_<loop>_<set>.csv); for the others only the worst-case "
                               "disturbance (worstcase_trajectories.csv) is recorded."))
    return make_section("worstcase-trajectories", "Worst-case trajectories of every test", blocks)


for _name, _make, _position in (("paper-summary", _paper_summary, 10), ("table1", _table1, 20), ("table2", _table2, 30),
                                ("table3", _table3, 40), ("table4", _table4, 50), ("hardware", _hardware, 60),
                                ("paper-other", _other_paper_tables, 70),
                                ("worstcase-trajectories", _worstcase_traces, 80)):
    register_section(_name, _make, _position)
