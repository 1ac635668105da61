"""``[[plant.limits]]``: limit elements on named signals of a loop, and the loops that carry them.

Each entry names a registered element of :data:`controllers.LIMIT_TYPES` (``type``), the
signal it acts on (``signal``) and the element's values::

    [[plant.limits]]
    type = "deadband"          # governor deadband ±0.036 Hz (controllers.DIESEL_GOVERNOR_DEADBAND)
    signal = "df_gov"
    width = 0.072              # [Hz]

    [[plant.limits]]
    type = "rate_limit"        # generation rate constraint
    signal = "dP_DG"
    rate = 1.0                 # [p.u./s]

    [[plant.limits]]
    type = "saturation"
    signal = "dP_DG"
    lower = -0.5               # [p.u.]; omit a side for a one-sided limit
    upper = 0.5

Elements on one signal act in the order given. Limits act on deviations from the operating
point, so a band must contain 0. Which signals a loop computes depends on the plant and the
controller (:func:`limitable_signals`): the LFC loop's governor and diesel chain
(:data:`controllers.LFC_LIMIT_SIGNALS`) and its base controller output ``u_b``; an open user
model's ``u`` and ``u_b``. A closed-loop model and the AVR and lab loops offer none.

Every bad entry is one :class:`~campaigns.spec.SpecError` line naming ``plant.limits[i].KEY``:
an unknown type or signal (with the closest name), a negative or zero rate, a negative width,
``lower > upper``, a band that excludes the operating point, a signal the loop of some
controller does not compute. The limits are part of the resolved spec (``wc-campaign show``)
and so of the spec hash and of every scenario id: ``--resume`` never mixes limited and
linear results.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from controllers import LFC_LIMIT_SIGNALS, LIMIT_TYPES, LimitElement, LimitError

from .user_models import load_plant_model
from .values import SpecError, array_of_tables, check_keys, choice, hint, integer, number, positive, string

__all__ = ["MAX_SIMULATIONS", "SEARCH_SEEDS", "MILP_TIME_LIMIT", "CERTIFIED_GAP", "SEARCH_KEYS", "LimitSearch", "check_search", "LIMITS_SUMMARY",
           "BAND_TYPES", "LFC_SIGNALS", "MODEL_SIGNALS", "limit_keys", "parse_limits",
           "limits_dict", "limit_label", "known_signals", "limitable_signals", "check_signal"]

BAND_TYPES = ("saturation", "energy_limit")
"""Element types with a band ``lower``/``upper``; an omitted side is unbounded."""
LFC_SIGNALS = LFC_LIMIT_SIGNALS + ("u_b",)
"""Signals of the LFC loop a limit may act on: the governor and diesel chain and the base controller's output."""
MODEL_SIGNALS = ("u", "u_b")
"""Signals of an open user model's loop a limit may act on: the control input and the base controller's output.

DOBC's estimate ``d_hat`` is none: a spec's DOBC always comes with its base controller's own
row, whose loop has no ``d_hat``, so a limit on it could never hold for every row."""


MAX_SIMULATIONS = 400
"""Default falsification budget of a worst-case source on a limited loop [simulations] (issue 19's target)."""
SEARCH_SEEDS = 2
"""Default random start vertices besides the linear worst case (:func:`worstcase.falsify`'s default)."""
MILP_TIME_LIMIT = 120.0
"""Default HiGHS time limit of the MILP certificate [s] (issue 19's target for the 20 s horizon)."""
CERTIFIED_GAP = 0.01
"""Default certificate tolerance: relative gap at or below which a row is ``certified``
(:data:`worstcase.CERTIFIED_GAP`, not imported: reading a spec does not load the solvers)."""
SEARCH_KEYS = ("max_simulations", "search_seeds", "search_seed", "milp_time_limit", "certified_gap")
"""Keys of a worst-case source that set how a limited loop's worst case is bounded."""


@dataclass(frozen=True, slots=True, kw_only=True)
class LimitSearch:
    """How a worst-case source bounds the worst case of a loop with limits (its keys on every worst-case source).

    Keyword-only, so a source's own keys keep their order; used only with ``[[plant.limits]]``
    (:mod:`campaigns.limits_kind`), and refused without.

    Attributes
    ----------
    max_simulations : int
        With ``[[plant.limits]]``: most limited-loop simulations of the falsification (the lower
        bound), seeds included (:func:`worstcase.falsify`).
    search_seeds : int
        With limits: random vertices of the set tried as start points besides the linear worst case.
    search_seed : int
        With limits: seed of those vertices and of HiGHS (the same seed gives the same search).
    milp_time_limit : float
        With limits: HiGHS time limit of the MILP certificate (the upper bound) [s].
    certified_gap : float
        With limits: relative gap (upper − lower)/upper at or below which a row is ``certified``;
        above it the row is ``lower bound only`` with the gap reached.
    """

    max_simulations: int = MAX_SIMULATIONS
    search_seeds: int = SEARCH_SEEDS
    search_seed: int = 0
    milp_time_limit: float = MILP_TIME_LIMIT
    certified_gap: float = CERTIFIED_GAP


def check_search(src) -> None:
    """Validate the :data:`SEARCH_KEYS` of a worst-case source (in place, as its ``__post_init__``)."""
    integer("search_seeds", src.search_seeds, 0)
    integer("max_simulations", src.max_simulations, 1 + src.search_seeds)
    integer("search_seed", src.search_seed, 0)
    object.__setattr__(src, "milp_time_limit", positive("milp_time_limit", src.milp_time_limit))
    gap = positive("certified_gap", src.certified_gap)
    if gap >= 1:
        raise SpecError("must be < 1 (a relative gap)", key="certified_gap", value=src.certified_gap)
    object.__setattr__(src, "certified_gap", gap)


LIMITS_SUMMARY = (
    "Limit elements on named signals of the loop, applied at every sample in the order given (several on one "
    "signal form a chain). Signals: the `lfc` loop's " + ", ".join(f"`{x}`" for x in LFC_SIGNALS)
    + "; an open user model's " + ", ".join(f"`{x}`" for x in MODEL_SIGNALS) + ". "
    "Limits act on deviations from the operating point: a band must contain 0. The paper's diesel unit: "
    "`controllers.DIESEL_LIMITS` (deadband 0.072 Hz on `df_gov`, rate limit 1 p.u./s and saturation ±0.5 p.u. on "
    "`dP_DG`, cited in `controllers.limits`). With limits a worst-case source's row brackets the worst peak: "
    "falsified lower bound, MILP upper bound, gap and status `certified` or `lower bound only` "
    "(`campaigns.kinds.limits`), set by its keys " + ", ".join(f"`{k}`" for k in SEARCH_KEYS) + "; its set must "
    "end at `loop.horizon`. Its `objective` (`peak`, `nadir`, `rocof`) is bounded in the maximised sense, the "
    "nadir as its depth −min Δf, in columns named after the objective's (`df_nadir_lower`, `df_nadir_upper`, "
    "`df_nadir_linear`). Step and noise rows are simulated with the limits. Kind `stress` takes no limits; "
    "`tune` minimises the falsified or the certified peak (`[tune] limited_objective`) and certifies its "
    "optimum once.")
"""The ``[[plant.limits]]`` section's text of ``docs/spec-reference.md``."""


def limit_keys(kind: str) -> tuple[str, ...]:
    """Spec keys of an element type: ``type``, ``signal`` and the element's values."""
    return ("type",) + tuple(f.name for f in dataclasses.fields(LIMIT_TYPES[kind]))


def _parse_one(t: object, i: int) -> LimitElement:
    prefix = f"limits[{i}]"
    if not isinstance(t, dict):
        raise SpecError("must be a table ([[plant.limits]])", key=prefix, value=t)
    kind = t.get("type")
    if kind is None:
        raise SpecError(f"is required ({', '.join(LIMIT_TYPES)})", key=f"{prefix}.type", value=None)
    choice(f"{prefix}.type", kind, tuple(LIMIT_TYPES))
    check_keys(t, limit_keys(kind), f"{prefix}.")
    if "signal" not in t:
        raise SpecError("is required (the signal the limit acts on)", key=f"{prefix}.signal", value=None)
    string(f"{prefix}.signal", t["signal"])
    values = {k: number(f"{prefix}.{k}", v) for k, v in t.items() if k not in ("type", "signal")}
    if kind in BAND_TYPES:
        if not values:
            raise SpecError("needs lower, upper or both", key=f"{prefix}.type", value=kind)
        values = {"lower": -math.inf, "upper": math.inf} | values
        _check_band(prefix, values["lower"], values["upper"])
    for key in ("rate", "width"):
        if key not in limit_keys(kind):
            continue
        if key not in values:
            raise SpecError("is required", key=f"{prefix}.{key}", value=None)
        if values[key] < 0 or (key == "rate" and values[key] == 0):
            raise SpecError(f"must be {'> 0' if key == 'rate' else '>= 0'}", key=f"{prefix}.{key}", value=values[key])
    try:
        return LIMIT_TYPES[kind](signal=t["signal"], **values)
    except LimitError as exc:  # a check of the element's own beyond the ones above
        raise SpecError(str(exc), key=prefix, value=t) from None


def _check_band(prefix: str, lower: float, upper: float) -> None:
    if lower > upper:
        raise SpecError(f"must be <= upper={upper!r}", key=f"{prefix}.lower", value=lower)
    if not lower <= 0.0 <= upper:
        key, value = (f"{prefix}.lower", lower) if lower > 0 else (f"{prefix}.upper", upper)
        raise SpecError(f"the band [{lower!r}, {upper!r}] excludes the operating point 0 (limits act on deviations "
                        "from it)", key=key, value=value)


def parse_limits(raw: dict) -> tuple[LimitElement, ...]:
    """The ``limits`` array of a ``[plant]`` table (keys ``limits[i].KEY`` in errors)."""
    if "limits" not in raw:
        return ()
    return tuple(_parse_one(t, i) for i, t in enumerate(array_of_tables(raw, "limits")))


def limit_label(el: LimitElement) -> str:
    """``kind(signal)``, as in :attr:`controllers.LimitedLoop.name`."""
    return f"{el.kind}({el.signal})"


def limits_dict(plant) -> dict:
    """``{"limits": [...]}`` of a resolved ``[plant]`` (unbounded band sides omitted), or ``{}``."""
    if not plant.limits:
        return {}
    out = []
    for el in plant.limits:
        values = {f.name: getattr(el, f.name) for f in dataclasses.fields(el) if f.name != "signal"}
        out.append({"type": el.kind, "signal": el.signal, **{k: v for k, v in values.items() if math.isfinite(v)}})
    return {"limits": out}


def known_signals(plant) -> tuple[str, ...]:
    """Every signal name a limit on this plant could mean (for the closest-name hint)."""
    if plant.model is None:
        ptype = plant.plant_type()
        return tuple(dict.fromkeys((*LFC_SIGNALS, "d_hat", *ptype.outputs))) if ptype.name == "lfc" else ()
    system = load_plant_model(plant).system
    return tuple(dict.fromkeys((*MODEL_SIGNALS, "d_hat", *system.input_labels, *system.output_labels)))


def limitable_signals(plant) -> tuple[str, ...]:
    """The signals a limit may act on in this plant's loop (with any controller)."""
    if plant.model is None:
        return LFC_SIGNALS if plant.plant_type().name == "lfc" else ()
    return () if plant.plant_type().closed else MODEL_SIGNALS


def check_signal(plant, el: LimitElement, i: int, controller: str | None) -> None:
    """Refuse a limit on a signal that is unknown, or that the loop of ``controller`` does not compute."""
    key = f"plant.limits[{i}].signal"
    can = limitable_signals(plant)
    if el.signal in can:
        return
    who = f"the loop of controller {controller!r}" if controller else f"the {plant.kind} loop"
    if not can:
        why = ("a closed-loop model feeds no signal back" if plant.model is not None
               else "limits act on the lfc loop and on open user models")
        raise SpecError(f"{who} has no signal a limit can act on ({why})", key=key, value=el.signal)
    if el.signal not in known_signals(plant):
        raise SpecError(f"is not a signal of the {plant.kind} loop; {hint(el.signal, known_signals(plant))}",
                        key=key, value=el.signal)
    raise SpecError(f"{who} does not compute it as a signal a limit can act on; it has {', '.join(can)}", key=key,
                    value=el.signal)
