"""What each campaign kind computes (sweep, stress, paper, tune) and what the kinds share."""

# Each kind module registers its handler; the order of these lines is the order of CAMPAIGN_KINDS.
from .kind import CAMPAIGN_KINDS, CampaignKind, KindPlan, kind_handler, register_kind
from .sweep import SweepKind  # noqa: I001
from .stress import StressKind
from .paper_tables import PAPER_TABLES, PaperKind
from .tune import TuneKind

__all__ = ["CAMPAIGN_KINDS", "PAPER_TABLES", "CampaignKind", "KindPlan", "PaperKind", "StressKind", "SweepKind",
           "TuneKind", "kind_handler", "register_kind"]
