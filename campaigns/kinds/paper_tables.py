"""The handler of ``kind = "paper"``: the paper's table functions (name → ``module:function``, imported lazily) as tasks.

Its spec half is :class:`campaigns.spec.paper_kind.PaperKindSpec`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module

import pandas as pd

from .costs import paper_estimate, paper_table_seconds
from ..spec.values import SpecError
from ..spec.paper_kind import PAPER_TABLE_NAMES
from ..spec.settings import PaperSettings
from ..store.outputs import write_table_outputs
from .kind import CampaignKind, KindPlan, register_kind
from .paper import SettingsError, TableOutput, check_loops
from .reference import COMPARISON_COLUMNS

__all__ = ["PAPER_TABLES", "PAPER_TABLE_NAMES", "PAPER_TABLE_PARTS", "CampaignError", "PaperKind", "PaperTask", "TableParts",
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
"""Table name → ``module:function`` taking PaperSettings and returning TableOutput (imported lazily).

Its names are the spec's :data:`~campaigns.spec.paper_kind.PAPER_TABLE_NAMES`, in that order
(``tests/test_kinds.py`` holds the two together)."""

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


class PaperKind(CampaignKind):
    """The paper's tables, each computed by its table function with :class:`PaperSettings`."""

    name = "paper"
    unit = "tasks"

    def plan(self, spec):
        for t in spec.tables:
            try:
                paper_table(t)  # fail before touching the folder when a table is unavailable
            except ValueError as exc:
                raise SpecError(str(exc), key="campaign.tables", value=t) from None
        try:
            check_loops(spec.settings, spec.tables)  # the loops each table builds first
        except SettingsError as exc:
            raise SpecError(exc.what, key=f"settings.{exc.name}", value=exc.value) from None
        tasks, seconds = [], {}
        for t in spec.tables:
            parts = table_parts(t)
            names = (None,) if parts is None else parts.names
            tasks += [PaperTask(t, spec.settings, part) for part in names]
            seconds |= {task.id: paper_table_seconds(spec.settings, t) / len(names) for task in tasks[-len(names):]}
        return KindPlan(tuple(tasks), {t.id: 1 for t in tasks}, len(tasks), seconds=seconds)

    @property
    def task(self):
        return run_paper_table

    def store(self, store, result, plan):
        name, table = result
        store.write_blob(name, table)
        return 1

    def result_seconds(self, result, plan, weight):
        return plan.seconds[result[0]], plan.seconds[result[0]]

    def finish(self, spec, plan, store):
        merged = TableOutput()
        for t in spec.tables:
            parts = table_parts(t)
            if parts is None:
                merged.extend(store.read_blob(t))
            else:
                merged.extend(parts.merge([store.read_blob(PaperTask(t, spec.settings, n).id) for n in parts.names]))
        comparison = pd.DataFrame(merged.comparison, columns=COMPARISON_COLUMNS) if merged.comparison else None
        write_table_outputs(store.folder, merged.results, comparison, merged.traces, merged.extra)
        files = ["results.csv"] + (["paper_comparison.csv"] if merged.comparison else [])
        files += [f"traces/{n}.csv" for n in merged.traces] + [f"{n}.csv" for n in merged.extra]
        return tuple(files)

    def summary(self, spec, plan):
        return f"kind={self.name}, tables {', '.join(spec.tables)}"

    def manifest_parameters(self, spec):
        return spec.settings.as_dict()

    def estimate(self, spec, workers):
        return paper_estimate(spec, workers)


register_kind(PaperKind())
