"""The loops of a spec's designs with the plant's ``[[plant.limits]]``, and the spec's cross-checks of them.

:func:`limited_loop_of` is the limited loop of one design (its linear part is the loop of
:func:`campaigns.spec.designs.closed_loop`, bit for bit); :func:`check_limited` refuses at
spec time what a worker could not compute: a signal some controller's loop does not compute,
a kind or a worst-case source the bounds do not cover (:mod:`campaigns.spec.limits_spec`).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

from controllers import LFC_LIMIT_SIGNALS, LimitedLoop, LimitError, limited_loop
from controllers.limited import lfc_blocks
from controllers.loops import plant_blocks

from .designs import CLOSED_LOOP_ROW, Design, closed_loop, designs
from .limits_spec import SEARCH_KEYS, check_signal, limit_label, limitable_signals
from .sources import InputWorstCase, WorstCaseSource
from .user_models import load_plant_model
from .values import SpecError

__all__ = ["check_limited", "limited_loop_for", "limited_loop_of"]


@lru_cache(maxsize=16)
def limited_loop_for(plant, dt: float, delay: float, base, dobc, linear) -> LimitedLoop:
    """The loop of ``plant`` closed by ``base`` (+ ``dobc``) with the plant's limits.

    Parameters
    ----------
    plant : PlantSpec
        A plant with ``limits`` (an LFC preset or an open user model).
    dt, delay : float
        Sample time and measurement delay [s].
    base, dobc : controllers
        The built base controller and DOBC (or None).
    linear : ClosedLoop
        The same loop without limits, as the linear engine builds it (the limited loop's
        linear part, bit for bit).
    """
    # The LFC loop taps the engine's signals (its split loop is lfc_limited_loop's, float for float) and
    # any other only when a limit acts on it.
    used = {el.signal for el in plant.limits}
    tapped = tuple(s for s in limitable_signals(plant) if s in used or (plant.model is None and s in LFC_LIMIT_SIGNALS))
    if plant.model is None:
        blocks = lfc_blocks(plant.params(), base, dobc)
        inputs = list(linear.inputs)
    else:
        blocks, inputs, _ = plant_blocks(load_plant_model(plant).system, base, dobc)
    return limited_loop(blocks, inputs, list(linear.outputs), tapped, plant.limits, name=linear.name, dt=dt,
                        delay=delay, linear=linear)


def limited_loop_of(plant, dt: float, delay: float, design: Design) -> LimitedLoop:
    """The limited loop of one design (cached with its linear loop, :func:`campaigns.spec.designs.closed_loop`)."""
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
        other than ``sweep`` or ``tune``, a signal unknown or not computed by some controller's loop, a
        set shorter than the loop's horizon.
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
    if spec.kind not in ("sweep", "tune"):
        why = {"stress": "its margin scales the set linearly, which a loop with limits does not follow"}.get(spec.kind, "")
        raise SpecError(f"kind={spec.kind!r} takes no limits ({why})", key="plant.limits",
                        value=[limit_label(el) for el in plant.limits])
    for s in worst:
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
