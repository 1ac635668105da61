"""Benchmark of issue 15: evaluations per second of the robust-tuning campaign.

Run from the repository root::

    python -m tests.benchmarks.bench_tune [--out DIR] [--evaluations N] [--workers W] [--quick]

One evaluation = one parameter vector (K_i, λ) of the shipped ``tune`` spec: the LFC DOBC loop
assembled, the certified worst peak |Δf| over the Table 3 test-16 box set, and the nominal
step's metrics (:func:`campaigns.kinds.tune.evaluate_point`). ``ours`` evaluates N Latin-hypercube
points through the campaign's :class:`~campaigns.executors.ProcessExecutor` (pool start
included); ``baseline`` evaluates the first ``--baseline`` of them one after the other in this
process and scales to N. Both give bit-identical records for the points they share (checked).
The issue's target: N = 1000 in ≤ 60 s on a 2-core machine. A second row breaks one
evaluation into loop assembly, worst case and step simulation.

The rows (``benchmark = "tune"``) replace earlier tune rows of ``DIR/benchmarks.csv`` and keep
the other benchmarks' rows; columns as :mod:`tests.benchmarks.bench`.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from campaigns.threads import blas_threads_pinned, pin_blas_threads

__all__ = ["TARGET_S", "breakdown", "evaluations", "main", "merge_csv"]

TARGET_S = 60.0
"""Issue 15: 1 000 evaluations on test-16 box within this wall time [s] on 2 cores."""
TARGET_N = 1000
CSV_COLUMNS = ("benchmark", "case", "ours_s", "baseline_s", "ratio", "note")


class BenchmarkCheckError(AssertionError):
    """Parallel and sequential evaluations disagree (the timing would be meaningless)."""


def _problem():
    from campaigns.kinds import kind_handler
    from campaigns.spec import resolve_spec

    spec = resolve_spec("tune")
    return spec, kind_handler("tune").problem(spec)


def _points(spec, n: int, seed: int) -> list[tuple[float, ...]]:
    from scipy.stats import qmc

    bounds = np.array(spec.tune.bounds)
    u = qmc.LatinHypercube(d=len(bounds), rng=seed).random(n)
    return [tuple(float(v) for v in row) for row in qmc.scale(u, bounds[:, 0], bounds[:, 1])]


def evaluations(n: int, workers: int, baseline: int, seed: int = 2023) -> dict:
    """Time ``n`` evaluations through worker processes and ``baseline`` of them in process."""
    from campaigns.executors import ProcessExecutor
    from campaigns.kinds.tune import TuneTask, evaluate_point, point_id

    spec, problem = _problem()
    tasks = [TuneTask(point_id(v), v, problem) for v in _points(spec, n, seed)]
    t0 = time.perf_counter()
    with ProcessExecutor(workers) as ex:
        par = {r.id: r.record for r in ex.map_unordered(evaluate_point, tasks)}
    ours = time.perf_counter() - t0
    m = min(baseline, n)
    with blas_threads_pinned():  # as the workers run
        t0, c0 = time.perf_counter(), time.process_time()
        seq = {t.id: evaluate_point(t).record for t in tasks[:m]}
        base = (time.perf_counter() - t0) * n / max(m, 1)
        cpu = (time.process_time() - c0) / max(m, 1)
    for pid, rec in seq.items():
        a, b = rec["worst"], par[pid]["worst"]
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            raise BenchmarkCheckError(f"point {pid}: in-process worst={a!r} but worker worst={b!r}")
    n_stable = sum(bool(r["stable"]) for r in par.values())
    return {"n": n, "workers": workers, "ours_s": ours, "baseline_s": base, "baseline_n": m, "stable": n_stable,
            "cpu_per_eval": cpu}


def breakdown(repeats: int = 5) -> dict[str, float]:
    """Mean time [s] of the parts of one evaluation at the paper's tuning."""
    from campaigns.kinds.scenarios import closed_loop, worst_case_set
    from campaigns.kinds.tune import TuneTask, evaluate_point, point_id
    from worstcase import worst_peak

    spec, problem = _problem()
    values = (0.2, 0.01)
    items, _ = problem.items(values)
    wc_item = next(it for it in items if it.scenario.source.type == "worstcase")
    out = {"assemble": 0.0, "worst": 0.0, "evaluation": 0.0}
    for _ in range(repeats):
        closed_loop.cache_clear()
        t0 = time.perf_counter()
        loop = closed_loop(*wc_item.loop_key)
        t1 = time.perf_counter()
        worst_peak(loop, worst_case_set(wc_item.scenario.source), horizon=wc_item.scenario.loop.horizon)
        t2 = time.perf_counter()
        closed_loop.cache_clear()
        evaluate_point(TuneTask(point_id(values), values, problem))
        t3 = time.perf_counter()
        out["assemble"] += (t1 - t0) / repeats
        out["worst"] += (t2 - t1) / repeats
        out["evaluation"] += (t3 - t2) / repeats
    return out


def merge_csv(rows: Sequence[dict], path: Path) -> Path:
    """Replace the ``tune`` rows of ``path`` (keeping the others), written by write-then-rename."""
    kept = []
    if path.is_file():
        with path.open(newline="", encoding="utf-8") as fh:
            kept = [r for r in csv.DictReader(fh) if r.get("benchmark") != "tune"]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS)
        w.writeheader()
        w.writerows(kept)
        w.writerows({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()} for r in rows)
    os.replace(tmp, path)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("wc-out/paper"), help="folder of benchmarks.csv")
    ap.add_argument("--evaluations", type=int, default=TARGET_N)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--baseline", type=int, default=50, help="points evaluated in process (scaled to N)")
    ap.add_argument("--quick", action="store_true", help="6 evaluations, 2 baseline points, 1 repeat")
    args = ap.parse_args(argv)
    pin_blas_threads()  # this process computes as the campaign's workers do
    n, base, reps = (6, 2, 1) if args.quick else (args.evaluations, args.baseline, 5)
    e = evaluations(n, args.workers, base)
    parts = breakdown(reps)
    met = ("target applies at N = 1000" if n < TARGET_N else "met" if e["ours_s"] <= TARGET_S * n / TARGET_N
           else "NOT met")
    rows = [
        {"benchmark": "tune", "case": f"{n} evaluations, test-16 box, {args.workers} workers",
         "ours_s": f"{e['ours_s']:.6g}", "baseline_s": f"{e['baseline_s']:.6g}",
         "ratio": f"{e['baseline_s'] / e['ours_s']:.4g}",
         "note": (f"structured Toeplitz engine; {e['stable']}/{n} stable; baseline = {e['baseline_n']} in-process "
                  f"evaluations scaled to {n}; target {TARGET_N} in <= {TARGET_S:g} s: {met} "
                  f"(load average {os.getloadavg()[0]:.1f} at the end: a busy machine slows both sides); CPU "
                  f"{1e3 * e['cpu_per_eval']:.1f} ms per evaluation, i.e. {TARGET_N} on {args.workers} idle cores "
                  f"in ~{TARGET_N * e['cpu_per_eval'] / args.workers:.0f} s plus the pool start")},
        {"benchmark": "tune", "case": "one evaluation at K_i = 0.2, λ = 0.01", "ours_s": f"{parts['evaluation']:.6g}",
         "baseline_s": "", "ratio": "",
         "note": (f"loop assembly {1e3 * parts['assemble']:.1f} ms (python-control interconnect), worst case "
                  f"{1e3 * parts['worst']:.1f} ms, rest (step, validation) "
                  f"{1e3 * (parts['evaluation'] - parts['assemble'] - parts['worst']):.1f} ms")},
    ]
    for r in rows:
        print(" | ".join(str(r[c]) for c in CSV_COLUMNS))
    print(merge_csv(rows, args.out / "benchmarks.csv"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
