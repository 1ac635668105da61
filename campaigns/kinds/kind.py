"""The campaign-kind handlers: what a kind plans, computes and writes, and the table of them.

The runner and the CLI look a spec's kind up in :data:`CAMPAIGN_KINDS` and call its
handler; neither compares kind strings. A handler

* plans the work as picklable tasks with weights (:meth:`CampaignKind.plan`);
* names the function a worker runs per task (:attr:`~CampaignKind.task`) and stores each
  result (:meth:`~CampaignKind.store`);
* writes the final files (:meth:`~CampaignKind.finish`);
* estimates memory and time from the spec alone (:meth:`~CampaignKind.estimate`, which the
  size guard of :mod:`campaigns.sizing` asks).

Reading, checking and writing back a kind's tables is the spec half of the kind
(:class:`campaigns.spec.KindSpec`). A new kind is one :class:`~campaigns.spec.KindSpec`
subclass registered in :mod:`campaigns.spec`, and one :class:`CampaignKind` subclass
registered here with :func:`register_kind`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from plants.registry import Registry

from ..spec.values import choice
from ..spec.campaign_spec import CampaignSpec

if TYPE_CHECKING:
    from .costs import SizeEstimate

__all__ = ["CAMPAIGN_KINDS", "CampaignKind", "KindPlan", "kind_handler", "register_kind"]


@dataclass(frozen=True, slots=True)
class KindPlan:
    """The work of one run: tasks (each with an ``id``), their weights and the total.

    Attributes
    ----------
    tasks : tuple
        Picklable tasks for :attr:`CampaignKind.task`.
    weights : dict of str to int
        Task id → units of progress (rows or tasks).
    total : int
        Sum of the weights.
    detail : object
        What :meth:`CampaignKind.finish` needs (e.g. the scenario :class:`~campaigns.kinds.scenarios.Plan`).
    seconds : dict of str to float
        Task id → expected compute time [s] (:mod:`campaigns.sizing`), which the ETA weighs
        finished work by; empty: every unit of weight costs the same.
    """

    tasks: tuple
    weights: dict[str, int]
    total: int
    detail: object = None
    seconds: dict[str, float] = dataclasses.field(default_factory=dict)


class CampaignKind:
    """Base of the kind handlers (see the module docstring)."""

    name: ClassVar[str] = ""
    """The kind's name: the same as its spec half's (:data:`campaigns.spec.KIND_SPECS`)."""
    unit: ClassVar[str] = "rows"

    def plan(self, spec: CampaignSpec) -> KindPlan:
        raise NotImplementedError

    @property
    def task(self) -> Callable:
        raise NotImplementedError

    def store(self, store, result, plan: KindPlan) -> int:
        """Write one task's result; returns its weight."""
        raise NotImplementedError

    def result_seconds(self, result, plan: KindPlan, weight: int) -> tuple[float, float]:
        """Expected compute time [s] of one finished task: as planned, and of what it computed.

        The ETA weighs work by these (:mod:`campaigns.progress`); work a task skipped leaves
        the total instead of counting as work done fast. Default: the task's weight for both.
        """
        return float(weight), float(weight)

    def execute(self, executor, work: list, plan: KindPlan, store, done: set[str], record: Callable) -> None:
        """Compute the pending ``work`` through ``executor``; ``record(result)`` stores each result.

        The default runs every planned task once; an adaptive kind (``tune``) decides its
        tasks as results arrive.
        """
        for result in executor.map_unordered(self.task, work):
            record(result)

    def stale(self, done: set[str], plan: KindPlan) -> set[str]:
        """Finished chunks in the folder that this plan does not contain (refused by ``--resume``)."""
        return done - set(plan.weights)

    def finish(self, spec: CampaignSpec, plan: KindPlan, store) -> tuple[str, ...]:
        raise NotImplementedError

    def summary(self, spec: CampaignSpec, plan: KindPlan) -> str:
        """The ``validate`` line after ``ok:``."""
        raise NotImplementedError

    def manifest_parameters(self, spec: CampaignSpec) -> dict | None:
        """The manifest's ``parameters``; None: the flattened resolved spec."""
        return None

    def estimate(self, spec: CampaignSpec, workers: int) -> SizeEstimate:
        """Memory and time of a run on ``workers`` workers, from the spec (never expanding it)."""
        raise NotImplementedError


CAMPAIGN_KINDS: Registry[CampaignKind] = Registry("campaign kind", ValueError)
"""Kind name → handler, in registration order (complete once :mod:`campaigns.kinds` is imported)."""


def register_kind(handler: CampaignKind) -> CampaignKind:
    """Add a campaign kind handler; a name can be registered once."""
    return CAMPAIGN_KINDS.register(handler.name, handler)


def kind_handler(kind: str) -> CampaignKind:
    """The handler of ``kind`` (a SpecError naming ``campaign.kind`` otherwise)."""
    return CAMPAIGN_KINDS[choice("campaign.kind", kind, CAMPAIGN_KINDS.names())]
