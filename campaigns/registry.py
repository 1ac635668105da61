"""The shipped campaigns (``campaigns/specs/*.toml``) and the paper's table functions."""

from __future__ import annotations

import tomllib
from collections.abc import Callable

from .kinds import PaperKind, kind_handler
from .kinds.paper import TableOutput
from .kinds.paper_tables import PAPER_TABLES, CampaignError, PaperTask, paper_table, run_paper_table
from .spec.settings import PaperSettings
from .spec.spec_files import resolve_spec, shipped_specs
from .threads import blas_threads_pinned

__all__ = [
    "PAPER_TABLES",
    "CampaignError",
    "PaperTask",
    "paper_table",
    "run_paper_campaign",
    "run_paper_table",
    "shipped_campaigns",
]


def shipped_campaigns() -> dict[str, str]:
    """Shipped campaign name → one-line description (read without running anything)."""
    out = {}
    for name, path in shipped_specs().items():
        try:
            desc = tomllib.loads(path.read_text(encoding="utf-8")).get("campaign", {}).get("description", "")
        except (OSError, tomllib.TOMLDecodeError) as exc:
            desc = f"(unreadable: {exc})"
        out[name] = " ".join(str(desc).split())
    return out


@blas_threads_pinned()
def run_paper_campaign(name: str, settings: PaperSettings | None = None,
                       progress: Callable[[str], None] | None = None) -> TableOutput:
    """Run a shipped paper campaign's tables in this process and merge their outputs.

    Parameters
    ----------
    name : str
        A shipped campaign of ``kind = "paper"`` (``table1`` … ``table4``, ``lab``, ``paper``).
    settings : PaperSettings, optional
        Overrides the spec's settings.
    progress : callable, optional
        Called with each table name before it runs.

    BLAS runs :data:`~campaigns.threads.BLAS_THREADS` threads meanwhile, as in ``wc-campaign run``,
    so the numbers are the same bits as the CLI's.
    """
    spec = resolve_spec(name)
    if not isinstance(kind_handler(spec.kind), PaperKind):
        raise CampaignError(f"campaign={name!r}: kind={spec.kind!r}, not a paper campaign")
    out = TableOutput()
    for table in spec.tables:
        if progress:
            progress(table)
        out.extend(paper_table(table)(settings or spec.settings))
    return out
