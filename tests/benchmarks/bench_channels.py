"""Benchmark of issue 20 (items 5 and 6): the worst case with many channels and outputs.

Run from the repository root::

    python -m tests.benchmarks.bench_channels [--quick] [--out DIR] [--blas-threads N]

Random stable systems (seeded), sampled at dt = 0.01 s; sets on 190 periods of 0.1 s
(t = 1 … 20 s) with a ±0.01 p.u. box per channel. Every time is a ratio against **one
simulation of the same horizon in the same process** (``controllers.simulate`` of the worst
trajectory, warm: the simulator's lifted matrices already built). The worst case is cold (a
fresh loop per run: step responses, bounds, search and re-simulation check included).

``closed``
    Per-channel box sets without couplings (closed form) at 2 … 50 channels; target ≤ 20×.
``growth``
    Closed-form time vs. states, channels and periods, with the fitted log-log exponent.
``budget``
    A per-period budget across all channels (|Σ_c x_c,t| ≤ 0.02 p.u.), 500 states × 50
    channels, bound-and-prune to a gap ≤ 1e-6 with the default LP settings (``"auto"``: HiGHS,
    no LP cap, see :func:`worstcase.peak.lp_budget_for`); target ≤ 60 s, ≤ 2 GB.
``exact``
    Item 6: the same budget on 50 states × 2 channels, and time-varying boxes with a TV budget,
    with the default LP settings, against the brute force "an LP at every sample and sign with
    HiGHS" (scipy linprog): values agree to 1e-6, the engine's gap ≤ 1e-6 and no row
    ``gap_limited``, and its time is at most the brute force's.

After the table, the fitted growth exponents (time ~ size^e) in states, channels and periods.

Peak memory is this process's VmHWM [MB] after each row (each heavy row runs first in a fresh
process). Writes ``DIR/bench_channels.csv`` (default ``wc-out/paper``) with the columns
``benchmark, case, ours_s, baseline_s, ratio, note, peak_rss_mb``; ``ratio = ours_s / baseline_s``
(the cost in simulations; < target is a pass).
"""

from __future__ import annotations

import os
import sys

if __name__ == "__main__":  # BLAS threads fixed before numpy loads (see tests/benchmarks/bench.py)
    _n = "1"
    for _i, _a in enumerate(sys.argv):
        if _a == "--blas-threads" and _i + 1 < len(sys.argv):
            _n = sys.argv[_i + 1]
    if _n != "0":
        for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(_var, _n)

import argparse
import csv
import math
import multiprocessing as mp
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

__all__ = ["Row", "random_loop", "box_channels", "closed_rows", "growth_rows", "budget_row", "exact_rows",
           "format_table", "format_exponents", "main"]

DT, TAU, T0 = 0.01, 0.1, 1.0
"""Sample time [s], period [s] and grid start [s] of every case (190 periods to 20 s)."""
HALF_WIDTH = 0.01
"""Box half-width of every channel [p.u.]."""
BUDGET = 0.02
"""Per-period budget across channels |Σ_c x_c,t| [p.u.] of the ``budget`` and ``exact`` rows."""
GAP = 1e-6
"""Relative gap every LP search must close (issue 20, item 6)."""


@dataclass(frozen=True, slots=True)
class Row:
    """One benchmark row; ``ratio = ours_s / baseline_s``."""

    benchmark: str
    case: str
    ours_s: float
    baseline_s: float
    note: str = ""
    peak_rss_mb: float = math.nan

    @property
    def ratio(self) -> float:
        return self.ours_s / self.baseline_s if self.baseline_s > 0 else math.nan


def random_loop(n_states: int, n_channels: int, n_outputs: int = 1, seed: int = 0):
    """A random stable continuous loop (poles −0.3 … −5 rad/s plus a skew part), ZOH at DT."""
    from controllers import ClosedLoop

    rng = np.random.default_rng([seed, n_states, n_channels])
    Q, _ = np.linalg.qr(rng.standard_normal((n_states, n_states)))
    S = rng.standard_normal((n_states, n_states))
    A = Q @ np.diag(-rng.uniform(0.3, 5.0, n_states)) @ Q.T + 0.5 * (S - S.T) / np.sqrt(n_states)
    B = rng.standard_normal((n_states, n_channels))
    C = rng.standard_normal((n_outputs, n_states)) / np.sqrt(n_states)
    sys_ = ct.ss(A, B, C, 0.0, inputs=[f"w{i}" for i in range(n_channels)],
                 outputs=[f"y{i}" for i in range(n_outputs)])
    return ClosedLoop(f"random {n_states}x{n_channels}", sys_, DT)


def box_channels(n_channels: int, n_periods: int, widths: np.ndarray | None = None):
    """±HALF_WIDTH boxes (or the given per-period half-widths, shape (n_channels, n_periods))."""
    from worstcase import BudgetSet, PeriodGrid

    grid = PeriodGrid(T0, T0 + n_periods * TAU, TAU)
    return [BudgetSet(f"w{i}", grid, 0.0,
                      -HALF_WIDTH if widths is None else tuple(-widths[i]),
                      HALF_WIDTH if widths is None else tuple(widths[i])) for i in range(n_channels)]


def _peak_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) / 1024.0
    return math.nan


def _one_simulation(loop, wc) -> float:
    """Median wall time [s] of a warm simulation of the worst trajectory (3 runs)."""
    from controllers import simulate

    horizon = wc.grid.horizon
    simulate(loop, wc.inputs, horizon, (wc.output,))
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        simulate(loop, wc.inputs, horizon, (wc.output,))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _timed_worst(n_states: int, n_channels: int, n_periods: int, couplings=(), **kw):
    from worstcase import worst_peak
    from worstcase.couplings import coupled

    loop = random_loop(n_states, n_channels)
    joint = coupled(box_channels(n_channels, n_periods), couplings)
    joint.feasibility()  # the set's own emptiness test is not the worst case's work
    t0 = time.perf_counter()
    wc = worst_peak(loop, joint, "y0", **kw)
    return time.perf_counter() - t0, wc, loop


def closed_rows(channels: Sequence[int], n_states: int, n_periods: int) -> list[Row]:
    rows = []
    for m in channels:
        secs, wc, loop = _timed_worst(n_states, m, n_periods)
        rows.append(Row("closed", f"{n_states} states x {m} ch, {n_periods} periods", secs, _one_simulation(loop, wc),
                        f"{wc.method}, value {wc.value:.6g}, gap {wc.gap:.2g}; target ratio <= 20", _peak_mb()))
    return rows


def _exponent(x: Sequence[float], y: Sequence[float]) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0]) if len(x) > 1 else math.nan


def growth_rows(states: Sequence[int], channels: Sequence[int], periods: Sequence[int]) -> list[Row]:
    rows = []
    for what, values in (("states", states), ("channels", channels), ("periods", periods)):
        secs = []
        for v in values:
            n, m, p = (v, 10, 190) if what == "states" else (200, v, 190) if what == "channels" else (200, 10, v)
            t, wc, loop = _timed_worst(n, m, p)
            secs.append(t)
            rows.append(Row(f"growth_{what}", f"{n} states x {m} ch, {p} periods", t, _one_simulation(loop, wc),
                            wc.method, _peak_mb()))
        rows.append(Row(f"growth_{what}", "fit", math.nan, math.nan,
                        f"time ~ {what}^{_exponent(values, secs):.2f} over {list(values)}"))
    return rows


def budget_row(n_states: int, n_channels: int, n_periods: int) -> list[Row]:
    from worstcase.couplings import SumLimit

    names = tuple(f"w{i}" for i in range(n_channels))
    secs, wc, loop = _timed_worst(n_states, n_channels, n_periods, (SumLimit(names, -BUDGET, BUDGET),), gap_rtol=GAP)
    rel = wc.gap / abs(wc.value)
    return [Row("budget", f"{n_states} states x {n_channels} ch, {n_periods} periods", secs,
                _one_simulation(loop, wc), f"{wc.solver} {wc.status}, {wc.n_solved} LPs, relative gap {rel:.2g}; "
                "target <= 60 s, <= 2 GB", _peak_mb())]


def _brute_force(loop, joint, output: str) -> tuple[float, float]:
    """max over every sample and sign of one HiGHS LP (scipy linprog) on the set's inequality form."""
    from scipy.optimize import linprog

    from worstcase import pulse_response

    t0 = time.perf_counter()
    form = joint.inequality_form()
    R = pulse_response(loop, joint, output).matrix
    bounds = list(zip(form.lo, form.hi))
    pad = np.zeros(form.n_z - form.n_x)
    best = -math.inf
    for r in R:
        for sign in (1.0, -1.0):
            res = linprog(-sign * np.concatenate([r, pad]), form.G, form.h, bounds=bounds, method="highs")
            best = max(best, -res.fun)
    return time.perf_counter() - t0, best


def exact_rows(n_periods: int) -> list[Row]:
    from worstcase import worst_peak
    from worstcase.couplings import SumLimit, coupled

    rng = np.random.default_rng(20)
    widths = HALF_WIDTH * rng.uniform(0.2, 1.0, (2, n_periods))
    cases = {
        "per-period budget, 50 states x 2 ch": coupled(box_channels(2, n_periods), (SumLimit(("w0", "w1"), -BUDGET / 2,
                                                                                          BUDGET / 2),)),
        "time-varying boxes + TV, 50 states x 2 ch": coupled(
            [type(ch)(ch.name, ch.grid, ch.forecast, ch.p_min, ch.p_max, total_variation=2 * HALF_WIDTH)
             for ch in box_channels(2, n_periods, widths)]),
    }
    rows = []
    for name, joint in cases.items():
        joint.feasibility()
        loop = random_loop(50, 2)
        t0 = time.perf_counter()
        wc = worst_peak(loop, joint, "y0", gap_rtol=GAP)  # default LP backend and cap ("auto")
        ours = time.perf_counter() - t0
        brute_s, brute = _brute_force(loop, joint, "y0")
        rows.append(Row("exact", name, ours, brute_s,
                        f"{wc.solver} {wc.status}, {wc.n_solved} LPs, value {wc.value:.9g} vs brute force {brute:.9g} "
                        f"(rel {abs(wc.value - brute) / abs(brute):.1e}), relative gap {wc.gap / abs(wc.value):.1e}",
                        _peak_mb()))
    return rows


def _fresh(fn_name: str, args: tuple) -> list[Row]:
    """Run ``fn_name(*args)`` in a fresh (spawned) process, so that its peak memory is its own."""
    with mp.get_context("spawn").Pool(1) as pool:
        return pool.apply(globals()[fn_name], args)


def run(quick: bool) -> list[Row]:
    p = 40 if quick else 190
    rows = _fresh("closed_rows", ((2, 10) if quick else (2, 10, 50, 100), 50 if quick else 500, p))
    rows += growth_rows((20, 50) if quick else (50, 200, 500), (2, 10) if quick else (2, 10, 50),
                        (20, 40) if quick else (50, 100, 190))
    rows += _fresh("budget_row", (20, 5, p) if quick else (500, 50, p))
    rows += _fresh("exact_rows", (20 if quick else 190,))
    return rows


def _g(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.4g}"


def write_csv(rows: Sequence[Row], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["benchmark", "case", "ours_s", "baseline_s", "ratio", "note", "peak_rss_mb"])
        for r in rows:
            w.writerow([r.benchmark, r.case, _g(r.ours_s), _g(r.baseline_s), _g(r.ratio), r.note, _g(r.peak_rss_mb)])
    return path


def format_table(rows: Sequence[Row]) -> str:
    lines = ["| benchmark | case | ours [s] | one simulation / brute force [s] | ratio | peak MB | note |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {r.benchmark} | {r.case} | {_g(r.ours_s)} | {_g(r.baseline_s)} | {_g(r.ratio)} | "
              f"{_g(r.peak_rss_mb)} | {r.note} |" for r in rows]
    return "\n".join(lines)


def format_exponents(rows: Sequence[Row]) -> str:
    """The fitted log-log growth exponents of the ``growth_*`` sections as a table."""
    lines = ["| growth in | exponent e (time ~ size^e) | sizes |", "|---|---|---|"]
    for r in rows:
        if r.case == "fit":
            what, rest = r.note.removeprefix("time ~ ").split("^", 1)
            exponent, sizes = rest.split(" over ", 1)
            lines.append(f"| {what} | {exponent} | {sizes} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke run)")
    ap.add_argument("--out", type=Path, default=Path("wc-out/paper"))
    ap.add_argument("--blas-threads", default="1", help="BLAS threads (0: library default); set before numpy loads")
    args = ap.parse_args(argv)
    rows = run(args.quick)
    print(format_table(rows))
    print()
    print(format_exponents(rows))
    print(f"wrote {write_csv(rows, args.out / 'bench_channels.csv')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
