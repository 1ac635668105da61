"""Report section of a ``kind = "tune"`` campaign: landscape, best tuning beside the reference, margin.

Reads ``tune.csv`` (one row per evaluated point), ``tune.json`` (the search's outcome and
the tuned parameter names) and ``tune_comparison.csv`` (best beside the spec's own tuning)
from the campaign folder; the section is left out when ``tune.csv`` is absent.
"""

from __future__ import annotations

import json
import math

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from . import tables
from ._paths import safe_child
from .figures import RC_PARAMS, figure_to_svg
from .sections import Block, Section, SectionBuilder, make_section, register_section, text_block

__all__ = ["landscape_svg", "tune_section"]

_TOP_POINTS = 10


def _read(b: SectionBuilder, name: str) -> pd.DataFrame | None:
    path = safe_child(b.data.folder, name)
    return pd.read_csv(path, dtype={"origin": "string", "point": "string", "where": "string"}) if path.is_file() else None


def _heat(ax, land: pd.DataFrame, x: str, y: str, norm) -> object | None:
    """The landscape grid as cells; infeasible or unstable cells are left blank (grey)."""
    xs, ys = np.sort(land[x].unique()), np.sort(land[y].unique())
    if xs.size < 2 or ys.size < 2:
        return None
    z = land.pivot_table(index=y, columns=x, values="_v", aggfunc="first").reindex(index=ys, columns=xs)
    ax.set_facecolor("#d9d9d9")
    return ax.pcolormesh(xs, ys, np.ma.masked_invalid(z.to_numpy(dtype=float)), norm=norm, cmap="viridis",
                         shading="nearest")


def landscape_svg(points: pd.DataFrame, x: str, y: str, objective: str, reference: str, key: str) -> str | None:
    """Worst case over two tuned parameters: the landscape grid, evaluated points, optimum and reference.

    Parameters
    ----------
    points : pandas.DataFrame
        ``tune.csv``.
    x, y : str
        Parameter columns of the axes.
    objective : str
        Objective name (colour-bar label).
    reference : str
        ``point`` id of the spec's own tuning ("" for none).
    key : str
        Unique id prefix, see :func:`reports.figures.figure_to_svg`.

    Returns
    -------
    str or None
        SVG, or None when no point is feasible.
    """
    df = points.copy()
    df["_v"] = np.where(df["feasible"].astype(bool), df["worst"].abs(), np.nan)
    good = df["_v"][np.isfinite(df["_v"]) & (df["_v"] > 0)]
    if good.empty:
        return None
    norm = LogNorm(vmin=float(good.min()), vmax=float(good.max()) * (1 + 1e-9))
    with matplotlib.rc_context(RC_PARAMS):
        fig = Figure(figsize=(7.0, 4.2), layout="constrained")
        ax = fig.subplots()
        land = df[df["origin"] == "landscape"]
        mesh = _heat(ax, land, x, y, norm) if not land.empty else None
        search = df[df["origin"] != "landscape"]
        dots = ax.scatter(search[x], search[y], c=search["_v"], norm=norm, cmap="viridis", s=14,
                          edgecolors="black", linewidths=0.4, label="evaluated (search)")
        bad = search[~search["feasible"].astype(bool)]
        if not bad.empty:
            ax.scatter(bad[x], bad[y], marker="x", color="#7f7f7f", s=14, linewidths=0.8, label="unstable or infeasible")
        ref = df[df["point"] == reference]
        if not ref.empty:
            # White on the heat map, black on the blank axes of a run without a landscape grid.
            ax.scatter(ref[x], ref[y], marker="s", facecolors="none", edgecolors="white" if mesh is not None else "black",
                       s=60, linewidths=1.4, label="spec's tuning")
        best = df[df["best"].astype(bool)]
        if not best.empty:
            ax.scatter(best[x], best[y], marker="*", color="#d62728", edgecolors="white", s=160, linewidths=0.8,
                       label="optimum")
        fig.colorbar(mesh if mesh is not None else dots, ax=ax, label=f"certified worst {objective} (feasible points)")
        ax.set(xlabel=x, ylabel=y, title="Worst-case landscape")
        ax.legend(loc="best", fontsize=7)
        return figure_to_svg(fig, key, "Worst-case landscape over the tuned parameters")


def _summary_text(summary: dict, points: pd.DataFrame) -> str:
    params = summary.get("parameters", [])
    best, ref = summary.get("best"), summary.get("reference")
    limit = summary.get("limit", math.nan)
    search = summary.get("search", {})
    head = (f"{summary.get('evaluations', len(points))} points evaluated "
            f"({int((points['origin'] != 'landscape').sum())} by the search: {search.get('nit', '?')} generations of "
            f"differential evolution, '{search.get('message', '')}'; "
            f"{int((points['origin'] == 'landscape').sum())} on the landscape grid); "
            f"{int((~points['stable'].astype(bool)).sum())} unstable.")
    if best is None:
        return head + " No point satisfies stability and the constraints."
    tuning = ", ".join(f"{p} = {tables.format_value(best[p])}" for p in params)
    text = (f"{head} Optimum: {tuning}, certified worst {summary.get('objective')} "
            f"{tables.format_value(best['worst'])} (bound {tables.format_value(best['bound'])}), margin to the "
            f"limit {tables.format_value(limit)}: {tables.format_value(limit - abs(best['worst']))}.")
    if ref is not None and ref.get("stable"):
        text += (" The spec's own tuning (" + ", ".join(f"{p} = {tables.format_value(ref[p])}" for p in params)
                 + f") has {tables.format_value(ref['worst'])}, margin {tables.format_value(limit - abs(ref['worst']))}.")
    return text


def tune_section(b: SectionBuilder) -> Section | None:
    """The tune section: summary, landscape heat map, best beside the reference, top points."""
    points = _read(b, "tune.csv")
    if points is None or points.empty:
        return None
    path = safe_child(b.data.folder, "tune.json")
    summary = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    params = summary.get("parameters") or [c for c in points.columns if c.count(".") >= 1][:2]
    blocks: list[Block | None] = [text_block(_summary_text(summary, points))]
    if len(params) >= 2:
        blocks.append(b.figure(landscape_svg, points, params[0], params[1], summary.get("objective", "peak"),
                               (summary.get("reference") or {}).get("point", ""), caption="Certified worst case of every feasible point (log colour scale); grey: "
                                       "unstable or breaking a constraint. Star: optimum; square: the spec's tuning."))
    cmp = _read(b, "tune_comparison.csv")
    if cmp is not None and not cmp.empty:
        blocks.append(Block("table", tables.frame_table(cmp.fillna(""), "Best tuning beside the spec's own")))
    top = points[points["feasible"].astype(bool)].sort_values("fitness", kind="mergesort").head(_TOP_POINTS)
    cols = ["eval", "origin", *params, "worst", "bound", "margin", "spectral_radius"]
    blocks.append(Block("table", tables.frame_table(top, f"The {len(top)} best feasible points",
                                                    columns=[c for c in cols if c in top.columns])))
    return make_section("tune", "Robust tuning", blocks)


register_section("tune", tune_section, 135)  # after the worst scenarios (130), before the benchmarks
