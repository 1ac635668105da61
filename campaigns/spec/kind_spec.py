"""The spec side of a campaign kind: the tables it reads and how they parse, check and print.

A kind has two halves. This one (:class:`KindSpec`, one per kind, registered by the spec
modules) turns a kind's TOML tables into a frozen :class:`~campaigns.spec.CampaignSpec`,
cross-checks it and writes it back; :mod:`campaigns.kinds` holds the other half, the handler
that plans, computes and writes the results. The spec therefore validates every kind without
importing any kind's computation.
"""

from __future__ import annotations

from typing import Any, ClassVar

from plants.registry import Registry

from .values import SpecError, choice

__all__ = ["KIND_SPECS", "KindSpec", "kind_spec", "register_kind_spec"]


class KindSpec:
    """Base of the kinds' spec halves: ``parse`` a kind's tables, ``check`` the frozen spec, ``to_dict`` it."""

    name: ClassVar[str] = ""
    tables: ClassVar[tuple[str, ...]] = ()
    """Top-level tables besides ``[campaign]`` that the kind reads."""
    campaign_keys: ClassVar[tuple[str, ...]] = ("name", "description", "kind", "seed")
    description: ClassVar[str] = ""

    def parse(self, raw: dict, common: dict[str, Any], camp: dict, base_dir: str):
        """The :class:`~campaigns.spec.CampaignSpec` of a TOML document (``common``: name, kind, description, origin)."""
        raise NotImplementedError

    def check(self, spec) -> None:
        """Cross-check a frozen spec of this kind (called by ``CampaignSpec.__post_init__``)."""
        raise NotImplementedError

    def to_dict(self, spec, out: dict[str, Any]) -> None:
        """Add the kind's tables of ``spec`` to the TOML-shaped dict ``out``."""
        raise NotImplementedError

    def refuse_tables(self, raw: dict) -> None:
        """Refuse a table that another kind reads and this one does not (one line naming it)."""
        known = {t for k in KIND_SPECS.values() for t in k.tables}
        for key in sorted(set(raw) - {"campaign"} - set(self.tables)):
            if key in known:
                raise SpecError(f"is not used by kind={self.name!r}", key=key, value="...")


KIND_SPECS: Registry[KindSpec] = Registry("campaign kind", ValueError)
"""Kind name → its :class:`KindSpec`, in registration order (complete once :mod:`campaigns.spec` is imported)."""


def register_kind_spec(record: KindSpec) -> KindSpec:
    """Add a kind's spec half; a name can be registered once."""
    return KIND_SPECS.register(record.name, record)


def kind_spec(kind: str) -> KindSpec:
    """The spec half of ``kind`` (a SpecError naming ``campaign.kind`` otherwise)."""
    return KIND_SPECS[choice("campaign.kind", kind, KIND_SPECS.names())]
