"""Writing a campaign folder: results, paper comparison, traces and provenance."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import tempfile
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import pandas as pd

from .reference import COMPARISON_COLUMNS

__all__ = [
    "RESULT_KEY_COLUMNS",
    "now_iso",
    "package_versions",
    "sort_results",
    "spec_hash",
    "write_csv_atomic",
    "write_json_atomic",
    "write_table_outputs",
]

RESULT_KEY_COLUMNS = ["campaign", "case", "scenario", "controller"]
_VERSIONED = ("wc-dobc", "numpy", "scipy", "control", "cvxpy", "clarabel", "pandas", "dask", "hypothesis")


def _atomic(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _atomic_bytes(data: bytes, path: Path) -> None:
    """Write bytes by write-then-rename (fsync before the rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_csv_atomic(df: pd.DataFrame, path: Path) -> None:
    """Write a CSV by write-then-rename, so a killed run never leaves half a file."""
    _atomic(Path(path), lambda fh: df.to_csv(fh, index=False, float_format="%.10g"))


def write_json_atomic(obj: dict, path: Path) -> None:
    """Write JSON by write-then-rename."""
    _atomic(Path(path), lambda fh: json.dump(obj, fh, indent=2, sort_keys=True, default=str))


def package_versions() -> dict[str, str]:
    """Versions of the packages that decide the numbers, plus Python and the platform."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def spec_hash(spec: dict) -> str:
    """SHA-256 of a canonical JSON form of a resolved spec (first 16 hex digits)."""
    blob = json.dumps(spec, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def sort_results(df: pd.DataFrame) -> pd.DataFrame:
    """Deterministic row order: by the key columns present, then the remaining columns' order."""
    keys = [c for c in RESULT_KEY_COLUMNS if c in df.columns]
    return df.sort_values(keys, kind="mergesort").reset_index(drop=True) if keys else df


def write_table_outputs(folder: Path, results: list[dict], comparison: list[dict],
                        traces: dict[str, pd.DataFrame], extra: dict[str, pd.DataFrame]) -> None:
    """Write results.csv, paper_comparison.csv, traces/*.csv and extra tables into ``folder``."""
    folder = Path(folder)
    write_csv_atomic(sort_results(pd.DataFrame(results)), folder / "results.csv")
    if comparison:
        write_csv_atomic(pd.DataFrame(comparison, columns=COMPARISON_COLUMNS), folder / "paper_comparison.csv")
    for name, df in traces.items():
        write_csv_atomic(df, folder / "traces" / f"{name}.csv")
    for name, df in extra.items():
        write_csv_atomic(df, folder / f"{name}.csv")


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
