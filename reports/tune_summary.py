"""A tune campaign's answer in words: the optimum, its certified worst case, the reference beside it.

Reads the files of a ``kind = "tune"`` folder (``tune.json``, ``tune.csv``,
``tune_comparison.csv`` and the manifest's ``spec.tune``) and says, with units: the
optimum and its certified worst case, the spec's own tuning (the paper's) beside it,
the margin to the limit, the search box and whether the optimum is interior or on
which of its bounds, and how the search ended, in words (never scipy's raw message).
For a loop with limits it says which bound the search minimised (the falsified lower
bound or the MILP's certified upper bound, ``tune.json`` ``minimised``) and the
certificate at the optimum: lower, upper bound, gap and status.
Both the headline (:mod:`reports.headline`) and the tune section (:mod:`reports.tune`)
use it, so they cannot disagree.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from ._paths import safe_child
from .campaign import CampaignData
from .robustness import as_float, fmt
from .units import parameter_label, parameter_unit

__all__ = ["BOUNDARY_RTOL", "TuneFiles", "read_tune", "search_box", "box_position", "search_outcome",
           "tuning_text", "tune_lead", "over_limit", "minimised_text", "certificate_text"]

#: A tuned value within this fraction of its search interval's width of a bound lies on that bound.
BOUNDARY_RTOL = 1e-6


@dataclass(frozen=True, slots=True)
class TuneFiles:
    """The tune outputs of one folder.

    Attributes
    ----------
    summary : dict
        ``tune.json``: objective, limit, tuned parameter paths, search outcome, best and
        reference records.
    points : pandas.DataFrame
        ``tune.csv``: one row per evaluated point.
    comparison : pandas.DataFrame or None
        ``tune_comparison.csv``: best beside the reference, if written.
    box : dict of str to tuple of float
        Search interval [lower, upper] of every tuned parameter (``spec.tune.parameters``).
    unit : str
        Unit of the objective's value (the worst case), from the manifest's units.
    """

    summary: dict[str, Any]
    points: pd.DataFrame
    comparison: pd.DataFrame | None
    box: dict[str, tuple[float, float]]
    unit: str


def _csv(data: CampaignData, name: str) -> pd.DataFrame | None:
    path = safe_child(data.folder, name)
    if not path.is_file():
        return None
    return pd.read_csv(path, dtype={"origin": "string", "point": "string", "where": "string",
                                    "quantity": "string", "case": "string", "unit": "string"})


def search_box(manifest: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    """The search interval of each tuned parameter, from the manifest's resolved spec.

    Parameters
    ----------
    manifest : Mapping
        Parsed ``manifest.json`` (``spec.tune.parameters``: path → [lower, upper]).

    Returns
    -------
    dict
        Parameter path → (lower, upper); empty when the manifest does not say.
    """
    spec = manifest.get("spec")
    tune = spec.get("tune") if isinstance(spec, Mapping) else None
    params = tune.get("parameters") if isinstance(tune, Mapping) else None
    if not isinstance(params, Mapping):
        return {}
    out = {}
    for path, bounds in params.items():
        lo, hi = (as_float(b) for b in bounds) if isinstance(bounds, list | tuple) and len(bounds) == 2 else (None, None)
        if lo is not None and hi is not None:
            out[str(path)] = (lo, hi)
    return out


def read_tune(data: CampaignData) -> TuneFiles | None:
    """The tune outputs of a folder, or ``None`` when it holds no ``tune.csv``."""
    points = _csv(data, "tune.csv")
    if points is None or points.empty:
        return None
    path = safe_child(data.folder, "tune.json")
    summary = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    units = data.manifest.get("units") if isinstance(data.manifest.get("units"), Mapping) else {}
    objective = str(summary.get("objective", "peak"))
    unit = str(units.get("df_max" if objective == "peak" else objective, "")) or "Hz"
    return TuneFiles(summary, points, _csv(data, "tune_comparison.csv"), search_box(data.manifest), unit)


def box_position(values: Mapping[str, Any], box: Mapping[str, tuple[float, float]]) -> dict[str, str]:
    """Where each tuned value lies in its search interval: ``"lower"``, ``"upper"`` or ``"interior"``.

    Parameters
    ----------
    values : Mapping
        Parameter path → value.
    box : Mapping
        Parameter path → (lower, upper), see :func:`search_box`.

    Returns
    -------
    dict
        Parameter path → position, for the parameters of ``box`` that ``values`` holds.
    """
    out = {}
    for path, (lo, hi) in box.items():
        v = as_float(values.get(path))
        if v is None:
            continue
        tol = BOUNDARY_RTOL * (hi - lo)
        out[path] = "lower" if v <= lo + tol else "upper" if v >= hi - tol else "interior"
    return out


def search_outcome(search: Mapping[str, Any]) -> str:
    """How the search ended, in words (scipy's ``success`` and iteration count, not its message).

    Parameters
    ----------
    search : Mapping
        ``tune.json``'s ``search``: ``nit``, ``nfev``, ``success``.

    Returns
    -------
    str
        E.g. ``"stopped at the iteration limit after 15 generations (326 evaluations)"``.
    """
    if not search:
        return "the search outcome was not recorded"
    nit, nfev = search.get("nit", "?"), search.get("nfev", "?")
    done = f"{nit} generations ({nfev} evaluations)"
    if search.get("success"):
        return f"converged after {done}"
    return f"stopped at the iteration limit after {done}, before the population converged"


def tuning_text(record: Mapping[str, Any], paths: list[str]) -> str:
    """``K_i = 0.02 p.u./(Hz·s), q_lambda = 0.003 s``: the tuned values of one record, with units."""
    return ", ".join(f"{parameter_label(p)} = {fmt(record.get(p))}"
                     + (f" {parameter_unit(p)}" if parameter_unit(p) not in ("", "-") else "") for p in paths)


def _position_sentence(best: Mapping[str, Any], box: Mapping[str, tuple[float, float]], paths: list[str]) -> str:
    box = {p: box[p] for p in [*paths, *box] if p in box}
    if not box:
        return "The search box is not recorded in the manifest."
    intervals = ", ".join(f"{parameter_label(p)} ∈ [{fmt(lo)}, {fmt(hi)}]"
                          + (f" {parameter_unit(p)}" if parameter_unit(p) not in ("", "-") else "")
                          for p, (lo, hi) in box.items())
    pos = box_position(best, box)
    edges = [f"the {where} bound of {parameter_label(p)}" for p, where in pos.items() if where != "interior"]
    if not edges:
        return f"Search box: {intervals}; the optimum is interior (no tuned value on a bound)."
    corner = " (a corner of the box)" if len(edges) == len(pos) and len(pos) > 1 else ""
    return (f"Search box: {intervals}; the optimum lies on {' and '.join(edges)}{corner}: "
            "a wider box may hold a better tuning.")


def over_limit(tune: TuneFiles, label: str = "best") -> list[tuple[str, str, float]]:
    """The comparison rows of one tuning (``best``/``reference``) whose worst case exceeds the limit.

    Returns
    -------
    list of (quantity, case, value)
        Table 3 set rows of ``tune_comparison.csv`` above ``tune.json``'s limit [objective unit].
    """
    limit = as_float(tune.summary.get("limit"))
    cmp = tune.comparison
    if limit is None or cmp is None or label not in cmp.columns:
        return []
    rows = cmp[cmp["quantity"].str.endswith(" set", na=False)]
    out = []
    for rec in rows.to_dict("records"):
        v = as_float(rec[label])
        if v is not None and abs(v) > limit:
            out.append((str(rec["quantity"]), str(rec["case"]), v))
    return out


def _margin(limit: float | None, worst: Any, unit: str) -> str:
    w = as_float(worst)
    if limit is None or w is None:
        return ""
    m = limit - abs(w)
    verdict = "within" if m >= 0 else "over"
    return f"margin to the {fmt(limit)} {unit} limit {fmt(m)} {unit} ({verdict} the limit)"


def minimised_text(summary: Mapping[str, Any]) -> str:
    """What the search minimised, in words (``tune.json``'s ``minimised``; older folders: the certified bound)."""
    said = str(summary.get("minimised") or "certified bound")
    mode = summary.get("limited_objective")
    return f"the {said} of the worst case" + (f" (tune.limited_objective = {mode!r})" if mode else "")


def certificate_text(summary: Mapping[str, Any], unit: str) -> str:
    """The certificate at the optimum of a loop with limits, in words ("" when there is none).

    Parameters
    ----------
    summary : Mapping
        ``tune.json``: its ``certificate`` (``worst`` = lower, ``bound`` = upper bound, ``gap``, ``status``).
    unit : str
        Unit of the objective's value.
    """
    cert = summary.get("certificate")
    if not isinstance(cert, Mapping):
        return ""
    gap = as_float(cert.get("gap"))
    gap_text = "—" if gap is None else f"{100 * gap:.3g} %"
    # The margin that holds whatever the search missed is the one to the proved bound.
    margin = _margin(as_float(summary.get("limit")), cert.get("bound"), unit)
    return (f"Certified at the optimum (falsification + MILP): lower bound {fmt(cert.get('worst'))} {unit}, "
            f"upper bound {fmt(cert.get('bound'))} {unit}, gap {gap_text}, status {cert.get('status', '—')}"
            + (f"; at the upper bound, {margin}." if margin else "."))


def tune_lead(tune: TuneFiles, where: str = "") -> list[str]:
    """The headline sentences of a tune campaign (see the module docstring).

    Parameters
    ----------
    tune : TuneFiles
        See :func:`read_tune`.
    where : str, optional
        The set the worst case is taken over, in words (e.g. "the box set of Table 3 test16").

    Returns
    -------
    list of str
    """
    s, u = tune.summary, tune.unit
    paths = [str(p) for p in s.get("parameters") or tune.box]
    limit = as_float(s.get("limit"))
    objective = "peak |Δf|" if s.get("objective", "peak") == "peak" and u == "Hz" else str(s.get("objective"))
    over = f" over {where}" if where else ""
    best, ref = s.get("best"), s.get("reference")
    if best is None:
        return [f"No evaluated point is stable and meets the constraints ({search_outcome(s.get('search', {}))})."]
    bound = as_float(best.get("bound"))
    if s.get("limited_objective"):
        cert = "a lower bound" if bound is None else f"MILP upper bound {fmt(bound)} {u}"
        found = "falsified worst" if s["limited_objective"] == "falsified" else "simulated worst"
    else:
        cert = (f"certified bound {fmt(bound)} {u}" if bound is not None and not math.isclose(
            bound, float(best["worst"]), rel_tol=1e-4) else "exact (certified bound = value)")
        found = "worst"
    out = [f"Minimised: {minimised_text(s)}.",
           f"Optimum: {tuning_text(best, paths)}: {found} {objective}{over} {fmt(best['worst'])} {u}, {cert}; "
           f"{_margin(limit, best['worst'], u)}."]
    if certified := certificate_text(s, u):
        out.append(certified)
    if ref is not None:
        text = (f"{fmt(ref['worst'])} {u}, {_margin(limit, ref['worst'], u)}" if ref.get("stable")
                else "an unstable loop")
        out.append(f"The spec's own (the paper's) tuning {tuning_text(ref, paths)}: {text}.")
    out.append(_position_sentence(best, tune.box, paths))
    out.append(f"Search: {len(tune.points)} points evaluated; differential evolution "
               f"{search_outcome(s.get('search', {}))}.")
    beyond = over_limit(tune, "best")
    if beyond and limit is not None:
        parts = ", ".join(f"{q.removeprefix('Table 3 ')} of {case} {fmt(v)} {u}" for q, case, v in beyond)
        out.append(f"Outside the tuned set the optimum exceeds the {fmt(limit)} {u} limit: {parts}.")
    return out
