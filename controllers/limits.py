"""Limit elements of a loop: saturation, rate limit (GRC), deadband, backlash, energy limit.

Each element acts on one named signal of a loop (``u``, ``dP_DG``, ``df_gov``...) at every
sample and is piecewise linear. All of them share one affine *clip form*
(:class:`ClipForm`): with the element's scalar state ``s`` (previous output, stored energy,
or none) and its input ``x``,

    v = clip(x, lower + β·s, upper + β·s)
    y = v                      (pass form: saturation, rate limit, energy limit)
    y = x − v + β·s            (dead form: deadband, backlash)
    s⁺ = carry_y·y + carry_s·s

So the simulator, the linearisation along a trajectory and the MILP encoding are written once
for every element; a new element is one class with ``clip_form(dt)`` and
:func:`register_limit`. Every element maps 0 to 0 from its zero state (the operating point),
and with its band wide (infinite bounds, zero width) it is the identity, bit for bit.

Presets for the paper's diesel unit
-----------------------------------
* Governor deadband: ±0.036 Hz, the largest governor deadband allowed for generating units
  by NERC Regional Reliability Standard BAL-001-TRE-1 (Primary Frequency Response in the
  ERCOT Region, 2016), the figure used for diesel and steam units in the LFC literature.
* Generation rate constraint: the LFC literature (P. Kundur, *Power System Stability and
  Control*, McGraw-Hill 1994, §11.1; H. Bevrani, *Robust Power System Frequency Control*,
  2nd ed., Springer 2014, ch. 2) models GRC as a rate limit on the prime-mover output, with
  0.1 p.u./min for non-reheat steam units. Diesel engines answer far faster; with no
  diesel figure in those sources, :data:`DIESEL_GRC` takes the unit's full rating in 1 s,
  1 p.u./s (a named choice, not a cited number). Slower is not a usable setting for the
  paper's loops: at 0.3 p.u./s a 0.1 p.u. load step already drives the Integral loop into a
  growing oscillation (|Δf| ≈ 20 Hz after 20 s, measured with :func:`controllers.simulate_limited`).
* Output limit: a diesel set carrying half its rating may move ±0.5 p.u. of it
  (:data:`DIESEL_OUTPUT_LIMIT`, a named choice: the paper states no loading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from plants.registry import Registry

__all__ = [
    "LimitError", "ClipForm", "LimitElement", "Saturation", "RateLimit", "Deadband", "Backlash", "EnergyLimit",
    "LIMIT_TYPES", "register_limit", "limit_type",
    "DIESEL_GOVERNOR_DEADBAND", "DIESEL_GRC", "DIESEL_OUTPUT_LIMIT", "DIESEL_LIMITS",
]


class LimitError(ValueError):
    """A limit element has an invalid value, or names a signal the loop does not compute."""


@dataclass(frozen=True, slots=True)
class ClipForm:
    """The affine clip form of an element at one sample time (see the module docstring).

    Attributes
    ----------
    lower, upper : float
        Bounds of the clip at zero state [signal unit]; ``lower <= upper``, may be infinite.
    beta : float
        Shift of both bounds per unit of state (1 for a previous output, −1/dt for energy).
    dead : bool
        Dead form ``y = x − v + β·s`` instead of the pass form ``y = v``.
    carry_y, carry_s : float
        State update ``s⁺ = carry_y·y + carry_s·s``.
    """

    lower: float
    upper: float
    beta: float = 0.0
    dead: bool = False
    carry_y: float = 0.0
    carry_s: float = 0.0

    @property
    def stateful(self) -> bool:
        """True when the bounds move with a state."""
        return self.beta != 0.0

    @property
    def inactive(self) -> bool:
        """True when the element is the identity on every input (infinite pass band or zero dead band)."""
        if self.dead:
            return self.lower == 0.0 and self.upper == 0.0 and self.beta == 0.0
        return self.lower == -math.inf and self.upper == math.inf


class LimitElement:
    """Base of the limit elements: a frozen dataclass with a ``signal`` and ``clip_form(dt)``.

    Subclasses set ``kind`` (the registry label) and ``unit`` (of their values).
    """

    __slots__ = ()
    kind: ClassVar[str] = ""
    signal: str

    def clip_form(self, dt: float) -> ClipForm:
        """The element's clip form at sample time ``dt`` [s]."""
        raise NotImplementedError(f"{type(self).__name__}.clip_form")

    def _check_signal(self) -> None:
        if not (isinstance(self.signal, str) and self.signal):
            raise LimitError(f"{type(self).__name__}: signal={self.signal!r} must be a non-empty signal name")


def _number(owner: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise LimitError(f"{owner}: {key}={value!r} must be a number")
    return float(value)


def _band(owner: str, lower: object, upper: object) -> None:
    lo, hi = _number(owner, "lower", lower), _number(owner, "upper", upper)
    if lo > hi:
        raise LimitError(f"{owner}: lower={lo!r} > upper={hi!r}")
    if not lo <= 0.0 <= hi:
        raise LimitError(f"{owner}: band [lower={lo!r}, upper={hi!r}] excludes the operating point 0")


def _width(owner: str, key: str, value: object, *, positive: bool) -> None:
    v = _number(owner, key, value)
    if v < 0 or (positive and v == 0) or (not positive and math.isinf(v)):
        need = "> 0" if positive else ">= 0 and finite"
        raise LimitError(f"{owner}: {key}={v!r} must be {need}")


@dataclass(frozen=True, slots=True)
class Saturation(LimitElement):
    """y = clip(x, lower, upper): a valve, output or power limit.

    Attributes
    ----------
    signal : str
        The limited signal.
    lower, upper : float
        Band [signal unit, p.u. for powers], ``lower <= 0 <= upper``; infinite means unlimited.
    """

    signal: str
    lower: float
    upper: float
    kind: ClassVar[str] = "saturation"

    def __post_init__(self) -> None:
        self._check_signal()
        _band("Saturation", self.lower, self.upper)

    def clip_form(self, dt: float) -> ClipForm:
        return ClipForm(float(self.lower), float(self.upper))


@dataclass(frozen=True, slots=True)
class RateLimit(LimitElement):
    """|y[k] − y[k−1]| <= rate·dt, y[−1] = 0: a generation rate constraint (GRC).

    Attributes
    ----------
    signal : str
        The limited signal.
    rate : float
        Largest rate of change [signal unit/s], > 0; infinite means unlimited.
    """

    signal: str
    rate: float
    kind: ClassVar[str] = "rate_limit"

    def __post_init__(self) -> None:
        self._check_signal()
        _width("RateLimit", "rate", self.rate, positive=True)

    def clip_form(self, dt: float) -> ClipForm:
        step = float(self.rate) * dt
        if math.isinf(step):
            return ClipForm(-math.inf, math.inf)
        return ClipForm(-step, step, beta=1.0, carry_y=1.0)


@dataclass(frozen=True, slots=True)
class Deadband(LimitElement):
    """y = 0 on |x| <= width/2, else x ∓ width/2: a governor deadband.

    Attributes
    ----------
    signal : str
        The limited signal.
    width : float
        Full width of the band [signal unit, Hz for a frequency], >= 0 (0: no deadband).
    """

    signal: str
    width: float
    kind: ClassVar[str] = "deadband"

    def __post_init__(self) -> None:
        self._check_signal()
        _width("Deadband", "width", self.width, positive=False)

    def clip_form(self, dt: float) -> ClipForm:
        h = float(self.width) / 2.0
        return ClipForm(-h, h, dead=True)


@dataclass(frozen=True, slots=True)
class Backlash(LimitElement):
    """y[k] = y[k−1] while |x[k] − y[k−1]| <= width/2, else x[k] ∓ width/2: play in a linkage.

    Attributes
    ----------
    signal : str
        The limited signal.
    width : float
        Full play [signal unit], >= 0 (0: no backlash).
    """

    signal: str
    width: float
    kind: ClassVar[str] = "backlash"

    def __post_init__(self) -> None:
        self._check_signal()
        _width("Backlash", "width", self.width, positive=False)

    def clip_form(self, dt: float) -> ClipForm:
        h = float(self.width) / 2.0
        if h == 0.0:
            return ClipForm(0.0, 0.0, dead=True)
        return ClipForm(-h, h, beta=1.0, dead=True, carry_y=1.0)


@dataclass(frozen=True, slots=True)
class EnergyLimit(LimitElement):
    """The stored energy e[k] = dt·Σ_{j<k} y[j] stays in [lower, upper]: a state-of-charge limit.

    The element passes its input unless the next sample would leave the band; then it delivers
    what is left, y = (bound − e)/dt. For a battery, ``signal`` is the power it delivers [p.u.]
    and ``e`` the energy drawn from it [p.u.·s]: ``upper`` is the energy above the minimum
    state of charge, ``−lower`` the room below the maximum.

    Attributes
    ----------
    signal : str
        The limited signal (a power).
    lower, upper : float
        Band of the integral of the signal [signal unit·s], ``lower <= 0 <= upper``.
    """

    signal: str
    lower: float
    upper: float
    kind: ClassVar[str] = "energy_limit"

    def __post_init__(self) -> None:
        self._check_signal()
        _band("EnergyLimit", self.lower, self.upper)

    def clip_form(self, dt: float) -> ClipForm:
        if math.isinf(self.lower) and math.isinf(self.upper):
            return ClipForm(-math.inf, math.inf)
        return ClipForm(float(self.lower) / dt, float(self.upper) / dt, beta=-1.0 / dt, carry_y=dt, carry_s=1.0)


LIMIT_TYPES: Registry[type[LimitElement]] = Registry("limit type", LimitError)
"""Registered limit elements by ``kind`` (the ``type`` of a spec's limit)."""


def register_limit(cls: type[LimitElement]) -> type[LimitElement]:
    """Register a limit element class under its ``kind`` (usable as a decorator).

    Raises
    ------
    LimitError
        If the class is no :class:`LimitElement`, has no ``kind``, or the kind is taken.
    """
    if not (isinstance(cls, type) and issubclass(cls, LimitElement)):
        raise LimitError(f"register_limit: cls={cls!r} must subclass LimitElement")
    if not (isinstance(cls.kind, str) and cls.kind):
        raise LimitError(f"register_limit: {cls.__name__}.kind={cls.kind!r} must be a non-empty string")
    if LIMIT_TYPES.get(cls.kind) is cls:
        return cls
    if cls.kind in LIMIT_TYPES:
        raise LimitError(f"register_limit: kind={cls.kind!r} is already {LIMIT_TYPES[cls.kind].__name__}")
    return LIMIT_TYPES.register(cls.kind, cls)


def limit_type(kind: str) -> type[LimitElement]:
    """The element class registered as ``kind``.

    Raises
    ------
    LimitError
        For an unknown kind (naming the known ones).
    """
    try:
        return LIMIT_TYPES[kind]
    except (KeyError, TypeError):
        raise LimitError(f"limit type={kind!r} is not one of {sorted(LIMIT_TYPES)}{LIMIT_TYPES.hint(kind)}") from None


for _cls in (Saturation, RateLimit, Deadband, Backlash, EnergyLimit):
    register_limit(_cls)

DIESEL_GOVERNOR_DEADBAND = Deadband("df_gov", 0.072)
"""±0.036 Hz on the frequency the governor's droop sees (NERC BAL-001-TRE-1, module docstring)."""
DIESEL_GRC = RateLimit("dP_DG", 1.0)
"""1 p.u./s on the diesel output: full rating in 1 s (a named choice, module docstring)."""
DIESEL_OUTPUT_LIMIT = Saturation("dP_DG", -0.5, 0.5)
"""±0.5 p.u. about a half-loaded operating point (a named choice, module docstring)."""
DIESEL_LIMITS = (DIESEL_GOVERNOR_DEADBAND, DIESEL_GRC, DIESEL_OUTPUT_LIMIT)
"""The paper's diesel unit with its cited deadband, its GRC and its output limit, in signal-flow order."""
