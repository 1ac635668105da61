"""Report section of a ``kind = "tune"`` campaign: landscape, best tuning beside the reference, margin.

Reads ``tune.csv`` (one row per evaluated point), ``tune.json`` (the search's outcome and
the tuned parameter names) and ``tune_comparison.csv`` (best beside the spec's own tuning)
from the campaign folder; the section is left out when ``tune.csv`` is absent.
"""

from __future__ import annotations

from dataclasses import replace

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from . import tables
from .figures import RC_PARAMS, figure_to_svg, label_axes
from .sections import Block, Section, SectionBuilder, make_section, register_section, text_block
from .tune_summary import TuneFiles, read_tune, tune_lead
from .units import UNIT_NOT_GIVEN, manifest_unit, parameter_label, parameter_unit

__all__ = ["landscape_svg", "tune_section"]

_TOP_POINTS = 10


def _on_grid(values: pd.Series, grid: np.ndarray) -> pd.Series:
    """Each value snapped to the grid value it equals (to rounding), NaN off the grid."""
    idx = np.clip(np.searchsorted(grid, values.to_numpy(dtype=float)), 0, grid.size - 1)
    near = [min((i, i - 1), key=lambda j: abs(grid[max(j, 0)] - v)) for i, v in zip(idx, values)]
    snapped = np.array([grid[max(j, 0)] for j in near])
    return pd.Series(np.where(np.isclose(snapped, values, rtol=1e-9, atol=0.0), snapped, np.nan), index=values.index)


def _heat(ax, df: pd.DataFrame, x: str, y: str, norm) -> object | None:
    """The landscape grid as cells; infeasible or unstable cells are left blank (grey).

    A grid point the search evaluated first (the spec's tuning, a corner) is stored once, with
    origin ``search``: every evaluated point on the grid fills its cell, whatever its origin."""
    land = df[df["origin"] == "landscape"]
    xs, ys = np.sort(land[x].unique()), np.sort(land[y].unique())
    if xs.size < 2 or ys.size < 2:
        return None
    cells = df.assign(**{x: _on_grid(df[x], xs), y: _on_grid(df[y], ys)}).dropna(subset=[x, y])
    z = cells.pivot_table(index=y, columns=x, values="_v", aggfunc="first", dropna=False).reindex(index=ys, columns=xs)
    ax.set_facecolor("#d9d9d9")
    return ax.pcolormesh(xs, ys, np.ma.masked_invalid(z.to_numpy(dtype=float)), norm=norm, cmap="viridis",
                         shading="nearest")


def _axis(path: str) -> str:
    unit = parameter_unit(path)
    return f"{parameter_label(path)} [{unit or UNIT_NOT_GIVEN}]"


def landscape_svg(points: pd.DataFrame, x: str, y: str, objective: str, reference: str, key: str,
                  unit: str = "Hz", minimised: str = "certified") -> str | None:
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
    unit : str, optional
        Unit of the worst case (colour bar).
    minimised : str, optional
        What the colour shows (colour bar): ``certified`` (the engine's worst case) or, for a
        loop with limits, ``falsified`` (a lower bound).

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
        mesh = _heat(ax, df, x, y, norm) if (df["origin"] == "landscape").any() else None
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
        bar = fig.colorbar(mesh if mesh is not None else dots, ax=ax)
        label_axes(bar.ax, None, f"{minimised} worst {objective} [{unit}] (feasible points)", "bar")
        label_axes(ax, _axis(x), _axis(y))
        ax.set_title("Worst-case landscape")
        ax.legend(loc="best", fontsize=7)
        return figure_to_svg(fig, key, "Worst-case landscape over the tuned parameters")


def _with_units(cmp: pd.DataFrame, tune: TuneFiles, manifest: dict) -> pd.DataFrame:
    """``tune_comparison.csv`` with the units it leaves empty: a parameter's, the objective's
    (worst case, margin) and each nominal-step metric's as the campaign recorded it."""
    def unit(rec: dict) -> str:
        if str(rec.get("unit") or "").strip():
            return str(rec["unit"])
        quantity, case = str(rec["quantity"]), str(rec["case"] or "")
        if quantity == "parameter":
            return parameter_unit(case) or UNIT_NOT_GIVEN
        if quantity == "nominal step":
            return manifest_unit(manifest, case)
        return tune.unit

    # Object columns: a value missing for one tuning (a step that never settles) prints blank, like a unit.
    filled = cmp.astype(object).fillna("")
    return filled.assign(unit=[unit(r) for r in filled.to_dict("records")])


def _distinct_best(points: pd.DataFrame, params: list[str], n: int) -> pd.DataFrame:
    """The ``n`` best feasible points, one per tuning as printed (the polish step's finite
    differences evaluate points 1e-8 apart: they are one tuning to a reader)."""
    feasible = points[points["feasible"].astype(bool)].sort_values("fitness", kind="mergesort")
    shown = feasible[params].apply(lambda col: col.map(tables.format_value))
    return feasible[~shown.duplicated()].head(n)


def tune_section(b: SectionBuilder) -> Section | None:
    """The tune section: the answer in words, landscape heat map, best beside the reference, top points."""
    tune = read_tune(b.data)
    if tune is None:
        return None
    points, summary = tune.points, tune.summary
    params = summary.get("parameters") or [c for c in points.columns if c.count(".") >= 1][:2]
    origin = points["origin"].astype(str)
    counts = (f"{len(points)} points evaluated: {int((origin != 'landscape').sum())} by the search, "
              f"{int((origin == 'landscape').sum())} on the landscape grid; "
              f"{int((~points['stable'].astype(bool)).sum())} unstable.")
    blocks: list[Block | None] = [text_block(" ".join(tune_lead(tune))), text_block(counts)]
    shown = "falsified" if summary.get("limited_objective") == "falsified" else "certified"
    if len(params) >= 2:
        what = "Falsified worst case (a lower bound)" if shown == "falsified" else "Certified worst case"
        blocks.append(b.figure(landscape_svg, points, params[0], params[1], summary.get("objective", "peak"),
                               (summary.get("reference") or {}).get("point", ""), unit=tune.unit, minimised=shown,
                               caption=f"{what} of every feasible point (log colour scale); grey: unstable or "
                                       "breaking a constraint. Star: optimum; square: the spec's tuning."))
    cmp = tune.comparison
    if cmp is not None and not cmp.empty:
        table = tables.frame_table(_with_units(cmp, tune, b.data.manifest), "Best tuning beside the spec's own")
        blocks.append(Block("table", replace(table, source="tune_comparison.csv")))
    top = _distinct_best(points, params, _TOP_POINTS)
    cols = [c for c in ["eval", "origin", *params, "minimised", "worst", "bound", "gap", "status", "margin",
                        "spectral_radius"] if c in top.columns]
    units = {c: parameter_unit(c) for c in params if c in cols}
    units |= {"worst": tune.unit, "bound": tune.unit, "margin": tune.unit, "gap": "-", "spectral_radius": "-"}
    table = tables.frame_table(top, f"The {len(top)} best feasible tunings (distinct to the printed digits)",
                               columns=cols, units={c: u for c, u in units.items() if u})
    blocks.append(Block("table", replace(table, source="tune.csv")))
    return make_section("tune", "Robust tuning", blocks)


register_section("tune", tune_section, 135)  # after the worst scenarios (130), before the benchmarks
