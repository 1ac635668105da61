"""Campaigns: the paper's tables, stress tests and the ``wc-campaign`` runner."""

from .paper import PAPER_SETTINGS, PaperSettings, TableOutput
from .reference import Tolerance, compare, paper_tables, paper_value
from .registry import PAPER_CAMPAIGNS, CampaignError, run_paper_campaign

__all__ = ["PAPER_SETTINGS", "PaperSettings", "TableOutput", "Tolerance", "compare", "paper_tables",
           "paper_value", "PAPER_CAMPAIGNS", "CampaignError", "run_paper_campaign"]
