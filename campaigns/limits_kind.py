"""Sweep rows of a plant with ``[[plant.limits]]``: limited simulation, and bounds on the worst case.

A loop with limits is not linear, so its worst case over a set is bracketed, never claimed:

* the **lower bound** is the simulated peak of a point of the set, found by falsification
  from the exact linear worst case (:func:`worstcase.falsify`; budget ``max_simulations``,
  ``search_seeds`` random start vertices drawn with ``search_seed``);
* the **upper bound** is the MILP certificate (:func:`worstcase.certify`, HiGHS with the
  falsified point as incumbent, ``milp_time_limit`` [s]);
* ``status`` is ``certified`` when (upper − lower)/upper ≤ ``certified_gap``, else
  ``lower bound only`` with the ``gap`` reached.

Each worst-case row on a limited plant has, for its value column ``C`` (``df_max`` for a
PV/load set, ``peak`` for an input's set): ``C_lower``, ``C_upper``, ``gap``, ``status``,
``peak_time`` (of the lower bound's peak), the linear worst case of the same loop without
limits beside them (``C_linear``, ``bound_linear``), the search's ``falsify_simulations`` and
HiGHS's ``milp_status``, ``milp_binaries``. Its times ``falsify_s`` and ``milp_s`` are kept
in ``results.csv`` (the only machine-dependent columns there): a certificate that stops at its
time limit depends on the machine anyway, and the row says so in its status. With traces, a
row's trajectory is stored like a linear worst case (``<controller>:df``, ``:dP_pv``,
``:dP_L``) with ``<controller>:df_linear`` (the linear loop at its own worst case) and, per
element, ``<controller>:active:<type>(<signal>)``: 1 where the element binds (a pass element:
saturation, rate or energy limit, clipping; a dead element: deadband, backlash, its input
inside the band with the input non-zero), the shading of the report's figures.

Step and noise rows of a limited plant are simulated with the limits
(:func:`controllers.simulate_limited`), so every row of the spec sees the same loop.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from controllers import LimitedLoop, LimitError, simulate, simulate_limited

from ._values import SpecError
from .limits_spec import SEARCH_KEYS, check_signal, limit_label, limited_loop_for
from .scenarios import (CLOSED_LOOP_ROW, Design, Item, closed_loop, designs, input_worst_case_set,
                        worst_case_set)
from .sources import InputWorstCase, WorstCaseSource

__all__ = ["CERTIFIED", "LOWER_ONLY", "check_limited", "limited_loop_of", "limited_worst", "limit_columns",
           "active_masks"]

CERTIFIED = "certified"
"""Status of a row whose MILP gap closed to the source's ``certified_gap``."""
LOWER_ONLY = "lower bound only"
"""Status of a row whose gap stayed above it: the value is a lower bound, never a worst case."""


def limited_loop_of(plant, dt: float, delay: float, design: Design) -> LimitedLoop:
    """The limited loop of one design (cached with its linear loop, :func:`campaigns.scenarios.closed_loop`)."""
    linear = closed_loop(plant, dt, delay, design)
    d = design.dobc
    dobc = plant.plant_type().dobc(plant.params(), d.q_order, d.q_lambda) if d else None
    return limited_loop_for(plant, dt, delay, design.base.build(), dobc, linear)


def check_limited(spec) -> None:
    """Cross-checks of a sweep-type spec with (or without) ``[[plant.limits]]``.

    Raises
    ------
    SpecError
        Without limits: a worst-case source that sets a search key. With limits: a kind
        other than ``sweep``, a signal unknown or not computed by some controller's loop, a
        worst-case objective other than the peak, a set shorter than the loop's horizon.
    """
    plant = spec.plant
    worst = [s for s in spec.sources if isinstance(s, (WorstCaseSource, InputWorstCase))]
    if not plant.limits:
        for s in worst:
            defaults = {f.name: f.default for f in dataclasses.fields(s)}
            for key in SEARCH_KEYS:
                if getattr(s, key) != defaults[key]:
                    raise SpecError("is only used with [[plant.limits]]", key=f"sources.{s.name}.{key}",
                                    value=getattr(s, key))
        return
    if spec.kind != "sweep":
        why = {"stress": "its margin scales the set linearly, which a loop with limits does not follow",
               "tune": "tuning minimises the linear certified worst case"}.get(spec.kind, "")
        raise SpecError(f"kind={spec.kind!r} takes no limits ({why})", key="plant.limits",
                        value=[limit_label(el) for el in plant.limits])
    for s in worst:
        if s.objective != "peak":
            raise SpecError("with [[plant.limits]] only objective = 'peak' is bounded (falsification and MILP)",
                            key=f"sources.{s.name}.objective", value=s.objective)
        if s.set_horizon != spec.loop.horizon:
            raise SpecError(f"must equal loop.horizon={spec.loop.horizon!r} with [[plant.limits]] (the MILP bounds "
                            "the peak over the set's periods only)", key=f"sources.{s.name}.set_horizon",
                            value=s.set_horizon)
    for design in designs({c.name: c for c in spec.controllers}) or [Design(CLOSED_LOOP_ROW, None)]:
        name = design.name if design.base is not None else None
        for i, el in enumerate(plant.limits):
            check_signal(plant, el, i, name)
        try:
            limited_loop_of(plant, spec.loop.dt, spec.loop.delay, design)
        except LimitError as exc:
            raise SpecError(str(exc), key="plant.limits", value=[limit_label(el) for el in plant.limits]) from None


def _status(gap: float, target: float) -> str:
    return CERTIFIED if gap <= target else LOWER_ONLY


def active_masks(loop: LimitedLoop, response) -> dict[str, np.ndarray]:
    """Per element ``type(signal)``: where it binds in scenario 0 (module docstring), (n_samples,) bool."""
    out, e = {}, 0
    for s in loop.signals:
        raw = response.raw[s][0]
        for el in loop.chain(s):
            mode = response.modes[e][:, 0]
            dead = el.clip_form(loop.dt).dead
            out[limit_label(el)] = (mode == 0) & (raw != 0) if dead else mode != 0
            e += 1
    return out


def limit_columns(src) -> tuple[str, ...]:
    """The value columns of a limited worst-case row of ``src``: lower, upper, linear."""
    c = "df_max" if isinstance(src, WorstCaseSource) else "peak"
    return f"{c}_lower", f"{c}_upper", f"{c}_linear"


def limited_worst(loop, item: Item, ctx) -> tuple[dict, dict]:
    """The row (and trace) of one worst-case item on a limited plant (module docstring)."""
    from worstcase import CertificateError, SolverError, certify, falsify, to_inputs, worst_peak

    src = item.scenario.source
    sc = item.scenario
    lim = limited_loop_of(sc.plant, sc.loop.dt, sc.loop.delay, item.design)
    pv_load = isinstance(src, WorstCaseSource)
    joint, output = (worst_case_set(src), "df") if pv_load else (input_worst_case_set(src), src.output)
    linear = worst_peak(loop, joint, output)
    fal = falsify(lim, joint, output, max_simulations=src.max_simulations, n_random_seeds=src.search_seeds,
                  seed=src.search_seed)
    lower_col, upper_col, linear_col = limit_columns(src)
    row = {linear_col: float(linear.value), "bound_linear": float(linear.bound),
           "falsify_simulations": int(fal.simulations), "falsify_s": float(fal.solve_time), "method": "falsify+milp"}
    try:
        cert = certify(lim, joint, output, incumbent=fal, time_limit=src.milp_time_limit,
                       gap_target=src.certified_gap, seed=src.search_seed)
    except (CertificateError, SolverError) as exc:
        row |= {lower_col: float(fal.value), upper_col: math.nan, "gap": math.nan, "status": LOWER_ONLY,
                "peak_time": float(fal.t_peak), "milp_status": f"failed: {exc}", "milp_binaries": 0,
                "milp_s": math.nan, "solve_s": float(fal.solve_time)}
        x = fal.x
    else:
        row |= {lower_col: float(cert.lower), upper_col: float(cert.upper), "gap": float(cert.gap),
                "status": _status(cert.gap, src.certified_gap), "peak_time": float(cert.t_peak),
                "milp_status": str(cert.solver_status), "milp_binaries": int(cert.n_binaries),
                "milp_s": float(cert.solve_time), "solve_s": float(fal.solve_time + cert.solve_time)}
        x = cert.x
    traces = {}
    if ctx.traces:
        traces[item.id] = _trace_frame(lim, item.design.name, to_inputs(joint, joint.stack(x)), linear, output,
                                       sc.loop.horizon, ctx.trace_every)
    return row, traces


def _trace_frame(lim: LimitedLoop, name: str, inputs: dict, linear, output: str, horizon: float,
                 every: float) -> pd.DataFrame:
    r = simulate_limited(lim, inputs, horizon, (output,))
    lin = simulate(lim.linear, linear.inputs, horizon, (output,))
    step = max(1, round(every / lim.dt))
    cols = {f"{name}:{output}": r[output][0], f"{name}:{output}_linear": lin[output][0]}
    for inp, pc in inputs.items():
        cols[f"{name}:{inp}"] = pc.samples(lim.dt, r.t.size)[0]
    frame = {k: v[::step] for k, v in cols.items()}
    starts = np.arange(0, r.t.size, step)
    for label, mask in active_masks(lim, r).items():
        # Active anywhere in a trace sample's window: thinning never hides a short clip.
        frame[f"{name}:active:{label}"] = np.maximum.reduceat(mask.astype(float), starts)
    return pd.DataFrame({"t": np.round(r.t[::step], 9), **frame})
