"""``[campaign]``, ``[output]`` and ``[stress]``: the validated campaign as one frozen object.

Which tables a campaign uses and how they are cross-checked is its kind's business
(:mod:`campaigns.kinds`); this module holds the objects.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

from .kind_spec import KIND_SPECS
from .values import boolean, choice, integer, label, positive, string
from .controller_spec import ControllerSpec
from .grid import GridSpec
from .loop_spec import LoopSpec
from .plant_spec import PlantSpec
from .settings import PaperSettings
from .sources import Source
from .tune_spec import TuneSpec

__all__ = ["CampaignSpec", "OutputSpec", "StressSpec"]


@dataclass(frozen=True, slots=True)
class OutputSpec:
    """What the run writes.

    Attributes
    ----------
    chunk_size : int
        Rows per task; a chunk file is written when its task finishes (resume granularity).
        Any size >= 1: a chunk holds at most the rows there are (the size guard counts those).
    traces : bool
        Write ``traces/<scenario>.csv`` (time, output and, for worst cases, the inputs).
    trace_every : float
        Trace sample spacing [s] (keeps trace files small).
    """

    chunk_size: int = 32
    traces: bool = False
    trace_every: float = 0.01

    KEYS: ClassVar[tuple[str, ...]] = ("chunk_size", "traces", "trace_every")

    def __post_init__(self) -> None:
        integer("chunk_size", self.chunk_size, 1)
        boolean("traces", self.traces)
        object.__setattr__(self, "trace_every", positive("trace_every", self.trace_every))


@dataclass(frozen=True, slots=True)
class StressSpec:
    """Robustness margin of worst-case rows (``kind = "stress"``).

    Attributes
    ----------
    limit : float
        Frequency limit [Hz]: the margin is the largest deviation scale k of the set for which
        the worst |Δf| stays ≤ limit.
    """

    limit: float = 0.5

    KEYS: ClassVar[tuple[str, ...]] = ("limit",)

    def __post_init__(self) -> None:
        object.__setattr__(self, "limit", positive("limit", self.limit))


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    """A validated campaign.

    Attributes
    ----------
    name, description, kind : str
        Identity; ``kind`` names a kind of :data:`campaigns.spec.KIND_SPECS`.
    seed : int
        Campaign seed: noise seeds derive from it (``paper``: it is ``settings.noise_seed``).
    plant, loop : PlantSpec, LoopSpec or None
        Sweep/stress only.
    controllers : tuple of ControllerSpec
        Sweep/stress only; one results row per scenario and controller.
    sources : tuple of Source
        Sweep/stress only.
    grid : GridSpec
        Parameter grid (sweep/stress).
    metrics : tuple of str
        Metrics of step and noise rows (default: all of :data:`METRICS` for the plant kind).
    output : OutputSpec
        Chunking and traces.
    stress : StressSpec or None
        Margin limit (kind = "stress").
    tables : tuple of str
        Paper tables to run (kind = "paper").
    settings : PaperSettings or None
        The paper settings (kind = "paper").
    tune : TuneSpec or None
        Tuned parameters, objective and constraints (kind = "tune").
    origin : str
        Where the spec came from (file path or shipped name); not part of its identity.
    """

    name: str
    kind: str
    description: str = ""
    seed: int = 0
    plant: PlantSpec | None = None
    loop: LoopSpec | None = None
    controllers: tuple[ControllerSpec, ...] = ()
    sources: tuple[Source, ...] = ()
    grid: GridSpec = GridSpec()
    metrics: tuple[str, ...] = ()
    output: OutputSpec = OutputSpec()
    stress: StressSpec | None = None
    tables: tuple[str, ...] = ()
    settings: PaperSettings | None = None
    tune: TuneSpec | None = None
    origin: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        label("campaign.name", self.name)
        choice("campaign.kind", self.kind, tuple(KIND_SPECS))
        string("campaign.description", self.description)
        integer("campaign.seed", self.seed, 0)
        KIND_SPECS[self.kind].check(self)

    # ---------------------------------------------------------------- helpers

    @property
    def resolved_metrics(self) -> tuple[str, ...]:
        """The metrics of step/noise rows: as given, or every metric of the plant kind."""
        return self.metrics

    def with_seed(self, seed: int) -> CampaignSpec:
        """A copy with another campaign seed (``paper``: also ``settings.noise_seed``)."""
        if self.settings is not None:
            return replace(self, seed=seed, settings=replace(self.settings, noise_seed=seed))
        return replace(self, seed=seed)

    def controller(self, name: str) -> ControllerSpec:
        return next(c for c in self.controllers if c.name == name)
