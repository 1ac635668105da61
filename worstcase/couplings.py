"""Couplings across named disturbance channels, as the joint ``A x ≤ b`` of a :class:`JointSet`.

Each channel keeps its own set (box, budget, ramp, total variation); a coupling ties several
channels together by name, on their deviations ``x_c = P_c − P_c,f`` [p.u.] from the forecast:

* :class:`SumLimit` — the summed deviation of some channels within ``[lower, upper]``, per
  period ("the total load change stays below X at every instant") or over the whole grid;
* :class:`MoveTogether` — the deviations of some channels within ``spread`` of each other at
  every period ("PV plants under one cloud move together"), with one auxiliary per period
  when that takes fewer rows than the pairs.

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

__all__ = ["Coupling", "CouplingRows", "SumLimit", "MoveTogether", "coupled"]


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


@dataclass(frozen=True, slots=True, eq=False)
class CouplingRows:
    """A coupling's rows ``A_x x + A_w w ≤ b`` with its own auxiliaries ``0 ≤ w ≤ w_upper``.

    Attributes
    ----------
    A_x : numpy.ndarray
        Shape (m, n_channels · n_periods), on the stacked deviations [p.u. coefficients].
    b : numpy.ndarray
        Shape (m,) [p.u.].
    A_w : numpy.ndarray
        Shape (m, n_aux) (n_aux may be 0).
    w_upper : numpy.ndarray
        Shape (n_aux,), upper bounds of the auxiliaries [p.u.].
    """

    A_x: np.ndarray
    b: np.ndarray
    A_w: np.ndarray
    w_upper: np.ndarray


class Coupling:
    """A linear coupling across named channels: ``rows(names, n_periods)`` gives its ``(A, b)``.

    Subclasses are frozen dataclasses with a ``channels`` field (the names they couple); one
    whose rows are fewer with auxiliaries overrides :meth:`formulation`."""

    __slots__ = ()
    channels: tuple[str, ...]

    def rows(self, names: tuple[str, ...], n_periods: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``A x ≤ b`` over the stacked deviations of the channels ``names`` (in that order)."""
        raise NotImplementedError(f"{type(self).__name__}.rows")

    def formulation(self, joint: JointSet) -> CouplingRows:
        """The rows :func:`coupled` adds to ``joint``: :meth:`rows`, without auxiliaries."""
        A, b = self.rows(joint.names, joint.n_periods)
        return CouplingRows(A, b, np.zeros((A.shape[0], 0)), np.zeros(0))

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
    :meth:`rows` gives the k (k − 1) rows per period of the pairs (both signs). With k ≥ 4
    channels :meth:`formulation` gives the same set in 2k rows and one auxiliary per period:
    the channels lie in a band [m_t, m_t + spread], m_t = L_t + w_t, w_t ≥ 0 with
    L_t = max_c lo_c,t − spread (lo: the box's lower deviation). Exact: for x in the set,
    m_t = max_c x_c,t − spread lies in [L_t, min_c hi_c,t], so 0 ≤ w_t ≤ min_c hi_c,t − L_t.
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

    def formulation(self, joint: JointSet) -> CouplingRows:
        """The pairs' rows for k ≤ 3 channels (no more rows than the band's 2k), else the band."""
        cols = self._columns(joint.names)
        k, n = len(cols), joint.n_periods
        if k * (k - 1) <= 2 * k:
            return Coupling.formulation(self, joint)
        lo, hi = joint.deviation_bounds()
        idx = np.array(cols)[:, None] * n + np.arange(n)[None, :]  # (k, n) columns of the channels
        floor = np.max(lo[idx], axis=0) - self.spread  # L_t
        t = np.arange(n)
        A_x = np.zeros((2 * k * n, joint.size))
        A_w = np.zeros((2 * k * n, n))
        for j in range(k):
            below, above = 2 * j * n + t, (2 * j + 1) * n + t
            # L_t + w_t − x_c,t ≤ 0, then x_c,t − w_t ≤ L_t + spread.
            A_x[below, idx[j]], A_w[below, t] = -1.0, 1.0
            A_x[above, idx[j]], A_w[above, t] = 1.0, -1.0
        b = np.concatenate([np.tile(-floor, k), np.tile(floor + self.spread, k)]).reshape(2, k, n)
        b = b.transpose(1, 0, 2).reshape(-1)  # per channel: its n "below" rows, then its n "above"
        # Every deviation box holds 0 (the forecast lies in its box), so min hi − L ≥ spread ≥ 0.
        return CouplingRows(A_x, b, A_w, np.min(hi[idx], axis=0) - floor)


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
        parts.append(cp.formulation(joint))
    if not parts:
        return joint
    n_aux = sum(p.w_upper.size for p in parts)
    if not n_aux:
        return JointSet(joint.channels, np.vstack([p.A_x for p in parts]), np.concatenate([p.b for p in parts]))
    # Each coupling's auxiliaries get their own columns after the deviations.
    A = np.zeros((sum(p.b.size for p in parts), joint.size + n_aux))
    row, col = 0, joint.size
    for p in parts:
        A[row:row + p.b.size, :joint.size] = p.A_x
        A[row:row + p.b.size, col:col + p.w_upper.size] = p.A_w
        row, col = row + p.b.size, col + p.w_upper.size
    return JointSet(joint.channels, A, np.concatenate([p.b for p in parts]),
                    np.concatenate([p.w_upper for p in parts]))
