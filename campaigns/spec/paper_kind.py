"""The spec of ``kind = "paper"``: ``campaign.tables`` (names of the paper's tables) and ``[settings]``."""

from __future__ import annotations

import dataclasses
from dataclasses import fields
from typing import Any

from .values import SpecError, choice
from .campaign_spec import CampaignSpec
from .kind_spec import KindSpec, register_kind_spec
from .settings import PaperSettings, parse_settings

__all__ = ["PAPER_TABLE_NAMES", "PaperKindSpec"]

PAPER_TABLE_NAMES = ("table1", "table2", "table3", "table4", "lab")
"""Tables a ``kind = "paper"`` campaign may list (the paper kind computes each: :data:`campaigns.kinds.PAPER_TABLES`)."""


class PaperKindSpec(KindSpec):
    """The paper's tables, each computed by its table function with :class:`PaperSettings`."""

    name = "paper"
    tables = ("settings",)
    campaign_keys = KindSpec.campaign_keys + ("tables",)
    description = "the paper's tables (campaign.tables) with [settings] overrides of PaperSettings"

    def parse(self, raw, common, camp, base_dir):
        self.refuse_tables(raw)
        tables = camp.get("tables")
        if not isinstance(tables, list) or not all(isinstance(t, str) for t in tables):
            raise SpecError("kind='paper' needs a list of table names", key="campaign.tables", value=tables)
        settings = parse_settings(raw.get("settings"), camp.get("seed"))
        return CampaignSpec(**common, seed=settings.noise_seed, tables=tuple(tables), settings=settings)

    def check(self, spec):
        for key in ("plant", "loop", "stress"):
            if getattr(spec, key) is not None:
                raise SpecError("is not used by kind='paper'", key=key, value="{...}")
        for key in ("controllers", "sources", "metrics"):
            if getattr(spec, key):
                raise SpecError("is not used by kind='paper'", key=key, value="[...]")
        if spec.grid.paths:
            raise SpecError("is not used by kind='paper' (use [settings])", key="grid", value=list(spec.grid.paths))
        if not spec.tables:
            raise SpecError("kind='paper' needs at least one table", key="campaign.tables", value=[])
        for t in spec.tables:
            choice("campaign.tables", t, PAPER_TABLE_NAMES)
        if len(set(spec.tables)) != len(spec.tables):
            raise SpecError("lists a table twice", key="campaign.tables", value=list(spec.tables))
        if not isinstance(spec.settings, PaperSettings):
            raise SpecError("kind='paper' needs PaperSettings", key="settings", value=spec.settings)
        if spec.seed != spec.settings.noise_seed:
            raise SpecError(f"must equal settings.noise_seed={spec.settings.noise_seed!r} for kind='paper'",
                            key="campaign.seed", value=spec.seed)

    def to_dict(self, spec, out):
        out["campaign"]["tables"] = list(spec.tables)
        settings: dict[str, Any] = {}
        for f in fields(PaperSettings):
            v = getattr(spec.settings, f.name)
            settings[f.name] = dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
        out["settings"] = settings


register_kind_spec(PaperKindSpec())
