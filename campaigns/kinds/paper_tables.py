"""The paper's table functions: name → ``module:function``, imported lazily, and the task of one table."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module

from .paper import TableOutput
from ..spec.settings import PaperSettings

__all__ = ["PAPER_TABLES", "PAPER_TABLE_NAMES", "PAPER_TABLE_PARTS", "CampaignError", "PaperTask", "TableParts",
           "paper_table", "run_paper_table", "table_parts"]


class CampaignError(ValueError):
    """A campaign name or table is invalid or unavailable (``name=value: what``)."""


PAPER_TABLES: dict[str, str] = {
    "table1": "campaigns.kinds.paper:table1",
    "table2": "campaigns.kinds.paper:table2",
    "table3": "campaigns.kinds.table3:table3",
    "table4": "campaigns.kinds.paper:table4",
    "lab": "campaigns.kinds.paper:lab",
}
"""Table name → ``module:function`` taking PaperSettings and returning TableOutput (imported lazily)."""

PAPER_TABLE_NAMES = tuple(PAPER_TABLES)
"""Tables a ``kind = \"paper\"`` campaign may list."""

PAPER_TABLE_PARTS: dict[str, str] = {"table3": "campaigns.kinds.table3:TABLE3_PARTS"}
"""Tables computed in parts, one task each: name → ``module:attribute`` of a :class:`TableParts`."""


@dataclass(frozen=True, slots=True)
class TableParts:
    """A table computed as several tasks (so progress and workers see each part).

    Attributes
    ----------
    names : tuple of str
        The parts, in table order (each a task id suffix and a resume unit).
    run : callable
        ``run(settings, name) -> TableOutput`` of one part.
    merge : callable
        ``merge(outputs) -> TableOutput``: the parts (in ``names`` order) joined into the
        table the table function returns.
    """

    names: tuple[str, ...]
    run: Callable[[PaperSettings, str], TableOutput]
    merge: Callable[[list[TableOutput]], TableOutput]


def table_parts(name: str) -> TableParts | None:
    """The parts of table ``name``, or None when it is one task."""
    if name not in PAPER_TABLE_PARTS:
        return None
    module, attr = PAPER_TABLE_PARTS[name].split(":")
    return getattr(import_module(module), attr)


def paper_table(name: str) -> Callable[[PaperSettings], TableOutput]:
    """The table function of ``name`` (imported on first use)."""
    if name not in PAPER_TABLES:
        raise CampaignError(f"table={name!r}: not one of {', '.join(PAPER_TABLES)}")
    module, func = PAPER_TABLES[name].split(":")
    try:
        return getattr(import_module(module), func)
    except (ImportError, AttributeError) as exc:
        raise CampaignError(f"table={name!r}: {PAPER_TABLES[name]} is not available ({exc})") from None


@dataclass(frozen=True, slots=True)
class PaperTask:
    """One paper table to compute: the executor's unit of work for ``kind = "paper"``."""

    table: str
    settings: PaperSettings
    part: str | None = None
    """One of the table's :class:`TableParts` names; None: the whole table."""

    @property
    def id(self) -> str:
        return self.table if self.part is None else f"{self.table}-{self.part}"


def run_paper_table(task: PaperTask) -> tuple[str, TableOutput]:
    """Compute one paper table, or one part of it (runs on a worker); returns (task id, output)."""
    if task.part is None:
        return task.id, paper_table(task.table)(task.settings)
    return task.id, table_parts(task.table).run(task.settings, task.part)
