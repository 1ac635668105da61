"""Campaign kinds as handlers: each owns its validation, planning, task and finish step.

The runner and the CLI look a spec's kind up in :data:`CAMPAIGN_KINDS` and call its
handler; neither compares kind strings. A handler

* parses its tables (:meth:`CampaignKind.parse`) and cross-checks the frozen spec
  (:meth:`~CampaignKind.check`);
* writes the spec back as a TOML-shaped dict (:meth:`~CampaignKind.to_dict`);
* plans the work as picklable tasks with weights (:meth:`~CampaignKind.plan`);
* names the function a worker runs per task (:attr:`~CampaignKind.task`) and stores each
  result (:meth:`~CampaignKind.store`);
* writes the final files (:meth:`~CampaignKind.finish`);
* estimates memory and time from the spec alone (:meth:`~CampaignKind.estimate`, the size
  guard of :mod:`campaigns.sizing`).

A new kind is one subclass and one :func:`register_kind` call.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import dataclasses

import pandas as pd

from controllers import ControllerError, FilterOrderError

from ._kind_registry import CAMPAIGN_KINDS, kind_handler, register_kind
from ._values import SpecError, array_of_tables, build, check_keys, choice, hint, on_dt_grid, table_of
from .campaign_spec import CampaignSpec, OutputSpec, StressSpec
from .controller_spec import parse_controller
from .grid import check_grid_path, parse_grid
from .limits_kind import check_limited
from .limits_spec import limits_dict
from .loop_spec import parse_loop
from .outputs import write_table_outputs
from .paper import SettingsError, TableOutput, check_loops
from .paper_tables import PAPER_TABLE_NAMES, PaperTask, paper_table, run_paper_table, table_parts
from .plant_spec import PLANT_PRESETS, PlantSpec, parse_plant
from .scenarios import CLOSED_LOOP_ROW, TIMING_COLUMNS, ChunkResult, Design, closed_loop, designs, plan, run_chunk
from .settings import PaperSettings, parse_settings
from .sizing import SECONDS_PER_ROW, SizeEstimate, item_seconds, paper_estimate, paper_table_seconds, sweep_estimate
from .sources import ZETAS, InputWorstCase, NoiseSource, Source, StepSource, WorstCaseSource, parse_source
from .store import StoreError, order_columns
from .stress import margins_table
from .user_models import load_plant_model

__all__ = ["CAMPAIGN_KINDS", "PAPER_TABLE_NAMES", "CampaignKind", "KindPlan", "PaperKind", "StressKind", "SweepKind",
           "kind_handler", "register_kind"]

_SWEEP_TABLES = ("plant", "loop", "controllers", "sources", "grid", "metrics", "output")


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
        What :meth:`CampaignKind.finish` needs (e.g. the scenario :class:`~campaigns.scenarios.Plan`).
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
    unit: ClassVar[str] = "rows"
    tables: ClassVar[tuple[str, ...]] = ()
    """Top-level tables besides ``[campaign]`` that the kind reads."""
    campaign_keys: ClassVar[tuple[str, ...]] = ("name", "description", "kind", "seed")
    description: ClassVar[str] = ""

    def parse(self, raw: dict, common: dict[str, Any], camp: dict, base_dir: str) -> CampaignSpec:
        raise NotImplementedError

    def check(self, spec: CampaignSpec) -> None:
        raise NotImplementedError

    def to_dict(self, spec: CampaignSpec, out: dict[str, Any]) -> None:
        raise NotImplementedError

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

    def refuse_tables(self, raw: dict) -> None:
        known = {t for h in CAMPAIGN_KINDS.values() for t in h.tables}
        for key in sorted(set(raw) - {"campaign"} - set(self.tables)):
            if key in known:
                raise SpecError(f"is not used by kind={self.name!r}", key=key, value="...")


# --------------------------------------------------------------------------- paper

class PaperKind(CampaignKind):
    """The paper's tables, each computed by its table function with :class:`PaperSettings`."""

    name = "paper"
    unit = "tasks"
    tables = ("settings",)
    campaign_keys = CampaignKind.campaign_keys + ("tables",)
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
        write_table_outputs(store.folder, merged.results, merged.comparison, merged.traces, merged.extra)
        files = ["results.csv"] + (["paper_comparison.csv"] if merged.comparison else [])
        files += [f"traces/{n}.csv" for n in merged.traces] + [f"{n}.csv" for n in merged.extra]
        return tuple(files)

    def summary(self, spec, plan):
        return f"kind={self.name}, tables {', '.join(spec.tables)}"

    def manifest_parameters(self, spec):
        return spec.settings.as_dict()

    def estimate(self, spec, workers):
        return paper_estimate(spec, workers)


# --------------------------------------------------------------------------- sweep

def _parse_metrics(raw: dict | None) -> tuple[str, ...]:
    t = table_of("metrics", raw if raw is not None else {})
    check_keys(t, ("names",), "metrics.")
    names = t.get("names", [])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise SpecError("must be a list of metric names", key="metrics.names", value=names)
    if len(set(names)) != len(names):
        raise SpecError("lists a metric twice", key="metrics.names", value=names)
    return tuple(names)


def _parse_simple(cls, raw: dict | None, key: str):
    t = table_of(key, raw if raw is not None else {})
    check_keys(t, cls.KEYS, f"{key}.")
    return build(cls, t, key)


def _plain(obj) -> dict[str, Any]:
    return {f.name: getattr(obj, f.name) for f in fields(obj) if getattr(obj, f.name) is not None}


class SweepKind(CampaignKind):
    """A grid of scenarios (plant × loop × sources × controllers), one results row each."""

    name = "sweep"
    tables = _SWEEP_TABLES
    description = "a grid of step, noise and worst-case scenarios over plant, loop, controller and source keys"

    def parse(self, raw, common, camp, base_dir):
        self.refuse_tables(raw)
        if "tables" in camp:
            raise SpecError(f"is only used by kind='paper', not kind={self.name!r}", key="campaign.tables",
                            value=camp["tables"])
        if "plant" not in raw:
            raise SpecError("is required: [plant] with preset = one of " + ", ".join(PLANT_PRESETS)
                            + " or model = 'module:function'", key="plant", value=None)
        plant = parse_plant(raw["plant"], base_dir)
        ptype = plant.plant_type()
        stress = _parse_simple(StressSpec, raw.get("stress"), "stress") if "stress" in raw else None
        return CampaignSpec(
            **common,
            output=_parse_simple(OutputSpec, raw.get("output"), "output"),
            seed=camp.get("seed", 0),
            plant=plant,
            loop=parse_loop(raw.get("loop"), {"dt": ptype.dt, "horizon": ptype.horizon}),
            controllers=tuple(parse_controller(i, t) for i, t in enumerate(array_of_tables(raw, "controllers"))),
            sources=tuple(parse_source(i, t, ptype.inputs) for i, t in enumerate(array_of_tables(raw, "sources"))),
            grid=parse_grid(raw.get("grid")),
            metrics=_parse_metrics(raw.get("metrics")),
            stress=stress,
            **self.parse_extra(raw),
        )

    def parse_extra(self, raw: dict) -> dict[str, Any]:
        """More :class:`CampaignSpec` fields read from the kind's own tables (none for a sweep)."""
        return {}

    def check(self, spec):
        if spec.tables:
            raise SpecError(f"is only used by kind='paper', not kind={spec.kind!r}", key="campaign.tables",
                            value=list(spec.tables))
        if spec.settings is not None:
            raise SpecError(f"is only used by kind='paper', not kind={spec.kind!r}", key="settings", value="{...}")
        if not isinstance(spec.plant, PlantSpec):
            raise SpecError("is required", key="plant", value=None)
        if spec.loop is None:
            raise SpecError("is required", key="loop", value=None)
        ptype = spec.plant.plant_type()
        self._check_controllers(spec, ptype)
        self._check_sources(spec, ptype)
        for m in spec.metrics:
            choice("metrics.names", m, ptype.metrics)
        if not spec.metrics:
            # Resolved explicitly, so `show` and the spec hash name every metric computed.
            object.__setattr__(spec, "metrics", ptype.metrics)
        self.check_stress(spec)
        check_limited(spec)
        if spec.plant.model is not None:
            _check_model_loops(spec)
        else:
            for design in designs({c.name: c for c in spec.controllers}):
                # Built once here so that validate refuses what a worker would fail on (K_i = 1e30).
                closed_loop(spec.plant, spec.loop.dt, spec.loop.delay, design)
        for path, values in spec.grid.cartesian + tuple(a for g in spec.grid.zipped for a in g):
            check_grid_path(spec, path, list(values))

    def check_stress(self, spec):
        if spec.stress is not None:
            raise SpecError("is only used by kind='stress'", key="stress", value="{...}")

    @staticmethod
    def _check_controllers(spec, ptype):
        if not spec.controllers and not ptype.closed:
            raise SpecError("needs at least one [[controllers]] entry", key="controllers", value=[])
        if spec.controllers and ptype.closed:
            raise SpecError("the model is a closed loop (no control input u): it takes no [[controllers]]",
                            key=f"controllers.{spec.controllers[0].name}", value=spec.controllers[0].type)
        names = [c.name for c in spec.controllers]
        for c in spec.controllers:
            key = f"controllers.{c.name}"
            if names.count(c.name) > 1:
                raise SpecError("is used by two controllers", key=f"{key}.name", value=c.name)
            if not c.wraps:
                if c.type not in ptype.base_types:
                    raise SpecError(f"the {ptype.name} loop takes a {' or '.join(ptype.base_types)} base controller",
                                    key=f"{key}.type", value=c.type)
                continue
            if c.base not in names:
                raise SpecError(f"must name another controller; {hint(c.base, names)}", key=f"{key}.base",
                                value=c.base)
            if spec.controllers[names.index(c.base)].wraps:
                raise SpecError(f"must be a base controller, not a {spec.controllers[names.index(c.base)].type}",
                                key=f"{key}.base", value=c.base)
            if c.structure is not None:
                if not ptype.structures:
                    raise SpecError(f"is not used by the {ptype.name} loop", key=f"{key}.structure",
                                    value=c.structure)
                choice(f"{key}.structure", c.structure, ptype.structures)
            try:
                ptype.dobc(spec.plant.params(), c.q_order, c.q_lambda)
            except FilterOrderError as exc:
                raise SpecError(str(exc), key=f"{key}.q_order", value=c.q_order) from None
            except ControllerError as exc:
                raise SpecError(str(exc), key=f"{key}.base", value=c.base) from None

    @staticmethod
    def _check_sources(spec, ptype):
        if not spec.sources:
            raise SpecError("needs at least one [[sources]] entry", key="sources", value=[])
        snames = [s.name for s in spec.sources]
        inputs = ptype.inputs
        for s in spec.sources:
            key = f"sources.{s.name}"
            if snames.count(s.name) > 1:
                raise SpecError("is used by two sources", key=f"{key}.name", value=s.name)
            for inp, _ in getattr(s, "amplitudes", ()):
                if inp not in inputs:
                    raise SpecError(f"is not an input of the {ptype.name} loop; {hint(inp, inputs)}",
                                    key=f"{key}.{inp}", value=dict(s.amplitudes)[inp])
            if isinstance(s, NoiseSource):
                if s.input not in inputs:
                    raise SpecError(f"is not an input of the {ptype.name} loop; {hint(s.input, inputs)}",
                                    key=f"{key}.input", value=s.input)
                on_dt_grid(f"{key}.sample_time", s.sample_time, spec.loop.dt)
            if isinstance(s, WorstCaseSource):
                if not {"dP_pv", "dP_L"} <= set(inputs) or ptype.output != "df":
                    raise SpecError(f"worst-case sources need PV and load inputs and a df output; the {ptype.name} "
                                    f"loop has inputs {', '.join(inputs)}", key=f"{key}.type", value=s.type)
                on_dt_grid(f"{key}.tau", s.tau, spec.loop.dt)
                if s.set_horizon > spec.loop.horizon:
                    raise SpecError(f"must be <= loop.horizon={spec.loop.horizon!r}", key=f"{key}.set_horizon",
                                    value=s.set_horizon)
            if isinstance(s, InputWorstCase):
                if s.input not in inputs:
                    raise SpecError(f"is not an input of the {ptype.name} loop; {hint(s.input, inputs)}",
                                    key=f"{key}.input", value=s.input)
                if s.output not in ptype.outputs:
                    raise SpecError(f"is not an output of the {ptype.name} loop; {hint(s.output, ptype.outputs)}",
                                    key=f"{key}.output", value=s.output)
                on_dt_grid(f"{key}.tau", s.tau, spec.loop.dt)
                if s.set_horizon > spec.loop.horizon:
                    raise SpecError(f"must be <= loop.horizon={spec.loop.horizon!r}", key=f"{key}.set_horizon",
                                    value=s.set_horizon)
            if isinstance(s, (StepSource, NoiseSource)) and s.t_step >= spec.loop.horizon:
                raise SpecError(f"must be < loop.horizon={spec.loop.horizon!r}", key=f"{key}.t_step", value=s.t_step)

    def to_dict(self, spec, out):
        out["plant"] = _plant_dict(spec.plant) | limits_dict(spec.plant)
        out["loop"] = _plain(spec.loop)
        if spec.controllers:
            out["controllers"] = [{"name": c.name, "type": c.type, **c.gains()} for c in spec.controllers]
        out["sources"] = [_source_dict(s) for s in spec.sources]
        if spec.grid.paths:
            grid: dict[str, Any] = {p: list(v) for p, v in spec.grid.cartesian}
            if spec.grid.zipped:
                grid["zip"] = [{p: list(v) for p, v in g} for g in spec.grid.zipped]
            out["grid"] = grid
        out["metrics"] = {"names": list(spec.resolved_metrics)}
        out["output"] = _plain(spec.output)
        if spec.stress is not None:
            out["stress"] = _plain(spec.stress)

    def plan(self, spec):
        p = plan(spec)  # validates every grid point before anything is written
        if spec.plant.model is not None:
            _refuse_all_unstable(p)
        return KindPlan(tuple(p.chunks), {c.id: len(c.items) for c in p.chunks}, p.n_rows, p,
                        {c.id: sum(map(item_seconds, c.items)) for c in p.chunks})

    @property
    def task(self):
        return run_chunk

    def store(self, store, result, plan):
        store.write_rows(result.chunk_id, result.rows, result.traces)
        return plan.weights[result.chunk_id]

    def result_seconds(self, result, plan, weight):
        if not isinstance(result, ChunkResult):
            return super().result_seconds(result, plan, weight)
        planned = plan.seconds[result.chunk_id]
        # A chunk is one closed loop; an unstable one is never simulated (run_chunk): its rows
        # cost their planning only.
        if any(r.get("stable") is False for r in result.rows):
            return planned, SECONDS_PER_ROW * len(result.rows)
        return planned, planned

    def finish(self, spec, plan, store):
        results = _results_table(plan.detail, store)
        store.write_table("results.csv", results)
        files = ["results.csv"]
        for name, frame in self.extra_tables(spec, results).items():
            store.write_table(name, frame)
            files.append(name)
        if spec.output.traces:
            files += _merge_traces(plan.detail, store)
        return tuple(files)

    def estimate(self, spec, workers):
        return sweep_estimate(spec, workers)

    def extra_tables(self, spec, results) -> dict:
        """Tables written beside ``results.csv`` (name → frame)."""
        return {}

    def summary(self, spec, plan):
        p = plan.detail
        n_ctrl = max(1, len(spec.controllers))
        return (f"kind={spec.kind}, {p.n_scenarios} scenarios x {n_ctrl} controllers = {p.n_rows} rows "
                f"in {len(p.chunks)} chunks")


class StressKind(SweepKind):
    """A sweep whose worst-case rows also carry the robustness margin (``margins.csv``)."""

    name = "stress"
    tables = _SWEEP_TABLES + ("stress",)
    description = "a sweep with worst-case sources whose rows carry the margin k* to [stress] limit (margins.csv)"

    def parse(self, raw, common, camp, base_dir):
        if "stress" not in raw:
            raw = {**raw, "stress": {}}
        return super().parse(raw, common, camp, base_dir)

    def check_stress(self, spec):
        if not isinstance(spec.stress, StressSpec):
            raise SpecError("kind='stress' needs a [stress] table (limit in Hz)", key="stress", value=None)
        if not any(isinstance(s, WorstCaseSource) for s in spec.sources):
            raise SpecError("kind='stress' needs a worstcase source", key="sources", value=[s.name for s in spec.sources])

    def extra_tables(self, spec, results):
        return {"margins.csv": margins_table(results, spec)}


def _plant_dict(plant: PlantSpec) -> dict[str, Any]:
    """``[plant]`` of a resolved spec: preset and overrides, or the model form."""
    if plant.model is None:
        return {"preset": plant.preset, **dict(plant.overrides)}
    out: dict[str, Any] = {"model": plant.model}
    if plant.nominal is not None:
        out["nominal"] = plant.nominal
    if plant.signals:
        out["signals"] = dict(plant.signals)
    if plant.parameters:
        out["parameters"] = dict(plant.parameters)
    if plant.files:
        out["files"] = dict(plant.files)
    return out


def _source_dict(s: Source) -> dict[str, Any]:
    d: dict[str, Any] = {"name": s.name, "type": s.type}
    for f in sorted(fields(s), key=lambda f: f.kw_only):  # a source's own keys first, the limits' search last
        if f.name in ("name", "amplitudes"):
            continue
        v = getattr(s, f.name)
        if v is not None:
            d[f.name] = v
    if isinstance(s, WorstCaseSource) and s.budget is not None:
        for k in ZETAS:  # implied by the budget; listing both would read as an override
            d.pop(k)
    d.update(dict(getattr(s, "amplitudes", ())))
    return d


def _check_model_loops(spec) -> None:
    """Build every controller's loop of a user model at the spec's nominal point: dt and delay.

    An unstable loop is a row (``stable = False``), as for a built-in plant; only a spec whose
    every loop is unstable is refused (:func:`_refuse_all_unstable`, when it is planned).
    """
    m = load_plant_model(spec.plant)
    dt = spec.loop.dt
    if not m.system.isctime(strict=True) and m.system.dt is not True and abs(m.system.dt - dt) > 1e-12 * dt:
        raise SpecError(f"is a discrete model with dt={m.system.dt!r}, not loop.dt={dt!r}", key="plant.model",
                        value=spec.plant.model)
    for design in designs({c.name: c for c in spec.controllers}) or [Design(CLOSED_LOOP_ROW, None)]:
        try:
            loop = closed_loop(spec.plant, dt, spec.loop.delay, design)
        except ControllerError as exc:
            raise SpecError(str(exc), key="plant.model", value=spec.plant.model) from None


def _refuse_all_unstable(p) -> None:
    """Refuse a user model's plan whose every closed loop is unstable: it would hold no result at all."""
    radii = []
    for chunk in p.chunks:
        loop = closed_loop(*chunk.items[0].loop_key)
        if loop.stable:
            return
        radii.append(float(loop.spectral_radius))
    spec = p.spec
    raise SpecError(f"every loop is unstable ({len(radii)} of {len(radii)}; smallest spectral radius="
                    f"{min(radii):.6g} at dt={spec.loop.dt!r}): no row would hold a result", key="plant.model",
                    value=spec.plant.model)


def _results_table(p, store):
    full = store.read_rows([c.id for c in p.chunks])
    planned = {it.id for it in p.items}
    got = full["item"].tolist() if "item" in full.columns else []
    if len(got) != len(set(got)) or set(got) != planned:
        dup = len(got) - len(set(got))
        raise StoreError(f"{store.target}: rows={len(got)}: expected {len(planned)} distinct rows, found {dup} "
                         f"duplicated and {len(planned - set(got))} missing; rerun with --force")
    full = full.sort_values("seq", kind="mergesort").reset_index(drop=True)
    return order_columns(full.drop(columns=[c for c in TIMING_COLUMNS if c in full.columns]), p.spec.grid.paths)


def _merge_traces(p, store) -> list[str]:
    by_scenario: dict[str, list] = {}
    for it in p.items:
        by_scenario.setdefault(it.scenario.id, []).append(it)
    files = []
    for sid, items in by_scenario.items():
        frames = [f for f in (store.item_trace(it.id) for it in items) if f is not None]
        if not frames:
            continue
        merged = frames[0][["t"]].copy()
        for f in frames:
            merged = pd.concat([merged, f.drop(columns="t")], axis=1)
        store.write_table(f"traces/{sid}.csv", merged)
        files.append(f"traces/{sid}.csv")
    return files


register_kind(SweepKind())
register_kind(StressKind())
register_kind(PaperKind())

# Kinds in their own modules register on import; importing them here, after every name they use
# from this module exists, makes the kind table complete for anyone who reads it.
from . import tune as _tune  # noqa: E402,F401
