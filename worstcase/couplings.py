"""Couplings across named disturbance channels, as the joint ``A x ≤ b`` of a :class:`JointSet`.

Each channel keeps its own set (box, budget, ramp, total variation); a coupling ties several
channels together by name, on their deviations ``x_c = P_c − P_c,f`` [p.u.] from the forecast:

* :class:`SumLimit` — the summed deviation of some channels within ``[lower, upper]``, per
  period ("the total load change stays below X at every instant") or over the whole grid;
* :class:`MoveTogether` — the deviations of some channels within ``spread`` of each other at
  every period ("PV plants under one cloud move together").

:func:`coupled` stacks the rows of any number of couplings into one :class:`JointSet`. A
coupling naming a channel that is not in the set raises :class:`SetDefinitionError` naming
the coupling, the channel and the closest valid name.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._set_errors import SetDefinitionError
from .sets import BudgetSet, JointSet

__all__ = ["Coupling", "SumLimit", "MoveTogether", "coupled"]


def _names(owner: str, channels: object) -> tuple[str, ...]:
    if isinstance(channels, str):
        channels = (channels,)
    if not isinstance(channels, Sequence) or not channels or not all(isinstance(c, str) and c for c in channels):
        raise SetDefinitionError(f"{owner}: channels={channels!r} must be a non-empty sequence of channel names")
    names = tuple(channels)
    for i, nm in enumerate(names):
        if nm in names[:i]:
            raise SetDefinitionError(f"{owner}: channels[{i}]={nm!r} is a duplicate")
    return names


def _finite_or_none(owner: str, key: str, value: object) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SetDefinitionError(f"{owner}: {key}={value!r} must be a finite real number or None")
    return float(value)


class Coupling:
    """A linear coupling across named channels: ``rows(names, n_periods)`` gives its ``(A, b)``.

    Subclasses are frozen dataclasses with a ``channels`` field (the names they couple)."""

    __slots__ = ()
    channels: tuple[str, ...]

    def rows(self, names: tuple[str, ...], n_periods: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``A x ≤ b`` over the stacked deviations of the channels ``names`` (in that order)."""
        raise NotImplementedError(f"{type(self).__name__}.rows")

    def _columns(self, names: tuple[str, ...]) -> list[int]:
        """Position of each named channel in ``names``; an unknown name is a one-line error."""
        out = []
        for nm in self.channels:
            if nm not in names:
                close = difflib.get_close_matches(nm, names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise SetDefinitionError(f"{type(self).__name__}: channel={nm!r} is not in the set's channels "
                                         f"{list(names)}{hint}")
            out.append(names.index(nm))
        return out


@dataclass(frozen=True, slots=True)
class SumLimit(Coupling):
    """``lower ≤ Σ_c x_c ≤ upper`` over the named channels [p.u.].

    Parameters
    ----------
    channels : sequence of str
        The channels summed (at least one, no duplicates).
    lower, upper : float or None
        Limits of the summed deviation [p.u.]; ``None`` drops that side (not both).
    per_period : bool
        ``True``: the limit holds at every period (Σ_c x_c,t); ``False``: on the sum over the
        whole grid (Σ_c Σ_t x_c,t), a budget across channels and time.
    """

    channels: tuple[str, ...]
    lower: float | None = None
    upper: float | None = None
    per_period: bool = True

    def __post_init__(self) -> None:
        owner = "SumLimit"
        object.__setattr__(self, "channels", _names(owner, self.channels))
        lower = _finite_or_none(owner, "lower", self.lower)
        upper = _finite_or_none(owner, "upper", self.upper)
        if lower is None and upper is None:
            raise SetDefinitionError(f"{owner}: lower=None and upper=None: give at least one limit")
        if lower is not None and upper is not None and lower > upper:
            raise SetDefinitionError(f"{owner}: lower={lower!r} > upper={upper!r}")
        if not isinstance(self.per_period, bool):
            raise SetDefinitionError(f"{owner}: per_period={self.per_period!r} must be True or False")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    def rows(self, names: tuple[str, ...], n_periods: int) -> tuple[np.ndarray, np.ndarray]:
        cols = self._columns(names)
        m = n_periods if self.per_period else 1
        s = np.zeros((m, len(names) * n_periods))
        t = np.arange(n_periods)
        for c in cols:
            s[t if self.per_period else 0, c * n_periods + t] = 1.0
        blocks, rhs = [], []
        if self.upper is not None:
            blocks.append(s)
            rhs.append(np.full(m, self.upper))
        if self.lower is not None:
            blocks.append(-s)
            rhs.append(np.full(m, -self.lower))
        return np.vstack(blocks), np.concatenate(rhs)


@dataclass(frozen=True, slots=True)
class MoveTogether(Coupling):
    """``|x_a,t − x_b,t| ≤ spread`` for every pair a, b of the named channels and every period.

    Parameters
    ----------
    channels : sequence of str
        At least two channels (no duplicates).
    spread : float
        Largest difference between any two of their deviations in one period [p.u.], ≥ 0.

    Notes
    -----
    k channels give k (k − 1) rows per period (each pair, both signs).
    """

    channels: tuple[str, ...]
    spread: float

    def __post_init__(self) -> None:
        owner = "MoveTogether"
        names = _names(owner, self.channels)
        if len(names) < 2:
            raise SetDefinitionError(f"{owner}: channels={names!r} must name at least two channels")
        spread = _finite_or_none(owner, "spread", self.spread)
        if spread is None or spread < 0:
            raise SetDefinitionError(f"{owner}: spread={self.spread!r} must be a finite number >= 0")
        object.__setattr__(self, "channels", names)
        object.__setattr__(self, "spread", spread)

    def rows(self, names: tuple[str, ...], n_periods: int) -> tuple[np.ndarray, np.ndarray]:
        cols = self._columns(names)
        pairs = [(a, b) for i, a in enumerate(cols) for b in cols[i + 1:]]
        t = np.arange(n_periods)
        A = np.zeros((2 * len(pairs) * n_periods, len(names) * n_periods))
        for j, (a, b) in enumerate(pairs):
            up = 2 * j * n_periods + t  # x_a − x_b ≤ spread, then x_b − x_a ≤ spread
            A[up, a * n_periods + t], A[up, b * n_periods + t] = 1.0, -1.0
            A[up + n_periods, a * n_periods + t], A[up + n_periods, b * n_periods + t] = -1.0, 1.0
        return A, np.full(A.shape[0], self.spread)


def coupled(channels: Sequence[BudgetSet] | BudgetSet, couplings: Sequence[Coupling] = ()) -> JointSet:
    """The joint set of ``channels`` (each with its own set) under the named ``couplings``.

    Parameters
    ----------
    channels : sequence of BudgetSet
        One set per channel, on one grid, names unique.
    couplings : sequence of Coupling
        :class:`SumLimit`, :class:`MoveTogether` or any :class:`Coupling`; none gives the
        uncoupled set (closed-form worst case when every channel is box + budget).

    Raises
    ------
    SetDefinitionError
        A coupling that is no :class:`Coupling`, or names a channel not in ``channels``.
    """
    joint = JointSet(channels if not isinstance(channels, BudgetSet) else (channels,))
    if isinstance(couplings, Coupling):
        couplings = (couplings,)
    parts = []
    for i, cp in enumerate(couplings):
        if not isinstance(cp, Coupling):
            raise SetDefinitionError(f"coupled: couplings[{i}]={cp!r} must be a Coupling (SumLimit, MoveTogether)")
        parts.append(cp.rows(joint.names, joint.n_periods))
    if not parts:
        return joint
    return JointSet(joint.channels, np.vstack([a for a, _ in parts]), np.concatenate([b for _, b in parts]))
