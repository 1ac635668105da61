"""Which shipped campaigns need ANDES (the optional ``andes`` extra), for the tests that run every list entry."""

from __future__ import annotations

import importlib.util
import tomllib

from campaigns.spec_files import shipped_specs

__all__ = ["ANDES_EXAMPLES", "ANDES_MISSING", "ANDES_SKIP_REASON"]

ANDES_EXAMPLES = tuple(sorted(
    name for name, path in shipped_specs().items()
    if str(tomllib.loads(path.read_text(encoding="utf-8")).get("plant", {}).get("model", "")).startswith(
        "examples.andes_grid:")))
"""Shipped campaigns whose model is ``examples.andes_grid`` (ANDES, GPL-3.0, an optional install)."""

ANDES_MISSING = importlib.util.find_spec("andes") is None
"""True when ANDES is not importable here (CI without the andes extra)."""

ANDES_SKIP_REASON = "ANDES is not installed (pip install 'wc-dobc[andes]'); its examples exit 2 with that hint"
