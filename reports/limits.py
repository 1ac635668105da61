"""Report section of a campaign whose plant has limits: the linear and the limited worst case side by side.

A worst-case row of a limited plant (``results.csv`` with ``<stem>_lower`` and ``<stem>_upper``:
``df_max`` for the peak |Δf|, ``df_nadir`` and ``rocof_max`` for the registry's other peak-type
objectives, ``peak`` or the objective's name for an input's set; see
:mod:`campaigns.kinds.limits`) brackets the worst case, in the maximised sense (a nadir as its
depth), between a falsified lower bound and the MILP's proved upper bound. The section shows,
per bounded quantity, source and loop, the linear worst case of the same loop without limits
beside the lower bound, the upper bound, the gap and the status: ``certified`` or ``lower bound
only``. It never calls a lower bound a worst case.

Each row's stored trajectory (``traces/<scenario>.csv``: ``<controller>:df``, ``:df_linear``,
the disturbances and ``:active:<type>(<signal>)``) is drawn with the samples where each limit
binds shaded, one colour per limit, and a lane per limit below.
"""

from __future__ import annotations

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from . import tables
from .figures import RC_PARAMS, figure_to_svg
from .sections import Block, Section, SectionBuilder, make_section, register_section, text_block
from .units import axis_label, metric_unit

__all__ = ["LIMIT_COLORS", "limited_rows", "limit_quantity", "limited_trace_svg", "limits_section", "active_spans"]

LIMIT_COLORS = ("#ff7f0e", "#9467bd", "#17becf", "#bcbd22", "#e377c2", "#8c564b")
"""Shading colour of each limit, in the order of the trace's ``active:`` columns."""

_STATUS_TEXT = {"certified": "certified (gap within the tolerance)",
                "lower bound only": "lower bound only (the MILP stopped with a gap)"}


_QUANTITIES = {"df_max": "peak |Δf|", "peak": "peak", "df_nadir": "nadir depth −min Δf", "nadir": "nadir depth −min y",
               "rocof_max": "RoCoF max |Δf(t_k+1) − Δf(t_k)|/dt", "rocof": "RoCoF max |y(t_k+1) − y(t_k)|/dt"}
"""What each value column stem of a limited row bounds, in the maximised sense (:mod:`campaigns.kinds.limits`)."""


def limit_quantity(stem: str) -> str:
    """The bounded quantity of a value column stem in words (``df_nadir`` → ``nadir depth −min Δf``)."""
    return _QUANTITIES.get(stem, stem)


def limited_rows(results: pd.DataFrame) -> list[tuple[pd.DataFrame, str]]:
    """The worst-case rows of a limited plant, grouped by value column stem (``df_max``, ``df_nadir``,
    ``rocof_max``, ``peak``...: every ``<stem>_lower`` with its ``<stem>_upper``), in column order;
    empty when there are none."""
    out = []
    for col in results.columns:
        stem = str(col).removesuffix("_lower")
        if stem == col or f"{stem}_upper" not in results.columns:
            continue
        rows = results[pd.to_numeric(results[col], errors="coerce").notna()]
        if not rows.empty:
            out.append((rows, stem))
    return out


def active_spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Intervals [t_start, t_end) where ``mask`` holds, each sample covering up to the next sample time.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s], increasing.
    mask : numpy.ndarray
        Bool (or 0/1) per sample.

    Returns
    -------
    list of (float, float)
        (start, width) pairs for :meth:`matplotlib.axes.Axes.broken_barh` [s].
    """
    on = np.asarray(mask, dtype=float) > 0.5
    if t.size == 0 or not on.any():
        return []
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
    out = []
    for start, stop in zip(edges[::2], edges[1::2]):
        end = t[stop] if stop < t.size else t[-1] + step
        out.append((float(t[start]), float(end - t[start])))
    return out


def limited_trace_svg(frame: pd.DataFrame, controller: str, output: str, title: str, key: str) -> str | None:
    """The limited loop's worst-case trajectory beside the linear one, each limit's activity shaded.

    Parameters
    ----------
    frame : pandas.DataFrame
        A trace of :mod:`campaigns.kinds.limits` (``t`` and ``<controller>:...`` columns).
    controller : str
        Whose columns to draw.
    output : str
        The analysed output (``df``).
    title : str
        Figure title.
    key : str
        Unique id prefix, see :func:`reports.figures.figure_to_svg`.

    Returns
    -------
    str or None
        SVG, or None when the trace has no column of ``controller``'s output.
    """
    prefix = f"{controller}:"
    if prefix + output not in frame.columns:
        return None
    t = frame["t"].to_numpy(dtype=float)
    active = [c for c in frame.columns if c.startswith(prefix + "active:")]
    inputs = [c for c in frame.columns if c.startswith(prefix) and c not in active
              and c not in (prefix + output, prefix + output + "_linear")]
    colors = dict(zip(active, LIMIT_COLORS * (1 + len(active) // len(LIMIT_COLORS))))
    with matplotlib.rc_context(RC_PARAMS):
        fig = Figure(figsize=(7.0, 5.6), layout="constrained")
        ax_y, ax_d, ax_a = fig.subplots(3, 1, sharex=True, height_ratios=[3, 2, 0.4 + 0.35 * max(1, len(active))])
        ax_y.plot(t, frame[prefix + output], color="black", lw=1.0, label="with limits (lower-bound point)")
        if prefix + output + "_linear" in frame.columns:
            ax_y.plot(t, frame[prefix + output + "_linear"], color="#1f77b4", lw=0.8, ls="--",
                      label="linear loop at its own worst case")
        for col in inputs:
            ax_d.step(t, frame[col], where="post", lw=0.8, label=col[len(prefix):])
        for lane, col in enumerate(active):
            spans = active_spans(t, frame[col].to_numpy())
            name = col[len(prefix + "active:"):]
            for ax in (ax_y, ax_d):
                for start, width in spans:
                    ax.axvspan(start, start + width, color=colors[col], alpha=0.15, lw=0)
            ax_a.broken_barh(spans, (lane - 0.4, 0.8), color=colors[col], label=f"{name} binds")
        ax_a.set_yticks(range(len(active)), [c[len(prefix + "active:"):] for c in active], fontsize=7)
        ax_a.set_ylim(-0.6, max(0, len(active) - 1) + 0.6)
        ax_y.set_ylabel(axis_label(output))
        ax_d.set_ylabel("disturbance [p.u.]")
        ax_a.set_xlabel("t [s]")
        ax_y.set_title(title)
        for ax in (ax_y, ax_d):
            ax.legend(loc="upper right", fontsize=7)
        return figure_to_svg(fig, key, title)


def _linear_bound(stem: str) -> str:
    return "bound_linear" if stem in ("df_max", "peak") else f"{stem}_bound_linear"


def _value_table(rows: pd.DataFrame, stem: str) -> tables.Table:
    cols = ["case", "controller", "set", f"{stem}_linear", _linear_bound(stem), f"{stem}_lower", f"{stem}_upper",
            "gap", "status", "peak_time", "falsify_simulations", "falsify_s", "milp_status", "milp_s"]
    units = {c: metric_unit(c) for c in cols}
    return tables.frame_table(rows, f"Worst {limit_quantity(stem)} with limits: linear worst case of the same loop "
                                    "without limits and its bound, falsified lower bound, MILP upper bound, relative "
                                    "gap and status", columns=[c for c in cols if c in rows.columns], units=units)


def _sentence(row: pd.Series, stem: str) -> str:
    lo, hi, lin = (row[f"{stem}_{k}"] for k in ("lower", "upper", "linear"))
    gap = row.get("gap")
    what = limit_quantity(stem)
    where = f"{row['controller']}, {row['case']}"
    bracket = (f"the worst {what} lies in [{tables.format_value(lo)}, {tables.format_value(hi)}]"
               if pd.notna(hi) else f"the worst {what} is at least {tables.format_value(lo)} (no MILP bound)")
    gap_text = f", gap {100 * float(gap):.1f} %" if pd.notna(gap) else ""
    return (f"{where}: {bracket}{gap_text}, {_STATUS_TEXT.get(str(row['status']), str(row['status']))}; "
            f"the linear loop's exact worst case is {tables.format_value(lin)}.")


def limits_section(b: SectionBuilder) -> Section | None:
    """The limits section: per bounded quantity a bounds table, one sentence per row, trajectories with the
    limits shaded."""
    groups = limited_rows(b.data.results)
    if not groups:
        return None
    blocks: list[Block | None] = [
        text_block("With limits the loop is not linear: its worst case is bracketed between the simulated value of a "
              "point of the set (falsification from the linear worst case) and the MILP's proved upper bound, in the "
              "maximised sense (a nadir as its depth −min Δf). A row is 'certified' only when the gap closes to the "
              "source's certified_gap; otherwise it is a lower bound only, never a worst case.")]
    for rows, stem in groups:
        blocks += [Block("table", _value_table(rows, stem)), *(text_block(_sentence(row, stem)) for _, row in rows.iterrows())]
        blocks += [_figure(b, row, stem) for _, row in rows.iterrows()]
    return make_section("limits", "Bounds on the worst case with limits", blocks)


def _figure(b: SectionBuilder, row: pd.Series, stem: str) -> Block | None:
    stem_name = str(row["scenario"])
    frame = b.data.traces.get(stem_name)
    if frame is None:
        return None
    b.used.add(stem_name)
    title = f"{row['controller']}, {row['case']}: the lower bound's point, with limits ({row['status']})"
    caption = (f"{row['controller']}, {row['case']} ({row['status']}): the output at the lower bound's point of the set "
               "(solid) and the linear loop at its own worst case (dashed); shaded where each limit binds, "
               "one lane per limit below.")
    output = row.get("output")  # an input's set names its output; a PV/load row's is Δf
    output = output if isinstance(output, str) and output else "df"
    return b.figure(limited_trace_svg, frame, str(row["controller"]), output, title, caption=caption)


register_section("limits", limits_section, 95)  # after the results summary (90), before the stress sections
