"""Benchmarks of issue 19: the worst case of the paper's LFC loops with the diesel unit's limits.

Run from the repository root::

    python -m tests.benchmarks.bench_limits [--out DIR] [--quick] [--backend auto|psy-taliro|scipy]

It prints one table and writes ``DIR/benchmarks_limits.csv`` (default ``wc-out/paper``) with the
columns of ``tests/benchmarks/bench.py``; ``ratio = baseline_s / ours_s``. BLAS runs on one
thread on both sides. The loops are the paper's Integral and DOBC LFC loops
(:data:`campaigns.kinds.paper.PAPER_SETTINGS`) with :data:`controllers.DIESEL_LIMITS` (governor
deadband ±0.036 Hz, GRC 1 p.u./s, output ±0.5 p.u.) at dt = :data:`DT`, on the Table 3
test-16 box set (:func:`campaigns.kinds.table3.table3_sets`, 190 periods of 0.1 s per channel).

``limits_search``
    :func:`worstcase.falsify` (linear seed, sequential LP, ≤ 400 simulations; the median of
    :data:`FALSIFY_REPEATS` runs) vs. PSY-TaLiRo (DualAnnealing, UniformRandom; 4 000
    evaluations) driving the same limited-loop simulator as its black box, in this process.
    Targets: our peak ≥ theirs, ≥ 100× less time. The note adds each side's time per
    simulation and the ratio with each side's time counted in its own simulations.
``limits_falsify``
    The falsifier alone: median time, simulations, and where the time goes (simulation,
    adjoint gradients, LPs, the linear seed), from :attr:`worstcase.Falsification.time_split`.
``limits_milp``
    :func:`worstcase.certify` at dt = :data:`DT` with the falsified incumbent and a 120 s limit:
    lower, upper, gap, status. Target: gap ≤ 1 %.
``limits_milp_dt``
    The same certificate on the same set at coarser sample times, to find the finest dt at
    which it closes within the time limit.
``limits_inactive``
    Every limit wide: lower = upper = the linear engine's worst case (1e-9).
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__":  # before numpy loads: both sides on one BLAS thread
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")

import argparse
import math
import statistics
import time
from dataclasses import dataclass, replace
from pathlib import Path

from campaigns.kinds.paper import PAPER_SETTINGS
from campaigns.kinds.table3 import TABLE3_TESTS, table3_sets
from controllers import (DIESEL_LIMITS, Integral, LimitedLoop, RateLimit, Saturation, lfc_dobc, lfc_limited_loop,
                         simulate_limited)
from tests.benchmarks.bench import BenchmarkCheckError, Row, format_table, lscpu_head, write_csv
from tests.benchmarks.bench import BlackBox, search_scipy, search_staliro  # the issue-7 search harness, reused as is
from worstcase import CERTIFIED_GAP, JointSet, certify, falsify, worst_peak

__all__ = ["DT", "MILP_TIME_LIMIT", "MILP_DTS", "FALSIFY_REPEATS", "LimitsSettings", "FULL", "QUICK", "limited_loops",
           "search_rows", "falsify_rows",
           "milp_rows", "horizon_rows", "landscape_rows", "inactive_rows", "run", "main", "MILP_HORIZONS",
           "LANDSCAPE_STARTS", "LANDSCAPE_RANDOM_SEEDS"]

DT = 0.02
"""Sample time of the limited loops [s] (issue 19's MILP target)."""
MILP_TIME_LIMIT = 120.0
"""HiGHS time limit of each certificate [s] (issue 19's target)."""
MILP_DTS = (0.1, 0.05)
"""Coarser sample times [s] tried for the finest dt at which the certificate closes."""
MILP_HORIZONS = (1.5, 2.0)
"""Set horizons [s] (the disturbance acts from t0 = 1 s) tried at dt = DT for the longest
horizon at which the certificate closes (measured: 1.5 s closes, 2 s does not)."""
LANDSCAPE_STARTS = 100
"""Falsifier runs (seeds 0, 1, …) whose spread shows how many local worst cases the limited loops have."""
LANDSCAPE_RANDOM_SEEDS = 4
"""Random start vertices per landscape run (the default is :data:`worstcase.N_RANDOM_SEEDS`)."""
TARGET_RATIO = 100.0
"""Issue 19: falsification ≥ 100× less time than the 4 000-evaluation search."""
TARGET_SIMULATIONS = 400
"""Issue 19: falsification within 400 simulations."""
FALSIFY_REPEATS = 3
"""Runs of the falsifier per loop: its time is their median (a run takes about a second, the
black box's a few minutes, so one run would weigh a load swing of a second against minutes)."""


@dataclass(frozen=True, slots=True)
class LimitsSettings:
    """Sizes of one benchmark run: search budget [evaluations], MILP time limit [s], seed."""

    budget: int = 4_000
    optimizers: tuple[str, ...] = ("DualAnnealing", "UniformRandom")
    milp_time_limit: float = MILP_TIME_LIMIT
    milp_dts: tuple[float, ...] = MILP_DTS
    milp_horizons: tuple[float, ...] = MILP_HORIZONS
    landscape_starts: int = LANDSCAPE_STARTS
    seed: int = 2023


FULL = LimitsSettings()
QUICK = LimitsSettings(budget=50, milp_time_limit=5.0, milp_dts=(), milp_horizons=(1.5,), landscape_starts=3)


def limited_loops(dt: float = DT, limits=DIESEL_LIMITS) -> dict[str, LimitedLoop]:
    """The paper's Integral and DOBC LFC loops with ``limits`` (the settings of Table 3)."""
    s = PAPER_SETTINGS
    base = Integral(s.K_i)
    return {"Integral": lfc_limited_loop(s.lfc, base, None, limits, dt=dt),
            "DOBC": lfc_limited_loop(s.lfc, base, lfc_dobc(s.lfc, s.q_order, s.q_lambda), limits, dt=dt)}


def test16_box(horizon: float | None = None) -> JointSet:
    """The Table 3 test-16 box set, over the paper's horizon or cut at ``horizon`` [s]."""
    s = PAPER_SETTINGS if horizon is None else replace(PAPER_SETTINGS, wc_horizon=horizon)
    return table3_sets(next(t for t in TABLE3_TESTS if t.test == "test16"), s)["box"]


def _backend(backend: str) -> tuple[object, str]:
    if backend in ("auto", "psy-taliro"):
        try:
            import staliro  # noqa: F401
            from staliro.optimizers import DualAnnealing, UniformRandom  # noqa: F401
            return search_staliro, ""
        except Exception as exc:  # noqa: BLE001 - any failure of the optional extra means the fallback
            if backend == "psy-taliro":
                raise
            return search_scipy, f" ({type(exc).__name__}: {exc})"
    return search_scipy, ""


def _timed_falsify(loop: LimitedLoop, joint: JointSet, seed: int, repeats: int):
    """``falsify`` run ``repeats`` times: the first result, the median wall time [s]; every run must agree."""
    runs = [falsify(loop, joint, seed=seed) for _ in range(repeats)]
    first = runs[0]
    if any(r.value != first.value or r.simulations != first.simulations for r in runs[1:]):
        raise BenchmarkCheckError(f"{loop.name}: falsify is not deterministic for seed {seed}")
    if not joint.contains(joint.stack(first.x)):
        raise BenchmarkCheckError(f"{loop.name}: falsified point leaves the set")
    return first, statistics.median(r.solve_time for r in runs)


def falsify_rows(loops: dict[str, LimitedLoop], found: dict, times: dict[str, float]) -> list[Row]:
    """Rows ``limits_falsify``: the falsifier's median time and where it goes (no baseline)."""
    rows = []
    for name, fal in found.items():
        split = ", ".join(f"{k} {v:.3g} s" for k, v in fal.time_split.items())
        per_sim = fal.time_split["simulate"] / fal.simulations
        rows.append(Row("limits_falsify", f"{name} + diesel limits, dt={loops[name].dt:g} s: falsify", times[name],
                        note=f"median of {FALSIFY_REPEATS} runs (all equal: deterministic); {fal.simulations} "
                             f"simulations (≤ {TARGET_SIMULATIONS} "
                             f"{'met' if fal.simulations <= TARGET_SIMULATIONS else 'MISSED'}), value {fal.value:.4f} Hz; "
                             f"last run: {split}; {1e3 * per_sim:.3g} ms per simulation, total "
                             f"{fal.solve_time / per_sim:.1f} simulation-equivalents", ours_peak=fal.value))
    return rows


def search_rows(loops: dict[str, LimitedLoop], joint: JointSet, s: LimitsSettings, backend: str = "auto",
                progress=None) -> tuple[list[Row], dict]:
    """Rows ``limits_search`` and ``limits_falsify``; also returns each loop's falsification (the MILP incumbents)."""
    search, why = _backend(backend)
    lo, hi = joint.deviation_bounds()
    rows, found, times = [], {}, {}
    for name, loop in loops.items():
        fal, ours_s = _timed_falsify(loop, joint, s.seed, FALSIFY_REPEATS)
        found[name], times[name] = fal, ours_s
        ours_sim = fal.time_split["simulate"] / fal.simulations
        for optimizer in s.optimizers:
            if progress:
                progress(f"{name} {optimizer} {s.budget}")
            box = BlackBox(loop, joint, simulate_limited)
            t0 = time.perf_counter()
            label = search(box, lo, hi, optimizer, s.budget, s.seed)
            base_s = time.perf_counter() - t0
            ratio = base_s / ours_s
            # Each side's time in its own mean simulation: the ratio without the machine's load swings.
            normalised = (base_s / (box.sim_s / box.calls)) / (ours_s / ours_sim)
            peak_ok = fal.value >= box.best
            time_ok = ratio >= TARGET_RATIO
            note = (f"{label}{why}, seed {s.seed}, {box.calls} evaluations ({box.sim_s:.3g} s in our simulator): "
                    f"best {box.best:.4f} Hz; ours {fal.value:.4f} Hz at t = {fal.t_peak:.2f} s in "
                    f"{fal.simulations} simulations (seeds {', '.join(f'{k} {v:.3f}' for k, v in fal.seed_values.items())}); "
                    f"target peak ≥ theirs {'met' if peak_ok else 'MISSED'}; target ≤ {TARGET_SIMULATIONS} "
                    f"simulations {'met' if fal.simulations <= TARGET_SIMULATIONS else 'MISSED'}; target time "
                    f"≥{TARGET_RATIO:g}× less {'met' if time_ok else f'MISSED ({ratio / TARGET_RATIO:.2f} of it)'}; "
                    f"per simulation {1e3 * box.sim_s / box.calls:.3g} ms theirs, {1e3 * ours_sim:.3g} ms ours; "
                    f"ratio in simulation-equivalents {normalised:.0f}×")
            rows.append(Row("limits_search", f"{name} + diesel limits, dt={loop.dt:g} s, {joint.n_periods}-period "
                            f"box, {optimizer}, {s.budget} evaluations", ours_s, base_s, note, fal.value,
                            box.best))
    return rows + falsify_rows(loops, found, times), found


def _milp_note(c) -> str:
    return (f"lower {c.lower:.4f} Hz, upper {c.upper:.4f} Hz, gap {100 * c.gap:.2f} %, {c.status} "
            f"(HiGHS: {c.solver_status}; {c.n_binaries} binaries, {c.n_variables} columns, {c.n_rows} rows; "
            f"incumbent passed: {c.warm_start})")


def _certificate_row(kind: str, case: str, loop: LimitedLoop, joint: JointSet, s: LimitsSettings, progress=None,
                     incumbent=None, target: bool = False) -> tuple[Row, bool]:
    """One certificate row (``target``: the note says whether the 1 % gap is met) and whether it closed."""
    if progress:
        progress(f"{kind}: {case}")
    c = certify(loop, joint, incumbent=incumbent, time_limit=s.milp_time_limit, seed=s.seed)
    closed = c.gap <= CERTIFIED_GAP
    note = _milp_note(c) + (f"; target gap ≤ 1 % {'met' if closed else 'MISSED'}" if target else "")
    return Row(kind, f"{case}, {s.milp_time_limit:g} s limit", c.solve_time, note=note, ours_peak=c.upper), closed


def milp_rows(loops: dict[str, LimitedLoop], joint: JointSet, incumbents: dict, s: LimitsSettings,
              progress=None) -> list[Row]:
    """Rows ``limits_milp`` (dt = DT) and ``limits_milp_dt`` (coarser dt, finest closing one named)."""
    rows = []
    for name, loop in loops.items():
        row, ok = _certificate_row("limits_milp", f"{name} + diesel limits, dt={loop.dt:g} s", loop, joint, s,
                                   progress, incumbents[name], target=True)
        rows.append(row)
        closed = [loop.dt] if ok else []
        for dt in s.milp_dts:
            row, ok = _certificate_row("limits_milp_dt", f"{name} + diesel limits, dt={dt:g} s",
                                       limited_loops(dt)[name], joint, s, progress)
            rows.append(row)
            closed += [dt] if ok else []
        tried = sorted({loop.dt, *s.milp_dts})
        finest = f"finest closing dt {min(closed):g} s" if closed else "closes at none of the dt tried"
        rows.append(Row("limits_milp_dt", f"{name}: dt tried {', '.join(f'{d:g}' for d in tried)} s", math.nan,
                        note=finest))
    return rows


def horizon_rows(loops: dict[str, LimitedLoop], s: LimitsSettings, progress=None) -> list[Row]:
    """Rows ``limits_milp_horizon``: the certificate on shorter sets, longest closing horizon named."""
    rows = []
    for name, loop in loops.items():
        closed = []
        for horizon in s.milp_horizons:
            joint = test16_box(horizon)
            row, ok = _certificate_row("limits_milp_horizon", f"{name} + diesel limits, dt={loop.dt:g} s, horizon "
                                       f"{horizon:g} s ({joint.n_periods} periods)", loop, joint, s, progress)
            rows.append(row)
            closed += [horizon] if ok else []
        longest = f"longest closing horizon {max(closed):g} s" if closed else "closes at none of the horizons tried"
        rows.append(Row("limits_milp_horizon", f"{name}: horizons tried {', '.join(f'{h:g}' for h in s.milp_horizons)} s",
                        math.nan, note=longest))
    return rows


def landscape_rows(loops: dict[str, LimitedLoop], joint: JointSet, found: dict, s: LimitsSettings,
                   progress=None) -> list[Row]:
    """Rows ``limits_landscape``: where the falsifier ends from many seeds, against the default run."""
    rows = []
    for name, loop in loops.items():
        if progress:
            progress(f"{name} landscape, {s.landscape_starts} seeds")
        t0 = time.perf_counter()
        values = [falsify(loop, joint, seed=k, patience=None, n_random_seeds=LANDSCAPE_RANDOM_SEEDS).value
                  for k in range(s.landscape_starts)]
        best = max(range(len(values)), key=values.__getitem__)
        rows.append(Row("limits_landscape", f"{name} + diesel limits, dt={loop.dt:g} s: falsify from "
                        f"{s.landscape_starts} seeds, patience off", time.perf_counter() - t0,
                        note=f"max {values[best]:.4f} Hz (seed {best}), median {statistics.median(values):.4f}, "
                             f"min {min(values):.4f}; the default run (seed {s.seed}) {found[name].value:.4f} Hz",
                        ours_peak=values[best]))
    return rows


def inactive_rows(joint: JointSet) -> list[Row]:
    """Rows ``limits_inactive``: wide limits give the linear engine's value as both bounds."""
    wide = (RateLimit("dP_DG", math.inf), Saturation("dP_DG", -math.inf, math.inf))
    rows = []
    for name, loop in limited_loops(DT, wide).items():
        t0 = time.perf_counter()
        c = certify(loop, joint)
        f = falsify(loop, joint)
        ours_s = time.perf_counter() - t0
        ref = worst_peak(loop.linear, joint, "df").value
        err = max(abs(c.lower - ref), abs(c.upper - ref), abs(f.value - ref)) / ref
        if err > 1e-9:
            raise BenchmarkCheckError(f"{name}: inactive limits differ from the linear worst case by {err:.2e}")
        rows.append(Row("limits_inactive", f"{name}, every limit wide", ours_s,
                        note=f"falsified {f.value:.6f}, lower {c.lower:.6f}, upper {c.upper:.6f} vs linear "
                             f"{ref:.6f} Hz: largest relative difference {err:.1e} (≤ 1e-9 met)"))
    return rows


def run(s: LimitsSettings = FULL, backend: str = "auto", progress=None) -> list[Row]:
    """Every row of this benchmark."""
    joint = test16_box()
    loops = limited_loops()
    rows, found = search_rows(loops, joint, s, backend, progress)
    rows += milp_rows(loops, joint, found, s, progress)
    rows += horizon_rows(loops, s, progress) + landscape_rows(loops, joint, found, s, progress)
    return rows + inactive_rows(joint)


def main(argv=None) -> int:
    """Command line (module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m tests.benchmarks.bench_limits", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("wc-out/paper"), help="folder of benchmarks_limits.csv")
    ap.add_argument("--quick", action="store_true", help="small budgets, a smoke run")
    ap.add_argument("--backend", choices=("auto", "psy-taliro", "scipy"), default="auto")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print(lscpu_head(), file=sys.stderr)
    try:
        rows = run(QUICK if args.quick else FULL, args.backend,
                   lambda m: print(f"[bench_limits {time.perf_counter() - t0:6.1f} s] {m}", file=sys.stderr, flush=True))
    except BenchmarkCheckError as exc:
        print(f"bench_limits: check failed: {exc}", file=sys.stderr)
        return 2
    path = write_csv(rows, args.out / "benchmarks_limits.csv")
    print(format_table(rows))
    print(f"\nwrote {path} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
