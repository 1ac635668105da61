"""Stress campaigns as the report reads them: grid, counts, limit verdicts, unstable rows.

A stress campaign (``kind = "stress"``) sweeps a grid of plant and loop
parameters and solves one worst case per grid point and controller.  Its
``results.csv`` has one row per grid point × controller with the grid
columns (``plant.H``, ``plant.D``, ``loop.delay``, ``sources.<name>.budget``,
as named by the manifest's ``grid.*`` parameters), ``stable``,
``spectral_radius``, ``df_max`` [Hz] and ``margin`` [-].  The manifest gives
the frequency limit (``spec.stress.limit`` or ``parameters["stress.limit"]``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from .campaign import natural_key
from .robustness import as_float, fmt
from . import figures, tables
from .sections import Block, Section, SectionBuilder, make_section, register_section, text_block
from .tables import Cell, Row, Table, format_value, is_unstable
from .units import metric_unit

__all__ = [
    "is_stress",
    "GRID_PREFIX",
    "GRID_LABELS",
    "Counts",
    "grid_columns",
    "grid_label",
    "frequency_limit",
    "row_counts",
    "limit_verdicts",
    "unstable_table",
    "stable_rows",
    "worst_source",
    "source_set_sentence",
]

#: Prefix of the manifest parameters that list the grid values.
GRID_PREFIX = "grid."

#: Axis labels (with units) of the usual grid columns.
GRID_LABELS: dict[str, str] = {
    "plant.H": "H [s]",
    "plant.D": "D [p.u./Hz]",
    "loop.delay": "delay [s]",
    "delay": "delay [s]",
}


def grid_label(column: str) -> str:
    """Label of a grid column: ``H [s]``; a budget column is ``budget (Table 3 test)``."""
    if column in GRID_LABELS:
        return GRID_LABELS[column]
    if column.endswith(".budget"):
        return "budget (Table 3 test)"
    return column


def grid_columns(manifest: Mapping[str, Any], results: pd.DataFrame) -> list[str]:
    """The grid parameters of a campaign that are columns of ``results.csv``, in spec order.

    Parameters
    ----------
    manifest : Mapping
        Parsed ``manifest.json`` (its ``parameters`` hold ``grid.<column>`` keys).
    results : pandas.DataFrame
        ``results.csv``.

    Returns
    -------
    list of str
        E.g. ``["plant.H", "plant.D", "loop.delay", "sources.worst.budget"]``:
        the columns of :data:`GRID_LABELS` first (H, D, delay: the usual axes
        of a heat map), then the others in manifest order; empty for a
        campaign without a grid.
    """
    params = manifest.get("parameters")
    if not isinstance(params, Mapping):
        return []
    cols = [k[len(GRID_PREFIX):] for k in params if str(k).startswith(GRID_PREFIX)]
    cols = [c for c in cols if c in results.columns]
    first = [c for c in GRID_LABELS if c in cols]
    return first + [c for c in cols if c not in first]


def frequency_limit(manifest: Mapping[str, Any]) -> float | None:
    """The campaign's |Δf| limit [Hz], or ``None`` if it has none."""
    spec = manifest.get("spec")
    if isinstance(spec, Mapping) and isinstance(spec.get("stress"), Mapping):
        limit = as_float(spec["stress"].get("limit"))
        if limit is not None:
            return limit
    params = manifest.get("parameters")
    return as_float(params.get("stress.limit")) if isinstance(params, Mapping) else None


@dataclass(frozen=True, slots=True)
class Counts:
    """Row counts of ``results.csv`` as the CLI reports them.

    Attributes
    ----------
    rows : int
        Rows of the file (scenarios × controllers): the CLI's "N rows".
    scenarios : int
        Distinct scenarios.
    controllers : int
        Distinct controllers.
    unstable : int
        Rows whose loop is unstable.
    """

    rows: int
    scenarios: int
    controllers: int
    unstable: int

    def sentence(self) -> str:
        """E.g. ``"576 rows = 288 scenarios × 2 controllers; 100 unstable."``."""
        text = f"{self.rows} rows = {self.scenarios} scenarios × {self.controllers} controllers"
        return text + (f"; {self.unstable} rows have an unstable loop." if self.unstable else ".")


def row_counts(results: pd.DataFrame) -> Counts:
    """Count rows, scenarios, controllers and unstable rows of ``results.csv``."""
    unstable = int(results["stable"].map(is_unstable).sum()) if "stable" in results else 0
    return Counts(len(results), int(results["scenario"].nunique()), int(results["controller"].nunique()),
                  unstable)


def stable_rows(results: pd.DataFrame) -> pd.DataFrame:
    """Rows whose loop is stable (or whose stability is not recorded)."""
    if "stable" not in results:
        return results
    return results[~results["stable"].map(is_unstable)]


def _short(column: str) -> str:
    """Name of a grid column without unit: ``H``, ``delay``, ``budget``."""
    return column.rsplit(".", 1)[-1]


def _where(rec: Mapping[str, Any], grid: list[str]) -> str:
    return ", ".join(f"{_short(c)} = {format_value(rec[c])}" for c in grid)


def limit_verdicts(results: pd.DataFrame, grid: list[str], limit: float) -> list[str]:
    """One sentence per controller: how many rows stay within the limit, and the worst one.

    Parameters
    ----------
    results : pandas.DataFrame
        ``results.csv`` of a stress campaign.
    grid : list of str
        Grid columns (see :func:`grid_columns`), used to say where the worst case lies.
    limit : float
        The |Δf| limit [Hz].

    Returns
    -------
    list of str
        E.g. ``"DOBC: 6 of 16 rows pass (worst |Δf| ≤ 0.5 Hz), 2 fail, 8 unstable (fail);
        largest stable worst case 0.2974 Hz at H = 2, D = 0.0067, ..."``.
    """
    out = []
    for controller in dict.fromkeys(results["controller"]):
        mine = results[results["controller"] == controller]
        unstable = int(mine["stable"].map(is_unstable).sum()) if "stable" in mine else 0
        peak = pd.to_numeric(stable_rows(mine)["df_max"], errors="coerce")
        passed, failed = int((peak <= limit).sum()), int((peak > limit).sum())
        text = (f"{controller}: {passed} of {len(mine)} rows pass (worst |Δf| ≤ {fmt(limit)} Hz), "
                f"{failed} fail")
        text += f", {unstable} unstable (fail)" if unstable else ""
        if peak.notna().any():
            rec = mine.loc[peak.idxmax()]
            text += f"; largest stable worst case {fmt(peak.max())} Hz at {_where(rec, grid)}"
        out.append(text + ".")
    return out


def unstable_table(results: pd.DataFrame, grid: list[str]) -> Table | None:
    """The rows whose loop is unstable, with the spectral radius that shows it.

    Parameters
    ----------
    results : pandas.DataFrame
        ``results.csv``.
    grid : list of str
        Grid columns shown per row.

    Returns
    -------
    Table or None
        ``None`` when every loop is stable.  One row per controller and grid
        point, sorted by controller then grid values; ``spectral radius`` is
        that of the sampled closed loop (> 1 is unstable), "not recorded"
        when the file has no such column.
    """
    if "stable" not in results:
        return None
    rows = results[results["stable"].map(is_unstable)]
    if rows.empty:
        return None
    keys = ["controller", *grid]
    rows = rows.iloc[sorted(range(len(rows)), key=lambda i: tuple(natural_key(str(rows[k].iloc[i])) for k in keys))]
    body = []
    for rec in rows.to_dict("records"):
        radius = rec.get("spectral_radius")
        cells = [Cell(str(rec["controller"]))] + [Cell(format_value(rec[c]), numeric=True) for c in grid]
        cells.append(Cell(format_value(radius, 7) if as_float(radius) is not None else "not recorded",
                          numeric=True))
        body.append(Row(tuple(cells), "unstable"))
    header = (tuple(Cell(t) for t in ["controller", *map(grid_label, grid), "spectral radius [-]"]),)
    caption = f"Unstable loops: {len(rows)} rows, no finite worst case (not plotted)"
    return Table(caption, header, tuple(body), css="unstable-rows")


def worst_source(parameters: Mapping[str, Any]) -> dict[str, Any] | None:
    """The first worst-case source of a flattened spec (``sources.<name>.<key>``), keys without prefix."""
    names = [k.split(".")[1] for k in parameters
             if str(k).startswith("sources.") and str(k).endswith(".type") and parameters[k] == "worstcase"]
    if not names:
        return None
    prefix = f"sources.{names[0]}."
    return {k[len(prefix):]: v for k, v in parameters.items() if str(k).startswith(prefix)}


def source_set_sentence(source: Mapping[str, Any]) -> str:
    """What a stress campaign's worst-case source allows, with its numbers.

    The sets are those of ``campaigns.kinds.scenarios.worst_case_set``: ``box`` bounds
    each period only; ``budget`` adds the paper's budget on the sums
    (Eqs. 17–18); ``ramp`` and ``tv`` add ramp or total-variation limits to
    the budget set.  Deviations scale by ``scale`` about the forecast.

    Parameters
    ----------
    source : Mapping
        The source's keys (see :func:`worst_source`).

    Returns
    -------
    str
    """
    f = {k: fmt(source.get(k)) for k in ("tau", "t0", "set_horizon", "forecast_pv", "forecast_load", "scale",
                                          "ramp_pv", "ramp_load", "tv_pv", "tv_load")}
    budget = source.get("budget")
    zetas = (f"the ζˡ, ζᵘ of Table 3's {budget} (or of each row's budget when the grid varies it)"
             if budget else "the spec's ζˡ, ζᵘ")
    base = (f"ΔP_PV and ΔP_L piecewise constant on {f['tau']} s periods from {f['t0']} s to "
            f"{f['set_horizon']} s, each period between ζˡ·P_f and ζᵘ·P_f with {zetas} "
            f"(P_f = {f['forecast_pv']} p.u. PV, {f['forecast_load']} p.u. load)")
    wset = str(source.get("set", ""))
    extra = {
        "box": "",
        "budget": ("; the budget ζˡ ≤ ΣP/ΣP_f ≤ ζᵘ on the sums (Eqs. 17–18), which these per-period bounds "
                   "already imply: the same set as Table 3's box"),
        "ramp": (f"; the budget on the sums, and ramps of at most {f['ramp_pv']} p.u./s (PV) and "
                 f"{f['ramp_load']} p.u./s (load)"),
        "tv": (f"; the budget on the sums, and a total variation of at most {f['tv_pv']} p.u. (PV) and "
               f"{f['tv_load']} p.u. (load)"),
    }.get(wset, "")
    scale = "" if as_float(source.get("scale")) == 1.0 else f"; every deviation scaled by k = {f['scale']}"
    return f"{base}{extra}{scale}."


# --------------------------------------------------------------------------- report sections

def _grid(b: SectionBuilder) -> list[str]:
    return grid_columns(b.data.manifest, b.data.results)


def is_stress(b: SectionBuilder) -> bool:
    """Whether the folder holds a stress campaign: grid columns and a worst-case peak per row."""
    return bool(_grid(b)) and "df_max" in b.data.results


def _grid_labels(grid: list[str]) -> dict[str, str]:
    return {c: grid_label(c) for c in grid}


def _stress_summary(b: SectionBuilder) -> Section | None:
    if not is_stress(b):
        return None
    res, grid = b.data.results, _grid(b)
    counts = row_counts(res)
    stable = stable_rows(res)
    cols = grid + [c for c in ("df_max", "bound", "margin", "method", "status", "spectral_radius") if c in res]
    blocks: list[Block | None] = [text_block(f"results.csv holds {counts.sentence()} Stable rows, worst first; "
                                        "the unstable rows are listed in their own table below.")]
    for controller in dict.fromkeys(res["controller"]):
        mine = stable[stable["controller"] == controller]
        peak = pd.to_numeric(mine["df_max"], errors="coerce")
        mine = mine.assign(_p=peak).sort_values("_p", ascending=False, kind="mergesort", na_position="last")
        total = int((res["controller"] == controller).sum())
        caption = f"{controller}: {len(mine)} stable rows of its {total} (of {counts.rows} in results.csv), worst first"
        table = tables.frame_table(mine, caption, columns=cols, max_rows=b.max_rows)
        header = (tuple(tables.Cell(grid_label(c) if c in grid else _column_label(c)) for c in cols),)
        blocks.append(Block("table", tables.Table(table.caption, header, table.rows, note=table.note)))
    if (unstable := unstable_table(res, grid)) is not None:
        blocks.append(Block("table", unstable))
    return make_section("summary", "Results per controller", blocks)


def _column_label(column: str) -> str:
    unit = metric_unit(column)
    return f"{column} [{unit}]" if unit else column


def _stress_heatmap(b: SectionBuilder) -> Section | None:
    if not is_stress(b):
        return None
    grid = _grid(b)
    numeric = [c for c in grid if pd.api.types.is_numeric_dtype(b.data.results[c])]
    if len(numeric) < 2:
        return None
    x, y = numeric[0], numeric[1]
    panel = numeric[2] if len(numeric) > 2 else None
    rest = [grid_label(c) for c in grid if c not in (x, y, panel)]
    limit = frequency_limit(b.data.manifest)
    over = f" Each cell is the largest worst case over {', '.join(rest)}." if rest else ""
    caption = (f"Worst peak |Δf| per {grid_label(x)} × {grid_label(y)}"
               + (f", one panel per {grid_label(panel)} and loop." if panel else ", one panel per loop.")
               + over + " Grey hatched cells: unstable loop, no finite worst case.")
    fig = b.figure(figures.worstcase_heatmap_svg, b.data.results, x, y, panel, _grid_labels(grid),
                   caption=caption, limit=limit)
    return make_section("heatmap", "Worst case over the grid", [fig])


def _margins(b: SectionBuilder) -> Section | None:
    res = b.data.results
    if is_stress(b) and "margin" in res:
        grid = _grid(b)
        blocks: list[Block | None] = [
            text_block("Margin k*: the largest scale of the set's deviations (ζ → 1 ± k·|ζ − 1|) for which the worst "
                  "|Δf| stays within the limit; k* < 1 means the set as given already exceeds it."),
            b.figure(figures.margin_points_svg, res, grid, _grid_labels(grid),
                     caption="Margin of every stable grid point against each grid parameter (unstable rows have "
                             "none and are listed in the unstable table)."),
        ]
        return make_section("margins", "Stress margins", blocks)
    margins = b.data.margins
    if margins is None or margins.empty:
        return None
    blocks = [
        text_block("Margin: the largest scale of the disturbance budget that keeps |Δf| within the limit."),
        Block("table", tables.frame_table(margins, "Margins", max_rows=b.max_rows,
                                          units={c: metric_unit(c) for c in margins.columns})),
    ]
    return make_section("margins", "Stress margins", blocks)


for _name, _make, _position in (("stress-summary", _stress_summary, 100), ("heatmap", _stress_heatmap, 110),
                                ("margins", _margins, 120)):
    register_section(_name, _make, _position)
