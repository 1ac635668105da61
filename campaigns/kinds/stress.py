"""The handler of ``kind = "stress"``: a sweep whose worst-case rows carry the robustness margin.

Its spec half is :class:`campaigns.spec.sweep_kind.StressKindSpec`; the margin is
:mod:`campaigns.kinds.margins`.
"""

from __future__ import annotations

from .kind import register_kind
from .margins import margins_table
from .sweep import SweepKind

__all__ = ["StressKind"]


class StressKind(SweepKind):
    """A sweep whose worst-case rows also carry the robustness margin (``margins.csv``)."""

    name = "stress"

    def extra_tables(self, spec, results):
        return {"margins.csv": margins_table(results, spec)}


register_kind(StressKind())
