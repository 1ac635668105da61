"""Self-contained HTML reports of finished campaign folders.

Works only from the files a campaign wrote (see :mod:`reports.campaign` for
the contract); it imports none of the packages that compute them.
"""

from ._paths import UnsafePathError, safe_child, safe_name
from .campaign import CampaignData, ReportInputError, load_campaign
from .html import REPORT_NAME, render_report

__all__ = [
    "render_report",
    "REPORT_NAME",
    "load_campaign",
    "CampaignData",
    "ReportInputError",
    "safe_child",
    "safe_name",
    "UnsafePathError",
]
