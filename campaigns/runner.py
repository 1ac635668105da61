"""Running a campaign into a folder: plan, execute chunks, store them, write the final tables.

``run_campaign(spec, out)`` is what ``wc-campaign run`` calls. Chunks are written as they
finish; the final ``results.csv`` is always rebuilt from the chunk files (fresh or resumed
run alike), sorted by ``seq`` (grid order) and validated: every planned row present exactly
once. Every run also writes ``results_long.csv`` (one row per scenario, controller, metric,
value and unit) and records each ``results.csv`` column's unit in ``manifest["units"]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .executors import Executor, make_executor
from .kinds import kind_handler
from .store.outputs import now_iso, package_versions, spec_hash, study_hash
from .progress import RunProgress
from .spec import CampaignSpec, SpecError, spec_to_dict
from .store import Store, StoreError
from .threads import blas_threads_pinned

__all__ = ["LONG_RESULTS", "SAMPLE_FRACTION", "Progress", "RunSummary", "flat_parameters", "run_campaign"]

SAMPLE_FRACTION = 0.5
"""A task that computed less than this fraction of its planned work (its loops were unstable,
so never simulated) is not a sample of the work rate the ETA divides by."""

LONG_RESULTS = "results_long.csv"
"""``results.csv`` in long form (``reports.tidy.results_long``), written by every run."""

Progress = Callable[[int, int], None]
"""Progress callback: (rows or tasks done, total); a :class:`~campaigns.progress.RunProgress` also gets
the expected compute time done and in all [s] (``work``), for its ETA."""


@dataclass(frozen=True, slots=True)
class RunSummary:
    """What a run did.

    Attributes
    ----------
    folder : Path
        The output folder.
    total : int
        Rows (sweep/stress) or tasks (paper: a table, or one test of Table 3) of the campaign.
    computed, skipped : int
        Chunks computed now, and chunks found finished (``--resume``).
    wall_s : float
        Wall time of this invocation [s].
    files : tuple of str
        Final files written (relative to ``folder``).
    """

    folder: Path
    total: int
    computed: int
    skipped: int
    wall_s: float
    files: tuple[str, ...] = field(default=())


def flat_parameters(doc: dict, prefix: str = "") -> dict[str, object]:
    """The resolved spec flattened to ``dotted.key → value`` (the manifest's ``parameters``)."""
    out: dict[str, object] = {}
    for k, v in doc.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flat_parameters(v, f"{key}."))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for x in v:
                out.update(flat_parameters(x, f"{key}.{x.get('name', v.index(x))}."))
        else:
            out[key] = v
    return out


def _signal_units(spec) -> dict[str, str]:
    """Unit of each signal of the spec's plant, from its record (a user model's declared units);
    ``"output"`` names the analysed output. Empty for a campaign without a ``[plant]`` (paper)."""
    plant = getattr(spec, "plant", None)
    if plant is None:
        return {}
    record = plant.plant_type()
    return {**dict(record.units), "output": record.output}


def _write_long_results(store: Store, signals: dict[str, str]) -> dict[str, str]:
    """Write ``results_long.csv`` (one row per scenario, controller, metric); return the column units.

    ``results.csv`` is read back as the report reads it, so both show the same rows and units.
    The indices' unit follows the analysed output's unit in ``signals`` (:func:`_signal_units`).
    """
    from reports import UNIT_NOT_GIVEN, column_units, load_campaign, results_long

    results = load_campaign(store.folder).results
    unit = signals.get(signals["output"], UNIT_NOT_GIVEN) if "output" in signals else None
    each = {k: v for k, v in signals.items() if k != "output"}  # a row's own output, a step's input: their units
    store.write_table(LONG_RESULTS, results_long(results, signal_unit=unit, signal_units=each))
    return {col: u for col, u in column_units(results, signal_unit=unit, signal_units=each).items() if u}


def _reporter(progress: Progress | None) -> Callable[[int, int, float, float, bool], None]:
    """Call ``progress`` with (done, total), giving a RunProgress the work done and in all first."""
    def tell(done: int, total: int, work_done: float, work_total: float, sample: bool) -> None:
        if isinstance(progress, RunProgress):
            progress.work(work_done, work_total, sample)
        if progress:
            progress(done, total)
    return tell


def _manifest(spec: CampaignSpec, doc: dict, h: str, executor: Executor, previous: dict | None) -> dict:
    now = now_iso()
    m = {"campaign": spec.name, "description": spec.description, "kind": spec.kind, "origin": spec.origin,
         "spec_hash": h, "study_hash": study_hash(doc), "seed": spec.seed, "spec": doc, "versions": package_versions(),
         "started": now, "finished": None, "status": "running", "resumed": [], **executor.describe()}
    params = kind_handler(spec.kind).manifest_parameters(spec)
    m["parameters"] = flat_parameters(doc) if params is None else params
    if previous is not None:
        m["started"] = previous.get("started", now)
        m["resumed"] = [*previous.get("resumed", []), now]
    return m


@blas_threads_pinned()
def run_campaign(spec: CampaignSpec, out: Path, *, executor: Executor | None = None, workers: int | None = None,
                 scheduler: str | None = None, dask: bool = False, resume: bool = False, force: bool = False,
                 progress: Progress | None = None, finalize: Callable[[Path], object] | None = None) -> RunSummary:
    """Run ``spec`` into the folder ``out``.

    This process runs BLAS with :data:`~campaigns.threads.BLAS_THREADS` threads until the run
    ends, as every worker does (:mod:`campaigns.threads`): the results are the same bits
    whichever executor computes them.

    Parameters
    ----------
    spec : CampaignSpec
        The validated campaign.
    out : Path
        Output folder.
    executor : Executor, optional
        Use this executor (left open); otherwise one is made from ``workers``, ``scheduler``,
        ``dask`` (see :func:`campaigns.executors.make_executor`) and closed at the end.
    resume : bool
        Keep the finished chunks of an earlier run of the same spec and compute the rest.
    force : bool
        Discard an earlier run's chunks in ``out``.
    progress : callable, optional
        Called with (done, total) at the start and after every chunk; a
        :class:`~campaigns.progress.RunProgress` is first given ``work(done_s, total_s)``.
    finalize : callable, optional
        Called with the folder of the new run once its tables are written, before it
        replaces ``out`` (the CLI renders ``report.html`` there); see :class:`Store`.

    Raises
    ------
    StoreError
        If ``out`` holds an earlier run and neither ``resume`` nor ``force`` is given, or
        ``resume`` meets another spec's results.
    """
    t0 = time.perf_counter()
    out = Path(out)
    doc = spec_to_dict(spec)
    h = spec_hash(doc)
    handler = kind_handler(spec.kind)
    try:
        p = handler.plan(spec)  # validates everything before the folder is touched
    except SpecError as exc:
        raise exc.in_file(spec.origin) if spec.origin else exc from None
    tasks, weights = p.tasks, p.weights
    store = Store(out)
    own = executor is None
    if own:
        # Before the folder is touched: a scheduler that cannot be reached must cost nothing.
        executor = make_executor(workers, scheduler, dask, n_tasks=len(tasks))
    try:
        done, previous = store.open(h, seed=spec.seed, resume=resume, force=force, study=study_hash(doc))
        stale = handler.stale(done, p)
        if stale:
            raise StoreError(f"{out}: chunks={sorted(stale)[:3]}: not part of this spec's plan; use another --out "
                             "or --force")
        total = p.total
        work = [t for t in tasks if t.id not in done]
        manifest = _manifest(spec, doc, h, executor, previous)
        store.write_manifest(manifest)
        completed = sum(weights.get(c, 1) for c in done)
        computed = 0
        # Work [s of expected compute]: the ETA divides what is left by the rate of what finished.
        seconds = p.seconds or {c: float(w) for c, w in weights.items()}
        work_total = sum(seconds.values()) if seconds else float(total)
        work_done = sum(seconds.get(c, 1.0) for c in done)
        unit_work = work_total / total if total else 1.0
        tell = _reporter(progress)
        tell(completed, total, work_done, work_total, True)

        def record(result, total_now: int | None = None) -> None:
            """Store one result; ``total_now``: the kind's revised count of the run's units.

            An adaptive kind learns its count as it goes (tune: the polish evaluations).
            Whatever a kind says, the totals never fall below what is done: progress is
            bookkeeping and never ends a run.
            """
            nonlocal completed, computed, work_done, work_total, total
            weight = handler.store(store, result, p)
            completed += weight
            computed += 1
            planned, spent = handler.result_seconds(result, p, weight)
            work_done, work_total = work_done + spent, work_total - planned + spent
            if total_now is not None:
                work_total += (total_now - total) * unit_work
                total = total_now
            total, work_total = max(total, completed), max(work_total, work_done)
            # The first task's interval holds the workers' start-up (processes, imports), not its work.
            tell(completed, total, work_done, work_total, computed > 1 and spent >= SAMPLE_FRACTION * planned)

        try:
            handler.execute(executor, work, p, store, done, record)
        except BaseException as exc:
            # Every finished chunk is already on disk; record why the run stopped.
            manifest.update(status="interrupted" if isinstance(exc, KeyboardInterrupt) else "failed",
                            error=f"{type(exc).__name__}: {exc}", stopped=now_iso())
            store.write_manifest(manifest)
            if isinstance(exc, SpecError) and spec.origin and not exc.file:
                raise exc.in_file(spec.origin) from None  # a worker found it: name the spec file too
            raise
        if completed != total:  # an adaptive kind ended before its bound: every unit is done
            total, work_total = completed, work_done
            tell(completed, total, work_done, work_total, False)
        files = handler.finish(spec, p, store)
        signals = _signal_units(spec)
        manifest["units"] = _write_long_results(store, signals)
        if signals:
            manifest["signal_units"] = signals
        files = (*files, LONG_RESULTS)
        manifest.update(status="complete", finished=now_iso(), wall_s=round(time.perf_counter() - t0, 3),
                        rows=total if handler.unit == "rows" else None, chunks=computed + len(done),
                        chunks_resumed=len(done))
        store.commit(manifest, finalize)
    finally:
        if own:
            executor.close()
        store.close()
    return RunSummary(out, total, computed, len(done), time.perf_counter() - t0, ("manifest.json", *files))
