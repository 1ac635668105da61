"""Robustness margins of worst-case rows, and ``margins.csv``.

The margin of a loop for a set S is the largest deviation scale k for which the worst peak
|Δf| over k·S stays within a limit (default 0.5 Hz).

Why one solve per row is enough
-------------------------------
The loop is linear and starts at rest, so Δf(t) = c_t · x for the stacked disturbance
deviation x = P − P_f. Scaling every deviation limit by k (box and budget bounds
ζ → 1 ± k·|ζ − 1|, ramp and total-variation limits × k, forecast fixed) maps the set S onto
k·S exactly, hence

    max_{x ∈ kS} max_t |c_t · x| = k · max_{x ∈ S} max_t |c_t · x| = k · W(1),

and the margin is k* = limit / W(1): no bisection. A source already at scale s has
W(s) = s·W(1), so k* = limit·s / W(s). ``tests/test_stress.py`` re-solves at k* and finds
the limit again. k* may exceed the physical range of the set (ζˡ(k) < 0 means negative PV
power); it is reported as is, a measure of distance to the limit.

Unstable loops have no finite worst case: their margins are NaN (with ``stable = False`` in
``results.csv``), never simulated.
"""

from __future__ import annotations

import math

import pandas as pd

from ..spec.campaign_spec import CampaignSpec

__all__ = ["MARGIN_COLUMNS", "margin", "margins_table"]

MARGIN_COLUMNS = ("controller", "H", "D", "delay", "test", "margin", "worst_df")
"""Columns of ``margins.csv``: worst_df is the worst peak |Δf| [Hz] at the source's scale."""


def margin(worst: float, limit: float, scale: float = 1.0) -> float:
    """Largest deviation scale k with worst peak ≤ ``limit``, from one solve at ``scale``.

    Parameters
    ----------
    worst : float
        Worst peak |Δf| [Hz] over the set at deviation scale ``scale``.
    limit : float
        Frequency limit [Hz].
    scale : float
        The scale at which ``worst`` was computed [-].

    Returns
    -------
    float
        k* = limit·scale/worst [-]; ``inf`` when the worst peak is 0, NaN when it is NaN.
    """
    if math.isnan(worst):
        return math.nan
    if worst <= 0:
        return math.inf
    return limit * scale / worst


def _column(frame: pd.DataFrame, path: str, default: object) -> pd.Series:
    if path in frame.columns:
        return frame[path].where(frame[path].notna(), default)
    return pd.Series(default, index=frame.index)


def margins_table(results: pd.DataFrame, spec: CampaignSpec) -> pd.DataFrame:
    """``margins.csv`` from the worst-case rows of a stress campaign's results.

    H and D come from the grid columns (``plant.H``, ``plant.D``) or, when not gridded, from
    the plant; ``test`` is the Table 3 budget name (or the source name for explicit budgets).
    With more than one worst-case source, ``case`` and ``set`` columns follow ``controller``.
    """
    wc = results[results["source"] == "worstcase"] if "source" in results.columns else results.iloc[0:0]
    params = spec.plant.params()
    out = pd.DataFrame({
        "controller": wc["controller"],
        "H": _column(wc, "plant.H", getattr(params, "H", math.nan)).astype(float),
        "D": _column(wc, "plant.D", getattr(params, "D", math.nan)).astype(float),
        "delay": wc["delay"].astype(float),
        "test": wc["budget"].where(wc["budget"].fillna("") != "", wc["case"]),
        "margin": wc["margin"].astype(float),
        "worst_df": wc["df_max"].astype(float),
    }, columns=list(MARGIN_COLUMNS))
    if wc["case"].nunique() > 1:
        # Several worst-case sources (e.g. box and budget sets): keep them apart.
        out.insert(1, "case", wc["case"])
        out.insert(2, "set", wc["set"])
    return out.reset_index(drop=True)
