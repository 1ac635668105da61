"""Benchmarks of issue 7: every speed claim is a ratio measured in one process run.

Run from the repository root::

    python -m tests.benchmarks.bench [--out DIR] [--quick] [--blas-threads N]

It prints one table and writes ``DIR/benchmarks.csv`` (default ``wc-out/paper``, so that
``wc-campaign report wc-out/paper`` shows it) with the columns
``benchmark, case, ours_s, baseline_s, ratio, note``; ``ratio = baseline_s / ours_s`` in every
row (> 1: ours is faster).

``throughput``
    Scenarios per second of :func:`controllers.simulate` (the ``PiecewiseConstant`` fast path
    and the per-sample-array path) vs. a plain loop calling ``control.forced_response`` once
    per scenario, on the LFC DOBC loop (12 states, dt = 1 ms), 20 s horizon, steps at t = 1 s
    with per-scenario amplitudes; peak |Δf| per scenario computed on both sides and compared
    (rel 1e-9) on the scenarios the baseline ran.
``search``
    Table 3 test 16 box set (0.1 s periods, t = 1…20 s): the exact :func:`worstcase.worst_peak`,
    cold (a fresh loop per run: step responses, bounds, re-simulation check included), vs.
    PSY-TaLiRo (dual annealing, uniform random) driving our simulator as its black box.
``wc_cost``
    The same cold worst case as a multiple of one simulation of the worst trajectory.
``scale``
    Test-16 box bounds at the physical limits, each in a fresh process with its peak RSS:
    0.1 s periods over 600 s (6 000 periods) and τ = dt over 20 s (19 000 periods).
``scaling_*``
    Worst-case time vs. number of periods, simulation time vs. batch size, with the fitted
    log-log growth exponent.

Not collected by pytest (no ``test_`` prefix); ``tests/test_bench_smoke.py`` runs it tiny.
"""

from __future__ import annotations

import argparse
import csv
import importlib.metadata
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from campaigns.kinds.paper import PAPER_SETTINGS
from campaigns.kinds.table3 import TABLE3_TESTS, Table3Test, table3_sets
from campaigns.threads import loaded_blas_threads, pin_blas_threads
from controllers import (
    ClosedLoop,
    PiecewiseConstant,
    lfc_dobc,
    lfc_loop,
    simulate,
    step_input,
)
from worstcase import BudgetSet, JointSet, PeriodGrid, to_inputs, worst_peak

__all__ = [
    "CSV_COLUMNS",
    "FULL",
    "QUICK",
    "BenchSettings",
    "BenchmarkCheckError",
    "cold_worst_case",
    "Row",
    "format_table",
    "growth_exponent",
    "lscpu_head",
    "machine",
    "main",
    "run",
    "scaling_batch",
    "scale_rows",
    "scaling_periods",
    "throughput",
    "worst_vs_search",
    "worstcase_cost",
    "write_csv",
]

CSV_COLUMNS = ("benchmark", "case", "ours_s", "baseline_s", "ratio", "note", "peak_rss_mb")
PEAK_RTOL = 1e-9
"""Relative agreement of our peaks with forced_response's (same recursion, round-off only)."""
TARGET_RATIO = 100.0
"""Issue 7 targets: throughput ≥ 100×, worst case ≥ 100× faster than the 4 000-evaluation search."""
TARGET_SEARCH_BUDGET = 4_000
"""The search budget the worst-case time target refers to [evaluations]."""
TARGET_SEARCH_RATIO = 1_000.0
"""Issue 13: the cold worst case ≥ 1 000× faster than the 4 000-evaluation search."""
TARGET_SIMULATIONS = 5.0
"""Issue 13: the cold worst case costs ≤ 5 simulations of the same horizon."""
TARGET_SCALE_S, TARGET_SCALE_MB = 60.0, 1024.0
"""Issue 13: each scale case < 60 s and < 1 GB peak RSS."""


class BenchmarkCheckError(AssertionError):
    """A correctness check inside a benchmark failed (the timing would be meaningless)."""


@dataclass(frozen=True, slots=True)
class Row:
    """One benchmark result.

    Attributes
    ----------
    benchmark, case, note : str
        Labels; ``note`` says what was measured, how, and whether a target is met.
    ours_s, baseline_s : float
        Wall times [s] (NaN when there is no baseline).
    ours_peak, baseline_peak : float
        Peaks |Δf| [Hz] behind the row, where they apply (not in the CSV; the note has them).
    max_rel_diff : float
        Largest relative peak difference ours vs. baseline on the scenarios both ran.
    peak_rss_mb : float
        Peak resident memory [MB] of the process that ran ours (scale rows: a fresh process;
        others: this process so far, NaN where not recorded).
    """

    benchmark: str
    case: str
    ours_s: float
    baseline_s: float = math.nan
    note: str = ""
    ours_peak: float = math.nan
    baseline_peak: float = math.nan
    max_rel_diff: float = math.nan
    peak_rss_mb: float = math.nan

    @property
    def ratio(self) -> float:
        """baseline_s / ours_s (NaN without a baseline)."""
        if not (math.isfinite(self.baseline_s) and math.isfinite(self.ours_s)) or self.ours_s <= 0:
            return math.nan
        return self.baseline_s / self.ours_s


@dataclass(frozen=True, slots=True)
class BenchSettings:
    """Sizes of one benchmark run.

    Attributes
    ----------
    horizon, t_step, period : float
        Throughput scenarios: horizon [s], step time [s], PiecewiseConstant period [s].
    sizes : tuple of int
        Numbers of scenarios of the throughput rows.
    chunk : int
        Scenarios simulated per call (bounds memory: one chunk of Δf is chunk × 20 001 floats).
    baseline_sample : int
        forced_response scenarios run (and extrapolated) when a size exceeds ``baseline_full_max``.
    baseline_full_max : int
        Sizes up to this run the baseline on every scenario.
    seed : int
        Seed of the step amplitudes and of the search runs.
    search_budgets : tuple of int
        Evaluations per search run.
    search_optimizers : tuple of str
        PSY-TaLiRo optimisers (``"DualAnnealing"``, ``"UniformRandom"``).
    repeats : int
        Our timings are the median of up to this many runs (fewer when one run exceeds 2 s).
    periods_tau : tuple of int
        Numbers of periods of the worst-case scaling over t = 0…20 s (τ = 20 s / n).
    periods_horizon : tuple of int
        Numbers of periods of the worst-case scaling at τ = 0.1 s (horizon = 1 s + n·τ).
    batches : tuple of int
        Batch sizes of the simulation scaling (PiecewiseConstant path).
    batches_arrays : tuple of int
        Batch sizes of the simulation scaling (per-sample-array path).
    test : str
        Table 3 test of the search and scaling sets.
    scale : bool
        Run the ``scale`` rows (600 s horizon, τ = dt; each in a fresh process).
    """

    horizon: float = 20.0
    t_step: float = 1.0
    period: float = 0.1
    sizes: tuple[int, ...] = (100, 1_000, 10_000)
    chunk: int = 1_000
    baseline_sample: int = 20
    baseline_full_max: int = 100
    seed: int = 2023
    search_budgets: tuple[int, ...] = (1_000, 4_000)
    search_optimizers: tuple[str, ...] = ("DualAnnealing", "UniformRandom")
    repeats: int = 3
    periods_tau: tuple[int, ...] = (50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000, 20_000)
    periods_horizon: tuple[int, ...] = (50, 100, 200, 500, 1_000, 2_000, 6_000)
    batches: tuple[int, ...] = (1, 3, 10, 30, 100, 300, 1_000, 3_000)
    batches_arrays: tuple[int, ...] = (1, 3, 10, 30, 100, 300, 1_000)
    test: str = "test16"
    scale: bool = False

    def __post_init__(self) -> None:
        for name in ("chunk", "baseline_sample", "repeats", "seed"):
            if getattr(self, name) < 1:
                raise ValueError(f"BenchSettings: {name}={getattr(self, name)!r} must be >= 1")
        for name in ("sizes", "search_budgets", "periods_tau", "periods_horizon", "batches", "batches_arrays"):
            if any(v < 1 for v in getattr(self, name)):
                raise ValueError(f"BenchSettings: {name}={getattr(self, name)!r} must be >= 1 each")
        bad = set(self.search_optimizers) - {"DualAnnealing", "UniformRandom"}
        if bad:
            raise ValueError(f"BenchSettings: search_optimizers={sorted(bad)!r} must be DualAnnealing/UniformRandom")


FULL = BenchSettings(scale=True)
"""The sizes of issues 7 and 13."""

QUICK = BenchSettings(sizes=(100,), chunk=100, baseline_sample=5, baseline_full_max=0, search_budgets=(100,),
                      repeats=1, periods_tau=(50, 100, 200), periods_horizon=(50, 100), batches=(1, 10, 100),
                      batches_arrays=(1, 10, 100))
"""A smoke run (< 60 s)."""


# --------------------------------------------------------------------------- helpers

def _timed(fn: Callable[[], object], repeats: int, budget: float = 2.0) -> tuple[float, object]:
    """Median wall time [s] of up to ``repeats`` calls (stops early once a call exceeds ``budget``)."""
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
        if times[-1] > budget:
            break
    return statistics.median(times), result


def _rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))) if a.size else 0.0


def _test(name: str) -> Table3Test:
    for t in TABLE3_TESTS:
        if t.test == name:
            return t
    raise ValueError(f"test={name!r} not in {[t.test for t in TABLE3_TESTS]}")


def _df_only(loop: ClosedLoop) -> ct.StateSpace:
    """The loop's discrete system restricted to the Δf output (what the baseline needs)."""
    s = loop.system
    i = loop.outputs.index("df")
    return ct.ss(s.A, s.B, s.C[[i]], s.D[[i]], s.dt)


def _forced_peak(sys_df: ct.StateSpace, t: np.ndarray, u: np.ndarray) -> float:
    """Baseline: one control.forced_response call, peak |Δf| [Hz]."""
    y = ct.forced_response(sys_df, T=t, U=u).outputs
    return float(np.max(np.abs(y)))


def growth_exponent(x: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of log y vs. log x (time ∝ x^slope)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size < 2:
        return math.nan
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def _g(v: float) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.4g}"


# --------------------------------------------------------------------------- 1. throughput

def _amplitudes(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-scenario steps: a PV drop and a load rise, each 5…100 % of the printed test-16 step."""
    t16 = _test("test16")
    rng = np.random.default_rng([seed, n])
    return -t16.dP_pv * rng.uniform(0.05, 1.0, n), t16.dP_load * rng.uniform(0.05, 1.0, n)


def _ours_peaks(loop: ClosedLoop, a_pv: np.ndarray, a_l: np.ndarray, s: BenchSettings, path: str) -> np.ndarray:
    """Peak |Δf| of every scenario, simulated ``s.chunk`` at a time through our simulator."""
    n_samples = round(s.horizon / loop.dt) + 1
    t = np.arange(n_samples) * loop.dt
    peaks = np.empty(a_pv.size)
    for lo in range(0, a_pv.size, s.chunk):
        sl = slice(lo, min(lo + s.chunk, a_pv.size))
        if path == "pc":
            inputs = {"dP_pv": PiecewiseConstant.step(a_pv[sl], s.t_step, s.period, s.horizon),
                      "dP_L": PiecewiseConstant.step(a_l[sl], s.t_step, s.period, s.horizon)}
        else:
            inputs = {"dP_pv": step_input(t, a_pv[sl], s.t_step), "dP_L": step_input(t, a_l[sl], s.t_step)}
        df = simulate(loop, inputs, s.horizon, ("df",))["df"]
        peaks[sl] = np.max(np.abs(df), axis=1)
    return peaks


def throughput(loop: ClosedLoop, s: BenchSettings = FULL) -> list[Row]:
    """Rows ``throughput``: ours (both input paths) vs. forced_response per scenario.

    Raises
    ------
    BenchmarkCheckError
        If a peak of ours differs from forced_response's by more than :data:`PEAK_RTOL`.
    """
    sys_df = _df_only(loop)
    n_samples = round(s.horizon / loop.dt) + 1
    t = np.arange(n_samples) * loop.dt
    _ours_peaks(loop, *_amplitudes(2, s.seed), s, "pc")  # warm the lifted-matrix caches of both paths
    _ours_peaks(loop, *_amplitudes(2, s.seed), s, "arr")
    _forced_peak(sys_df, t, np.zeros((2, n_samples)))
    rows = []
    for n in s.sizes:
        a_pv, a_l = _amplitudes(n, s.seed)
        if n <= s.baseline_full_max:
            idx = np.arange(n)
        else:
            idx = np.sort(np.random.default_rng([s.seed, n, 1]).choice(n, min(s.baseline_sample, n), replace=False))
        t0 = time.perf_counter()
        base = np.array([_forced_peak(sys_df, t, np.vstack([step_input(t, a_pv[i], s.t_step)[0],
                                                            step_input(t, a_l[i], s.t_step)[0]])) for i in idx])
        base_s = (time.perf_counter() - t0) * n / idx.size
        how = (f"baseline run on all {n}" if idx.size == n else
               f"baseline sampled: {idx.size} of {n} scenarios run, time extrapolated ×{n / idx.size:g}")
        for path, label in (("pc", "PiecewiseConstant steps"), ("arr", "per-sample arrays")):
            ours_s, peaks = _timed(lambda a=a_pv, b=a_l, p=path: _ours_peaks(loop, a, b, s, p), s.repeats)
            rel = _rel_diff(peaks[idx], base)
            if rel > PEAK_RTOL:
                raise BenchmarkCheckError(f"throughput n={n} path={path!r}: peaks differ from forced_response "
                                          f"by rel={rel:.3g} > {PEAK_RTOL}")
            ratio = base_s / ours_s
            met = "met" if ratio >= TARGET_RATIO else f"MISSED ({ratio / TARGET_RATIO:.2f} of it)"
            chunks = f"in chunks of {s.chunk}" if n > s.chunk else "one call"
            note = (f"{n / ours_s:.4g} vs {n / base_s:.4g} scenarios/s; {how}; ours {chunks}; "
                    f"peak |Δf| max {peaks.max():.4f} Hz, max rel diff vs forced_response {rel:.1e} "
                    f"on {idx.size}; target ≥{TARGET_RATIO:g}× {met}")
            rows.append(Row("throughput", f"{n} scenarios, {label}", ours_s, base_s, note,
                            float(peaks[idx].max()), float(base.max()), rel))
    return rows


# --------------------------------------------------------------------------- 2. worst case vs search

@dataclass(slots=True)
class BlackBox:
    """Peak |Δf| [Hz] of one decision vector (per-period ΔP_PV then ΔP_L), by ``simulator``.

    ``simulator`` is :func:`controllers.simulate` for a linear loop, or
    :func:`controllers.simulate_limited` for a loop with limits (bench_limits).
    """

    loop: object
    joint: JointSet
    simulator: object = simulate
    calls: int = 0
    sim_s: float = 0.0
    best: float = -math.inf
    best_x: np.ndarray | None = field(default=None, repr=False)

    def __call__(self, x: np.ndarray) -> float:
        t0 = time.perf_counter()
        r = self.simulator(self.loop, to_inputs(self.joint, np.asarray(x, float)), self.joint.grid.horizon, ("df",))
        peak = float(np.max(np.abs(r["df"])))
        self.sim_s += time.perf_counter() - t0
        self.calls += 1
        if peak > self.best:
            self.best, self.best_x = peak, np.array(x, float)
        return peak


def _psy_taliro_version() -> str | None:
    try:
        return importlib.metadata.version("psy-taliro")
    except importlib.metadata.PackageNotFoundError:
        return None


def search_staliro(box: BlackBox, lo: np.ndarray, hi: np.ndarray, optimizer: str, budget: int, seed: int) -> str:
    """PSY-TaLiRo 3.x: one run of ``optimizer`` minimising −peak over the box."""
    import staliro
    from staliro.optimizers import DualAnnealing, UniformRandom

    names = [f"x{i:04d}" for i in range(lo.size)]
    options = staliro.TestOptions(static_inputs={k: (float(a), float(b)) for k, a, b in zip(names, lo, hi)},
                                  iterations=budget, seed=seed, runs=1)

    @staliro.costfunc
    def cost(inputs):
        return -box(np.asarray(inputs.sample.values, float))

    opt = DualAnnealing() if optimizer == "DualAnnealing" else UniformRandom()
    runs = staliro.staliro(cost, opt, options)
    found = -min(e.cost for e in runs[0].evaluations)
    if not math.isclose(found, box.best, rel_tol=1e-12):
        raise BenchmarkCheckError(f"psy-taliro best={found!r} != black-box best={box.best!r}")
    return f"PSY-TaLiRo {_psy_taliro_version()} {optimizer}"


def search_scipy(box: BlackBox, lo: np.ndarray, hi: np.ndarray, optimizer: str, budget: int, seed: int) -> str:
    """Fallback without psy-taliro: the same two searches written with scipy / numpy."""
    from scipy.optimize import dual_annealing

    if optimizer == "DualAnnealing":
        dual_annealing(lambda x: -box(x), list(zip(lo, hi)), maxfun=budget, no_local_search=True,
                       rng=np.random.default_rng(seed))
    else:
        for x in np.random.default_rng(seed).uniform(lo, hi, size=(budget, lo.size)):
            box(x)
    return f"FALLBACK scipy/numpy {optimizer} (psy-taliro unavailable)"


def worst_vs_search(loop: ClosedLoop, joint: JointSet, s: BenchSettings = FULL,
                    backend: str = "auto") -> tuple[list[Row], object]:
    """Rows ``search``: exact worst case vs. each optimiser × budget; also returns the WorstCase.

    ``backend`` is ``"auto"`` (PSY-TaLiRo when importable, else the scipy fallback, said in the
    note), ``"psy-taliro"`` or ``"scipy"``.

    Raises
    ------
    BenchmarkCheckError
        If a search finds a peak above the exact worst case, or leaves the box.
    """
    ours_s, wc = cold_worst_case(joint, max(5, s.repeats))
    lo, hi = joint.deviation_bounds()
    fallback_reason = ""
    if backend == "auto":
        try:
            import staliro  # noqa: F401
            from staliro.optimizers import DualAnnealing, UniformRandom  # noqa: F401
            backend = "psy-taliro"
        except Exception as exc:  # noqa: BLE001 - any failure of the optional extra means the fallback
            backend, fallback_reason = "scipy", f" ({type(exc).__name__}: {exc})"
    if backend not in ("psy-taliro", "scipy"):
        raise ValueError(f"worst_vs_search: backend={backend!r} must be 'auto', 'psy-taliro' or 'scipy'")
    search = search_staliro if backend == "psy-taliro" else search_scipy
    rows = []
    for optimizer in s.search_optimizers:
        for budget in s.search_budgets:
            box = BlackBox(loop, joint)
            t0 = time.perf_counter()
            label = search(box, lo, hi, optimizer, budget, s.seed)
            base_s = time.perf_counter() - t0
            if box.best_x is not None and not (np.all(box.best_x >= lo - 1e-12) and np.all(box.best_x <= hi + 1e-12)):
                raise BenchmarkCheckError(f"{label}: best sample leaves the box")
            if box.best > wc.value * (1 + 1e-9):
                raise BenchmarkCheckError(f"{label}: found peak={box.best!r} > exact worst case={wc.value!r}")
            ratio = base_s / ours_s
            met = ("met" if ratio >= TARGET_SEARCH_RATIO else f"MISSED ({ratio / TARGET_SEARCH_RATIO:.2f} of it)")
            note = (f"{label}{fallback_reason}, seed {s.seed}, {box.calls} evaluations "
                    f"({box.sim_s:.3g} s of it in our simulator): peak found {box.best:.4f} Hz vs exact "
                    f"{wc.value:.4f} Hz (certified bound {wc.bound:.4f}, {wc.method}; "
                    f"{100 * box.best / wc.value:.0f} % of it)")
            if budget == TARGET_SEARCH_BUDGET:
                note += f"; ours cold; target time ≥{TARGET_SEARCH_RATIO:g}× less {met}; target peak ≥ theirs met"
            rows.append(Row("search", f"{joint.n_periods}-period box, {optimizer}, {budget} evaluations",
                            ours_s, base_s, note, wc.value, box.best))
    return rows, wc


def _peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MB] (Linux ru_maxrss is in kB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cold_worst_case(joint: JointSet, repeats: int) -> tuple[float, object]:
    """Median time [s] of :func:`worst_peak` on a fresh LFC DOBC loop per run: step responses,
    bounds, search and the re-simulation check all included (nothing cached)."""
    loops = [lfc_loop(dobc=lfc_dobc()) for _ in range(repeats)]
    joint.feasibility()  # the set's own (cached) emptiness test is not the engine's work
    times, wc = [], None
    for lp in loops:
        t0 = time.perf_counter()
        wc = worst_peak(lp, joint, "df")
        times.append(time.perf_counter() - t0)
    return statistics.median(times), wc


def _own_peak_rss_mb() -> float:
    """This process's own peak RSS [MB]: VmHWM (ru_maxrss survives exec on Linux, so a spawned
    child would report its parent's peak)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) / 1024.0
    return _peak_rss_mb()


def _scale_case(which: str) -> tuple[float, float, float, float, str, int]:
    """One scale case in this (fresh) process: (seconds, peak, bound, peak RSS MB, method, periods)."""
    grid = PeriodGrid(1.0, 601.0, 0.1) if which == "horizon" else PeriodGrid(1.0, 20.0, 1e-3)
    joint = _box_set(_test("test16"), grid)
    loop = lfc_loop(dobc=lfc_dobc())
    t0 = time.perf_counter()
    wc = worst_peak(loop, joint, "df")
    return time.perf_counter() - t0, wc.value, wc.bound, _own_peak_rss_mb(), wc.method, grid.n_periods


def scale_rows() -> list[Row]:
    """Rows ``scale``: 600 s at τ = 0.1 s and τ = dt over 20 s, each in a fresh process
    (multiprocessing ``spawn``) so that its peak RSS is its own."""
    import multiprocessing as mp

    rows = []
    ctx = mp.get_context("spawn")
    for which, label in (("horizon", "τ = 0.1 s, t = 1…601 s"), ("tau", "τ = dt = 1 ms, t = 1…20 s")):
        with ctx.Pool(1) as pool:
            el, peak, bound, rss, method, n = pool.apply(_scale_case, (which,))
        met = "met" if el < TARGET_SCALE_S and rss < TARGET_SCALE_MB else "MISSED"
        rows.append(Row("scale", f"{n} periods, {label}", el, math.nan,
                        f"{method}, peak {peak:.6f} Hz, bound {bound:.6f} (gap {(bound - peak) / peak:.1e}); "
                        f"peak RSS {rss:.0f} MB; target < {TARGET_SCALE_S:g} s and < {TARGET_SCALE_MB:g} MB {met}",
                        peak, peak_rss_mb=rss))
    return rows


def worstcase_cost(loop: ClosedLoop, wc, ours_s: float, horizon: float, s: BenchSettings = FULL) -> list[Row]:
    """Rows ``wc_cost``: the worst-case time ``ours_s`` [s] vs. one simulation of the worst
    trajectory ``wc.inputs`` over ``horizon`` [s], by simulate() and by forced_response."""
    simulate(loop, wc.inputs, horizon, ("df",))
    sim_s, r = _timed(lambda: simulate(loop, wc.inputs, horizon, ("df",)), max(20, s.repeats))
    n_samples = r.t.size
    u = np.vstack([wc.inputs[k].samples(loop.dt, n_samples)[0] for k in loop.inputs])
    sys_df = _df_only(loop)
    fr_s, fr_peak = _timed(lambda: _forced_peak(sys_df, r.t, u), s.repeats)
    ours_peak = float(np.max(np.abs(r["df"][0])))
    rel = _rel_diff(np.array([ours_peak]), np.array([fr_peak]))
    if rel > PEAK_RTOL:
        raise BenchmarkCheckError(f"wc_cost: simulate peak={ours_peak!r} vs forced_response={fr_peak!r}")
    rows = []
    for label, one in (("one simulate() of the worst trajectory", sim_s),
                       ("one control.forced_response of it", fr_s)):
        note = (f"cold worst case = {ours_s / one:.4g} × one simulation ({horizon:g} s, 1 scenario); "
                f"peak {ours_peak:.4f} Hz both ways")
        if label.startswith("one simulate"):
            met = "met" if ours_s <= TARGET_SIMULATIONS * one else "MISSED"
            note += f"; target ≤ {TARGET_SIMULATIONS:g} simulations {met}"
        rows.append(Row("wc_cost", label, ours_s, one, note, ours_peak, fr_peak, rel, _peak_rss_mb()))
    return rows


# --------------------------------------------------------------------------- 3. scaling

def _box_set(test: Table3Test, grid: PeriodGrid) -> JointSet:
    """The Table 3 ``box`` set of ``test`` on another grid (box = budget bounds)."""
    p = PAPER_SETTINGS
    return JointSet((BudgetSet.paper("dP_pv", grid, p.pv_forecast, test.zeta_l_pv, test.zeta_u_pv),
                     BudgetSet.paper("dP_L", grid, p.load_forecast, test.zeta_l_load, test.zeta_u_load)))


def scaling_periods(loop: ClosedLoop, counts: Sequence[int], vary: str, s: BenchSettings = FULL,
                    span: float = 20.0, tau: float = 0.1) -> list[Row]:
    """Rows ``scaling_wc_<vary>``: worst_peak time vs. number of periods, plus a fit row.

    ``vary="tau"``: periods on t = 0…``span`` s, τ = span/n (samples fixed, columns grow; t0 = 0
    because the worst trajectory must start on the τ grid);
    ``vary="horizon"``: τ fixed, t = 1 s … 1 s + n·τ (samples and columns grow).
    """
    if vary not in ("tau", "horizon"):
        raise ValueError(f"scaling_periods: vary={vary!r} must be 'tau' or 'horizon'")
    test = _test(s.test)
    rows, ns, ts = [], [], []
    for n in counts:
        grid = PeriodGrid(0.0, span, span / n) if vary == "tau" else PeriodGrid(1.0, 1.0 + n * tau, tau)
        joint = _box_set(test, grid)
        if n == counts[0]:
            worst_peak(loop, joint, "df")  # warm-up once
        el, wc = _timed(lambda j=joint: worst_peak(loop, j, "df"), s.repeats)
        ns.append(n)
        ts.append(el)
        rows.append(Row(f"scaling_wc_{vary}", f"{n} periods", el, math.nan,
                        f"τ={grid.tau:g} s, t={grid.t0:g}…{grid.horizon:g} s, {wc.method}, peak {wc.value:.4f} Hz",
                        wc.value, peak_rss_mb=_peak_rss_mb()))
    k = growth_exponent(ns, ts)
    rows.append(Row(f"scaling_wc_{vary}", "fit", math.nan, math.nan,
                    f"log-log growth exponent {k:.3f} (worst-case time ∝ n_periods^{k:.2f}, n={ns[0]}…{ns[-1]})"))
    return rows


def scaling_batch(loop: ClosedLoop, batches: Sequence[int], path: str, s: BenchSettings = FULL) -> list[Row]:
    """Rows ``scaling_sim_<path>``: one simulate() call's time vs. batch size, plus a fit row."""
    if path not in ("pc", "arr"):
        raise ValueError(f"scaling_batch: path={path!r} must be 'pc' or 'arr'")
    n_samples = round(s.horizon / loop.dt) + 1
    t = np.arange(n_samples) * loop.dt
    rows, ts = [], []
    for b in batches:
        a_pv, a_l = _amplitudes(b, s.seed)
        if path == "pc":
            inputs = {"dP_pv": PiecewiseConstant.step(a_pv, s.t_step, s.period, s.horizon),
                      "dP_L": PiecewiseConstant.step(a_l, s.t_step, s.period, s.horizon)}
        else:
            inputs = {"dP_pv": step_input(t, a_pv, s.t_step), "dP_L": step_input(t, a_l, s.t_step)}
        if b == batches[0]:
            simulate(loop, inputs, s.horizon, ("df",))  # warm-up once
        el, _ = _timed(lambda u=inputs: simulate(loop, u, s.horizon, ("df",)), max(s.repeats, 5 if b <= 100 else 1))
        ts.append(el)
        rows.append(Row(f"scaling_sim_{path}", f"batch {b}", el, math.nan,
                        f"{b / el:.4g} scenarios/s, {s.horizon:g} s at dt={loop.dt:g} s, Δf only"))
    k = growth_exponent(batches, ts)
    big = [i for i, b in enumerate(batches) if b >= 100]
    k_big = growth_exponent([batches[i] for i in big], [ts[i] for i in big]) if len(big) >= 2 else math.nan
    rows.append(Row(f"scaling_sim_{path}", "fit", math.nan, math.nan,
                    f"log-log growth exponent {k:.3f} over batch {batches[0]}…{batches[-1]}"
                    + (f", {k_big:.3f} over batch ≥ 100" if math.isfinite(k_big) else "")))
    return rows


# --------------------------------------------------------------------------- run, output

def machine() -> str:
    """One line: CPU, cores, python/numpy/scipy/control/psy-taliro versions, BLAS threads, load."""
    import scipy

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = " ".join(f"{v:.2f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    blas = ", ".join(str(n) for n in sorted(set(loaded_blas_threads().values())))
    return (f"{cpu}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}; python "
            f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, control "
            f"{ct.__version__}, psy-taliro {_psy_taliro_version() or 'not installed'}; BLAS threads {blas}; "
            f"load average {load}")


def lscpu_head(lines: int = 10) -> str:
    """``lscpu | head`` when lscpu exists (for docs/benchmarks.md)."""
    if shutil.which("lscpu") is None:
        return ""
    out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    return "\n".join(out.splitlines()[:lines])


def run(s: BenchSettings = FULL, backend: str = "auto", progress: Callable[[str], None] | None = None) -> list[Row]:
    """Every benchmark in one process, in order; returns the rows (machine row last)."""
    say = progress or (lambda msg: None)
    loop = lfc_loop(dobc=lfc_dobc())
    if loop.system.nstates != 12 or loop.dt != 1e-3:
        raise BenchmarkCheckError(f"LFC DOBC loop has nstates={loop.system.nstates}, dt={loop.dt} (expected 12, 1e-3)")
    start = machine()
    say(f"machine: {start}")
    rows: list[Row] = []
    say("1/3 throughput")
    rows += throughput(loop, s)
    say("2/3 worst case vs search")
    joint = table3_sets(_test(s.test))["box"]
    search_rows, wc = worst_vs_search(loop, joint, s, backend)
    rows += search_rows
    rows += worstcase_cost(loop, wc, search_rows[0].ours_s, joint.grid.horizon, s)
    if s.scale:
        say("3/3 scale (fresh processes) and scaling")
        rows += scale_rows()
    else:
        say("3/3 scaling")
    rows += scaling_periods(loop, s.periods_tau, "tau", s)
    rows += scaling_periods(loop, s.periods_horizon, "horizon", s)
    rows += scaling_batch(loop, s.batches, "pc", s)
    rows += scaling_batch(loop, s.batches_arrays, "arr", s)
    rows.append(Row("machine", "this run", math.nan, math.nan, f"{start}; load average at end "
                    + (" ".join(f"{v:.2f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a")))
    return rows


def _csv_value(v: float) -> str:
    return "" if not math.isfinite(v) else repr(float(v))


def write_csv(rows: Sequence[Row], path: Path) -> Path:
    """Write ``benchmarks.csv`` with :data:`CSV_COLUMNS` (NaN as empty)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            w.writerow([r.benchmark, r.case, _csv_value(r.ours_s), _csv_value(r.baseline_s), _csv_value(r.ratio),
                        r.note, _csv_value(r.peak_rss_mb)])
    return path


def format_table(rows: Sequence[Row]) -> str:
    """A Markdown table of the rows (the README pastes it)."""
    out = ["| benchmark | case | ours [s] | baseline [s] | ratio | peak RSS [MB] | note |",
           "|---|---|---:|---:|---:|---:|---|"]
    for r in rows:
        note = r.note.replace("|", "\\|")
        out.append(f"| {r.benchmark} | {r.case} | {_g(r.ours_s)} | {_g(r.baseline_s)} | {_g(r.ratio)} | "
                   f"{_g(r.peak_rss_mb)} | {note} |")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m tests.benchmarks.bench [--out DIR] [--quick] [--blas-threads N]``."""
    ap = argparse.ArgumentParser(prog="python -m tests.benchmarks.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("wc-out/paper"), help="folder of benchmarks.csv")
    ap.add_argument("--quick", action="store_true", help="small sizes, a smoke run (< 60 s)")
    ap.add_argument("--backend", choices=("auto", "psy-taliro", "scipy"), default="auto",
                    help="search baseline (auto: psy-taliro when installed, else scipy, said in the notes)")
    ap.add_argument("--blas-threads", type=int, default=1,
                    help="BLAS threads for both sides and the fresh processes (0: library default)")
    args = ap.parse_args(argv)
    if args.blas_threads < 0:
        ap.error(f"--blas-threads={args.blas_threads}: must be >= 0")
    if args.blas_threads:
        pin_blas_threads(args.blas_threads)
    s = QUICK if args.quick else FULL
    t0 = time.perf_counter()
    print(lscpu_head(), file=sys.stderr)
    try:
        rows = run(s, args.backend, progress=lambda m: print(f"[bench {time.perf_counter() - t0:6.1f} s] {m}",
                                                             file=sys.stderr, flush=True))
    except BenchmarkCheckError as exc:
        print(f"bench: check failed: {exc}", file=sys.stderr)
        return 2
    path = write_csv(rows, args.out / "benchmarks.csv")
    print(format_table(rows))
    print(f"\nwrote {path} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
