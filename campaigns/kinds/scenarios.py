"""Expanding a campaign into scenarios, and evaluating a chunk of them.

Terms
-----
scenario
    One disturbance on one plant: resolved plant parameters, loop settings (dt, delay,
    horizon), one source and a noise replicate. Its id is a hash of exactly these.
item
    A scenario evaluated with one controller: one row of ``results.csv``. Its id hashes the
    scenario id and the controller's resolved parameters (a DOBC includes its base's gains).
chunk
    Items of one closed loop (same plant, dt, delay and controller), at most
    ``output.chunk_size`` of them: the unit of work sent to an executor and of resume.

Chunks depend on the spec only (never on the number of workers or on what finished first),
and the rows of a chunk depend on the chunk only, so results are identical bit for bit
whichever executor runs them and in whatever order.

Noise seeds
-----------
A noise source with an explicit ``seed`` uses ``numpy.random.default_rng(seed + replicate)``
(``seed = 2023`` reproduces Table 4 Case D). Otherwise the seed is
``SeedSequence([campaign seed, h])`` with ``h`` a 64-bit hash of the *disturbance*: the
source's parameters, the horizon and the replicate, but not the plant or the controller. So
every controller and every plant variant of a campaign sees the same noise realisation
for the same disturbance (common random numbers: comparisons between controllers are
paired), and no seed depends on execution order.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import socket
import time
from collections.abc import Iterable
from dataclasses import dataclass, field, fields, replace

import numpy as np
import pandas as pd

from controllers import (
    LimitedLoop,
    PiecewiseConstant,
    SettlingBand,
    iae,
    ise,
    itae,
    itse,
    max_overshoot,
    nadir,
    peak_abs,
    peak_time,
    rocof,
    settling_time,
    simulate,
    simulate_limited,
)

from ..spec.values import SpecError
from ..spec.campaign_spec import CampaignSpec
from ..spec.loop_spec import LoopSpec
from ..spec.plant_spec import PlantSpec
from ..spec.channels import joint_set
from ..spec.sources import ChannelWorstCase, InputWorstCase, NoiseSource, Source, StepSource, WorstCaseSource
from ..spec.designs import CLOSED_LOOP_ROW, Design, closed_loop, designs
from .channel_results import worst_over_channels
from ..spec.limited_loops import limited_loop_of
from .limits import limited_worst
from .margins import margin

__all__ = [
    "CLOSED_LOOP_ROW",
    "TIMING_COLUMNS",
    "Chunk",
    "ChunkContext",
    "ChunkResult",
    "Design",
    "Item",
    "Plan",
    "Scenario",
    "closed_loop",
    "describe_row",
    "designs",
    "noise_rng",
    "plan",
    "run_chunk",
    "stable_hash",
    "trace_frame",
    "input_worst_case_set",
    "worst_case_set",
]

TIMING_COLUMNS = ("solve_s",)
"""Columns that depend on the machine, kept out of ``results.csv`` so it is reproducible."""

def stable_hash(obj: object, n: int = 12) -> str:
    """First ``n`` hex digits of the SHA-256 of the canonical JSON of ``obj``."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_canonical_default).encode()
    return hashlib.sha256(blob).hexdigest()[:n]


def _canonical_default(obj: object) -> object:
    if hasattr(obj, "__dataclass_fields__"):
        # compare=False fields (a spec's origin, a model's folder) are where, not what: not hashed.
        return {"__type__": type(obj).__name__, **{f.name: getattr(obj, f.name) for f in fields(obj) if f.compare}}
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"stable_hash: {obj!r} has no canonical form")


# --------------------------------------------------------------------------- plan objects

@dataclass(frozen=True, slots=True)
class Scenario:
    """One disturbance on one plant (see the module docstring)."""

    plant: PlantSpec
    loop: LoopSpec
    source: Source
    replicate: int = 0
    id: str = field(init=False, default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "id", stable_hash({"plant": self.plant, "loop": self.loop, "source": self.source,
                                                    "replicate": self.replicate}))

    @property
    def disturbance_hash(self) -> int:
        """64-bit hash of what defines the disturbance signal (not plant, not controller)."""
        return int(stable_hash({"source": self.source, "horizon": self.loop.horizon,
                                "replicate": self.replicate}, 16), 16)


@dataclass(frozen=True, slots=True)
class Item:
    """A scenario with one controller: one results row."""

    seq: int
    scenario: Scenario
    design: Design
    labels: tuple[tuple[str, object], ...] = ()
    id: str = field(init=False, default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "id", stable_hash({"scenario": self.scenario.id, "design": self.design}))

    @property
    def loop_key(self) -> tuple:
        """What the closed loop depends on: plant, dt, delay and controller."""
        s = self.scenario
        return (s.plant, s.loop.dt, s.loop.delay, self.design)


@dataclass(frozen=True, slots=True)
class ChunkContext:
    """Campaign-wide settings a chunk needs on the worker."""

    campaign: str
    seed: int
    metrics: tuple[str, ...]
    limit: float | None = None
    traces: bool = False
    trace_every: float = 0.01


@dataclass(frozen=True, slots=True)
class Chunk:
    """A batch of items of one closed loop; ``id`` = index + hash of the item ids."""

    index: int
    items: tuple[Item, ...]
    context: ChunkContext
    id: str = field(init=False, default="")

    def __post_init__(self) -> None:
        h = stable_hash([it.id for it in self.items], 8)
        object.__setattr__(self, "id", f"{self.index:05d}-{h}")


@dataclass(slots=True)
class ChunkResult:
    """Rows (and optional traces, item id → frame) of one chunk, with its wall time."""

    chunk_id: str
    rows: list[dict]
    traces: dict[str, pd.DataFrame] = field(default_factory=dict)
    wall_s: float = 0.0
    worker: str = ""


@dataclass(frozen=True, slots=True)
class Plan:
    """Everything a run will compute, in a fixed order."""

    spec: CampaignSpec
    items: tuple[Item, ...]
    chunks: tuple[Chunk, ...]

    @property
    def n_scenarios(self) -> int:
        return len({it.scenario.id for it in self.items})

    @property
    def n_rows(self) -> int:
        return len(self.items)


# --------------------------------------------------------------------------- expansion

def _apply(spec: CampaignSpec, point: tuple[tuple[str, object], ...]):
    plant, loop = spec.plant, spec.loop
    ctrls = {c.name: c for c in spec.controllers}
    srcs = {s.name: s for s in spec.sources}
    for path, value in point:
        head, *rest = path.split(".")
        try:
            if head == "plant":
                plant = plant.with_value(".".join(rest), value)
            elif head == "loop":
                loop = replace(loop, **{rest[0]: value})
            elif head == "controllers":
                ctrls[rest[0]] = ctrls[rest[0]].with_value(rest[1], value)
            else:
                srcs[rest[0]] = srcs[rest[0]].with_value(".".join(rest[1:]), value)
        except SpecError as exc:
            raise SpecError(exc.what, key=f"grid.{path}", value=value) from None
    if point:
        # Cross-checks (DOBC order vs plant, delay vs dt, t_step vs horizon) at this point.
        try:
            replace(spec, plant=plant, loop=loop, controllers=tuple(ctrls.values()), sources=tuple(srcs.values()))
        except SpecError as exc:
            where = ", ".join(f"{p}={v!r}" for p, v in point)
            raise SpecError(f"{exc.what} (at grid point {where})", key=exc.key, value=exc.value) from None
    return plant, loop, ctrls, srcs


def _labels(point, design: Design, source: Source) -> tuple[tuple[str, object], ...]:
    out = []
    for path, value in point:
        head, *rest = path.split(".")
        relevant = (head in ("plant", "loop") or (head == "controllers" and rest[0] in design.uses)
                    or (head == "sources" and rest[0] == source.name))
        out.append((path, value if relevant else None))
    return tuple(out)


def plan(spec: CampaignSpec) -> Plan:
    """Expand a sweep/stress spec into items and chunks.

    Items are numbered in grid order (first axis slowest), then source, replicate and
    controller order; an item that two grid points produce identically (e.g. the Integral row
    of a grid over a DOBC parameter) appears once. Chunks group items of one closed loop.

    Raises
    ------
    SpecError
        If a grid value is invalid at some grid point (message names the path and value).
    """
    if spec.plant is None:
        raise SpecError("has no scenario grid; run its tables instead", key="campaign.kind", value=spec.kind)
    items: list[Item] = []
    seen: set[str] = set()
    for point in spec.grid.points():
        plant, loop, ctrls, srcs = _apply(spec, point)
        loop_designs = designs(ctrls) or [Design(CLOSED_LOOP_ROW, None)]
        for source in srcs.values():
            for r in range(getattr(source, "replicates", 1)):
                scenario = Scenario(plant, loop, source, r)
                for design in loop_designs:
                    item = Item(len(items), scenario, design, _labels(point, design, source))
                    if item.id not in seen:
                        seen.add(item.id)
                        items.append(item)
    ctx = ChunkContext(spec.name, spec.seed, spec.resolved_metrics,
                       spec.stress.limit if spec.stress else None, spec.output.traces, spec.output.trace_every)
    # Group by closed loop, keeping the first-seen order of loops and the item order inside.
    groups: dict[tuple, list[Item]] = {}
    for it in items:
        groups.setdefault(it.loop_key, []).append(it)
    chunks: list[Chunk] = []
    size = spec.output.chunk_size
    for members in groups.values():
        for i in range(0, len(members), size):
            chunks.append(Chunk(len(chunks), tuple(members[i:i + size]), ctx))
    return Plan(spec, tuple(items), tuple(chunks))


# --------------------------------------------------------------------------- evaluation

def noise_rng(item: Item, campaign_seed: int) -> np.random.Generator:
    """The noise generator of an item's scenario (see the module docstring)."""
    src, r = item.scenario.source, item.scenario.replicate
    if getattr(src, "seed", None) is not None:
        return np.random.default_rng(src.seed + r)
    return np.random.default_rng(np.random.SeedSequence([campaign_seed, item.scenario.disturbance_hash]))


def _on_grid(t: float, period: float) -> bool:
    k = round(t / period)
    return abs(k * period - t) <= 1e-9 * max(1.0, t)


def _step_period(times: Iterable[float], dt: float) -> float:
    # The coarsest period that holds every step: the simulator then propagates one period per
    # matrix product (cost independent of the number of samples in it).
    times = list(times)
    for p in (0.1, 0.01, 0.001):
        if p >= dt and _on_grid(p, dt) and all(_on_grid(t, p) for t in times):
            return p
    return dt


def _step_values(items: list[Item], inputs: tuple[str, ...], period: float, horizon: float) -> dict[str, np.ndarray]:
    # The period count of PiecewiseConstant.step, so an explicit noise seed draws exactly the
    # samples of Table 4 Case D.
    last = max(round(it.scenario.source.t_step / period) for it in items)
    n = max(math.ceil(horizon / period - 1e-9), last + 1)
    vals = {k: np.zeros((len(items), n)) for k in inputs}
    for i, it in enumerate(items):
        src = it.scenario.source
        k = round(src.t_step / period)
        for name, amp in src.amplitudes:
            vals[name][i, k:] = amp
    return vals


def _index_metrics(tracking: bool, t: np.ndarray, y: np.ndarray, names: tuple[str, ...], band: float,
                   final: np.ndarray | None = None, vs: np.ndarray | None = None) -> dict[str, np.ndarray]:

    out: dict[str, np.ndarray] = {}
    if tracking:
        # Table 2 convention: indices on the controller error V_ref − V_s, MO = peak V_t.
        e = final[:, None] - vs
        fns = {"ISE": lambda: ise(t, e), "ITSE": lambda: itse(t, e), "IAE": lambda: iae(t, e),
               "ITAE": lambda: itae(t, e), "MO": lambda: max_overshoot(y),
               "settling_time": lambda: np.array([
                   settling_time(t, y[i], SettlingBand(band, "relative", "final"), final=float(final[i]))
                   if final[i] != 0 else np.nan for i in range(y.shape[0])])}
    else:
        fns = {"df_max": lambda: peak_abs(y), "ISE": lambda: ise(t, y), "ITSE": lambda: itse(t, y),
               "IAE": lambda: iae(t, y), "ITAE": lambda: itae(t, y), "peak_time": lambda: peak_time(t, y),
               "nadir": lambda: nadir(y), "rocof": lambda: rocof(t, y),
               "settling_time": lambda: settling_time(t, y, SettlingBand(band, "relative", "peak"))}
    for name in names:
        out[name] = np.asarray(fns[name](), dtype=float)
    return out


def trace_frame(t: np.ndarray, every: float, dt: float, columns: dict[str, np.ndarray]) -> pd.DataFrame:
    """A trace table: ``t`` [s] and ``columns`` kept every ``every`` [s] of the ``dt`` [s] grid, t rounded to 1 ns."""
    step = max(1, round(every / dt))
    return pd.DataFrame({"t": np.round(t[::step], 9), **{k: v[::step] for k, v in columns.items()}})


def _simulate_batch(loop, ptype, items: list[Item], ctx: ChunkContext) -> tuple[list[dict], dict]:
    """Steps or noise items sharing a loop and horizon: one batched simulation."""

    first = items[0].scenario
    horizon, dt = first.loop.horizon, first.loop.dt
    inputs = ptype.inputs
    src0 = first.source
    if isinstance(src0, NoiseSource):
        ts = src0.sample_time
        period = ts if all(_on_grid(it.scenario.source.t_step, ts) for it in items) else dt
        vals = _step_values(items, inputs, period, horizon)
        n = vals[inputs[0]].shape[1]
        q = round(ts / period)
        for i, it in enumerate(items):
            src = it.scenario.source
            m = -(-n // q)
            noise = noise_rng(it, ctx.seed).normal(0.0, math.sqrt(src.power / ts), size=m)
            vals[src.input][i] += np.repeat(noise, q)[:n]
    else:
        period = _step_period((it.scenario.source.t_step for it in items), dt)
        vals = _step_values(items, inputs, period, horizon)
    pcs = {k: PiecewiseConstant(period, v) for k, v in vals.items()}
    out, sensed = ptype.output, ptype.tracking
    outs = (out, sensed) if sensed else (out,)
    r = (simulate_limited if isinstance(loop, LimitedLoop) else simulate)(loop, pcs, horizon, outs)
    y = r[out]
    # A tracking loop has one reference input; its final value is the set-point of the indices.
    final = vals[inputs[0]][:, -1] if sensed else None
    m = _index_metrics(bool(sensed), r.t, y, ctx.metrics, first.loop.settling_band, final,
                       r[sensed] if sensed else None)
    rows = [{k: float(v[i]) for k, v in m.items()} for i in range(len(items))]
    traces = {}
    if ctx.traces:
        for i, it in enumerate(items):
            cols = {f"{it.design.name}:{out}": y[i]}
            traces[it.id] = trace_frame(r.t, ctx.trace_every, dt, cols)
    return rows, traces


def worst_case_set(source: WorstCaseSource, scale: float | None = None):
    """The joint PV/load set of a worst-case source at deviation scale ``scale``.

    Every deviation limit scales by k about the forecast: box and budget bounds
    ζ → 1 ± k·|ζ − 1|, ramp and total-variation limits × k. The set of deviations is then
    k·S, so the worst peak is k times the worst peak over S (see :mod:`campaigns.kinds.margins`).
    """
    # The paper's set is one instance of the channels' sets: dP_pv and dP_L, no coupling.
    k = source.scale if scale is None else scale
    return joint_set(source.channel_sets(), tau=source.tau, t0=source.t0, set_horizon=source.set_horizon, scale=k)


def input_worst_case_set(source: InputWorstCase, scale: float | None = None):
    """The one-channel set of an :class:`~campaigns.spec.sources.InputWorstCase` at deviation scale ``scale``."""
    from worstcase import BudgetSet, JointSet, PeriodGrid

    k = source.scale if scale is None else scale
    grid = PeriodGrid(t0=source.t0, horizon=source.set_horizon, tau=source.tau)
    lo, hi, box_lo, box_hi = (1.0 + k * (z - 1.0) for z in (
        source.zeta_l, source.zeta_u,
        source.zeta_l if source.box_l is None else source.box_l,
        source.zeta_u if source.box_u is None else source.box_u))
    p_min, p_max = sorted((box_lo * source.level, box_hi * source.level))
    if source.set == "box":
        return JointSet((BudgetSet(source.input, grid, forecast=source.level, p_min=p_min, p_max=p_max),))
    ramp = None if source.ramp is None else k * source.ramp
    return JointSet((BudgetSet.paper(source.input, grid, forecast=source.level, zeta_l=lo, zeta_u=hi, p_min=p_min,
                                     p_max=p_max, ramp=ramp),))


def _worst_columns(src: WorstCaseSource | InputWorstCase | ChannelWorstCase) -> tuple[str, str]:
    """Result columns of a worst-case source's value and certificate.

    The peak keeps ``df_max`` (PV/load sets, |Δf| [Hz]) or ``peak`` (an input's set) and
    ``bound``; any other objective is named by the registry (``df_nadir``, ``rocof_max``; an
    input's set: the objective's name), its certificate ``<column>_bound``, so a column
    always carries one unit. A channels source's outputs have units of their own: its
    columns are ``worst`` (the peak) or ``worst_<objective>`` and ``<column>_bound``, and the
    row's ``unit`` column names the unit of its worst output.
    """
    if isinstance(src, ChannelWorstCase):
        column = "worst" if src.objective == "peak" else f"worst_{src.objective}"
        return column, f"{column}_bound"
    if src.objective == "peak":
        return ("df_max" if isinstance(src, WorstCaseSource) else "peak"), "bound"
    from worstcase import objective

    column = objective(src.objective).column if isinstance(src, WorstCaseSource) else src.objective
    return column, f"{column}_bound"


def _worst(loop, item: Item, ctx: ChunkContext) -> tuple[dict, dict]:
    from worstcase import worst_case

    src = item.scenario.source
    horizon = item.scenario.loop.horizon
    pv_load = isinstance(src, WorstCaseSource)
    traces = {}
    if isinstance(src, ChannelWorstCase):
        row, wc, traces = worst_over_channels(loop, item, _worst_columns(src))
        outputs = src.outputs
    else:
        joint, output = (worst_case_set(src), "df") if pv_load else (input_worst_case_set(src), src.output)
        if item.scenario.plant.limits:
            sc = item.scenario
            limited = limited_loop_of(sc.plant, sc.loop.dt, sc.loop.delay, item.design)
            return limited_worst(loop, limited, item, ctx, joint, output)
        wc = worst_case(loop, joint, src.objective, output=output, horizon=horizon)
        value_col, bound_col = _worst_columns(src)
        row = {value_col: float(wc.value), "peak_time": float(wc.t_peak), bound_col: float(wc.bound),
               "method": str(wc.method), "status": str(wc.status), "solve_s": float(wc.solve_time)}
        outputs = (output,)
    if ctx.limit is not None and pv_load and src.objective == "peak":
        row["margin"] = margin(wc.value, ctx.limit, src.scale)
    if ctx.traces:
        r = simulate(loop, wc.inputs, horizon, outputs)
        cols = {f"{item.design.name}:{o}": r[o][0] for o in outputs}
        for name, pc in wc.inputs.items():
            cols[f"{item.design.name}:{name}"] = pc.samples(loop.dt, r.t.size)[0]
        traces[item.id] = trace_frame(r.t, ctx.trace_every, loop.dt, cols)
    return row, traces


def describe_row(item: Item, ctx: ChunkContext, stable: bool, radius: float) -> dict:
    """The leading columns of an item's results row: campaign, case, scenario, controller, grid labels, stability."""
    s = item.scenario
    src = s.source
    row = {"campaign": ctx.campaign, "case": src.name, "scenario": s.id, "controller": item.design.name,
           "seq": item.seq, "item": item.id, "source": src.type,
           "set": src.set if isinstance(src, (WorstCaseSource, InputWorstCase, ChannelWorstCase)) else (
               "step" if isinstance(src, StepSource) else "noise"),
           "delay": s.loop.delay}
    row.update(dict(item.labels))
    if isinstance(src, NoiseSource):
        row["replicate"] = s.replicate
    if isinstance(src, WorstCaseSource):
        row.update({"budget": src.budget or "", "scale": src.scale})
    if isinstance(src, InputWorstCase):
        row.update({"output": src.output, "scale": src.scale})
    row.update({"stable": stable, "spectral_radius": radius})
    return row


def _nan_metrics(item: Item, ctx: ChunkContext) -> dict:
    src = item.scenario.source
    if isinstance(src, (WorstCaseSource, InputWorstCase, ChannelWorstCase)):
        out = {k: math.nan for k in (*_worst_columns(src), "peak_time", "solve_s")}
        out |= {"method": "", "status": "unstable"}
        if ctx.limit is not None and isinstance(src, WorstCaseSource) and src.objective == "peak":
            out["margin"] = math.nan
        return out
    return {k: math.nan for k in ctx.metrics}


def run_chunk(chunk: Chunk) -> ChunkResult:
    """Evaluate every item of a chunk (runs on a worker; pure function of the chunk).

    Unstable loops are never simulated: their rows have ``stable = False`` and NaN metrics.
    """
    start = time.perf_counter()
    ctx = chunk.context
    rows: list[dict] = []
    traces: dict[str, pd.DataFrame] = {}
    groups: dict[tuple, list[Item]] = {}
    for it in chunk.items:
        groups.setdefault(it.loop_key, []).append(it)
    for key, members in groups.items():
        loop = closed_loop(*key)
        stable, radius = bool(loop.stable), float(loop.spectral_radius)
        plant = members[0].scenario.plant
        ptype = plant.plant_type()
        metrics: dict[str, dict] = {}
        if not stable:
            metrics = {it.id: _nan_metrics(it, ctx) for it in members}
        else:
            batches: dict[tuple, list[Item]] = {}
            for it in members:
                src = it.scenario.source
                if isinstance(src, (WorstCaseSource, InputWorstCase, ChannelWorstCase)):
                    metrics[it.id], tr = _worst(loop, it, ctx)
                    traces.update(tr)
                    continue
                bkey = (src.type, it.scenario.loop.horizon, it.scenario.loop.settling_band,
                        getattr(src, "sample_time", None))
                batches.setdefault(bkey, []).append(it)
            sim_loop = limited_loop_of(*key) if plant.limits and batches else loop
            for batch in batches.values():
                values, tr = _simulate_batch(sim_loop, ptype, batch, ctx)
                metrics.update({it.id: v for it, v in zip(batch, values)})
                traces.update(tr)
        rows += [describe_row(it, ctx, stable, radius) | metrics[it.id] for it in members]
    rows.sort(key=lambda r: r["seq"])
    return ChunkResult(chunk.id, rows, traces, time.perf_counter() - start, f"{socket.gethostname()}:{os.getpid()}")
