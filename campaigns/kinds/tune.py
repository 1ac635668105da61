"""Robust tuning (``kind = "tune"``): the parameters that minimise the certified worst case.

The spec is a sweep spec (plant, loop, controllers, sources, an optional ``[grid]`` of loops)
plus ``[tune]`` (:mod:`campaigns.spec.tune_spec`). For a parameter vector θ the *evaluation* is

.. math::  W(θ) = \\max_{g ∈ \\text{grid}} \\; \\max_{S ∈ \\text{sets}} \\; \\max_{x ∈ S} J(y_{θ,g}(x)),

with J the objective of :mod:`worstcase.objectives` (peak |Δf| by default), each inner maximum
the exact, certified engine (:func:`worstcase.worst_case`), and the nominal ``steps`` sources
simulated on every grid loop for the step metrics and their limits. The outer minimum over θ
in the box of ranges is scipy's :func:`~scipy.optimize.differential_evolution`:

* ``rng`` = the campaign seed, Latin-hypercube initial population, the spec's own values as
  its first member ``x0`` when they lie inside the ranges;
* ``updating="deferred"`` and ``workers`` = a map over a whole generation that sends the
  points not yet evaluated to the campaign's executor (processes or Dask), so one
  generation's evaluations run in parallel;
* ``polish`` off by default (or scipy's bounded L-BFGS-B, its evaluations stored alike).

On a plant with ``[[plant.limits]]`` the loop is not linear and each inner maximum is
bracketed instead (:mod:`campaigns.kinds.tune_limits`): W(θ) is the falsified worst case
(``[tune] limited_objective = "falsified"``, the default: a lower bound, fast) or the MILP's
certified upper bound (``"certified"``: slow); the optimum is then certified once (falsify +
MILP, with trajectories: chunk ``cert-…``), and ``tune.csv`` (``minimised``,
``certified_worst``/``_bound``/``_gap``/``_status`` on the best row), ``results.csv`` and
``tune.json`` (``minimised``, ``certificate``) say which bound was minimised and what the
certificate at the optimum is. Table 3's rows of ``tune_comparison.csv`` are the linear
engine's and are left out there.

The size guard (:mod:`campaigns.kinds.tune_costs`) refuses, in ``validate`` and ``run``, a
tune whose most evaluations × the cost of one exceed ``[tune] max_compute_hours``.

Unstable or constraint-breaking points are rows with ``stable = False`` (or
``feasible = False``) and a finite penalty for the optimiser (:class:`~campaigns.spec.tune_spec.TuneSpec`
``penalty``), never NaN. Every evaluated point is one chunk of the run store, keyed by the
parameter vector (its exact float64 bits): a resumed run replays the same deterministic
search and reads every point it has already evaluated, so it ends with the same result.

Outputs: ``tune.csv`` (one row per evaluated point, in evaluation order; ``origin`` =
``search`` for the optimiser's points, polish included, ``landscape`` for the heat-map grid,
``reference`` for the spec's own values when the search did not visit them), ``results.csv``
(the best and the reference point's rows per loop and source), ``traces/tune_best_*.csv``
(the best point's worst-case trajectories, re-run) and, for the LFC family,
``tune_comparison.csv``: the best tuning beside the spec's own (the paper's K_i = 0.2,
λ = 0.01 in the shipped specs), with nominal step metrics, the 16 Table 3 steps and the worst
case in every Table 3 set; ``tune.json``: scipy's outcome, the best and the reference records.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from controllers import PiecewiseConstant, simulate

from ..spec.values import SpecError
from ..spec.campaign_spec import CampaignSpec
from ..spec.grid import GridSpec
from ..spec.sources import InputWorstCase, StepSource, WorstCaseSource
from ..spec.tune_kind import tuned_name
from ..spec.tune_spec import CERTIFIED_OBJECTIVE, FALSIFIED_OBJECTIVE, TuneSpec
from .kind import KindPlan, register_kind
from .scenarios import (Chunk, ChunkContext, closed_loop, describe_row, input_worst_case_set, plan, run_chunk,
                        stable_hash, trace_frame, worst_case_set)
from .sweep import SweepKind
from .tune_costs import tune_estimate
from .tune_limits import CERTIFICATE_PREFIX, limited_bounds, minimised, point_status

__all__ = ["POINT_PREFIX", "TuneKind", "TuneProblem", "TuneResult", "TuneState", "TuneTask", "evaluate_point",
           "point_id"]

POINT_PREFIX = "pt-"
"""Chunk ids of evaluated points: ``pt-`` + a hash of the parameter vector's float64 bits."""

_UNDEFINED_EXCESS = 1000.0
# A limited step metric that is undefined (NaN: e.g. never settles) counts as this relative excess.


def point_id(values: tuple[float, ...]) -> str:
    """The chunk id of a parameter vector (exact: two vectors share it only if bit-identical)."""
    return POINT_PREFIX + stable_hash([float(v).hex() for v in values], 16)


# --------------------------------------------------------------------------- the problem


@dataclass(frozen=True, slots=True)
class TuneProblem:
    """What a worker needs to evaluate a parameter vector (picklable, spec-only).

    Attributes
    ----------
    base : CampaignSpec
        The spec as a ``sweep`` (its ``[grid]`` = the loops the design must hold across).
    tune : TuneSpec
        Tuned paths, objective, constraints and penalty.
    controller : str
        The tuned design (``model`` for a closed-loop user model).
    """

    base: CampaignSpec
    tune: TuneSpec
    controller: str

    def point_spec(self, values: tuple[float, ...], grid: bool = True) -> CampaignSpec:
        """The sweep at θ = ``values`` (over the robust grid, or the nominal loop with ``grid=False``)."""
        fixed = tuple((p, (float(v),)) for p, v in zip(self.tune.paths, values))
        g = self.base.grid
        axes = GridSpec(g.cartesian + fixed, g.zipped) if grid else GridSpec(fixed)
        try:
            return replace(self.base, grid=axes)
        except SpecError as exc:
            raise _tune_key(exc, self.tune) from None

    def items(self, values: tuple[float, ...], grid: bool = True):
        """The scenario items of the tuned design at θ (every grid loop × source)."""
        try:
            p = plan(self.point_spec(values, grid))
        except SpecError as exc:
            raise _tune_key(exc, self.tune) from None
        return [it for it in p.items if it.design.name == self.controller], p


def _tune_key(exc: SpecError, tune: TuneSpec) -> SpecError:
    """An error at a tuned value (keyed ``grid.PATH``), keyed as the tuned parameter instead."""
    for path in tune.paths:
        if exc.key == f"grid.{path}":
            return SpecError(exc.what, key=f"tune.parameters.{path}", value=list(dict(tune.parameters)[path]))
    return exc


@dataclass(frozen=True, slots=True)
class TuneTask:
    """One parameter vector to evaluate.

    ``traces``: also return the worst-case trajectories; ``certify``: on a plant with limits,
    bound every worst case by falsification and the MILP certificate whatever
    ``limited_objective`` says (the certificate at the optimum; trajectories of a limited
    loop come only with it).
    """

    id: str
    values: tuple[float, ...]
    problem: TuneProblem
    traces: bool = False
    grid: bool = True
    certify: bool = False

    def __post_init__(self) -> None:
        limited = bool(self.problem.base.plant.limits)
        if self.traces and limited and not self.certifies:
            raise ValueError(f"TuneTask: traces={self.traces!r} on a plant with limits needs certify=True")

    @property
    def certifies(self) -> bool:
        """Whether a limited loop's worst cases get their MILP certificate."""
        return self.certify or self.problem.tune.limited_objective == CERTIFIED_OBJECTIVE


@dataclass(slots=True)
class TuneResult:
    """An evaluated point: its ``tune.csv`` record, per-loop rows, optional traces, fitness."""

    id: str
    values: tuple[float, ...]
    record: dict
    rows: list[dict]
    fitness: float
    traces: dict[str, pd.DataFrame] = field(default_factory=dict)
    wall_s: float = 0.0


# --------------------------------------------------------------------------- evaluation


def _set_of(src):
    if isinstance(src, WorstCaseSource):
        return worst_case_set(src), "df"
    return input_worst_case_set(src), src.output


def _worst_row(loop, item, objective: str, lp_budget: int, traces: bool, every: float) -> tuple[dict, dict]:
    from worstcase import objective as registered
    from worstcase import worst_case

    joint, output = _set_of(item.scenario.source)
    horizon = item.scenario.loop.horizon
    wc = worst_case(loop, joint, objective, output=output, horizon=horizon, lp_budget=lp_budget)
    obj = registered(objective)
    row = {obj.column: float(wc.value), "peak_time": float(wc.t_peak), "bound": float(wc.bound),
           "method": str(wc.method), "status": str(wc.status), "solve_s": float(wc.solve_time)}
    out = {}
    if traces:
        r = simulate(loop, wc.inputs, horizon, (output,))
        cols = {f"{item.design.name}:{output}": r[output][0]}
        cols |= {f"{item.design.name}:{name}": pc.samples(loop.dt, r.t.size)[0] for name, pc in wc.inputs.items()}
        out[item.id] = trace_frame(r.t, every, loop.dt, cols)
    return row, out


def _where(item, tuned: tuple[str, ...]) -> str:
    """Where a worst case occurs: the source and the grid values of its loop."""
    labels = [f"{p}={v!r}" for p, v in item.labels if v is not None and p not in tuned]
    return ", ".join([f"source={item.scenario.source.name}", *labels])


def _largest(steps: dict[str, float], rows: list[dict], metrics: tuple[str, ...]) -> None:
    """Fold step rows into the largest value per metric; undefined anywhere (NaN) stays undefined."""
    for r in rows:
        for m in metrics:
            old, v = steps.get(m, -math.inf), r[m]
            steps[m] = math.nan if math.isnan(v) or math.isnan(old) else max(old, v)


def _score(tune: TuneSpec, stable: bool, radius: float, worst: float, bound: float,
           steps: dict[str, float], falsified: bool) -> tuple[dict, float]:
    """The point's verdict and the fitness the optimiser sees (see :class:`TuneSpec` ``penalty``).

    ``falsified``: the fitness is the attained (falsified) worst case of a loop with limits,
    otherwise the certified bound; a point without a finite one scores the penalty.
    """
    if not stable:
        return {"worst": math.nan, "bound": math.nan, "feasible": False, "violation": math.nan}, \
            2.0 * tune.penalty * radius
    excess = 0.0
    for m, lim in tune.constraints:
        v = steps.get(m, math.nan)
        excess += _UNDEFINED_EXCESS if math.isnan(v) else max(0.0, v / lim - 1.0)
    feasible = excess == 0.0
    # The certificate, not the attained value: a gap-limited search must not look better than it is
    # (a limited loop's falsified objective is a lower bound by choice, and says so in its outputs).
    value = worst if falsified else bound
    if not math.isfinite(value):
        value = tune.penalty
    fitness = value if feasible else tune.penalty * (1.0 + excess)
    return {"worst": worst, "bound": bound, "feasible": feasible, "violation": excess}, fitness


def _worst_bounds(loop, item, task: TuneTask, ctx, obj) -> tuple[dict, dict, float, float]:
    """One worst-case item's row, trajectories, attained value and bound (linear engine or limited bounds)."""
    tune = task.problem.tune
    if not item.scenario.plant.limits:
        row, tr = _worst_row(loop, item, tune.objective, tune.lp_budget, task.traces, ctx.trace_every)
        return row, tr, row[obj.column], row["bound"]
    joint, output = _set_of(item.scenario.source)
    return limited_bounds(loop, item, ctx, joint, output, task.certifies)


def evaluate_point(task: TuneTask) -> TuneResult:
    """Evaluate one parameter vector on every grid loop and source (runs on a worker).

    If any grid loop is unstable nothing is simulated or solved: the point is
    ``stable = False`` with the penalty 2·penalty·ρ, ρ the largest spectral radius.
    """
    from worstcase import objective as registered

    start = time.perf_counter()
    tune = task.problem.tune
    obj = registered(tune.objective)
    items, plan = task.problem.items(task.values, task.grid)
    spec = plan.spec
    ctx = ChunkContext(spec.name, spec.seed, spec.resolved_metrics, None, task.traces, spec.output.trace_every)
    groups: dict[tuple, list] = {}
    for it in items:
        groups.setdefault(it.loop_key, []).append(it)
    loops = {key: closed_loop(*key) for key in groups}
    radius = max(float(lp.spectral_radius) for lp in loops.values())
    stable = all(lp.stable for lp in loops.values())
    rows: list[dict] = []
    traces: dict[str, pd.DataFrame] = {}
    worst, bound, where = -math.inf, -math.inf, ""
    steps: dict[str, float] = {}
    statuses: list[str] = []
    limited = bool(spec.plant.limits)
    said = minimised(tune, limited)
    for key, members in groups.items():
        loop = loops[key]
        if not stable:
            rows += [describe_row(it, ctx, bool(loop.stable), float(loop.spectral_radius)) for it in members]
            continue
        stepped = tuple(it for it in members if isinstance(it.scenario.source, StepSource))
        if stepped:
            res = run_chunk(Chunk(0, stepped, ctx))
            rows += res.rows
            traces.update(res.traces)
            _largest(steps, res.rows, ctx.metrics)
        for it in members:
            if isinstance(it.scenario.source, (WorstCaseSource, InputWorstCase)):
                row, tr, value, upper = _worst_bounds(loop, it, task, ctx, obj)
                rows.append(describe_row(it, ctx, True, float(loop.spectral_radius)) | row | {"minimised": said})
                traces.update(tr)
                statuses.append(row["status"])
                if obj.sign * value > worst:
                    worst, where = obj.sign * value, _where(it, tune.paths)
                # NaN (no certificate) anywhere leaves the point without a bound.
                bound = math.nan if math.isnan(upper) or math.isnan(bound) else max(bound, obj.sign * upper)
    falsified = limited and not task.certifies
    verdict, fitness = _score(tune, stable, radius, worst, bound, steps, falsified)
    record = {p: v for p, v in zip(tune.paths, task.values)}
    record |= {"objective": tune.objective, "minimised": said, "stable": stable, "spectral_radius": radius, **verdict,
               "worst": obj.sign * verdict["worst"], "bound": obj.sign * verdict["bound"], "where": where}
    if limited:
        b, w = verdict["bound"], verdict["worst"]
        record |= {"gap": (b - w) / b if stable and b > 0 else math.nan,
                   "status": point_status(statuses) if stable else "unstable"}
    if any(isinstance(s, StepSource) for s in spec.sources):
        record |= {f"step_{m}": steps.get(m, math.nan) for m in spec.resolved_metrics}
    record["fitness"] = float(fitness)
    return TuneResult(task.id, task.values, record, rows, float(fitness), traces, time.perf_counter() - start)


# --------------------------------------------------------------------------- the search


@dataclass(slots=True)
class TuneState:
    """A run's search: the problem, the evaluated points in order, scipy's outcome."""

    problem: TuneProblem
    reference: tuple[float, ...] | None
    order: list[tuple[str, str]] = field(default_factory=list)
    results: dict[str, TuneResult] = field(default_factory=dict)
    outcome: dict = field(default_factory=dict)
    certificate: TuneResult | None = None


def _reference_values(spec: CampaignSpec, paths: tuple[str, ...]) -> tuple[float, ...] | None:
    """The spec's own values of the tuned paths (None when one is not a plain number)."""
    out = []
    for path in paths:
        head, *rest = path.split(".")
        if head == "controllers":
            v = spec.controller(rest[0]).gains().get(rest[1])
        elif head == "loop":
            v = getattr(spec.loop, rest[0])
        elif head == "sources":
            v = getattr(next(s for s in spec.sources if s.name == rest[0]), rest[1], None)
        elif spec.plant.model is None:
            v = getattr(spec.plant.params(), rest[-1], None)
        else:
            v = dict(spec.plant.parameters).get(rest[-1])
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return None
        out.append(float(v))
    return tuple(out)


def _probe_points(tune: TuneSpec, reference) -> list[tuple[float, ...]]:
    """The reference (when inside the ranges), the centre and the corners of the ranges."""
    import itertools

    bounds = tune.bounds
    pts = []
    if reference is not None and all(lo <= v <= hi for v, (lo, hi) in zip(reference, bounds)):
        pts.append(reference)
    pts.append(tuple((lo + hi) / 2 for lo, hi in bounds))
    pts += list(itertools.product(*bounds))
    return pts


def _first_stable(problem: TuneProblem, points) -> tuple[tuple[float, ...] | None, float]:
    rho = math.inf
    for values in points:
        items, _ = problem.items(values)
        loops = [closed_loop(*k) for k in dict.fromkeys(it.loop_key for it in items)]
        if all(lp.stable for lp in loops):
            return values, rho
        rho = min(rho, max(float(lp.spectral_radius) for lp in loops))
    return None, rho


class TuneKind(SweepKind):
    """Robust tuning: minimise the certified worst case over parameter ranges (see the module docstring)."""

    name = "tune"
    unit = "evaluations"

    # ------------------------------------------------------------------ plan and run

    def problem(self, spec) -> TuneProblem:
        base = replace(spec, kind="sweep", tune=None)
        return TuneProblem(base, spec.tune, tuned_name(spec))

    def plan(self, spec):
        problem = self.problem(spec)
        reference = _reference_values(spec, spec.tune.paths)
        stable, rho = _first_stable(problem, _probe_points(spec.tune, reference))
        if stable is None:
            params = {p: list(spec.tune.effective_range(p)) for p in spec.tune.paths}
            key, value = ((f"tune.parameters.{spec.tune.paths[0]}", params[spec.tune.paths[0]]) if len(params) == 1
                          else ("tune.parameters", params))
            raise SpecError(f"every probed point (centre and corners of the ranges) is unstable on some grid loop "
                            f"(smallest spectral radius {rho:.6f} >= 1)", key=key, value=value)
        return KindPlan((), {}, spec.tune.max_evaluations() + _certificates(spec), TuneState(problem, reference))

    @property
    def task(self):
        return evaluate_point

    def store(self, store, result, plan):
        store.write_blob(result.id, result)
        return 1

    def stale(self, done, plan):
        return {c for c in done if not c.startswith((POINT_PREFIX, CERTIFICATE_PREFIX))}

    def execute(self, executor, work, plan, store, done, record):
        """Search, then the landscape grid and the reference point, each point evaluated once.

        The plan's total bounds the search's evaluations (generations × population) plus the
        landscape, the reference and, on a plant with limits, the certificate at the optimum;
        scipy's polish (L-BFGS-B) decides its count as it goes. From the polish on, every
        result carries the revised total: the points evaluated so far (resumed included) and
        the landscape, reference and certificate still to come.
        """
        state: TuneState = plan.detail
        tune = state.problem.tune
        spec = state.problem.base
        later = _landscape_points(tune) if tune.landscape else []
        if state.reference is not None:
            later.append(state.reference)
        later_ids = {point_id(_snap(v, state.reference)) for v in later}
        points_done = {c for c in done if c.startswith(POINT_PREFIX)}
        certificates = _certificates(spec)
        searching = [True]

        def total_now() -> int | None:
            return None if searching[0] else len(later_ids.union(points_done, state.results)) + certificates

        def polishing() -> None:
            searching[0] = False

        def evaluate(batch, origin: str) -> list[float]:
            points = [_snap(tuple(float(v) for v in x), state.reference) for x in batch]
            ids = [point_id(v) for v in points]
            todo: dict[str, TuneTask] = {}
            for pid, values in zip(ids, points):
                if pid in state.results or pid in todo:
                    continue
                if pid in done:
                    state.results[pid] = store.read_blob(pid)
                else:
                    todo[pid] = TuneTask(pid, values, state.problem)
            for result in executor.map_unordered(evaluate_point, list(todo.values())):
                state.results[result.id] = result
                record(result, total_now())
            seen = {i for i, _ in state.order}
            for pid in dict.fromkeys(ids):
                if pid not in seen:
                    state.order.append((pid, origin))
            return [state.results[pid].fitness for pid in ids]

        state.outcome = _search(tune, spec.seed, state.reference, evaluate, polishing)
        polishing()
        if tune.landscape:
            evaluate(_landscape_points(tune), "landscape")
        if state.reference is not None:
            evaluate([state.reference], "reference")
        if certificates:
            _certify_best(executor, state, store, done, record, total_now())

    def estimate(self, spec, workers):
        return tune_estimate(spec, workers)

    def finish(self, spec, plan, store):
        return _write_outputs(spec, plan.detail, store)

    def summary(self, spec, plan):
        state: TuneState = plan.detail
        items, _ = state.problem.items(_probe_points(spec.tune, None)[0])
        n_loops = len({it.loop_key for it in items})
        n_sets = sum(isinstance(s, (WorstCaseSource, InputWorstCase)) for s in spec.sources)
        limited = bool(spec.plant.limits)
        certified = " + the optimum's certificate" if limited else ""
        return (f"kind=tune, {len(spec.tune.paths)} parameters ({', '.join(spec.tune.paths)}) of "
                f"{state.problem.controller!r}, {n_loops} loops x {n_sets} worst-case sets, objective "
                f"{spec.tune.objective} (minimising the {minimised(spec.tune, limited)}), at most "
                f"{spec.tune.max_evaluations()} evaluations{certified}")


def _certificates(spec: CampaignSpec) -> int:
    """Evaluations after the search: the optimum's certificate on a plant with limits (1), else none."""
    return 1 if spec.plant.limits else 0


def _certify_best(executor, state: TuneState, store, done: set[str], record: Callable, total: int) -> None:
    """The optimum's certificate (falsify + MILP, trajectories), one more stored evaluation (resumed if done)."""
    best = _best(state)
    if best is None:
        return
    cid = CERTIFICATE_PREFIX + best.removeprefix(POINT_PREFIX)
    if cid in done:
        state.certificate = store.read_blob(cid)
        return
    task = TuneTask(cid, state.results[best].values, state.problem, traces=True, certify=True)
    for result in executor.map_unordered(evaluate_point, [task]):
        state.certificate = result
        record(result, total)


def _snap(values: tuple[float, ...], reference) -> tuple[float, ...]:
    """The reference itself for a point within round-off of it (scipy rescales x0 to [0, 1] and back)."""
    if reference is not None and all(math.isclose(v, r, rel_tol=1e-12, abs_tol=1e-15) for v, r in zip(values, reference)):
        return reference
    return values


def _landscape_points(tune: TuneSpec) -> list[tuple[float, ...]]:
    """A regular grid over the first two parameters (the others at their range centres)."""
    import itertools

    bounds = tune.bounds
    axes = [np.linspace(lo, hi, tune.landscape) if i < 2 else np.array([(lo + hi) / 2])
            for i, (lo, hi) in enumerate(bounds)]
    return [tuple(float(v) for v in p) for p in itertools.product(*axes)]


def _search(tune: TuneSpec, seed: int, reference, evaluate: Callable, polishing: Callable[[], None]) -> dict:
    """scipy's differential evolution with a generation-wide map (see the module docstring).

    ``polishing()`` is called when the polish starts, i.e. when the generations are over.
    """
    from scipy.optimize import differential_evolution, minimize

    def polish(fun, x0, **options):
        # scipy's own polish (L-BFGS-B from the best member, within the bounds), announced.
        polishing()
        return minimize(fun, x0, method="L-BFGS-B", **options)

    bounds = tune.bounds
    x0 = None
    if reference is not None and all(lo <= v <= hi for v, (lo, hi) in zip(reference, bounds)):
        x0 = np.array(reference)
    res = differential_evolution(lambda x: evaluate([x], "search")[0], bounds, maxiter=tune.maxiter,
                                 popsize=tune.popsize, tol=tune.tol, mutation=tune.mutation,
                                 recombination=tune.recombination, rng=seed, polish=polish if tune.polish else False,
                                 init="latinhypercube", updating="deferred", x0=x0,
                                 workers=lambda _f, xs: evaluate(list(xs), "search"))
    return {"x": [float(v) for v in res.x], "fun": float(res.fun), "nit": int(res.nit), "nfev": int(res.nfev),
            "success": bool(res.success), "message": str(res.message)}


# --------------------------------------------------------------------------- outputs

_LEADING = ("eval", "origin", "point")
_TRAILING = ("objective", "minimised", "worst", "bound", "margin", "feasible", "stable", "spectral_radius",
             "violation")
_CERTIFIED_FIELDS = ("worst", "bound", "gap", "status")
"""The certificate at the optimum, in ``tune.csv`` as ``certified_<field>`` (``worst``: lower, ``bound``: upper)."""


def _tune_table(spec: CampaignSpec, state: TuneState, best: str | None) -> pd.DataFrame:
    from .margins import margin

    tune = spec.tune
    cert = state.certificate.record if state.certificate is not None else None
    rows = []
    for n, (pid, origin) in enumerate(state.order):
        rec = dict(state.results[pid].record)
        worst = rec["worst"]
        row = {"eval": n, "origin": origin, "point": pid, **{p: rec[p] for p in tune.paths},
               "objective": rec["objective"], "worst": worst, "bound": rec["bound"],
               "margin": tune.limit - abs(worst) if math.isfinite(worst) else math.nan,
               "scale_margin": margin(abs(worst), tune.limit) if math.isfinite(worst) and worst else math.nan,
               **{k: v for k, v in rec.items() if k not in tune.paths and k not in ("objective", "worst", "bound")},
               "best": pid == best}
        if cert is not None:
            row |= {f"certified_{k}": cert[k] if pid == best else math.nan for k in _CERTIFIED_FIELDS}
        rows.append(row)
    df = pd.DataFrame(rows)
    first = [c for c in (*_LEADING, *tune.paths, *_TRAILING) if c in df.columns]
    return df[first + [c for c in df.columns if c not in first]]


def _best(state: TuneState) -> str | None:
    """The feasible point of least certified worst case (the first in evaluation order among ties)."""
    best, value = None, math.inf
    for pid, _ in state.order:
        res = state.results[pid]
        if res.record["feasible"] and res.fitness < value:
            best, value = pid, res.fitness
    return best


def _lfc_family(spec: CampaignSpec) -> bool:
    ptype = spec.plant.plant_type()
    return {"dP_pv", "dP_L"} <= set(ptype.inputs) and ptype.output == "df"


def _table3_rows(loop, test: str) -> list[tuple[str, str, str, float]]:
    """The 16 Table 3 steps and the worst case in every Table 3 set of ``test`` (peak |Δf| [Hz])."""
    from worstcase import worst_peak

    from ..spec.settings import PAPER_SETTINGS as s
    from .table3 import TABLE3_TESTS, table3_sets

    h = s.wc_horizon
    unit = simulate(loop, {"dP_pv": PiecewiseConstant.step(np.array([1.0, 0.0]), s.wc_t0, s.wc_tau, h),
                           "dP_L": PiecewiseConstant.step(np.array([0.0, 1.0]), s.wc_t0, s.wc_tau, h)}, h, ("df",))
    amp = np.array([[-t.dP_pv, t.dP_load] for t in TABLE3_TESTS])
    peaks = np.max(np.abs(amp @ unit["df"]), axis=1)
    out = [("Table 3 step", t.test, "Hz", float(v)) for t, v in zip(TABLE3_TESTS, peaks)]
    one = next(t for t in TABLE3_TESTS if t.test == test)
    for name, joint in table3_sets(one, s).items():
        wc = worst_peak(loop, joint, "df", lp_budget=s.wc_lp_budget)
        out.append((f"Table 3 {name} set", test, "Hz", float(wc.value)))
    return out


def _comparison(spec: CampaignSpec, state: TuneState, points: dict[str, str]) -> pd.DataFrame:
    """Each tuning (label → point id) side by side: parameters, worst, margin, step metrics, Table 3."""
    tune = spec.tune
    test = next((s.budget for s in spec.sources if isinstance(s, WorstCaseSource) and s.budget), "test16")
    columns: dict[str, dict[tuple[str, str, str], float]] = {}
    for label, pid in points.items():
        res = state.results[pid]
        rec = res.record
        col = {("parameter", p, ""): v for p, v in zip(tune.paths, res.values)}
        said = "" if not spec.plant.limits else f", {rec['minimised']}"
        col[(f"worst {tune.objective} (tune sets and loops{said})", "", "")] = rec["worst"]
        col[(f"margin to limit {tune.limit:g}", "", "")] = tune.limit - abs(rec["worst"]) if rec["stable"] else math.nan
        col |= {("nominal step", k.removeprefix("step_"), ""): v for k, v in rec.items() if k.startswith("step_")}
        items, _ = state.problem.items(res.values, grid=False)
        loop = closed_loop(*items[0].loop_key)
        if loop.stable and _lfc_family(spec) and not spec.plant.limits:  # Table 3's sets are the linear engine's
            col |= {(q, case, unit): v for q, case, unit, v in _table3_rows(loop, test)}
        columns[label] = col
    keys = list(dict.fromkeys(k for c in columns.values() for k in c))
    return pd.DataFrame([{"quantity": q, "case": case, "unit": unit,
                          **{label: c.get((q, case, unit), math.nan) for label, c in columns.items()}}
                         for q, case, unit in keys])


def _best_with_traces(spec: CampaignSpec, state: TuneState, best: str) -> TuneResult:
    """The optimum with its trajectories: re-run (linear loop) or its certificate (loop with limits), checked.

    A re-run must give the stored worst case (the engine is deterministic); a certificate's
    simulated lower bound starts from the same falsification, so it is never below a falsified
    objective's stored value.
    """
    stored = state.results[best].record["worst"]
    if spec.plant.limits:
        cert = state.certificate
        if cert is None or cert.values != state.results[best].values:
            raise RuntimeError(f"tune: best point {best}: its certificate is missing")
        falsified = spec.tune.limited_objective == FALSIFIED_OBJECTIVE
        if falsified and cert.record["worst"] < stored * (1 - 1e-9) - 1e-12:
            raise RuntimeError(f"tune: best point {best}: certified lower={cert.record['worst']!r} is below the "
                               f"falsified worst={stored!r}")
        return cert
    rerun = evaluate_point(TuneTask(best, state.results[best].values, state.problem, traces=True))
    if not math.isclose(rerun.record["worst"], stored, rel_tol=1e-9, abs_tol=1e-12):
        raise RuntimeError(f"tune: best point {best}: re-run worst={rerun.record['worst']!r} differs from the "
                           f"stored worst={stored!r}")
    return rerun


def _write_outputs(spec: CampaignSpec, state: TuneState, store) -> tuple[str, ...]:
    import json

    from ..store.outputs import write_json_atomic
    from ..store.folder import order_columns

    best = _best(state)
    files = ["tune.csv"]
    store.write_table("tune.csv", _tune_table(spec, state, best))
    labels: dict[str, str] = {}
    if state.reference is not None:
        labels["reference"] = point_id(state.reference)
    frames = []
    if best is not None:
        labels["best"] = best
        rerun = _best_with_traces(spec, state, best)
        for i, (item_id, frame) in enumerate(sorted(rerun.traces.items())):
            row = next(r for r in rerun.rows if r["item"] == item_id)
            name = f"traces/tune_best_{row['case']}_{i:02d}.csv"
            store.write_table(name, frame)
            files.append(name)
        frames.append(pd.DataFrame(rerun.rows).assign(tuning="best"))
    if "reference" in labels:
        frames.append(pd.DataFrame(state.results[labels["reference"]].rows).assign(tuning="reference"))
    results = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        columns=["campaign", "case", "scenario", "controller"])
    results = results.drop(columns=[c for c in ("solve_s",) if c in results.columns])
    store.write_table("results.csv", order_columns(results))
    files.insert(1, "results.csv")
    if labels:
        store.write_table("tune_comparison.csv", _comparison(spec, state, labels))
        files.append("tune_comparison.csv")
    limited = bool(spec.plant.limits)
    summary = {"objective": spec.tune.objective, "limit": spec.tune.limit, "parameters": list(spec.tune.paths),
               "limited_objective": spec.tune.limited_objective if limited else None,
               "minimised": minimised(spec.tune, limited), "evaluations": len(state.order), "search": state.outcome,
               "certificate": None if state.certificate is None else {
                   "point": state.certificate.id, **{k: state.certificate.record[k] for k in _CERTIFIED_FIELDS}},
               "best": None if best is None else {"point": best, **{
                   k: v for k, v in state.results[best].record.items()}},
               "reference": None if "reference" not in labels else {
                   "point": labels["reference"], **state.results[labels["reference"]].record}}
    write_json_atomic(json.loads(json.dumps(summary, default=float)), store.folder / "tune.json")
    files.append("tune.json")
    return tuple(files)


register_kind(TuneKind())
