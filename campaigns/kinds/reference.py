"""The paper's tables (a shipped copy of ``tables.csv``) and paper-vs-reproduced comparison rows."""

from __future__ import annotations

import math
from decimal import Decimal
from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files

import pandas as pd

__all__ = ["Tolerance", "paper_tables", "paper_value", "printed_resolution", "compare", "compare_at_most", "unavailable",
           "calibrated", "COMPARISON_COLUMNS"]

COMPARISON_COLUMNS = ["table", "case", "row", "metric", "paper", "reproduced", "unit", "abs_err",
                      "rel_err", "tolerance", "verdict", "reason"]


@dataclass(frozen=True, slots=True)
class Tolerance:
    """Acceptance band of one reproduced number: |err| ≤ max(abs, rel·|paper|).

    Attributes
    ----------
    rel : float
        Relative tolerance [-].
    abs : float
        Absolute tolerance [unit of the quantity].
    why : str
        The reason for this tolerance (printed in reports).
    """

    rel: float = 0.0
    abs: float = 0.0
    why: str = ""

    def __post_init__(self) -> None:
        if self.rel < 0 or self.abs < 0 or (self.rel == 0 and self.abs == 0):
            raise ValueError(f"Tolerance: rel={self.rel!r}, abs={self.abs!r} must be >= 0 and not both 0")

    def accepts(self, paper: float, reproduced: float) -> bool:
        return abs(reproduced - paper) <= max(self.abs, self.rel * abs(paper)) + 1e-12

    def describe(self) -> str:
        parts = ([f"rel {100 * self.rel:g}%"] if self.rel else []) + ([f"abs {self.abs:g}"] if self.abs else [])
        return " or ".join(parts)


def printed_resolution(table: str, case: str, row: str, metric: str) -> float:
    """Half a unit in the last digit the paper prints for one cell (e.g. 0.0005 for −0.006)."""
    df = _raw_tables()
    hit = df[(df.table == table) & (df.case == case) & (df.row == row) & (df.metric == metric)]
    if hit.empty:
        raise KeyError(f"paper table cell table={table!r} case={case!r} row={row!r} metric={metric!r} not found")
    exponent = Decimal(hit.value.iloc[0]).as_tuple().exponent
    return 0.5 * 10.0 ** int(exponent)


@lru_cache(maxsize=1)
def _raw_tables() -> pd.DataFrame:
    return pd.read_csv(files("campaigns") / "data" / "paper_tables.csv", dtype=str)


@lru_cache(maxsize=1)
def paper_tables() -> pd.DataFrame:
    """All numbers of the paper's Tables 1-4 and the lab case (``table,case,row,metric,value,unit,note``)."""
    path = files("campaigns") / "data" / "paper_tables.csv"
    return pd.read_csv(path, dtype={"table": str, "case": str, "row": str, "metric": str})


def paper_value(table: str, case: str, row: str, metric: str) -> tuple[float, str]:
    """The printed value and unit of one table cell; KeyError names the missing key."""
    df = paper_tables()
    hit = df[(df.table == table) & (df.case == case) & (df.row == row) & (df.metric == metric)]
    if hit.empty:
        raise KeyError(f"paper table cell table={table!r} case={case!r} row={row!r} metric={metric!r} not found")
    unit = hit.unit.iloc[0]
    return float(hit.value.iloc[0]), "" if pd.isna(unit) else str(unit)


def compare(table: str, case: str, row: str, metric: str, reproduced: float, tol: Tolerance,
            mismatch_reason: str = "") -> dict:
    """One ``paper_comparison.csv`` row; the verdict is ``match`` or ``mismatch`` (with a reason)."""
    paper, unit = paper_value(table, case, row, metric)
    finite = reproduced is not None and math.isfinite(reproduced)
    abs_err = reproduced - paper if finite else math.nan
    rel_err = abs_err / abs(paper) if finite and paper != 0 else math.nan
    ok = finite and tol.accepts(paper, reproduced)
    reason = "" if ok else (mismatch_reason or f"outside tolerance ({tol.describe()})")
    if not finite and not mismatch_reason:
        reason = "not defined for this response (did not settle within the horizon)"
    return {"table": table, "case": case, "row": row, "metric": metric, "paper": paper,
            "reproduced": reproduced if finite else math.nan, "unit": unit, "abs_err": abs_err,
            "rel_err": rel_err, "tolerance": tol.describe() + (f" ({tol.why})" if tol.why else ""),
            "verdict": "match" if ok else "mismatch", "reason": reason}


def unavailable(table: str, case: str, row: str, metric: str, reason: str) -> dict:
    """A comparison row for a paper value that cannot be reproduced (e.g. unpublished gains)."""
    paper, unit = paper_value(table, case, row, metric)
    return {"table": table, "case": case, "row": row, "metric": metric, "paper": paper,
            "reproduced": math.nan, "unit": unit, "abs_err": math.nan, "rel_err": math.nan,
            "tolerance": "", "verdict": "unavailable", "reason": reason}


def calibrated(table: str, case: str, row: str, metric: str, reproduced: float, reason: str) -> dict:
    """A comparison row for a value made equal to the paper's by calibration: verdict
    ``calibrated``, never a match (it cannot disagree), with the reason saying what was scaled."""
    paper, unit = paper_value(table, case, row, metric)
    abs_err = reproduced - paper
    return {"table": table, "case": case, "row": row, "metric": metric, "paper": paper,
            "reproduced": reproduced, "unit": unit, "abs_err": abs_err,
            "rel_err": abs_err / abs(paper) if paper != 0 else math.nan, "tolerance": "",
            "verdict": "calibrated", "reason": reason}


def compare_at_most(table: str, case: str, row: str, metric: str, reproduced: float, why: str) -> dict:
    """Comparison row for a value the paper only bounds from above ("less than a second")."""
    paper, unit = paper_value(table, case, row, metric)
    ok = math.isfinite(reproduced) and reproduced <= paper
    return {"table": table, "case": case, "row": row, "metric": metric, "paper": paper,
            "reproduced": reproduced, "unit": unit, "abs_err": reproduced - paper,
            "rel_err": (reproduced - paper) / abs(paper), "tolerance": f"<= paper ({why})",
            "verdict": "match" if ok else "mismatch", "reason": "" if ok else f"paper states less than {paper:g}"}
