"""Read a finished campaign folder into memory, checking the file contract.

The report works only from files: it never imports the packages that made
them, so a folder copied to another machine renders the same report.
Only ``manifest.json`` and ``results.csv`` are required; every other file is
optional and its report section is left out when the file is absent.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from ._paths import safe_child

__all__ = [
    "ReportInputError",
    "CampaignData",
    "load_campaign",
    "REQUIRED_COLUMNS",
    "METRIC_COLUMNS",
    "WORSTCASE_SETS",
    "OLD_WORSTCASE_SETS",
    "natural_key",
]


class ReportInputError(ValueError):
    """A campaign folder is missing a required file or column."""


#: Columns each optional table must have when present (the campaign contract).
REQUIRED_COLUMNS: dict[str, tuple[str, ...]] = {
    "results.csv": ("campaign", "case", "scenario", "controller"),
    "paper_comparison.csv": (
        "table", "case", "row", "metric", "paper", "reproduced", "unit",
        "abs_err", "rel_err", "tolerance", "verdict", "reason",
    ),
    "worstcase.csv": (
        "test", "controller", "set", "peak_hz", "t_peak_s", "bound_hz", "method", "solve_s",
    ),
    "worstcase_trajectories.csv": ("test", "controller", "set", "channel", "period_start_s", "deviation_pu"),
    "qfilter_bode.csv": ("lambda", "omega", "gain_db", "phase_deg"),
    "margins.csv": ("controller", "margin"),
    "benchmarks.csv": ("benchmark", "case", "ours_s", "baseline_s", "ratio", "note"),
}

#: Metric columns results.csv may carry, in display order.
METRIC_COLUMNS: tuple[str, ...] = (
    "df_max", "ISE", "ITSE", "IAE", "ITAE", "MO", "settling_time", "settling_band",
    "nadir", "rocof", "peak_time", "stable",
)

#: Disturbance sets of the worst-case analysis, in display order (step first).
WORSTCASE_SETS: tuple[str, ...] = ("step", "box", "ramp", "tv", "sum_budget")

#: ``worstcase.csv`` set names of folders written before the one vocabulary: old → current. In
#: that file ``budget`` was always Table 3's wide set with the ζ budget on the sums.
OLD_WORSTCASE_SETS: dict[str, str] = {"budget": "sum_budget"}

# Columns of these tables are read as text so "1" and "hw" stay labels, and a
# verdict or reason is never turned into a number or NaN by type inference.
_TEXT_COLUMNS: dict[str, tuple[str, ...]] = {
    "results.csv": ("campaign", "case", "scenario", "controller"),
    "paper_comparison.csv": ("table", "case", "row", "metric", "unit", "verdict", "reason"),
    "worstcase.csv": ("test", "controller", "set", "method"),
    "worstcase_trajectories.csv": ("test", "controller", "set", "channel"),
    "margins.csv": ("controller",),
    "benchmarks.csv": ("benchmark", "case", "note"),
}


@dataclass(frozen=True, slots=True)
class CampaignData:
    """Everything the report reads from one campaign folder.

    Attributes
    ----------
    folder : Path
        The campaign folder.
    manifest : dict
        Parsed ``manifest.json``.
    results : pandas.DataFrame
        ``results.csv``: one row per scenario x controller.
    paper : pandas.DataFrame or None
        ``paper_comparison.csv`` if present.
    worstcase : pandas.DataFrame or None
        ``worstcase.csv`` if present.
    trajectories : pandas.DataFrame or None
        ``worstcase_trajectories.csv`` if present: the worst-case disturbance
        deviation [p.u.] per test, controller, set, channel and period.
    bode : pandas.DataFrame or None
        ``qfilter_bode.csv`` if present.
    margins : pandas.DataFrame or None
        ``margins.csv`` if present.
    benchmarks : pandas.DataFrame or None
        ``benchmarks.csv`` if present.
    traces : dict of str to pandas.DataFrame
        ``traces/*.csv`` keyed by file stem, sorted by name.
    files : tuple of str
        Relative paths of the contract files that were read, sorted.
    """

    folder: Path
    manifest: dict[str, Any]
    results: pd.DataFrame
    paper: pd.DataFrame | None = None
    worstcase: pd.DataFrame | None = None
    trajectories: pd.DataFrame | None = None
    bode: pd.DataFrame | None = None
    margins: pd.DataFrame | None = None
    benchmarks: pd.DataFrame | None = None
    traces: dict[str, pd.DataFrame] = field(default_factory=dict)
    files: tuple[str, ...] = ()


def _read_manifest(folder: Path) -> dict[str, Any]:
    path = safe_child(folder, "manifest.json")
    if not path.is_file():
        raise ReportInputError(f"folder={str(folder)!r} has no manifest.json")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ReportInputError(f"file={str(path)!r} is not valid JSON: {exc}") from exc
    if not isinstance(manifest, dict):
        raise ReportInputError(f"file={str(path)!r} must hold a JSON object")
    return manifest


def _read_table(folder: Path, name: str, *, required: bool = False) -> pd.DataFrame | None:
    path = safe_child(folder, name)
    if not path.is_file():
        if required:
            raise ReportInputError(f"folder={str(folder)!r} has no {name}")
        return None
    text = {col: "string" for col in _TEXT_COLUMNS.get(name, ())}
    try:
        frame = pd.read_csv(path, dtype=text, keep_default_na=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ReportInputError(f"file={str(path)!r} is not a readable CSV: {exc}") from exc
    missing = [c for c in REQUIRED_COLUMNS.get(name, ()) if c not in frame.columns]
    if missing:
        raise ReportInputError(f"file={str(path)!r} lacks columns {missing}")
    for col in text:
        # Empty text cells become "" so templates never print "<NA>".
        frame[col] = frame[col].fillna("").astype(str)
    return frame


def _read_traces(folder: Path) -> dict[str, pd.DataFrame]:
    tdir = folder / "traces"
    if not tdir.is_dir():
        return {}
    traces: dict[str, pd.DataFrame] = {}
    for path in sorted(tdir.glob("*.csv")):
        try:
            frame = pd.read_csv(path)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise ReportInputError(f"file={str(path)!r} is not a readable CSV: {exc}") from exc
        if "t" not in frame.columns:
            raise ReportInputError(f"file={str(path)!r} lacks the time column 't'")
        traces[path.stem] = frame
    return traces


def load_campaign(folder: Path) -> CampaignData:
    """Read a campaign folder.

    Parameters
    ----------
    folder : Path
        Folder written by ``wc-campaign run``.

    Returns
    -------
    CampaignData
        The parsed files; absent optional files are ``None``.

    Raises
    ------
    ReportInputError
        If ``manifest.json`` or ``results.csv`` is missing, a file cannot be
        parsed, or a present file lacks a contract column.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ReportInputError(f"folder={str(folder)!r} is not a directory")
    manifest = _read_manifest(folder)
    tables = {
        name: _read_table(folder, name, required=name == "results.csv")
        for name in REQUIRED_COLUMNS
    }
    for name in ("worstcase.csv", "worstcase_trajectories.csv"):
        if tables[name] is not None:
            tables[name]["set"] = tables[name]["set"].replace(OLD_WORSTCASE_SETS)
    traces = _read_traces(folder)
    files = ["manifest.json"] + [n for n, t in tables.items() if t is not None]
    files += [f"traces/{stem}.csv" for stem in traces]
    return CampaignData(
        folder=folder,
        manifest=manifest,
        results=tables["results.csv"],
        paper=tables["paper_comparison.csv"],
        worstcase=tables["worstcase.csv"],
        trajectories=tables["worstcase_trajectories.csv"],
        bode=tables["qfilter_bode.csv"],
        margins=tables["margins.csv"],
        benchmarks=tables["benchmarks.csv"],
        traces=traces,
        files=tuple(sorted(files)),
    )


def natural_key(text: str) -> tuple:
    """Sort key that orders ``test2`` before ``test10``.

    Parameters
    ----------
    text : str
        Any label.

    Returns
    -------
    tuple
        Alternating text and integer parts.
    """
    parts = re.split(r"(\d+)", str(text))
    return tuple(int(p) if p.isdigit() else p for p in parts)
