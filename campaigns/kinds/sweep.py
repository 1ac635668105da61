"""The handler of ``kind = "sweep"``: a grid of scenarios, planned as chunks of one closed loop each.

Its spec half is :class:`campaigns.spec.sweep_kind.SweepKindSpec`; the scenarios and chunks it
plans and evaluates are :mod:`campaigns.kinds.scenarios`.
"""

from __future__ import annotations

import pandas as pd

from .costs import SECONDS_PER_ROW, item_seconds, sweep_estimate
from ..spec.values import SpecError
from ..store import StoreError, order_columns
from .kind import CampaignKind, KindPlan, register_kind
from .scenarios import TIMING_COLUMNS, ChunkResult, closed_loop, plan, run_chunk

__all__ = ["SweepKind"]


class SweepKind(CampaignKind):
    """A grid of scenarios (plant × loop × sources × controllers), one results row each."""

    name = "sweep"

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
