"""The table of campaign-kind handlers (filled by :mod:`campaigns.kinds`, read by the spec objects)."""

from __future__ import annotations

from ._values import choice

__all__ = ["CAMPAIGN_KINDS", "kind_handler", "register_kind"]

CAMPAIGN_KINDS: dict[str, object] = {}
"""Kind name → handler (a :class:`campaigns.kinds.CampaignKind`), in registration order."""


def register_kind(handler):
    """Add a campaign kind handler; a name can be registered once."""
    if handler.name in CAMPAIGN_KINDS:
        raise ValueError(f"campaign kind={handler.name!r} is already registered")
    CAMPAIGN_KINDS[handler.name] = handler
    return handler


def kind_handler(kind: str):
    """The handler of ``kind`` (a SpecError naming ``campaign.kind`` otherwise)."""
    return CAMPAIGN_KINDS[choice("campaign.kind", kind, tuple(CAMPAIGN_KINDS))]
