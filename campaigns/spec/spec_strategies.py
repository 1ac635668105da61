"""Hypothesis strategies of ``wc-campaign`` spec documents, valid and deliberately broken.

Built from the spec code's own constants (kinds, tables, metrics, sets, keys), so the
strategies cannot drift from the schema they exercise:

=============================  ======================================================================
strategy                       draws
=============================  ======================================================================
:func:`campaign_specs`         valid spec documents (TOML-shaped dicts)
:func:`broken_campaign_specs`  spec files with one deliberate defect (:class:`BrokenSpec`)
:func:`spec_toml`              (a function) TOML text of a document, independent of ``to_toml``
=============================  ======================================================================

This module imports hypothesis (the ``test`` extra); :mod:`campaigns` itself does not.
"""

from __future__ import annotations

import math
import string
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

from hypothesis import assume
from hypothesis import strategies as st
from hypothesis.strategies import SearchStrategy

from controllers import CONTROLLER_TYPES, PLANT_TYPES, plant_type
from worstcase.strategies import LFC_RANGES, argument_error, check_choice  # the same argument errors as the loop strategies

from .campaign_spec import OutputSpec, StressSpec
from .kind_table import KIND_SPECS
from .paper_kind import PAPER_TABLE_NAMES
from .loop_spec import LoopSpec
from .settings import PaperSettings
from .sources import SOURCE_TYPES, WORSTCASE_SETS
from .spec_files import campaign_keys, top_keys
from .values import MIN_MAGNITUDE

__all__ = ["SPEC_DEFECTS", "BrokenSpec", "broken_campaign_specs", "campaign_specs", "spec_toml"]


_NAME_CHARS = string.ascii_letters + string.digits + "_"
_names = st.text(_NAME_CHARS, min_size=1, max_size=12)
_texts = st.text(st.characters(blacklist_categories=("Cs",)), max_size=30)
_LFC_METRICS = plant_type("lfc").metrics
_PAPER_TABLES = PAPER_TABLE_NAMES
_WC_SETS = WORSTCASE_SETS



def spec_floats(lo: float, hi: float) -> SearchStrategy[float]:
    """Floats in [lo, hi] as a spec may hold them: 0 or of magnitude >= MIN_MAGNITUDE (no subnormals)."""
    return st.floats(lo, hi).map(lambda x: 0.0 if abs(x) < MIN_MAGNITUDE else x)


def _on(k: int, dt: float) -> float:
    return round(k * dt, 12)


@st.composite
def _loop_table(draw, dt_choices=(0.01, 0.005, 0.002, 0.001)) -> dict:
    dt = draw(st.sampled_from(dt_choices))
    horizon = _on(draw(st.integers(200, 3000)), dt) if dt >= 0.005 else _on(draw(st.integers(1000, 5000)), dt)
    return {"dt": dt, "delay": _on(draw(st.integers(0, 5)), dt), "horizon": horizon,
            "settling_band": draw(st.sampled_from((0.02, 0.05, 0.1)))}


@st.composite
def _controllers(draw) -> list[dict]:
    out = [{"name": "Integral", "type": "integral", "K_i": draw(spec_floats(0.01, 1.0))}]
    if draw(st.booleans()):
        out.append({"name": "DOBC", "type": "dobc", "base": "Integral", "q_order": draw(st.integers(3, 5)),
                    "q_lambda": draw(spec_floats(0.005, 0.1))})
    return out


@st.composite
def _worstcase_source(draw, loop: dict) -> dict:
    horizon = loop["horizon"]
    tau = _on(draw(st.integers(1, 5)), 0.1)  # a multiple of every dt drawn; horizon >= 1 s
    lead = draw(st.integers(0, min(2, math.floor(horizon / tau + 1e-9) - 1)))
    t0 = _on(lead, tau)
    n = draw(st.integers(1, math.floor(horizon / tau + 1e-9) - lead))
    src = {"name": "worst", "type": "worstcase", "set": draw(st.sampled_from(_WC_SETS)), "tau": tau, "t0": t0,
           "set_horizon": _on(lead + n, tau)}
    if draw(st.booleans()):
        src["budget"] = f"test{draw(st.integers(1, 16))}"
    else:
        d_pv, d_l = draw(spec_floats(0.0, 0.5)), draw(spec_floats(0.0, 0.5))
        src |= {"zeta_l_pv": 1 - d_pv, "zeta_u_pv": 1 + d_pv, "zeta_l_load": 1 - d_l, "zeta_u_load": 1 + d_l}
    if src["set"] == "ramp":
        src["ramp_pv"] = draw(spec_floats(0.0, 1.0))
    if src["set"] == "tv":
        src["tv_load"] = draw(spec_floats(0.0, 1.0))
    if draw(st.booleans()):
        src["scale"] = draw(spec_floats(0.1, 3.0))
    return src


@st.composite
def _step_source(draw, loop: dict) -> dict:
    # t_step < 1 s <= loop.horizon
    src = {"name": "steps", "type": "steps", "t_step": _on(draw(st.integers(0, 9)), 0.1)}
    for key in draw(st.lists(st.sampled_from(("dP_pv", "dP_L")), min_size=1, max_size=2, unique=True)):
        src[key] = draw(spec_floats(-0.2, 0.2))
    return src


@st.composite
def _noise_source(draw, loop: dict) -> dict:
    return {"name": "noise", "type": "noise", "input": "dP_L", "power": draw(spec_floats(0.0, 1e-6)),
            "sample_time": _on(draw(st.integers(1, 5)), loop["dt"]), "seed": draw(st.integers(0, 2**31 - 1)),
            "replicates": draw(st.integers(1, 3)), "t_step": 0.5, "dP_L": 0.1}


@st.composite
def _sweep_doc(draw, kind: str) -> dict:
    loop = draw(_loop_table())
    ctrls = draw(_controllers())
    doc: dict = {
        "campaign": {"name": draw(_names), "kind": kind, "description": draw(_texts),
                     "seed": draw(st.integers(0, 2**31 - 1))},
        "plant": {"preset": plant_type("lfc").default_preset},
        "loop": loop,
        "controllers": ctrls,
    }
    for key in draw(st.lists(st.sampled_from(tuple(LFC_RANGES)), max_size=2, unique=True)):
        lo, hi = LFC_RANGES[key]
        doc["plant"][key] = draw(spec_floats(lo, hi))
    makers = {"steps": _step_source, "noise": _noise_source, "worstcase": _worstcase_source}
    chosen = draw(st.lists(st.sampled_from(tuple(makers)), min_size=1, max_size=3, unique=True))
    if kind == "stress" and "worstcase" not in chosen:
        chosen.append("worstcase")
    doc["sources"] = [draw(makers[m](loop)) for m in chosen]
    grid: dict = {}
    if draw(st.booleans()):
        grid["plant"] = {"H": draw(st.lists(spec_floats(0.5, 10.0), min_size=1, max_size=3, unique=True))}
    if draw(st.booleans()):
        grid["loop"] = {"delay": sorted({_on(k, loop["dt"]) for k in draw(st.lists(st.integers(0, 5), min_size=1,
                                                                                    max_size=3))})}
    if len(ctrls) > 1 and draw(st.booleans()):
        grid["controllers"] = {"DOBC": {"q_lambda": draw(st.lists(spec_floats(0.005, 0.1), min_size=1, max_size=3,
                                                                  unique=True))}}
    if grid:
        doc["grid"] = grid
    if draw(st.booleans()):
        doc["metrics"] = {"names": draw(st.lists(st.sampled_from(_LFC_METRICS), min_size=1, unique=True))}
    if draw(st.booleans()):
        doc["output"] = {"chunk_size": draw(st.integers(1, 64)), "traces": draw(st.booleans()),
                         "trace_every": draw(st.sampled_from((0.01, 0.05, 0.1)))}
    if kind == "stress":
        doc["stress"] = {"limit": draw(spec_floats(0.05, 5.0))}
    return doc


@st.composite
def _paper_doc(draw) -> dict:
    doc: dict = {"campaign": {"name": draw(_names), "kind": "paper", "description": draw(_texts),
                              "tables": draw(st.lists(st.sampled_from(_PAPER_TABLES), min_size=1, unique=True))}}
    settings: dict = {}
    if draw(st.booleans()):
        settings["K_i"] = draw(spec_floats(0.05, 1.0))
    if draw(st.booleans()):
        settings["lfc"] = {"H": draw(spec_floats(0.5, 10.0))}
    if draw(st.booleans()):
        doc["campaign"]["seed"] = draw(st.integers(0, 2**31 - 1))
    doc["settings"] = settings
    return doc


_SPEC_KINDS = tuple(k for k in KIND_SPECS if k in ("sweep", "stress", "paper"))
# The kinds whose documents these strategies build; a tune spec's validity depends on the
# stability of its probed loops, which a random document cannot promise (tests/test_tune.py).


def campaign_specs(kinds: Sequence[str] = _SPEC_KINDS) -> SearchStrategy[dict]:
    """Valid ``wc-campaign`` spec documents: TOML-shaped dicts (see :mod:`campaigns.spec`).

    LFC sweeps and stress campaigns with integral and DOBC controllers, step, noise and
    worst-case sources, small grids over ``plant.H``, ``loop.delay`` and the DOBC λ, and paper
    campaigns with a subset of the tables and a few settings overrides. :func:`spec_toml`
    writes one as TOML text.

    Parameters
    ----------
    kinds : sequence of {"sweep", "stress", "paper"}
        Campaign kinds to draw.

    Returns
    -------
    SearchStrategy[dict]
    """
    kinds = tuple(kinds)
    if not kinds:
        raise argument_error("campaign_specs", "kinds=() is empty")
    for k in kinds:
        check_choice("campaign_specs", "kinds", k, _SPEC_KINDS)
    options = [(_paper_doc() if k == "paper" else _sweep_doc(k)) for k in kinds]
    return st.one_of(options)


@dataclass(frozen=True, slots=True)
class BrokenSpec:
    """A campaign spec file with one deliberate defect.

    Attributes
    ----------
    text : bytes
        The file's content (usually UTF-8 TOML; the ``non_utf8`` defect is not).
    defect : str
        One of :data:`SPEC_DEFECTS`.
    detail : str
        What exactly was broken, e.g. ``"loop.dt=-0.01"``: quote it in assertion messages.
    key : str or None
        The last component of the offending key when the defect is about one key (a valid
        error message should name it), else None.
    """

    text: bytes
    defect: str
    detail: str
    key: str | None = None


def _leaves(doc: dict, prefix: tuple = ()) -> list[tuple[tuple, object]]:
    """(path, value) of every scalar leaf; list indices are path items too."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc)
    for k, v in items:
        if isinstance(v, (dict, list)) and v and (isinstance(v, dict) or isinstance(v[0], dict)):
            out += _leaves(v, prefix + (k,))
        else:
            out.append((prefix + (k,), v))
    return out


def _get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


def _set(doc, path, value) -> None:
    _get(doc, path[:-1])[path[-1]] = value


def _copy(doc):
    if isinstance(doc, dict):
        return {k: _copy(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_copy(v) for v in doc]
    return doc


def _dotted(doc: dict, path: tuple) -> str:
    parts, node = [], doc
    for p in path:
        if isinstance(p, int):
            name = node[p].get("name") if isinstance(node[p], dict) else None
            parts.append(str(name) if name is not None else f"[{p}]")
        else:
            parts.append(str(p))
        node = node[p]
    return ".".join(parts)


_POSITIVE_KEYS = {"dt", "horizon", "K_i", "q_lambda", "H", "D", "R", "T_g", "T_d", "limit", "trace_every",
                  "tau", "set_horizon", "sample_time"}
_REQUIRED = (("campaign", "name"), ("campaign", "kind"))


def _mutations(doc: dict) -> list[str]:
    """Defects that apply to this document."""
    kind = doc["campaign"]["kind"]
    out = ["unknown_key", "wrong_type", "bad_choice", "missing_required", "bad_name", "toml_syntax",
           "non_utf8", "duplicate_key", "wrong_kind_table", "negative_seed"]
    if kind != "paper":
        out += ["non_finite", "non_positive", "delay_below_dt", "short_horizon", "unknown_base", "duplicate_name",
                "low_q_order", "bad_grid_path", "bad_grid_value", "empty_grid_axis", "bad_budget"]
    if kind == "stress":
        out += ["stress_without_limit"]
    return out


SPEC_DEFECTS: tuple[str, ...] = (
    "unknown_key", "wrong_type", "bad_choice", "missing_required", "bad_name", "toml_syntax", "non_utf8",
    "duplicate_key", "wrong_kind_table", "negative_seed", "non_finite", "non_positive", "delay_below_dt",
    "short_horizon", "unknown_base", "duplicate_name", "low_q_order", "bad_grid_path", "bad_grid_value",
    "empty_grid_axis", "bad_budget", "stress_without_limit",
)
"""Defects of :func:`broken_campaign_specs`; each makes a spec invalid under the documented
schema of :mod:`campaigns.spec` (unknown keys, wrong types, impossible values, broken files)."""

def _typo(key: str, valid) -> str:
    """A misspelling of a real key (two letters swapped, else one dropped, else an 'x' added) that is no key."""
    candidates = [key[:i] + key[i + 1] + key[i] + key[i + 2:] for i in range(len(key) - 1) if key[i] != key[i + 1]]
    candidates += [key[:i] + key[i + 1:] for i in range(1, len(key))] + [key + "x"]
    return next(c for c in candidates if c not in valid and c.strip("_") == c)


def _valid_keys() -> set[str]:
    """Every key name the spec knows: tables, campaign keys, loop/output/stress keys, controller keys, sources."""
    keys = set(top_keys()) | set(campaign_keys()) | set(LoopSpec.KEYS) | set(OutputSpec.KEYS) | set(StressSpec.KEYS)
    keys |= {k for r in CONTROLLER_TYPES.values() for k in r.keys} | {"name", "type"}
    keys |= {k for c in SOURCE_TYPES.values() for k in c.KEYS} | {f.name for f in fields(PaperSettings)}
    keys |= {f.name for r in PLANT_TYPES.values() for f in fields(r.parameters)}
    return keys


@st.composite
def _broken(draw, doc: dict, defect: str) -> BrokenSpec:
    doc = _copy(doc)
    kind = doc["campaign"]["kind"]
    key: str | None = None
    text: str | None = None
    if defect == "unknown_key":
        tables = [k for k, v in doc.items() if isinstance(v, dict)]
        table = draw(st.sampled_from(tables))
        if draw(st.booleans()):
            typo = _typo(table, _valid_keys())
            doc[typo] = doc.pop(table)
            key, detail = typo, f"table [{table}] renamed [{typo}]"
        else:
            inner = [k for k, v in doc[table].items() if not isinstance(v, dict)] or ["name"]
            k = draw(st.sampled_from(inner))
            typo = _typo(k, _valid_keys())
            if table == "plant":  # plant keys are parameter names: a typo is an unknown parameter
                typo = "Hx"
            doc[table][typo] = doc[table].get(k, 1.0)
            key, detail = typo, f"{table}.{typo} added"
    elif defect == "wrong_type":
        numeric = [(p, v) for p, v in _leaves(doc)
                   if isinstance(v, (int, float)) and not isinstance(v, bool) and p[-1] != "description"]
        if not numeric:
            numeric = [(("campaign", "name"), doc["campaign"]["name"])]
        path, _ = draw(st.sampled_from(numeric))
        if path == ("campaign", "name"):
            bad = draw(st.sampled_from([3, True, [1], {"a": 1}]))
        else:
            bad = draw(st.sampled_from(["abc", True, [1.0, 2.0], {"a": 1}]))
        _set(doc, path, bad)
        key, detail = str(path[-1]), f"{_dotted(doc, path)}={bad!r}"
    elif defect == "bad_choice":
        options = [(("campaign", "kind"), "swep")]
        if kind != "paper":
            options += [(("plant", "preset"), "APPENDIX_B_LFC"), (("controllers", 0, "type"), "integrall")]
            options += [(("sources", i, "type"), "stepz") for i in range(len(doc["sources"]))]
            options += [(("sources", i, "set"), "boxx") for i, s in enumerate(doc["sources"]) if "set" in s]
            options += [(("sources", i, "budget"), "test17") for i, s in enumerate(doc["sources"]) if "budget" in s]
            if "metrics" in doc:
                options += [(("metrics", "names"), ["ISEE"])]
        else:
            options += [(("campaign", "tables"), ["table5"])]
        path, bad = draw(st.sampled_from(options))
        _set(doc, path, bad)
        key, detail = str(path[-1]), f"{'.'.join(map(str, path))}={bad!r}"
    elif defect == "missing_required":
        options = list(_REQUIRED)
        if kind != "paper":
            options += [("plant",), ("controllers", 0, "type"), ("controllers", 0, "name"), ("controllers", 0, "K_i")]
            if len(doc["controllers"]) > 1:
                options += [("controllers", 1, "base"), ("controllers", 1, "q_order")]
        else:
            options += [("campaign", "tables")]
        path = draw(st.sampled_from(options))
        del _get(doc, path[:-1])[path[-1]]
        key, detail = str(path[-1]), f"{'.'.join(map(str, path))} removed"
    elif defect == "bad_name":
        bad = draw(st.sampled_from(["", "has space", "semi;colon", "-dash", "ünïcode"]))
        doc["campaign"]["name"] = bad
        key, detail = "name", f"campaign.name={bad!r}"
    elif defect == "toml_syntax":
        base = spec_toml(doc)
        lines = base.splitlines()
        where = draw(st.integers(0, len(lines)))
        junk = draw(st.sampled_from(["[[[", "key = ", "x = \"unterminated", "= 1", "[campaign", "a = [1, 2",
                                     "t = 1979-13-45"]))
        text = "\n".join(lines[:where] + [junk] + lines[where:]) + "\n"
        detail = f"line {where + 1}: {junk!r}"
    elif defect == "non_utf8":
        raw = spec_toml(doc).encode() + b"# \xff\xfe not utf-8\n"
        return BrokenSpec(raw, defect, "bytes 0xff 0xfe in a comment")
    elif defect == "duplicate_key":
        text = spec_toml(doc) + "\n[campaign]\nname = \"again\"\n"
        detail = "[campaign] twice"
    elif defect == "wrong_kind_table":
        if kind == "paper":
            doc["loop"] = {"dt": 0.01}
            key, detail = "loop", "[loop] in a paper campaign"
        else:
            doc["settings"] = {"K_i": 0.2}
            key, detail = "settings", f"[settings] in a {kind} campaign"
    elif defect == "negative_seed":
        bad = draw(st.sampled_from([-1, -2023, 1.5]))
        doc["campaign"]["seed"] = bad
        key, detail = "seed", f"campaign.seed={bad!r}"
    elif defect in ("non_finite", "non_positive"):
        paths = [p for p, v in _leaves(doc) if p[-1] in _POSITIVE_KEYS and p[0] != "grid"
                 and isinstance(v, (int, float)) and not isinstance(v, bool)]
        path = draw(st.sampled_from(paths))
        bad = (draw(st.sampled_from([math.nan, math.inf, -math.inf])) if defect == "non_finite"
               else draw(st.sampled_from([0.0, -1.0, -1e-3])))
        _set(doc, path, bad)
        key, detail = str(path[-1]), f"{_dotted(doc, path)}={bad!r}"
    elif defect == "delay_below_dt":
        doc["loop"]["delay"] = doc["loop"]["dt"] * 0.5
        key, detail = "delay", f"loop.delay={doc['loop']['delay']!r} with dt={doc['loop']['dt']!r}"
    elif defect == "short_horizon":
        doc["loop"]["horizon"] = doc["loop"]["dt"] * draw(st.integers(1, 9))
        key, detail = "horizon", f"loop.horizon={doc['loop']['horizon']!r} < 10 dt"
    elif defect == "unknown_base":
        doc["controllers"].append({"name": "DOBC2", "type": "dobc", "base": "Integrall", "q_order": 3,
                                   "q_lambda": 0.01})
        key, detail = "base", "controllers.DOBC2.base='Integrall'"
    elif defect == "duplicate_name":
        doc["controllers"].append(dict(doc["controllers"][0]))
        key, detail = "name", f"two controllers named {doc['controllers'][0]['name']!r}"
    elif defect == "low_q_order":
        bad = draw(st.sampled_from([1, 2, 0, -3]))
        doc["controllers"].append({"name": "DOBCx", "type": "dobc", "base": "Integral", "q_order": bad,
                                   "q_lambda": 0.01})
        key, detail = "q_order", f"controllers.DOBCx.q_order={bad!r} (< relative degree 3)"
    elif defect == "bad_grid_path":
        path = draw(st.sampled_from(["plant.Hx", "loop.dtt", "foo.bar", "controllers.Nope.K_i",
                                     "controllers.Integral.q_lambda", "sources.nope.tau"]))
        head, _, tail = path.partition(".")
        doc.setdefault("grid", {}).setdefault(head, {})
        node = doc["grid"][head]
        parts = tail.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = [1.0]
        key, detail = parts[-1], f"grid.{path} = [1.0]"
    elif defect == "bad_grid_value":
        path, bad = draw(st.sampled_from([(("plant", "H"), [-1.0]), (("plant", "D"), [0.0]),
                                          (("loop", "dt"), [-0.01]), (("controllers", "Integral", "K_i"), [-0.2]),
                                          (("plant", "H"), ["one"]), (("plant", "H"), 2.0)]))
        node = doc.setdefault("grid", {})
        for p in path[:-1]:
            node = node.setdefault(p, {})
        node[path[-1]] = bad
        key, detail = path[-1], f"grid.{'.'.join(path)} = {bad!r}"
    elif defect == "empty_grid_axis":
        doc.setdefault("grid", {}).setdefault("plant", {})["H"] = []
        key, detail = "H", "grid.plant.H = []"
    elif defect == "bad_budget":
        d = draw(spec_floats(0.01, 0.5))
        doc["sources"].append({"name": "worst_bad", "type": "worstcase", "set": "box", "zeta_l_pv": 1 + d,
                               "zeta_u_pv": 1 + 2 * d, "zeta_l_load": 1.0, "zeta_u_load": 1.1, "tau": 0.1,
                               "t0": 1.0, "set_horizon": 2.0})
        key, detail = "zeta_l_pv", f"sources.worst_bad.zeta_l_pv={1 + d!r} > 1"
    elif defect == "stress_without_limit":
        doc.pop("stress", None)
        if draw(st.booleans()):
            doc["stress"] = {}
            doc["stress"]["limit"] = draw(st.sampled_from([0.0, -0.5]))
            key, detail = "limit", f"stress.limit={doc['stress']['limit']!r}"
        else:
            doc["sources"] = [s for s in doc["sources"] if s["type"] != "worstcase"] or [
                {"name": "steps", "type": "steps", "t_step": 1.0, "dP_L": 0.1}]
            detail = "stress campaign without a worstcase source"
    else:  # pragma: no cover - SPEC_DEFECTS and this function are kept in step by a test
        raise AssertionError(defect)
    if text is None:
        text = spec_toml(doc)
    return BrokenSpec(text.encode("utf-8"), defect, detail, key)


def broken_campaign_specs(defects: Sequence[str] = SPEC_DEFECTS,
                          kinds: Sequence[str] = _SPEC_KINDS) -> SearchStrategy[BrokenSpec]:
    """Spec files with exactly one deliberate defect, built from a valid :func:`campaign_specs` draw.

    Every draw must be rejected by ``wc-campaign validate FILE`` with exit status 2 and one
    line ``wc-campaign: error: ...`` on stderr (no traceback). Defects that do not apply to
    a drawn document's kind (e.g. a delay off the dt grid in a paper campaign) are not drawn
    for it.

    Parameters
    ----------
    defects : sequence of str
        Subset of :data:`SPEC_DEFECTS`.
    kinds : sequence of str
        Campaign kinds of the underlying valid document.

    Returns
    -------
    SearchStrategy[BrokenSpec]
    """
    defects = tuple(defects)
    for d in defects:
        check_choice("broken_campaign_specs", "defects", d, SPEC_DEFECTS)
    if not defects:
        raise argument_error("broken_campaign_specs", "defects=() is empty")

    @st.composite
    def draw_broken(draw) -> BrokenSpec:
        doc = draw(campaign_specs(kinds))
        usable = [d for d in _mutations(doc) if d in defects]
        if not usable:
            # e.g. only sweep defects requested but a paper document drawn
            assume(False)
        return draw(_broken(doc, draw(st.sampled_from(usable))))

    return draw_broken()


# --------------------------------------------------------------------------- TOML writer


def _toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(k: str) -> str:
    return k if k and all(c in _NAME_CHARS + "-" for c in k) else _toml_str(k)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"spec_toml: value={v!r} has no TOML form")


def spec_toml(doc: Mapping[str, object]) -> str:
    """Write a spec document as TOML text (independent of :func:`campaigns.spec.to_toml`).

    Tables become ``[table]`` headers, lists of tables ``[[array]]`` entries, nested tables
    dotted headers; other values are inline (NaN and ±inf as TOML's ``nan``, ``inf``).
    """
    lines: list[str] = []

    def is_aot(v: object) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    def table(prefix: str, t: Mapping[str, object]) -> None:
        plain = [(k, v) for k, v in t.items() if not isinstance(v, dict) and not is_aot(v)]
        for k, v in plain:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in t.items():
            name = f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k)
            if isinstance(v, dict):
                lines.append("")
                lines.append(f"[{name}]")
                table(name, v)
            elif is_aot(v):
                for entry in v:
                    lines.append("")
                    lines.append(f"[[{name}]]")
                    table(name, entry)

    table("", doc)
    return "\n".join(lines).lstrip("\n") + "\n"
