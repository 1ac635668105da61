"""The shipped paper campaigns and what each one runs."""

from __future__ import annotations

from typing import Callable

from . import paper
from .paper import PaperSettings, TableOutput

__all__ = ["PAPER_CAMPAIGNS", "run_paper_campaign", "CampaignError"]


class CampaignError(ValueError):
    """A campaign name or setting is invalid."""


PAPER_CAMPAIGNS: dict[str, tuple[str, tuple[Callable[[PaperSettings], TableOutput], ...]]] = {
    "table1": ("Table 1: gain, phase and cut-off of Q(s)=1/(λs+1)⁴", (paper.table1,)),
    "table2": ("Table 2: AVR step responses of the literature PID sets and DOBC (Cases A, B)", (paper.table2,)),
    "table4": ("Table 4: LFC Integral vs DOBC, worst step (B), delay (C), load noise (D)", (paper.table4,)),
    "lab": ("Laboratory case: identified plant, Integral vs DOBC peak ratio and recovery", (paper.lab,)),
}
PAPER_CAMPAIGNS["paper"] = ("Every table of the paper and the lab case",
                            tuple(f for _, fs in list(PAPER_CAMPAIGNS.values()) for f in fs))


def run_paper_campaign(name: str, settings: PaperSettings, progress: Callable[[str], None] | None = None) -> TableOutput:
    """Run one shipped campaign's table functions and merge their outputs."""
    if name not in PAPER_CAMPAIGNS:
        raise CampaignError(f"campaign={name!r} is not one of {sorted(PAPER_CAMPAIGNS)}")
    out = TableOutput()
    for fn in PAPER_CAMPAIGNS[name][1]:
        if progress:
            progress(fn.__name__)
        out.extend(fn(settings))
    return out
