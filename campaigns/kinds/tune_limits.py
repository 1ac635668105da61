"""Tuning a loop with ``[[plant.limits]]``: what one evaluation minimises, and the certificate at the optimum.

A loop with limits is not linear: its worst peak over a set is bracketed between a falsified
lower bound and the MILP's proved upper bound (:mod:`campaigns.kinds.limits`), never known
exactly. ``[tune] limited_objective`` says which bound the search minimises:

* ``"falsified"`` (default): the falsified worst case of every worst-case item
  (:func:`worstcase.falsify` with the source's ``max_simulations``, ``search_seeds``,
  ``search_seed``), a lower bound. Fast (hundreds of simulations), deterministic for the
  seed, so a resumed search replays exactly; the optimum is the tuning whose *found* worst
  case is least, which a larger worst case the search missed could still beat.
* ``"certified"``: the MILP's upper bound (falsification, then :func:`worstcase.certify`
  with the source's ``milp_time_limit`` and ``certified_gap``): the tuning whose *proved*
  worst case is least. Slow (one MILP per item and point); a MILP stopped by its time limit
  makes the bound, and so the search, depend on the machine.

Either way the optimum is certified once after the search (one more evaluation, falsify +
MILP, with trajectories): its rows carry ``C_lower``, ``C_upper``, ``gap`` and ``status``
(``certified`` or ``lower bound only``) like a limited sweep's, and the tune's outputs state
which bound was minimised (:data:`MINIMISED`).
"""

from __future__ import annotations

import math

from ..spec.limited_loops import limited_loop_of
from ..spec.tune_spec import CERTIFIED_OBJECTIVE, FALSIFIED_OBJECTIVE
from .limits import CERTIFIED, LOWER_ONLY, falsify_source, limit_columns, limited_worst

__all__ = ["CERTIFICATE_PREFIX", "LINEAR_MINIMISED", "MINIMISED", "limited_bounds", "minimised", "point_status"]

CERTIFICATE_PREFIX = "cert-"
"""Chunk ids of the certificate at the optimum: ``cert-`` + the optimum's point hash."""

LINEAR_MINIMISED = "certified bound"
"""What a tune of a linear loop minimises: the exact engine's certified bound of the worst case."""
MINIMISED = {FALSIFIED_OBJECTIVE: "falsified lower bound", CERTIFIED_OBJECTIVE: "certified upper bound (MILP)"}
"""``limited_objective`` → what a tune of a loop with limits minimises, in the words of its outputs."""


def minimised(tune, limited: bool) -> str:
    """What the search minimises, in words (the ``minimised`` column of ``tune.csv`` and ``tune.json``)."""
    return MINIMISED[tune.limited_objective] if limited else LINEAR_MINIMISED


def limited_bounds(loop, item, ctx, joint, output: str, certify: bool) -> tuple[dict, dict, float, float]:
    """One worst-case item of a loop with limits: its row, trajectories, lower and upper bound.

    Parameters
    ----------
    loop : ClosedLoop
        The item's loop without limits.
    item, ctx
        The item (:class:`campaigns.kinds.scenarios.Item`) and its chunk's context
        (``ctx.traces``: trajectories, only with ``certify``).
    joint : JointSet
        The source's set.
    output : str
        The output whose peak is bounded.
    certify : bool
        Falsify and certify (the row of a limited sweep, :func:`campaigns.kinds.limits.limited_worst`);
        otherwise falsify only: the row's upper bound and gap are NaN, its status
        ``lower bound only``.

    Returns
    -------
    row : dict
    traces : dict
    lower, upper : float
        The falsified (or, certified, the best simulated) worst peak and the proved bound
        (NaN without a certificate) [output unit].

    Raises
    ------
    ValueError
        If trajectories are asked for without the certificate.
    """
    sc = item.scenario
    src = sc.source
    lim = limited_loop_of(sc.plant, sc.loop.dt, sc.loop.delay, item.design)
    lower_col, upper_col, *_ = limit_columns(src)
    if certify:
        row, traces = limited_worst(loop, lim, item, ctx, joint, output)
        return row, traces, row[lower_col], row[upper_col]
    if ctx.traces:
        raise ValueError(f"limited_bounds: traces={ctx.traces!r}: the trajectories of a limited loop come with its "
                         "certificate (certify=True)")
    fal = falsify_source(lim, joint, output, src)
    row = {lower_col: float(fal.value), upper_col: math.nan, "gap": math.nan, "status": LOWER_ONLY,
           "peak_time": float(fal.t_peak), "falsify_simulations": int(fal.simulations),
           "falsify_s": float(fal.solve_time), "method": "falsify", "solve_s": float(fal.solve_time)}
    return row, {}, float(fal.value), math.nan


def point_status(statuses: list[str]) -> str:
    """A point's status over its items: ``certified`` only when every item's certificate closed."""
    return CERTIFIED if statuses and all(s == CERTIFIED for s in statuses) else LOWER_ONLY
