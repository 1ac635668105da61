"""The table of every kind's spec half (``kind =`` is one of its names): the kind modules, imported once."""

from __future__ import annotations

# Each registers its kinds; the order of these lines is the order of KIND_SPECS.
from . import sweep_kind  # noqa: F401,I001  (sweep, stress)
from . import paper_kind  # noqa: F401
from . import tune_kind  # noqa: F401
from .kind_spec import KIND_SPECS, kind_spec

__all__ = ["KIND_SPECS", "kind_spec"]
