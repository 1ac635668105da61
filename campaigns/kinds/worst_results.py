"""The worst cases stored in a finished campaign folder, checksum-verified (``wc-campaign show-results``).

Sweep and stress folders hold worst cases as the ``source = "worstcase"`` rows of
``results.csv``, their trajectories (when the spec asked for traces) as the
``<controller>:df``, ``:dP_pv``, ``:dP_L`` columns of ``traces/<scenario>.csv``. Paper
folders hold them in ``worstcase.csv``, their per-period deviations in
``worstcase_trajectories.csv`` and their responses in ``traces/worstcase_*.csv``; the JSON
document is :func:`reports.worstcase_document`.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from ..store.folder import TEXT_COLUMNS, Store, StoreError

__all__ = ["stored_worst_cases", "worst_cases_document"]


def stored_worst_cases(folder: Path) -> pd.DataFrame:
    """The worst-case rows of ``folder`` (``show-results --format csv``).

    Raises
    ------
    StoreError
        If the folder was not written by ``wc-campaign run``, fails its checksums, or
        holds no worst case.
    """
    folder = Path(folder)
    manifest = Store(folder).verify()
    if manifest is None or "files" not in manifest:
        raise StoreError(f"{folder}: manifest.json=None: not a folder written by wc-campaign run (no verified "
                         "manifest)")
    if "worstcase.csv" in manifest["files"]:
        rows = pd.read_csv(folder / "worstcase.csv", dtype={c: str for c in ("test", "controller", "set")})
        rows = rows[rows["set"] != "step"].reset_index(drop=True)
    else:
        rows = pd.read_csv(folder / "results.csv", dtype={c: str for c in TEXT_COLUMNS})
        rows = rows[rows.get("source", pd.Series(dtype=str)) == "worstcase"].reset_index(drop=True)
    if rows.empty:
        raise StoreError(f"{folder}: worst_cases=0: the folder holds no worst-case rows")
    return rows


def _trace_arrays(folder: Path, scenario: str, controller: str) -> dict[str, list]:
    path = folder / "traces" / f"{scenario}.csv"
    if not path.is_file():
        return {}
    frame = pd.read_csv(path)
    prefix = f"{controller}:"
    cols = {c[len(prefix):]: frame[c].tolist() for c in frame.columns if c.startswith(prefix)}
    return {"t": frame["t"].tolist(), **cols} if cols else {}


def worst_cases_document(folder: Path) -> dict:
    """:func:`reports.worstcase_document` of a verified folder (``show-results --format json``).

    A sweep or stress worst-case row whose run wrote traces gets them as its ``response``
    (``t`` [s], ``dP_pv``, ``dP_L`` [p.u.], ``df`` [Hz] as arrays).

    Raises
    ------
    StoreError
        As :func:`stored_worst_cases`.
    """
    from reports import load_campaign, worstcase_document

    stored_worst_cases(folder)  # checksums, and at least one worst case
    doc = worstcase_document(load_campaign(folder))
    for case in doc["worst_cases"]:
        if case.get("response") is None and case.get("scenario") is not None:
            trace = _trace_arrays(Path(folder), str(case["scenario"]), str(case["controller"]))
            case["response"] = {k: [_plain(x) for x in v] for k, v in trace.items()} or None
    return doc


def _plain(v):
    if hasattr(v, "item"):
        v = v.item()
    return None if isinstance(v, float) and not math.isfinite(v) else v
