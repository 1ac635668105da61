"""Which shipped campaigns need ANDES (the optional ``andes`` extra), for the tests that run every list entry."""

from __future__ import annotations

import importlib.util
import tomllib

import pytest

from campaigns.spec.spec_files import shipped_specs

__all__ = ["ANDES_EXAMPLES", "ANDES_MARKS", "ANDES_MISSING", "ANDES_SKIP_REASON", "shipped_params"]

ANDES_EXAMPLES = tuple(sorted(
    name for name, path in shipped_specs().items()
    if str(tomllib.loads(path.read_text(encoding="utf-8")).get("plant", {}).get("model", "")).startswith(
        "examples.andes_grid:")))
"""Shipped campaigns whose model is ``examples.andes_grid`` (ANDES, GPL-3.0, an optional install)."""

ANDES_MISSING = importlib.util.find_spec("andes") is None
"""True when ANDES is not importable here (CI without the andes extra)."""

ANDES_SKIP_REASON = "ANDES is not installed (pip install 'wc-dobc[andes]'); its examples exit 2 with that hint"

ANDES_MARKS = (pytest.mark.skipif(ANDES_MISSING, reason=ANDES_SKIP_REASON),
               pytest.mark.filterwarnings("ignore:::andes"))
"""Marks of a test that runs ANDES: skipped without it; ANDES's own deprecation warnings are not this project's."""


def shipped_params(names) -> list:
    """``names`` as pytest parameters, the ANDES examples among them with :data:`ANDES_MARKS`."""
    return [pytest.param(n, marks=ANDES_MARKS) if n in ANDES_EXAMPLES else n for n in names]
