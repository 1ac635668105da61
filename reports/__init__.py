"""Self-contained HTML reports of finished campaign folders, and their results as data.

Works only from the files a campaign wrote (see :mod:`reports.campaign` for
the contract); it imports none of the packages that compute them.
"""

from ._paths import UnsafePathError, safe_child, safe_name
from .campaign import CampaignData, ReportInputError, load_campaign
from .headline import Headline, build_headline
from .html import REPORT_NAME, render_report
from . import limits, paper, replay, stress, tune  # noqa: F401,E402  (each kind's section module registers its sections)
from .tidy import column_units, results_long, worstcase_document
from .units import UNIT_NOT_GIVEN

__all__ = [
    "render_report",
    "REPORT_NAME",
    "load_campaign",
    "CampaignData",
    "ReportInputError",
    "build_headline",
    "Headline",
    "results_long",
    "column_units",
    "worstcase_document",
    "safe_child",
    "safe_name",
    "UnsafePathError",
    "UNIT_NOT_GIVEN",
]
