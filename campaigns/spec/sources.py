"""``[[sources]]``: steps, band-limited noise and worst-case sets, one entry per disturbance."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from importlib.resources import files
from typing import ClassVar

from .values import (SpecError, build, check_keys, choice, entry_prefix, integer, label, nonnegative, number,
                      optional, positive, string)
from .channels import ChannelSet, ChannelWorstCase, parse_channel_source
from .worst_checks import check_periods, worst_objective
from .limits_spec import SEARCH_KEYS, LimitSearch, check_search

__all__ = ["P_F_LOAD", "P_F_PV", "SOURCE_TYPES", "ZETAS", "WORSTCASE_SETS", "RENAMED_SETS", "ChannelWorstCase",
           "InputWorstCase", "NoiseSource", "Source", "StepSource", "WorstCaseSource", "parse_source", "table3_budgets",
           "set_choice"]

WORSTCASE_SETS = ("box", "sum_budget", "ramp", "tv")
"""Worst-case sets, named as in Table 3 and every report: ``box`` (each period within the budget
bounds, so the budget on the sums holds too); ``sum_budget`` (the paper's budget ζ on the sums,
Eqs. 17–18, with wider per-period bounds so that it binds); ``ramp`` and ``tv`` (the box plus a ramp
limit or a total-variation budget)."""

RENAMED_SETS: dict[str, dict[str, str]] = {
    "worstcase": {"budget": "box"},
    "worstcase_input": {"budget": "sum_budget"},
}
"""Set names refused since the one vocabulary, per source type: old name → the name of the same set.
A PV/load ``budget`` was Table 3's box; an input's ``budget`` was its sum budget."""


def set_choice(source_type: str, value: object, options: tuple[str, ...]) -> str:
    """The ``set`` key of a worst-case source; an old name is refused with the new name as the hint."""
    new = RENAMED_SETS.get(source_type, {}).get(str(value))
    if new is not None:
        raise SpecError(f"set {value!r} was renamed: use set = {new!r} (the same set; sets are named as in "
                        "Table 3: box, sum_budget, ramp, tv)", key="set", value=value)
    return choice("set", value, options)

P_F_PV = 0.165
"""PV forecast [p.u.] implied by Table 3's printed steps (docs/reproduction.md)."""
P_F_LOAD = 0.333
"""Load forecast [p.u.] implied by Table 3's printed steps (docs/reproduction.md)."""

@lru_cache(maxsize=1)
def table3_budgets() -> dict[str, dict[str, float]]:
    """The 16 budgets of Table 3: test name → ``zeta_l_pv, zeta_u_pv, zeta_l_load, zeta_u_load`` [-].

    Read from the shipped copy of the paper's tables (``campaigns/data/paper_tables.csv``), the
    file :mod:`campaigns.kinds.reference` reads too: the spec reads the data, not the paper
    kind's modules (validating a spec should not import the worst-case solver stack).
    """
    import pandas as pd

    keys = ("zeta_l_pv", "zeta_u_pv", "zeta_l_load", "zeta_u_load")
    df = pd.read_csv(files("campaigns") / "data" / "paper_tables.csv",
                     dtype={"table": str, "case": str, "row": str, "metric": str})
    df = df[(df.table == "3") & df.metric.isin(keys)]
    out: dict[str, dict[str, float]] = {}
    for row in df.itertuples():
        out.setdefault(str(row.row), {})[str(row.metric)] = float(row.value)
    return dict(sorted(out.items(), key=lambda kv: int(kv[0].removeprefix("test"))))



@dataclass(frozen=True, slots=True)
class StepSource:
    """Disturbance (or reference) steps at ``t_step``.

    Attributes
    ----------
    name : str
        Label (the ``case`` column of results).
    t_step : float
        Step time [s].
    amplitudes : tuple of (str, float)
        Loop input → step amplitude [p.u.]: ``dP_pv``, ``dP_L`` (LFC), ``V_ref`` (AVR), ``d`` (lab).
    """

    name: str = "steps"
    t_step: float = 1.0
    amplitudes: tuple[tuple[str, float], ...] = ()

    type: ClassVar[str] = "steps"
    KEYS: ClassVar[tuple[str, ...]] = ("name", "type", "t_step")

    def __post_init__(self) -> None:
        label("name", self.name)
        object.__setattr__(self, "t_step", nonnegative("t_step", self.t_step))
        object.__setattr__(self, "amplitudes", _amplitudes(self.amplitudes))

    def keys(self, inputs: tuple[str, ...]) -> tuple[str, ...]:
        """Spec keys on a plant whose loop has ``inputs``."""
        return self.KEYS + inputs

    def with_value(self, key: str, value: object):
        if key not in self.KEYS:  # a loop input: one of the step amplitudes
            return replace(self, amplitudes=tuple({**dict(self.amplitudes), key: value}.items()))
        return replace(self, **{key: value})


def _amplitudes(items) -> tuple[tuple[str, float], ...]:
    return tuple(sorted((k, number(k, v)) for k, v in dict(items).items()))


@dataclass(frozen=True, slots=True)
class NoiseSource:
    """Band-limited white noise on one input (Simulink convention), on top of optional steps.

    Attributes
    ----------
    name : str
        Label.
    input : str
        The loop input that carries the noise (``dP_L`` for LFC).
    power : float
        Noise power [p.u.²·s]; sample variance = power / sample_time.
    sample_time : float
        Hold time of each noise sample [s], a multiple of the loop's dt.
    seed : int or None
        Explicit seed: replicate r uses ``numpy.random.default_rng(seed + r)`` (seed 2023,
        replicate 0 is Table 4 Case D's noise). None: derived from the campaign seed and the
        disturbance (see :mod:`campaigns.kinds.scenarios`).
    replicates : int
        Independent noise realisations per scenario.
    t_step : float
        Time of the steps [s].
    amplitudes : tuple of (str, float)
        Steps under the noise, as for :class:`StepSource`.
    """

    name: str = "noise"
    input: str = "dP_L"
    power: float = 1e-9
    sample_time: float = 0.01
    seed: int | None = None
    replicates: int = 1
    t_step: float = 1.0
    amplitudes: tuple[tuple[str, float], ...] = ()

    type: ClassVar[str] = "noise"
    KEYS: ClassVar[tuple[str, ...]] = ("name", "type", "input", "power", "sample_time", "seed", "replicates",
                                       "t_step")

    def __post_init__(self) -> None:
        label("name", self.name)
        string("input", self.input)
        object.__setattr__(self, "power", nonnegative("power", self.power))
        object.__setattr__(self, "sample_time", positive("sample_time", self.sample_time))
        if self.seed is not None:
            integer("seed", self.seed, 0)
        integer("replicates", self.replicates, 1)
        object.__setattr__(self, "t_step", nonnegative("t_step", self.t_step))
        object.__setattr__(self, "amplitudes", _amplitudes(self.amplitudes))

    keys = StepSource.keys
    with_value = StepSource.with_value


ZETAS = ("zeta_l_pv", "zeta_u_pv", "zeta_l_load", "zeta_u_load")


@dataclass(frozen=True, slots=True)
class WorstCaseSource(LimitSearch):
    """Exact worst case of the peak |Δf| over a polyhedral PV/load set (LFC only).

    The set of each channel is the paper's, named as in Table 3: forecast P_f, box
    ζˡ·P_f ≤ P ≤ ζᵘ·P_f per period (``set = "box"``; the budget ζˡ ≤ ΣP/ΣP_f ≤ ζᵘ then holds),
    tightened by a ramp limit (``"ramp"``) or a total-variation budget (``"tv"``); or the
    paper's budget on the sums with wider per-period bounds, PV in [0, ζᵘ·P_f] and load in
    [ζˡ·P_f, ``load_max``·P_f] (``"sum_budget"``, Eqs. 17–18). ``scale`` k scales every
    deviation limit about the forecast (ζ → 1 ± k·|ζ − 1|, ramp and TV × k).

    Attributes
    ----------
    name : str
        Label.
    set : str
        ``"box"``, ``"sum_budget"``, ``"ramp"`` or ``"tv"`` (:data:`WORSTCASE_SETS`, named as in
        Table 3; the old ``"budget"``, which was the box, is refused with a hint).
    budget : str or None
        A Table 3 test name (``test1`` … ``test16``) giving the four ζ; or None and explicit ζ.
    zeta_l_pv, zeta_u_pv, zeta_l_load, zeta_u_load : float
        Budget bounds [-] (filled from ``budget`` when it is given).
    forecast_pv, forecast_load : float
        Forecasts P_f [p.u.] (Table 3: 0.165 and 0.333).
    tau, t0, set_horizon : float
        Period [s], start of the first period [s], end of the last period [s] of the set.
    ramp_pv, ramp_load : float or None
        Ramp limits [p.u./s] (``set = "ramp"``).
    tv_pv, tv_load : float or None
        Total-variation budgets [p.u.] (``set = "tv"``).
    load_max : float
        Upper per-period load bound of ``set = "sum_budget"`` [× forecast] (the paper's
        campaigns: ``PaperSettings.budget_load_max``).
    scale : float
        Deviation scale k [-] (1 = the set as given).
    objective : str
        Worst-case objective of Δf from :mod:`worstcase.objectives` (``"peak"``, ``"nadir"``,
        ``"rocof"``, …); its registry column names the result (``df_max``, ``df_nadir``,
        ``rocof_max``).

    With ``[[plant.limits]]`` the keys of :class:`~campaigns.limits_spec.LimitSearch` set how
    the worst case of the limited loop is bounded.
    """

    name: str = "worstcase"
    set: str = "box"
    budget: str | None = None
    zeta_l_pv: float | None = None
    zeta_u_pv: float | None = None
    zeta_l_load: float | None = None
    zeta_u_load: float | None = None
    forecast_pv: float = P_F_PV
    forecast_load: float = P_F_LOAD
    tau: float = 0.1
    t0: float = 1.0
    set_horizon: float = 20.0
    ramp_pv: float | None = None
    ramp_load: float | None = None
    tv_pv: float | None = None
    tv_load: float | None = None
    load_max: float = 2.0
    scale: float = 1.0
    objective: str = "peak"

    type: ClassVar[str] = "worstcase"
    KEYS: ClassVar[tuple[str, ...]] = ("name", "type", "set", "budget", *ZETAS, "forecast_pv", "forecast_load",
                                       "tau", "t0", "set_horizon", "ramp_pv", "ramp_load", "tv_pv", "tv_load",
                                       "load_max", "scale", "objective", *SEARCH_KEYS)

    def __post_init__(self) -> None:
        label("name", self.name)
        check_search(self)
        object.__setattr__(self, "objective", worst_objective(self.objective))
        set_choice(self.type, self.set, WORSTCASE_SETS)
        if self.budget is not None:
            budgets = table3_budgets()
            choice("budget", self.budget, tuple(budgets))
            for k in ZETAS:
                given = getattr(self, k)
                if given is not None and number(k, given) != budgets[self.budget][k]:
                    raise SpecError(f"conflicts with budget={self.budget!r} (which sets {k}="
                                    f"{budgets[self.budget][k]!r}); give either budget or the zetas",
                                    key=k, value=given)
                object.__setattr__(self, k, budgets[self.budget][k])
        for k in ZETAS:
            if getattr(self, k) is None:
                raise SpecError("is required without a budget (or give budget = 'test1' … 'test16')",
                                key=k, value=None)
            object.__setattr__(self, k, nonnegative(k, getattr(self, k)))
        for ch in ("pv", "load"):
            lo, hi = getattr(self, f"zeta_l_{ch}"), getattr(self, f"zeta_u_{ch}")
            if not lo <= 1.0 <= hi:
                raise SpecError(f"must satisfy zeta_l_{ch} <= 1 <= zeta_u_{ch} (the forecast is in the set)",
                                key=f"zeta_l_{ch}", value=lo)
        for k in ("forecast_pv", "forecast_load"):
            object.__setattr__(self, k, positive(k, getattr(self, k)))
        object.__setattr__(self, "load_max", number("load_max", self.load_max))
        if self.load_max < self.zeta_u_load:
            raise SpecError(f"must be at least zeta_u_load={self.zeta_u_load!r} (the per-period bound holds the budget)",
                            key="load_max", value=self.load_max)
        check_periods(self)
        for k in ("ramp_pv", "ramp_load", "tv_pv", "tv_load"):
            object.__setattr__(self, k, optional(nonnegative, k, getattr(self, k)))
        need = {"ramp": ("ramp_pv", "ramp_load"), "tv": ("tv_pv", "tv_load")}
        for s, keys in need.items():
            given = [k for k in keys if getattr(self, k) is not None]
            if self.set == s and not given:
                raise SpecError(f"needs {' or '.join(keys)}", key="set", value=self.set)
            if self.set != s and given:
                raise SpecError(f"is only used with set={s!r}", key=given[0], value=getattr(self, given[0]))

    def keys(self, inputs: tuple[str, ...]) -> tuple[str, ...]:
        return self.KEYS

    def with_value(self, key: str, value: object):
        if key == "budget":
            # A new budget replaces the four zetas it defines.
            return replace(self, budget=value, **{k: None for k in ZETAS})
        return replace(self, **{key: value})

    def zetas(self, scale: float | None = None) -> dict[str, float]:
        """The four ζ at deviation scale k (default ``self.scale``): ζ → 1 ± k·|ζ − 1|."""
        k = self.scale if scale is None else scale
        return {z: 1.0 + k * (getattr(self, z) - 1.0) for z in ZETAS}

    def channel_sets(self) -> tuple[ChannelSet, ChannelSet]:
        """The paper's two channels ``dP_pv`` and ``dP_L`` as :class:`~campaigns.spec.channels.ChannelSet` (ratio form).

        A channel takes ``set = "ramp"`` or ``"tv"`` only when its own limit is given (the
        other keeps the budget), as the paper's ramp set limits the PV ramp only.
        """
        out = []
        for ch, name, f in (("pv", "dP_pv", self.forecast_pv), ("load", "dP_L", self.forecast_load)):
            ramp, tv = getattr(self, f"ramp_{ch}"), getattr(self, f"tv_{ch}")
            zetas = {"forecast": f, "zeta_l": getattr(self, f"zeta_l_{ch}"), "zeta_u": getattr(self, f"zeta_u_{ch}")}
            if self.set in ("box", "sum_budget"):
                out.append(ChannelSet(name, self.set, **zetas, **self._sum_budget_box(ch)))
                continue
            own = self.set if (ramp if self.set == "ramp" else tv) is not None else "sum_budget"
            out.append(ChannelSet(name, own, **zetas, ramp=ramp, tv=tv))
        return tuple(out)

    def _sum_budget_box(self, ch: str) -> dict:
        # Table 3's sum_budget set: wider per-period bounds (PV down to zero, load up to load_max), so that
        # the budget on the sums binds.
        if self.set != "sum_budget":
            return {}
        return {"box_u": self.load_max} if ch == "load" else {"box_l": 0.0}


@dataclass(frozen=True, slots=True)
class InputWorstCase(LimitSearch):
    """Exact worst case of the peak |output| over a polyhedral set of trajectories of one loop input.

    For any plant: e.g. the AVR's reference voltage ``V_ref`` with output ``dVt`` (V_t − V_ref).
    The set is the paper's construction on one channel: the input is piecewise constant on
    periods τ from t0 to set_horizon, inside the box ζˡ·level ≤ v ≤ ζᵘ·level per period
    (``set = "box"``), plus the budget ζˡ ≤ Σv/Σlevel ≤ ζᵘ (``"sum_budget"``, binding when the box
    bounds ``box_l``, ``box_u`` are wider), plus a ramp limit (``"ramp"``). ``scale`` k scales the deviation limits about the level (ζ → 1 ± k·|ζ − 1|).

    Attributes
    ----------
    name : str
        Label.
    input : str
        The loop input that carries the trajectories (e.g. ``V_ref``).
    output : str
        The loop output whose peak |·| is maximised (e.g. ``dVt`` [p.u.]).
    set : str
        ``"box"``, ``"sum_budget"`` or ``"ramp"`` (named as in Table 3).
    level : float
        The nominal value of the input over the set [input unit] (the forecast; ≠ 0).
    zeta_l, zeta_u : float
        Budget bounds [-] on the mean of the input over the set, ``zeta_l <= 1 <= zeta_u``.
    box_l, box_u : float or None
        Per-period box bounds [-] (× level), ``box_l <= zeta_l`` and ``box_u >= zeta_u``;
        None: the budget bounds (the paper's default).
    ramp : float or None
        Ramp limit [input unit/s] (``set = "ramp"``).
    tau, t0, set_horizon : float
        Period [s], start of the first period [s], end of the last period [s].
    scale : float
        Deviation scale k [-].
    objective : str
        Worst-case objective of ``output`` from :mod:`worstcase.objectives` (default ``"peak"``,
        column ``peak``; any other writes a column named after the objective).

    With ``[[plant.limits]]`` the keys of :class:`~campaigns.limits_spec.LimitSearch` set how
    the worst case of the limited loop is bounded.
    """

    name: str = "worstcase_input"
    input: str = ""
    output: str = ""
    set: str = "sum_budget"
    level: float = 1.0
    zeta_l: float = 0.9
    zeta_u: float = 1.1
    box_l: float | None = None
    box_u: float | None = None
    ramp: float | None = None
    tau: float = 0.1
    t0: float = 1.0
    set_horizon: float = 5.0
    scale: float = 1.0
    objective: str = "peak"

    type: ClassVar[str] = "worstcase_input"
    KEYS: ClassVar[tuple[str, ...]] = ("name", "type", "input", "output", "set", "level", "zeta_l", "zeta_u", "box_l",
                                       "box_u", "ramp",
                                       "tau", "t0", "set_horizon", "scale", "objective", *SEARCH_KEYS)
    SETS: ClassVar[tuple[str, ...]] = ("box", "sum_budget", "ramp")

    def __post_init__(self) -> None:
        label("name", self.name)
        check_search(self)
        object.__setattr__(self, "objective", worst_objective(self.objective))
        for key in ("input", "output"):
            if not string(key, getattr(self, key)):
                raise SpecError("is required (a loop signal name)", key=key, value=getattr(self, key))
        set_choice(self.type, self.set, self.SETS)
        object.__setattr__(self, "level", number("level", self.level))
        if self.level == 0:
            raise SpecError("must be non-zero (the box is zeta * level)", key="level", value=self.level)
        for k in ("zeta_l", "zeta_u"):
            object.__setattr__(self, k, nonnegative(k, getattr(self, k)))
        if not self.zeta_l <= 1.0 <= self.zeta_u:
            raise SpecError("must satisfy zeta_l <= 1 <= zeta_u (the level is in the set)", key="zeta_l",
                            value=self.zeta_l)
        for k, z in (("box_l", self.zeta_l), ("box_u", self.zeta_u)):
            v = optional(nonnegative, k, getattr(self, k))
            if v is not None and (v > z if k == "box_l" else v < z):
                raise SpecError(f"must {'not exceed' if k == 'box_l' else 'be at least'} the budget bound {z!r}",
                                key=k, value=v)
            object.__setattr__(self, k, v)
        check_periods(self)
        object.__setattr__(self, "ramp", optional(nonnegative, "ramp", self.ramp))
        if (self.set == "ramp") != (self.ramp is not None):
            raise SpecError("ramp is needed with set='ramp' and only then", key="ramp", value=self.ramp)

    def keys(self, inputs: tuple[str, ...]) -> tuple[str, ...]:
        return self.KEYS

    def with_value(self, key: str, value: object):
        return replace(self, **{key: value})


Source = StepSource | NoiseSource | WorstCaseSource | InputWorstCase | ChannelWorstCase
SOURCE_TYPES = {c.type: c for c in (StepSource, NoiseSource, WorstCaseSource, InputWorstCase, ChannelWorstCase)}


def parse_source(i: int, t: dict, inputs: tuple[str, ...]) -> Source:
    """The ``i``-th ``[[sources]]`` table on a plant whose loop has ``inputs``."""
    prefix = entry_prefix("sources", i, t)
    stype = t.get("type")
    if stype is None:
        raise SpecError(f"is required ({', '.join(SOURCE_TYPES)})", key=f"{prefix}.type", value=None)
    cls = SOURCE_TYPES[choice(f"{prefix}.type", stype, tuple(SOURCE_TYPES))]
    if cls is ChannelWorstCase:
        return parse_channel_source(t, prefix)
    stepped = cls in (StepSource, NoiseSource)  # these take step amplitudes keyed by loop input
    allowed = cls.KEYS + (inputs if stepped else ())
    check_keys(t, allowed, f"{prefix}.")
    kwargs = {k: v for k, v in t.items() if k != "type" and not (stepped and k in inputs)}
    if stepped:
        kwargs["amplitudes"] = tuple((k, v) for k, v in t.items() if k in inputs)
    kwargs.setdefault("name", stype)
    return build(cls, kwargs, prefix)
