"""The spec of ``kind = "sweep"`` and ``kind = "stress"``: plant, loop, controllers, sources, grid, metrics, output.

:class:`SweepKindSpec` reads and cross-checks those tables (every controller's loop is built
once, so ``validate`` refuses what a worker would fail on); :class:`StressKindSpec` adds
``[stress]``. The handlers that plan and run them are in :mod:`campaigns.kinds.sweep` and
:mod:`campaigns.kinds.margins`.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from controllers import ControllerError, FilterOrderError

from .values import SpecError, array_of_tables, build, check_keys, choice, hint, on_dt_grid, table_of
from .campaign_spec import CampaignSpec, OutputSpec, StressSpec
from .channels import check_channel_source
from .controller_spec import parse_controller
from .designs import CLOSED_LOOP_ROW, Design, closed_loop, designs
from .grid import check_grid_path, parse_grid
from .kind_spec import KindSpec, register_kind_spec
from .limited_loops import check_limited
from .limits_spec import limits_dict
from .loop_spec import parse_loop
from .plant_spec import PLANT_PRESETS, PlantSpec, parse_plant
from .sources import (ZETAS, ChannelWorstCase, InputWorstCase, NoiseSource, Source, StepSource, WorstCaseSource,
                      parse_source)
from .user_models import load_plant_model

__all__ = ["SWEEP_TABLES", "StressKindSpec", "SweepKindSpec"]

SWEEP_TABLES = ("plant", "loop", "controllers", "sources", "grid", "metrics", "output")
"""The tables of a sweep, which every kind built on it (stress, tune) reads too."""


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


class SweepKindSpec(KindSpec):
    """A grid of scenarios (plant × loop × sources × controllers), one results row each."""

    name = "sweep"
    tables = SWEEP_TABLES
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
            if isinstance(s, ChannelWorstCase):
                check_channel_source(s, spec, ptype, key)
                continue
            if spec.plant.model is not None and "df" not in ptype.outputs:
                raise SpecError(f"analyses df, which this model does not have (outputs {', '.join(ptype.outputs)}); "
                                "use a type='channels' source naming its outputs", key=f"{key}.type", value=s.type)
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


class StressKindSpec(SweepKindSpec):
    """A sweep whose worst-case rows also carry the robustness margin (``margins.csv``)."""

    name = "stress"
    tables = SWEEP_TABLES + ("stress",)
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
    if isinstance(s, ChannelWorstCase):
        return s.to_dict()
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
            closed_loop(spec.plant, dt, spec.loop.delay, design)
        except ControllerError as exc:
            raise SpecError(str(exc), key="plant.model", value=spec.plant.model) from None


register_kind_spec(SweepKindSpec())
register_kind_spec(StressKindSpec())
