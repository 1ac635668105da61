"""Writing a resolved spec back: the TOML-shaped dict of ``wc-campaign show`` and its TOML text."""

from __future__ import annotations

import json
import math
import re
from typing import Any

from .campaign_spec import CampaignSpec
from .kind_table import kind_spec

__all__ = ["spec_to_dict", "to_toml"]


def spec_to_dict(spec: CampaignSpec) -> dict[str, Any]:
    """The resolved spec as a TOML-shaped dict (defaults filled in, None omitted).

    ``parse_spec(spec_to_dict(spec)) == spec`` for every valid spec.
    """
    camp: dict[str, Any] = {"name": spec.name, "kind": spec.kind, "description": spec.description, "seed": spec.seed}
    out: dict[str, Any] = {"campaign": camp}
    kind_spec(spec.kind).to_dict(spec, out)
    return out


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"to_toml: value={v!r} has no TOML form")


def to_toml(doc: dict[str, Any]) -> str:
    """Format a TOML-shaped dict (scalars, lists, tables, arrays of tables) as TOML text."""
    lines: list[str] = []

    def table(prefix: str, t: dict, header: str | None) -> None:
        scalars = {k: v for k, v in t.items() if not isinstance(v, dict) and not _is_aot(v)}
        if header is not None and (scalars or not t):
            lines.append(header)
        for k, v in scalars.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        if header is not None and (scalars or not t):
            lines.append("")
        for k, v in t.items():
            name = f"{prefix}{_toml_key(k)}"
            if isinstance(v, dict):
                table(f"{name}.", v, f"[{name}]")
            elif _is_aot(v):
                for entry in v:
                    table(f"{name}.", entry, f"[[{name}]]")

    table("", doc, None)
    return "\n".join(lines).rstrip() + "\n"


def _is_aot(v: object) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)
