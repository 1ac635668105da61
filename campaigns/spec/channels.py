"""``type = "channels"`` sources: the worst case over any number of named disturbance channels.

A model declares its disturbance channels (its inputs other than ``u``) and its outputs by
name (:attr:`campaigns.spec.user_models.LoadedModel.units` gives their units). A channels source
gives each channel it drives its own set, optional couplings across channels, and the
outputs whose worst objective is sought (the worst over several is their maximum)::

    [[sources]]
    name = "loads"
    type = "channels"
    outputs = ["df_coi", "df_GENROU_1"]
    tau = 0.1
    t0 = 1.0
    set_horizon = 20.0

    [sources.channels.dP_PQ_0]        # deviation form: a box on P - P_f [channel unit]
    set = "box"
    lower = -0.05
    upper = 0.05

    [sources.channels.dP_PQ_1]        # ratio form: the paper's zeta x forecast
    set = "sum_budget"
    forecast = 0.3
    zeta_l = 0.8
    zeta_u = 1.2

    [[sources.couplings]]             # total load change at most 0.06 at every period
    type = "sum"
    channels = ["dP_PQ_0", "dP_PQ_1"]
    upper = 0.06

The sets are those of :class:`worstcase.BudgetSet`: ``box`` (per-period bounds), ``budget``
(+ ζˡ ≤ ΣP/ΣP_f ≤ ζᵘ), ``ramp`` (+ a ramp limit), ``tv`` (+ a total-variation budget);
couplings are :class:`worstcase.SumLimit` (``type = "sum"``) and
:class:`worstcase.MoveTogether` (``type = "together"``). Loop inputs the source does not
name stay at zero. The paper's worst-case source (:class:`~campaigns.spec.sources.WorstCaseSource`)
is one instance: :meth:`~campaigns.spec.sources.WorstCaseSource.channel_sets` gives its two
channels ``dP_pv`` and ``dP_L`` and :func:`joint_set` builds its set.

``replay = "module:function"`` names the source simulator: the campaign calls
``function(t, trajectories, **plant.parameters)`` with the worst disturbance of each channel
sampled at the loop's dt and stores its outputs beside the linear prediction
(:mod:`campaigns.kinds.replay`). Like a model, the replay is code whose content is part of the
spec: the resolved source records ``[sources.replay_files]``, the sha256 of every file its
module can reach (:func:`campaigns.spec.model_files.reference_file_hashes`), so an edited replay
module is another spec hash and ``--resume`` recomputes its chunks (as for ``[plant.files]``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import ClassVar

from .values import (SpecError, array_of_tables, boolean, build, check_keys, choice, entry_prefix, hint, integer,
                      label, nonnegative, number, on_dt_grid, optional, string, table_of)
from .model_files import reference_file_hashes
from .user_models import UNIT_NOT_GIVEN, import_function, load_plant_model
from .worst_checks import check_periods, worst_objective

__all__ = ["CHANNEL_SETS", "COUPLING_TYPES", "DEFAULT_LP_BUDGET", "ChannelSet", "ChannelCoupling", "ChannelWorstCase",
           "check_channel_source", "check_replay_files", "joint_set", "parse_channel_source"]

CHANNEL_SETS = ("box", "sum_budget", "ramp", "tv")
"""A channel's set: box only; box + budget; + ramp limit; + total-variation budget (as the paper's sets)."""

COUPLING_TYPES = ("sum", "together")
"""Couplings across channels: summed deviation within limits; deviations within a spread of each other."""

DEFAULT_LP_BUDGET = "auto"
"""Default LP cap of one output's search: :data:`worstcase.LP_BUDGET` (not imported: validating a spec
should not import the solver stack; a test keeps them equal)."""

_REFERENCE = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_COUPLING_KEY = re.compile(r"^couplings\[(\d+)\]\.(\w+)$")


@dataclass(frozen=True, slots=True)
class ChannelSet:
    """The set of one disturbance channel, piecewise constant on the source's periods.

    Two forms. Deviation form: ``lower <= P - P_f <= upper`` per period [channel unit]
    (``set = "box"``, ``"ramp"`` or ``"tv"``; the budget is a ratio to the forecast, so
    ``"sum_budget"`` needs the ratio form). Ratio form (the paper's): ``forecast`` P_f and
    ``zeta_l <= 1 <= zeta_u``, the box ζ·P_f per period (``box_l``, ``box_u`` widen it) and,
    for ``budget``/``ramp``/``tv``, the budget ζˡ ≤ ΣP/ΣP_f ≤ ζᵘ.

    Attributes
    ----------
    name : str
        The channel: a loop input of the model.
    set : str
        One of :data:`CHANNEL_SETS`.
    lower, upper : float or None
        Deviation box [channel unit], ``lower <= 0 <= upper`` (deviation form).
    forecast : float
        P_f [channel unit], non-zero (ratio form; default 1).
    zeta_l, zeta_u : float or None
        Budget bounds [-] (ratio form).
    box_l, box_u : float or None
        Box bounds [-] × P_f, ``box_l <= zeta_l``, ``box_u >= zeta_u``; None: the budget bounds.
    ramp : float or None
        Ramp limit [channel unit/s] (``set = "ramp"`` only, and needed there).
    tv : float or None
        Total-variation budget [channel unit] (``set = "tv"`` only, and needed there).
    """

    name: str
    set: str
    lower: float | None = None
    upper: float | None = None
    forecast: float = 1.0
    zeta_l: float | None = None
    zeta_u: float | None = None
    box_l: float | None = None
    box_u: float | None = None
    ramp: float | None = None
    tv: float | None = None

    KEYS: ClassVar[tuple[str, ...]] = ("set", "lower", "upper", "forecast", "zeta_l", "zeta_u", "box_l", "box_u",
                                       "ramp", "tv")

    def __post_init__(self) -> None:
        if self.set is None:
            raise SpecError(f"the channel has no set; give set = {' | '.join(CHANNEL_SETS)}", key="set", value=None)
        if self.set == "budget":
            raise SpecError("set 'budget' was renamed: use set = 'sum_budget' (the same set; sets are named as in "
                            "Table 3: box, sum_budget, ramp, tv)", key="set", value=self.set)
        choice("set", self.set, CHANNEL_SETS)
        for k in ("lower", "upper", "zeta_l", "zeta_u", "box_l", "box_u"):
            object.__setattr__(self, k, optional(number, k, getattr(self, k)))
        object.__setattr__(self, "forecast", number("forecast", self.forecast))
        for k in ("ramp", "tv"):
            object.__setattr__(self, k, optional(nonnegative, k, getattr(self, k)))
        deviation = self.lower is not None or self.upper is not None
        ratio = any(getattr(self, k) is not None for k in ("zeta_l", "zeta_u", "box_l", "box_u"))
        if deviation == ratio:
            raise SpecError("give either lower and upper (a deviation box) or zeta_l and zeta_u (x forecast)",
                            key="lower" if deviation else "zeta_l", value=self.lower if deviation else None)
        if deviation:
            self._check_deviation()
        else:
            self._check_ratio()
        for k, s in (("ramp", "ramp"), ("tv", "tv")):
            if (self.set == s) != (getattr(self, k) is not None):
                raise SpecError(f"is needed with set={s!r} and only then", key=k, value=getattr(self, k))

    def _check_deviation(self) -> None:
        for k in ("lower", "upper"):
            if getattr(self, k) is None:
                raise SpecError("is required in the deviation form (lower and upper)", key=k, value=None)
        if not self.lower <= 0.0 <= self.upper:
            raise SpecError(f"must satisfy lower <= 0 <= upper={self.upper!r} (zero deviation is in the set)",
                            key="lower", value=self.lower)
        if self.set == "sum_budget":
            raise SpecError("a budget is a ratio to the forecast: give forecast, zeta_l and zeta_u", key="set",
                            value=self.set)

    def _check_ratio(self) -> None:
        if self.forecast == 0:
            raise SpecError("must be non-zero in the ratio form (the box is zeta * forecast)", key="forecast",
                            value=self.forecast)
        for k in ("zeta_l", "zeta_u"):
            if getattr(self, k) is None:
                raise SpecError("is required in the ratio form (zeta_l and zeta_u)", key=k, value=None)
            nonnegative(k, getattr(self, k))
        if not self.zeta_l <= 1.0 <= self.zeta_u:
            raise SpecError("must satisfy zeta_l <= 1 <= zeta_u (the forecast is in the set)", key="zeta_l",
                            value=self.zeta_l)
        for k, z, ok in (("box_l", self.zeta_l, lambda v, z: v <= z), ("box_u", self.zeta_u, lambda v, z: v >= z)):
            v = getattr(self, k)
            if v is not None and not (nonnegative(k, v) >= 0 and ok(v, z)):
                raise SpecError(f"must be {'at most' if k == 'box_l' else 'at least'} the budget bound {z!r}",
                                key=k, value=v)

    def budget_set(self, grid, scale: float = 1.0):
        """The :class:`worstcase.BudgetSet` of this channel on ``grid`` at deviation scale k.

        Every deviation limit scales by k: ζ → 1 + k·(ζ − 1), lower/upper, ramp and TV × k.
        """
        from worstcase import BudgetSet

        k = scale
        ramp = None if self.ramp is None else k * self.ramp
        tv = None if self.tv is None else k * self.tv
        if self.lower is not None:
            return BudgetSet(self.name, grid, forecast=0.0, p_min=k * self.lower, p_max=k * self.upper, ramp=ramp,
                             total_variation=tv)
        f = self.forecast
        lo, hi = (1.0 + k * (z - 1.0) for z in (self.zeta_l, self.zeta_u))
        if self.box_l is None and self.box_u is None:
            if self.set == "box":
                return BudgetSet(self.name, grid, forecast=f, p_min=lo * f, p_max=hi * f)
            return BudgetSet.paper(self.name, grid, forecast=f, zeta_l=lo, zeta_u=hi, ramp=ramp, total_variation=tv)
        box_lo, box_hi = (1.0 + k * (z - 1.0) for z in (self.zeta_l if self.box_l is None else self.box_l,
                                                          self.zeta_u if self.box_u is None else self.box_u))
        p_min, p_max = sorted((box_lo * f, box_hi * f))
        if self.set == "box":
            return BudgetSet(self.name, grid, forecast=f, p_min=p_min, p_max=p_max)
        return BudgetSet.paper(self.name, grid, forecast=f, zeta_l=lo, zeta_u=hi, p_min=p_min, p_max=p_max,
                               ramp=ramp, total_variation=tv)

    def to_dict(self) -> dict:
        """The channel's spec table (keys left at None omitted; the default forecast only in the ratio form)."""
        out = {k: getattr(self, k) for k in self.KEYS if getattr(self, k) is not None}
        if self.lower is not None:
            out.pop("forecast")
        return out


@dataclass(frozen=True, slots=True)
class ChannelCoupling:
    """A coupling across channels (``[[sources.couplings]]``).

    Attributes
    ----------
    type : str
        ``"sum"``: ``lower <= Σ_c (P_c − P_c,f) <= upper`` [channel unit], at every period
        (``per_period = true``) or over the whole set; ``"together"``: every two channels'
        deviations within ``spread`` [channel unit] of each other at every period.
    channels : tuple of str
        The channels coupled (``"sum"``: at least one, ``"together"``: at least two).
    lower, upper : float or None
        Limits of the sum (``"sum"``; at least one).
    per_period : bool
        Sum per period (default) or over the whole grid (``"sum"``).
    spread : float or None
        Largest difference [channel unit] (``"together"``), ≥ 0.
    """

    type: str
    channels: tuple[str, ...]
    lower: float | None = None
    upper: float | None = None
    per_period: bool = True
    spread: float | None = None

    KEYS: ClassVar[tuple[str, ...]] = ("type", "channels", "lower", "upper", "per_period", "spread")

    def __post_init__(self) -> None:
        choice("type", self.type, COUPLING_TYPES)
        chans = self.channels
        if isinstance(chans, str) or not isinstance(chans, (list, tuple)) or not chans:
            raise SpecError("must be a non-empty list of channel names", key="channels", value=chans)
        for i, c in enumerate(chans):
            string(f"channels[{i}]", c)
            if c in chans[:i]:
                raise SpecError("is named twice", key=f"channels[{i}]", value=c)
        object.__setattr__(self, "channels", tuple(chans))
        boolean("per_period", self.per_period)
        for k in ("lower", "upper"):
            object.__setattr__(self, k, optional(number, k, getattr(self, k)))
        object.__setattr__(self, "spread", optional(nonnegative, "spread", self.spread))
        if self.type == "sum":
            if self.spread is not None:
                raise SpecError("is only used with type='together'", key="spread", value=self.spread)
            if self.lower is None and self.upper is None:
                raise SpecError("a sum coupling needs lower or upper", key="upper", value=None)
            if self.lower is not None and self.upper is not None and self.lower > self.upper:
                raise SpecError(f"must not exceed upper={self.upper!r}", key="lower", value=self.lower)
        else:
            for k in ("lower", "upper"):
                if getattr(self, k) is not None:
                    raise SpecError("is only used with type='sum'", key=k, value=getattr(self, k))
            if self.spread is None:
                raise SpecError("is needed with type='together'", key="spread", value=None)
            if len(self.channels) < 2:
                raise SpecError("must name at least two channels to move together", key="channels",
                                value=list(self.channels))

    def coupling(self, scale: float = 1.0):
        """The :class:`worstcase.SumLimit` or :class:`worstcase.MoveTogether` at deviation scale k (limits × k)."""
        from worstcase import MoveTogether, SumLimit

        if self.type == "together":
            return MoveTogether(self.channels, scale * self.spread)
        return SumLimit(self.channels, None if self.lower is None else scale * self.lower,
                        None if self.upper is None else scale * self.upper, self.per_period)

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in self.KEYS if getattr(self, k) is not None}
        out["channels"] = list(self.channels)
        if self.type == "together":
            out.pop("per_period")
        return out


@dataclass(frozen=True, slots=True)
class ChannelWorstCase:
    """Exact worst case of a peak-type objective over named channels, of one or several named outputs.

    Attributes
    ----------
    name : str
        Label.
    channels : tuple of ChannelSet
        One set per driven channel (loop inputs), at least one, names unique.
    couplings : tuple of ChannelCoupling
        Couplings across the channels (each naming only channels of this source).
    outputs : tuple of str
        The loop outputs analysed; the worst case is the worst over them (the result names the
        output that attains it, and lists every output's value in ``worst_outputs.csv``).
    objective : str
        Peak-type objective of :mod:`worstcase.objectives` (``"peak"``, ``"nadir"``, ``"rocof"``).
    tau, t0, set_horizon : float
        Period [s], start of the first period [s], end of the last period [s].
    scale : float
        Deviation scale k [-] of every set and coupling (1 = as given).
    replay : str or None
        ``"module:function"`` replaying the worst disturbance in the model's source simulator.
    replay_files : tuple of (str, str)
        Every source file the replay's module can reach (relative to its import root) → the
        sha256 of its bytes, sorted; filled in when the spec is checked. Given in a spec, the
        files must still have this content. Part of the spec hash: an edited replay module is
        another spec, so ``--resume`` recomputes its results.
    lp_budget : int or "auto"
        Most LPs one output's search may solve (then status ``gap_limited``, the gap in the
        bound); 0: no cap, the search runs until every bound is within the gap tolerance of the
        value; ``"auto"`` (default): the engine's choice, :func:`worstcase.peak.lp_budget_for`
        (no cap for sets coupled across channels and for TV sets outside the per-row
        Lagrangian, which close only uncapped; :data:`worstcase.LP_BUDGET` otherwise).
    """

    name: str = "channels"
    channels: tuple[ChannelSet, ...] = ()
    couplings: tuple[ChannelCoupling, ...] = ()
    outputs: tuple[str, ...] = ()
    objective: str = "peak"
    tau: float = 0.1
    t0: float = 1.0
    set_horizon: float = 20.0
    scale: float = 1.0
    replay: str | None = None
    replay_files: tuple[tuple[str, str], ...] = ()
    lp_budget: int | str = DEFAULT_LP_BUDGET

    type: ClassVar[str] = "channels"
    KEYS: ClassVar[tuple[str, ...]] = ("name", "type", "channels", "couplings", "outputs", "objective", "tau", "t0",
                                       "set_horizon", "scale", "replay", "replay_files", "lp_budget")

    def __post_init__(self) -> None:
        label("name", self.name)
        object.__setattr__(self, "objective", worst_objective(self.objective))
        if not self.channels:
            raise SpecError("needs at least one [sources.channels.NAME] table", key="channels", value={})
        names = [c.name for c in self.channels]
        outputs = self.outputs
        if isinstance(outputs, str):
            outputs = (outputs,)
        if not isinstance(outputs, (list, tuple)) or not outputs:
            raise SpecError("is required: the output name, or a list of them", key="outputs", value=self.outputs)
        for i, o in enumerate(outputs):
            string(f"outputs[{i}]", o)
            if o in outputs[:i]:
                raise SpecError("is named twice", key=f"outputs[{i}]", value=o)
        object.__setattr__(self, "outputs", tuple(outputs))
        for i, cp in enumerate(self.couplings):
            for c in cp.channels:
                if c not in names:
                    raise SpecError(f"is not a channel of this source; {hint(c, names)}",
                                    key=f"couplings[{i}].channels", value=c)
        check_periods(self)
        if self.lp_budget != "auto":
            integer("lp_budget", self.lp_budget, 0)
        if self.replay is not None and not _REFERENCE.match(string("replay", self.replay)):
            raise SpecError("must be 'package.module:function'", key="replay", value=self.replay)
        self._check_replay_files()

    def _check_replay_files(self) -> None:
        files = self.replay_files
        files = tuple(files.items()) if isinstance(files, dict) else files
        if not isinstance(files, (list, tuple)):
            raise SpecError("must be a table path -> sha256", key="replay_files", value=files)
        if files and self.replay is None:
            raise SpecError("is only used with replay = ...", key="replay_files", value=dict(files))
        for path, digest in files:
            if not _SHA256.match(str(digest)):
                raise SpecError("must be the 64 hex digits of a sha256", key=f"replay_files.{path}", value=digest)
        object.__setattr__(self, "replay_files", tuple(sorted((str(p), str(d)) for p, d in files)))

    @property
    def set(self) -> str:
        """The ``set`` column of results: the channels' sets, with ``+coupled`` when couplings tie them."""
        sets = "/".join(sorted({c.set for c in self.channels}))
        return sets + ("+coupled" if self.couplings else "")

    def keys(self, inputs: tuple[str, ...]) -> tuple[str, ...]:
        # The replay is code fingerprinted once per spec (replay_files), not a value to grid.
        return tuple(k for k in self.KEYS if k not in ("replay", "replay_files"))

    def check_grid_key(self, key: str) -> None:
        """Require ``key`` to address a gridable value of this source (the grid path after ``sources.NAME.``).

        A scalar key (``scale``, ``tau``, ...), ``channels.CHANNEL.KEY`` (a key of
        :class:`ChannelSet`, e.g. ``channels.dP_a.upper``) or ``couplings[I].KEY`` (a key of
        the I-th ``[[sources.couplings]]`` from 0, e.g. ``couplings[0].upper``).

        Raises
        ------
        SpecError
            (key ``key``) A path that does not exist here, with the closest name.
        """
        head, _, rest = key.partition(".")
        scalars = tuple(k for k in self.keys(()) if k not in _TABLE_KEYS)
        if head == "channels":
            self._channel_key(key, rest)
        elif head.startswith("couplings"):
            self._coupling_key(key)
        elif rest or key not in scalars:
            raise SpecError(f"unknown key of the channels source {self.name!r}; {hint(head, scalars)} (or "
                            "channels.CHANNEL.KEY, couplings[I].KEY)", key=key, value=None)

    def _channel_key(self, key: str, rest: str) -> tuple[str, str]:
        names = [c.name for c in self.channels]
        name, _, k = rest.partition(".")
        if not name or "." in k:
            raise SpecError(f"grid one channel's key as channels.CHANNEL.KEY (e.g. channels.{names[0]}.upper)",
                            key=key, value=None)
        if name not in names:
            raise SpecError(f"is not a channel of the source {self.name!r}; {hint(name, names)}", key=key,
                            value=None)
        keys = ChannelSet.KEYS
        if k not in keys:
            raise SpecError(f"unknown key of channel {name!r}; {hint(k, keys) if k else 'valid: ' + ', '.join(keys)}",
                            key=key, value=None)
        return name, k

    def _coupling_key(self, key: str) -> tuple[int, str]:
        m = _COUPLING_KEY.match(key)
        n = len(self.couplings)
        if m is None:
            raise SpecError(f"grid a coupling's key as couplings[I].KEY, I from 0 to {n - 1} (the source has {n})"
                            if n else f"the source {self.name!r} has no couplings", key=key, value=None)
        i, k = int(m.group(1)), m.group(2)
        if i >= n:
            raise SpecError(f"the source {self.name!r} has {n} coupling{'s' * (n != 1)}" +
                            (f" (couplings[0] to couplings[{n - 1}])" if n else ""), key=key, value=None)
        keys = _COUPLING_GRID_KEYS[self.couplings[i].type]
        if k not in keys:
            raise SpecError(f"unknown key of a {self.couplings[i].type!r} coupling; {hint(k, keys)}", key=key,
                            value=None)
        return i, k

    def with_value(self, key: str, value: object):
        """A copy with the value at grid key ``key`` (:meth:`check_grid_key`) replaced, validated."""
        self.check_grid_key(key)
        head, _, rest = key.partition(".")
        if head == "channels":
            name, k = self._channel_key(key, rest)
            chans = tuple(_replaced(c, k, value, f"channels.{name}") if c.name == name else c for c in self.channels)
            return replace(self, channels=chans)
        if head.startswith("couplings"):
            i, k = self._coupling_key(key)
            coups = list(self.couplings)
            coups[i] = _replaced(coups[i], k, value, f"couplings[{i}]")
            return replace(self, couplings=tuple(coups))
        return replace(self, **{key: value})

    def to_dict(self) -> dict:
        """The source's spec table (``wc-campaign show``)."""
        out = {"name": self.name, "type": self.type, "outputs": list(self.outputs), "objective": self.objective,
               "tau": self.tau, "t0": self.t0, "set_horizon": self.set_horizon, "scale": self.scale,
               "lp_budget": self.lp_budget}
        if self.replay is not None:
            out["replay"] = self.replay
        if self.replay_files:
            out["replay_files"] = dict(self.replay_files)
        out["channels"] = {c.name: c.to_dict() for c in self.channels}
        if self.couplings:
            out["couplings"] = [c.to_dict() for c in self.couplings]
        return out


_TABLE_KEYS = ("name", "type", "channels", "couplings")
"""Keys of a channels source that are no scalar grid key (its identity, and the tables gridded key by key)."""

_COUPLING_GRID_KEYS = {"sum": ("lower", "upper", "per_period"), "together": ("spread",)}
"""Gridable keys of a coupling by type (its type and channels are its structure)."""


def _replaced(obj, key: str, value: object, prefix: str):
    """``replace(obj, key=value)``, a SpecError's key prefixed by ``prefix``."""
    try:
        return replace(obj, **{key: value})
    except SpecError as exc:
        raise exc.within(prefix) from None


def joint_set(channels, couplings=(), *, tau: float, t0: float, set_horizon: float, scale: float = 1.0):
    """The :class:`worstcase.JointSet` of ``channels`` (:class:`ChannelSet`) under ``couplings``, at scale k."""
    from worstcase import PeriodGrid, coupled

    grid = PeriodGrid(t0=t0, horizon=set_horizon, tau=tau)
    return coupled(tuple(c.budget_set(grid, scale) for c in channels), tuple(c.coupling(scale) for c in couplings))


def parse_channel_source(t: dict, prefix: str) -> ChannelWorstCase:
    """A ``type = "channels"`` ``[[sources]]`` table (keys checked, errors prefixed by ``prefix``)."""
    check_keys(t, ChannelWorstCase.KEYS, f"{prefix}.")
    chans = []
    for name, table in table_of(f"{prefix}.channels", t.get("channels", {})).items():
        key = f"{prefix}.channels.{name}"
        table = table_of(key, table)
        check_keys(table, ChannelSet.KEYS, f"{key}.")
        chans.append(build(ChannelSet, {"name": name, "set": table.get("set"), **table}, key))
    coups = []
    for i, table in enumerate(array_of_tables(t, "couplings")):
        key = entry_prefix(f"{prefix}.couplings", i, table)
        check_keys(table, ChannelCoupling.KEYS, f"{key}.")
        if "type" not in table:
            raise SpecError(f"is required ({', '.join(COUPLING_TYPES)})", key=f"{key}.type", value=None)
        if "channels" not in table:
            raise SpecError("is required (the channel names it couples)", key=f"{key}.channels", value=None)
        coups.append(build(ChannelCoupling, table, key))
    kwargs = {k: v for k, v in t.items() if k not in ("type", "channels", "couplings")}
    kwargs.setdefault("name", "channels")
    return build(ChannelWorstCase, {**kwargs, "channels": tuple(chans), "couplings": tuple(coups)}, prefix)


def check_channel_source(source: ChannelWorstCase, spec, ptype, key: str) -> None:
    """Check a channels source against its plant: channel and output names, periods, the replay function.

    Raises
    ------
    SpecError
        A channel that is no disturbance input of the loop, an output that is not one of its
        outputs (with the closest name), periods off the loop's dt or past its horizon, a
        replay on a plant that is no user model, or a replay reference that does not import.
    """
    inputs = tuple(i for i in ptype.inputs if i != "u")
    for ch in source.channels:
        if ch.name not in inputs:
            raise SpecError(f"is not a disturbance channel of the {ptype.name} loop; {hint(ch.name, inputs)}",
                            key=f"{key}.channels.{ch.name}", value=ch.to_dict())
    for o in source.outputs:
        if o not in ptype.outputs:
            raise SpecError(f"is not an output of the {ptype.name} loop; {hint(o, ptype.outputs)}",
                            key=f"{key}.outputs", value=o)
    if spec.plant.model is not None:
        units = {o: load_plant_model(spec.plant).unit(o) for o in source.outputs}
        given = {u for u in units.values() if u != UNIT_NOT_GIVEN}
        if len(given) > 1:
            raise SpecError(f"the worst over several outputs compares their values, which need one unit; these have "
                            f"{', '.join(f'{o} [{u}]' for o, u in units.items())}: give each unit its own source",
                            key=f"{key}.outputs", value=list(source.outputs))
    on_dt_grid(f"{key}.tau", source.tau, spec.loop.dt)
    if source.set_horizon > spec.loop.horizon:
        raise SpecError(f"must be <= loop.horizon={spec.loop.horizon!r}", key=f"{key}.set_horizon",
                        value=source.set_horizon)
    if source.replay is not None:
        if spec.plant.model is None or not ptype.closed:
            raise SpecError("replays a closed-loop user model in its own simulator; this plant is "
                            + ("a preset" if spec.plant.model is None else "an open plant closed by [[controllers]]"),
                            key=f"{key}.replay", value=source.replay)
        import_function(source.replay, f"{key}.replay", spec.plant.base_dir)
        # Resolved here, where the spec's folder is known: the files enter the spec hash as [plant.files] do.
        object.__setattr__(source, "replay_files", check_replay_files(source, spec.plant.base_dir, key))


def check_replay_files(source: ChannelWorstCase, base_dir: str, key: str) -> tuple[tuple[str, str], ...]:
    """The fingerprints of the files ``source.replay`` loads now, checked against ``source.replay_files`` if given.

    Raises
    ------
    SpecError
        A source file that cannot be read, or ``replay_files`` that differ from the files
        now (a replay module edited since the spec was resolved, or during a run: a worker
        checks again before it replays).
    """
    try:
        now = reference_file_hashes(source.replay, base_dir)
    except OSError as exc:
        raise SpecError(f"cannot read the sources of the replay's module ({exc})", key=f"{key}.replay",
                        value=source.replay) from None
    listed, current = dict(source.replay_files), dict(now)
    if listed and listed != current:
        path = next(p for p in sorted(listed.keys() | current.keys()) if listed.get(p) != current.get(p))
        why = ("is not a file the replay loads" if path not in current else
               "the replay loads this file, which replay_files does not list" if path not in listed else
               f"the file has changed (its sha256 is now {current[path]!r})")
        raise SpecError(f"{why}; remove {key}.replay_files to record the files as they are now",
                        key=f"{key}.replay_files.{path}", value=listed.get(path))
    return now
