"""What each campaign kind computes (sweep, stress, paper, tune) and what the kinds share."""

from . import tune  # noqa: F401  (registers itself)
from .sweep import CAMPAIGN_KINDS, PAPER_TABLE_NAMES, CampaignKind, KindPlan, PaperKind, StressKind, SweepKind, \
    kind_handler, register_kind

__all__ = ["CAMPAIGN_KINDS", "PAPER_TABLE_NAMES", "CampaignKind", "KindPlan", "PaperKind", "StressKind", "SweepKind",
           "kind_handler", "register_kind"]
