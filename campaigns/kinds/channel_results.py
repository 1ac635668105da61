"""Worst cases of channels sources: their results row, their long tables, and the replay.

A channels source (:class:`~campaigns.spec.channels.ChannelWorstCase`) gives one row of
``results.csv`` per controller (``worst``: the worst value over its outputs, ``output``: the
output that attains it, ``unit``: its unit, ``worst_bound``: the certificate) and three long tables beside it, whatever the number of channels and
outputs:

* ``worst_outputs.csv`` — ``scenario, controller, item, case, output, unit, value, bound``:
  every analysed output's worst value and certificate;
* ``worst_channels.csv`` — ``scenario, controller, item, case, channel, unit, period,
  t_start_s, t_end_s, deviation``: the worst disturbance of each channel per period;
* ``replay.csv`` (a source with ``replay``) — ``scenario, controller, item, case, output, unit,
  t, linear, replay, replay_status``: the worst disturbance replayed in the source simulator
  beside the linear prediction, every analysed output at every sample. A replay that failed
  numerically at a grid point (:mod:`campaigns.kinds.replay`) keeps its rows: the linear
  prediction, NaN where the replay gave no value, ``replay_status = "failed: <reason>"``; the
  results row carries the same ``replay_status`` (``"ok"`` when every output was replayed).

Each worker stores them per item as trace frames of the chunk (named ``<item>-outputs``,
``<item>-channels``, ``<item>-replay``), so the store checksums them and ``--resume`` reuses
them; :func:`channel_tables` merges them when the run finishes.
"""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from controllers import simulate

from ..spec.channels import ChannelWorstCase, check_replay_files, joint_set
from .replay import replay_frame, replay_status, run_replay
from ..spec.user_models import HARNESS_UNITS, UNIT_NOT_GIVEN, load_plant_model

__all__ = ["CHANNEL_TABLES", "channel_documents", "channel_tables", "worst_over_channels"]

CHANNEL_TABLES = {"outputs": "worst_outputs.csv", "channels": "worst_channels.csv", "replay": "replay.csv"}
"""Per-item frame suffix → the long table it is merged into."""


def worst_over_channels(loop, item, columns: tuple[str, str]):
    """The worst case of a channels source's item: ``(row, WorstCase, frames)``.

    ``columns`` names the row's value and bound; ``frames`` are the item's long frames
    (module docstring), the replay's among them when the source names one.
    """
    from worstcase import worst_case

    src: ChannelWorstCase = item.scenario.source
    horizon = item.scenario.loop.horizon
    joint = joint_set(src.channels, src.couplings, tau=src.tau, t0=src.t0, set_horizon=src.set_horizon,
                      scale=src.scale)
    wc = worst_case(loop, joint, src.objective, output=src.outputs, horizon=horizon,
                    lp_budget=src.lp_budget if src.lp_budget == "auto" else (src.lp_budget or None))
    value_col, bound_col = columns
    row = {value_col: float(wc.value), "peak_time": float(wc.t_peak), bound_col: float(wc.bound),
           "output": str(wc.output), "unit": _unit_of(item.scenario.plant)(str(wc.output)),
           "method": str(wc.method), "status": str(wc.status), "solve_s": float(wc.solve_time)}
    frames = {f"{item.id}-outputs": pd.DataFrame(list(wc.by_output), columns=["output", "value", "bound"]),
              f"{item.id}-channels": wc.to_frame().rename(columns={"deviation_pu": "deviation"})}
    if src.replay is not None:
        r = simulate(loop, wc.inputs, horizon, src.outputs)
        trajectories = {name: pc.samples(loop.dt, r.t.size)[0] for name, pc in wc.inputs.items()}
        plant = item.scenario.plant
        check_replay_files(src, plant.base_dir, f"sources.{src.name}")  # unchanged since the spec was read
        replayed = run_replay(src.replay, f"sources.{src.name}.replay", plant.base_dir, dict(plant.parameters),
                              r.t, trajectories, src.outputs)
        frames[f"{item.id}-replay"] = replay_frame(r.t, {o: r[o][0] for o in src.outputs}, replayed)
        row["replay_status"] = replay_status(replayed)
    return row, wc, frames


def _unit_of(plant):
    if plant.model is None:
        return lambda name: HARNESS_UNITS.get(name, UNIT_NOT_GIVEN)
    return load_plant_model(plant).unit


def channel_tables(p, store) -> dict[str, pd.DataFrame]:
    """The long tables of a finished plan's channels sources (:data:`CHANNEL_TABLES`; none without such a source)."""
    parts: dict[str, list[pd.DataFrame]] = {}
    for it in p.items:
        if not isinstance(it.scenario.source, ChannelWorstCase):
            continue
        unit = _unit_of(it.scenario.plant)
        ids = {"scenario": it.scenario.id, "controller": it.design.name, "item": it.id, "case": it.scenario.source.name}
        for suffix, name in CHANNEL_TABLES.items():
            frame = store.item_trace(f"{it.id}-{suffix}")
            if frame is None:
                continue
            signal = "channel" if suffix == "channels" else "output"
            frame.insert(0, "unit", frame[signal].map(unit))
            frame.insert(0, signal, frame.pop(signal))
            for k, v in reversed(ids.items()):
                frame.insert(0, k, v)
            parts.setdefault(name, []).append(frame)
    return {name: pd.concat(frames, ignore_index=True) for name, frames in parts.items()}


def _json(v):
    v = v.item() if hasattr(v, "item") else v
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _read(folder: Path, name: str) -> pd.DataFrame | None:
    path = folder / name
    return pd.read_csv(path, dtype={c: str for c in ("scenario", "controller", "item", "case")}) if path.is_file() \
        else None


def channel_documents(folder: Path, results: pd.DataFrame) -> list[dict]:
    """The channels sources' worst cases of a finished folder as JSON items (``show-results --format json``).

    One item per ``source == "channels"`` row of ``results``: its columns, ``outputs`` (each
    analysed output's ``value``, ``bound`` and ``unit``), ``disturbance`` (``period_start_s``
    and each channel's worst deviation per period, with ``units``) and ``replay`` (output →
    ``t`` [s], ``linear``, ``replay`` (null where the replay failed) and ``status``; null without
    one). Read from the tables of :data:`CHANNEL_TABLES`, which the caller has verified.
    """
    if "source" not in results.columns:
        return []
    rows = results[results["source"].astype(str) == "channels"]
    tables = {suffix: _read(folder, name) for suffix, name in CHANNEL_TABLES.items()}
    items = []
    for rec in rows.to_dict("records"):
        item_id = str(rec["item"])
        doc = {str(k): _json(v) for k, v in rec.items()}
        mine = {k: (None if f is None else f[f["item"] == item_id]) for k, f in tables.items()}
        out = mine["outputs"]
        doc["outputs"] = [] if out is None else [
            {"output": r.output, "unit": r.unit, "value": _json(r.value), "bound": _json(r.bound)}
            for r in out.itertuples()]
        ch = mine["channels"]
        if ch is None or ch.empty:
            doc["disturbance"] = None
        else:
            first = ch[ch["channel"] == ch["channel"].iloc[0]]
            doc["disturbance"] = {"period_start_s": first["t_start_s"].tolist(),
                                  "units": dict(zip(ch["channel"], ch["unit"])),
                                  **{c: g["deviation"].tolist() for c, g in ch.groupby("channel", sort=False)}}
        rp = mine["replay"]
        doc["replay"] = None if rp is None or rp.empty else {
            o: {"t": g["t"].tolist(), "linear": g["linear"].tolist(), "replay": [_json(v) for v in g["replay"]],
                "status": str(g["replay_status"].iloc[0])}
            for o, g in rp.groupby("output", sort=False)}
        items.append(doc)
    return items
