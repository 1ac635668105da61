"""Report sections: their blocks, the builder that plans their figures, and the table of section makers.

A section maker is ``make(builder) -> Section | None`` (None: the folder holds nothing for
it). Each registers itself with :func:`register_section` at a position; :mod:`reports.html`
assembles every registered maker in position order. A campaign kind's section is a module
that registers one (:mod:`reports.tune`); nothing here knows any kind.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pandas as pd
from markupsafe import Markup

from plants.registry import Registry

from .campaign import CampaignData
from .robustness import worst_disturbances

__all__ = ["SECTIONS", "Block", "PendingFigure", "Progress", "ReportSection", "Section", "SectionBuilder",
           "draw_figures", "make_section", "register_section", "registered_sections", "text_block"]

Progress = Callable[[int, int], None]
"""Progress callback ``progress(done, total)``: figures drawn and to draw, the protocol of
:func:`campaigns.runner.run_campaign`'s ``progress`` (a figure is the unit: one costs 0.1–1 s)."""


@dataclass(frozen=True, slots=True)
class Block:
    """One piece of a section: ``kind`` is ``table``, ``figure`` or ``text``.

    Attributes
    ----------
    kind : str
        Which template macro renders it.
    value : Any
        A :class:`~reports.tables.Table`, SVG :class:`~markupsafe.Markup`
        or text.
    caption : str
        Figure caption (figures only).
    """

    kind: str
    value: Any
    caption: str = ""


@dataclass(frozen=True, slots=True)
class Section:
    """A report section with an anchor id, a title and its blocks."""

    id: str
    title: str
    blocks: tuple[Block, ...]
    collapsed: bool = False


@dataclass(frozen=True, slots=True)
class PendingFigure:
    """A figure planned while the sections are built and drawn after them (:func:`draw_figures`), so that
    progress knows how many there are."""

    plot: Callable[..., str | None]
    args: tuple
    kwargs: dict[str, Any]

    def draw(self) -> str | None:
        return self.plot(*self.args, **self.kwargs)


@dataclass(slots=True)
class SectionBuilder:
    """Mutable state while sections are built: figure ids, used traces, disturbances by worst case."""

    data: CampaignData
    max_rows: int
    worst_scenarios: int
    used: set[str] = field(default_factory=set)
    count: int = 0
    _disturbances: dict | None = None

    def figure(self, plot: Callable[..., str | None], *args: Any, caption: str, **kwargs: Any) -> Block:
        """Plan ``plot(*args, key, **kwargs)`` with a fresh key; :func:`draw_figures` draws it
        and leaves the block out if it drew nothing."""
        self.count += 1
        return Block("figure", PendingFigure(plot, (*args, f"fig{self.count}"), kwargs), caption)

    def disturbance(self, test: str, controller: str, wset: str) -> tuple[list[float], dict[str, list[float]]] | None:
        """One worst case's disturbance, see :func:`reports.robustness.worst_disturbances` (grouped once)."""
        if self._disturbances is None:
            self._disturbances = worst_disturbances(self.data.trajectories)
        return self._disturbances.get((str(test), str(controller), str(wset)))

    def traces(self, pattern: str) -> Iterator[tuple[str, str, pd.DataFrame]]:
        """Traces whose stem fully matches ``pattern``, marked as used.

        Yields ``(stem, group, frame)`` where ``group`` is the pattern's
        first group (e.g. the case letter), or ``""``.
        """
        for stem, frame in self.data.traces.items():
            if (match := re.fullmatch(pattern, stem)) is not None:
                self.used.add(stem)
                yield stem, match.group(1) or "", frame


def text_block(text: str) -> Block:
    """A paragraph of text."""
    return Block("text", text)


def make_section(sid: str, title: str, blocks: list[Block | None], collapsed: bool = False) -> Section | None:
    """A section of the blocks that are not None; None when none is left (the report leaves it out)."""
    kept = tuple(b for b in blocks if b is not None)
    return Section(sid, title, kept, collapsed) if kept else None


@dataclass(frozen=True, slots=True)
class ReportSection:
    """A registered section maker.

    Attributes
    ----------
    name : str
        Registry name (the section's anchor id, by convention).
    make : callable
        ``make(builder: SectionBuilder) -> Section | None``.
    position : float
        Where it stands in the report: makers run, and their sections appear, in increasing position.
    """

    name: str
    make: Callable[[SectionBuilder], Section | None]
    position: float


SECTIONS: Registry[ReportSection] = Registry("report section", ValueError)
"""Section name → :class:`ReportSection`, in registration order (complete once :mod:`reports` is imported)."""


def register_section(name: str, make: Callable[[SectionBuilder], Section | None], position: float) -> ReportSection:
    """Add a section maker at ``position`` (see :data:`SECTIONS`); a name can be registered once."""
    return SECTIONS.register(name, ReportSection(name, make, float(position)))


def registered_sections() -> list[ReportSection]:
    """The registered makers in report order (position; registration order among equal positions)."""
    return sorted(SECTIONS.values(), key=lambda r: r.position)


def draw_figures(sections: list[Section], progress: Progress | None) -> list[Section]:
    """Draw every planned figure in report order, calling ``progress`` after each; blocks that drew
    nothing are left out, and so are sections left without a block."""
    total = sum(isinstance(block.value, PendingFigure) for s in sections for block in s.blocks)
    done = 0
    if progress is not None:
        progress(done, total)
    out = []
    for section in sections:
        blocks = []
        for block in section.blocks:
            if isinstance(block.value, PendingFigure):
                svg = block.value.draw()
                done += 1
                if progress is not None:
                    progress(done, total)
                if svg is None:
                    continue
                block = Block("figure", Markup(svg), block.caption)
            blocks.append(block)
        if blocks:
            out.append(Section(section.id, section.title, tuple(blocks), section.collapsed))
    return out
