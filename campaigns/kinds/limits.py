"""Sweep rows of a plant with ``[[plant.limits]]``: limited simulation, and bounds on the worst case.

A loop with limits is not linear, so its worst case over a set is bracketed, never claimed:

* the **lower bound** is the simulated objective of a point of the set, found by falsification
  from the exact linear worst case (:func:`worstcase.falsify`; budget ``max_simulations``,
  ``search_seeds`` random start vertices drawn with ``search_seed``);
* the **upper bound** is the MILP certificate (:func:`worstcase.certify`, HiGHS with the
  falsified point as incumbent, ``milp_time_limit`` [s]);
* ``status`` is ``certified`` when (upper − lower)/upper ≤ ``certified_gap``, else
  ``lower bound only`` with the ``gap`` reached.

The source's ``objective`` is any peak-type objective of :mod:`worstcase.objectives`
(``"peak"``, ``"nadir"``, ``"rocof"``), bounded in its *maximised* sense: the peak |y|, the
nadir's depth −min y (≥ 0 for a frequency drop), the RoCoF max |Δy|/dt [unit/s]. Each
worst-case row on a limited plant has, for its value column ``C`` (:func:`limit_stem`:
``df_max`` for the peak of a PV/load set, ``peak`` for an input's set; otherwise the
registry's column, ``df_nadir``, ``rocof_max``, or for an input's set the objective's name):
``C_lower``, ``C_upper``, ``gap``, ``status``, ``peak_time`` (of the lower bound's sample),
the linear worst case of the same loop without limits beside them in the same sense
(``C_linear`` and its certificate ``bound_linear``; ``C_bound_linear`` for an objective other
than the peak, so that a column carries one unit), the search's ``falsify_simulations`` and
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

import math

import numpy as np
import pandas as pd

from controllers import LimitedLoop, simulate, simulate_limited

from ..spec.limits_spec import limit_label
from ..spec.sources import WorstCaseSource

__all__ = ["CERTIFIED", "LOWER_ONLY", "limited_worst", "falsify_source", "limit_stem", "limit_columns", "active_masks"]

CERTIFIED = "certified"
"""Status of a row whose MILP gap closed to the source's ``certified_gap``."""
LOWER_ONLY = "lower bound only"
"""Status of a row whose gap stayed above it: the value is a lower bound, never a worst case."""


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


def limit_stem(src) -> str:
    """The value column a worst-case row of ``src`` would have without limits (module docstring)."""
    pv_load = isinstance(src, WorstCaseSource)
    if src.objective == "peak":
        return "df_max" if pv_load else "peak"
    from worstcase import objective

    return objective(src.objective).column if pv_load else src.objective


def limit_columns(src) -> tuple[str, str, str, str]:
    """The value columns of a limited worst-case row of ``src``: lower, upper, linear, linear bound."""
    c = limit_stem(src)
    return f"{c}_lower", f"{c}_upper", f"{c}_linear", "bound_linear" if src.objective == "peak" else f"{c}_bound_linear"


def falsify_source(lim: LimitedLoop, joint, output: str, src):
    """:func:`worstcase.falsify` of ``output`` with a worst-case source's objective and search
    settings (``max_simulations``, ``search_seeds`` random vertices, ``search_seed``)."""
    from worstcase import falsify

    return falsify(lim, joint, output, objective=src.objective, max_simulations=src.max_simulations,
                   n_random_seeds=src.search_seeds, seed=src.search_seed)


def limited_worst(loop, lim: LimitedLoop, item, ctx, joint, output: str) -> tuple[dict, dict]:
    """The row (and trace) of one worst-case item on a limited plant (module docstring).

    Parameters
    ----------
    loop : ClosedLoop
        The item's loop without limits.
    lim : LimitedLoop
        The same loop with the plant's limits (:func:`campaigns.spec.limited_loops.limited_loop_of`).
    item, ctx
        The item (:class:`campaigns.kinds.scenarios.Item`) and its chunk's context.
    joint : JointSet
        The source's set (its grid ends at the loop's horizon).
    output : str
        The output whose objective (the source's) is bounded.
    """
    from worstcase import CertificateError, SolverError, certify, objective, to_inputs, worst_case

    src = item.scenario.source
    sc = item.scenario
    linear = worst_case(loop, joint, src.objective, output)
    sign = objective(src.objective).sign  # the registry reports the nadir as a minimum; the bounds maximise
    fal = falsify_source(lim, joint, output, src)
    lower_col, upper_col, linear_col, linear_bound_col = limit_columns(src)
    row = {linear_col: sign * float(linear.value), linear_bound_col: sign * float(linear.bound),
           "falsify_simulations": int(fal.simulations), "falsify_s": float(fal.solve_time), "method": "falsify+milp"}
    try:
        cert = certify(lim, joint, output, objective=src.objective, incumbent=fal, time_limit=src.milp_time_limit,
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
