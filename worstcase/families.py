"""Constraint families of the uncertainty sets: box, budget, ramp, total variation, A·x ≤ b.

A channel's set (:class:`~worstcase.sets.BudgetSet`) is the intersection of constraint
families on its deviation ``x = P − P_f`` [p.u.]. Each family is one class that supplies
everything the engine needs from it:

* ``cvxpy(ch, x)`` — its LP constraints on a cvxpy deviation variable, labelled by group;
* ``rows(ch)`` — the same as matrix rows ``Gx x + Gs s ≤ h`` (``s``: the family's own
  auxiliaries, ``aux_count(ch)`` of them, bounded by ``aux_bounds``), used by the LP search and the
  weak-duality certificates;
* ``contains(ch, x, tol)`` — the numeric membership test;
* ``scaled(ch, k)`` — the family of the set scaled by ``k`` about the forecast (``x ∈ U``
  iff ``k·x ∈ kU``);
* ``relaxation_bound(ch, stats)`` — an upper bound of every row over box ∩ this family
  alone, from the row's increment statistics (:class:`IncrementStats`); ``None`` when the
  box bound is all the family offers. The certificates take the least over families;
* ``precheck(ch)`` — closed-form emptiness tests (raise
  :class:`~worstcase.sets.InfeasibleSetError`).

Box and budget are ``closed_form`` families (the fractional knapsack of
:mod:`worstcase.linear` solves them exactly); any other family sends the search to the LP.
A new family is one subclass of :class:`ConstraintFamily` plus :func:`register_family`;
pass instances to ``BudgetSet(..., extra=(family,))``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import ClassVar

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from plants.registry import Registry

from ._set_errors import InfeasibleSetError, SetDefinitionError, infeasible

__all__ = [
    "ConstraintFamily",
    "IncrementStats",
    "Box",
    "Budget",
    "Ramp",
    "TotalVariation",
    "LinearCoupling",
    "FAMILIES",
    "register_family",
]

Row = tuple[str, sp.csr_matrix, "sp.csr_matrix | None", np.ndarray]


@dataclass(frozen=True, slots=True)
class IncrementStats:
    """Statistics of rows written on the increments ``d_s = x_s − x_{s−1}`` (``x_{−1} = 0``).

    With C̃_s = Σ_{t ≥ s} c_t, ``c·x = Σ_s d_s C̃_s``; a family bounding the increments bounds
    every row through these (one value per row).

    Attributes
    ----------
    lin : numpy.ndarray
        Σ_s φ_s C̃_s, φ the forecast increments [output unit].
    l1 : numpy.ndarray
        Σ_s |C̃_s| [output unit / p.u.].
    linf : numpy.ndarray
        max_s |C̃_s| [output unit / p.u.].
    """

    lin: np.ndarray
    l1: np.ndarray
    linf: np.ndarray

    @classmethod
    def of_rows(cls, ch, c: np.ndarray) -> IncrementStats:
        """The statistics of explicit rows ``c`` (shape (m, n_periods)) on channel ``ch``."""
        tail = np.cumsum(c[:, ::-1], axis=1)[:, ::-1]
        return cls(tail @ ch.forecast_increments, np.sum(np.abs(tail), axis=1), np.max(np.abs(tail), axis=1))


class ConstraintFamily:
    """One family of linear constraints on a channel's deviation (see the module docstring).

    Subclasses are frozen dataclasses; they set ``group`` (the label in LP constraints and
    infeasibility reports) and override what they need. Defaults: no auxiliaries, no
    relaxation bound beyond the box, no precheck, not closed form.
    """

    group: ClassVar[str] = ""
    closed_form: ClassVar[bool] = False

    def aux_count(self, ch) -> int:
        """Number of auxiliary LP variables the family's ``rows`` use on channel ``ch``."""
        return 0

    def cvxpy(self, ch, x: cp.Expression) -> list[tuple[str, cp.Constraint]]:
        raise NotImplementedError(f"{type(self).__name__}.cvxpy")

    def rows(self, ch) -> list[Row]:
        raise NotImplementedError(f"{type(self).__name__}.rows")

    def contains(self, ch, x: np.ndarray, tol: float) -> bool:
        raise NotImplementedError(f"{type(self).__name__}.contains")

    def scaled(self, ch, k: float) -> ConstraintFamily:
        raise NotImplementedError(f"{type(self).__name__}.scaled")

    def aux_bounds(self, ch) -> tuple[np.ndarray, np.ndarray]:
        """Finite bounds of the auxiliaries, valid on the whole set (so the LP optimum is kept)."""
        return np.zeros(0), np.zeros(0)

    def relaxation_bound(self, ch, stats: IncrementStats) -> tuple[np.ndarray, float] | None:
        """Upper bound of every row over box ∩ this family and the weight of the statistics'
        rounding error in it, or ``None`` (the box bound is used)."""
        return None

    def precheck(self, ch) -> None:
        """Closed-form emptiness test against the box; raises :class:`InfeasibleSetError`."""


FAMILIES: Registry[type[ConstraintFamily]] = Registry("constraint family", SetDefinitionError)
"""Registered constraint families by group label."""


def register_family(cls: type[ConstraintFamily]) -> type[ConstraintFamily]:
    """Register a family class under its ``group`` label (usable as a decorator).

    Raises
    ------
    SetDefinitionError
        If the class is no :class:`ConstraintFamily`, has no ``group``, or the label is taken
        by another class.
    """
    if not (isinstance(cls, type) and issubclass(cls, ConstraintFamily)):
        raise SetDefinitionError(f"register_family: cls={cls!r} must subclass ConstraintFamily")
    group = cls.group
    if not isinstance(group, str) or not group:
        raise SetDefinitionError(f"register_family: {cls.__name__}.group={group!r} must be a non-empty string")
    if FAMILIES.get(group) is cls:
        return cls
    if group in FAMILIES:
        raise SetDefinitionError(f"register_family: group={group!r} is already {FAMILIES[group].__name__}")
    return FAMILIES.register(group, cls)


def _nonnegative(owner: str, key: str, value: object) -> float:
    """``value`` as a float if it is a finite real ≥ 0 (bool excluded), else a one-line error."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value < 0:
        raise SetDefinitionError(f"{owner}: {key}={value!r} must be a finite real number >= 0")
    return float(value)


def _difference(ch, x: cp.Expression) -> cp.Expression:
    """Power changes ``P^t − P^{t−1}`` of a cvxpy deviation (``P^{−1} = initial``)."""
    return difference_matrix(ch.n_periods) @ x + ch.forecast_increments


def difference_matrix(n: int) -> sp.csr_matrix:
    """Lower bidiagonal ``D`` with ``(D x)_t = x_t − x_{t−1}`` and ``x_{−1} = 0``."""
    return sp.diags([np.ones(n), -np.ones(n - 1)], [0, -1], shape=(n, n), format="csr")


# --------------------------------------------------------------------------- built-ins


@register_family
@dataclass(frozen=True, slots=True)
class Box(ConstraintFamily):
    """``P_min^t ≤ P^t ≤ P_max^t`` (paper Eq. (17)); the bounds live on the channel."""

    group: ClassVar[str] = "box"
    closed_form: ClassVar[bool] = True

    def cvxpy(self, ch, x):
        lo, hi = ch.deviation_bounds()
        return [(self.group, x >= lo), (self.group, x <= hi)]

    def rows(self, ch):
        # The box is kept out of G: its multipliers follow in closed form from a dual residual.
        return []

    def contains(self, ch, x, tol):
        lo, hi = ch.deviation_bounds()
        return not (np.any(x < lo - tol) or np.any(x > hi + tol))

    def scaled(self, ch, k):
        return self


@register_family
@dataclass(frozen=True, slots=True)
class Budget(ConstraintFamily):
    """``ζˡ ≤ Σ_t P^t / Σ_t P_f^t ≤ ζᵘ`` (paper Eq. (18)) [-]; ``None`` drops a side."""

    group: ClassVar[str] = "budget"
    closed_form: ClassVar[bool] = True
    zeta_l: float | None = None
    zeta_u: float | None = None

    def __post_init__(self) -> None:
        for key in ("zeta_l", "zeta_u"):
            value = getattr(self, key)
            if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)
                                      or not math.isfinite(value)):
                raise SetDefinitionError(f"Budget: {key}={value!r} must be a finite real number or None")
        if self.zeta_l is not None and self.zeta_u is not None and self.zeta_l > self.zeta_u:
            raise SetDefinitionError(f"Budget: zeta_l={self.zeta_l!r} > zeta_u={self.zeta_u!r}")

    def cvxpy(self, ch, x):
        s = ch.forecast_sum
        out = []
        if self.zeta_l is not None:
            out.append(("budget_lower", -cp.sum(x) / s <= 1.0 - self.zeta_l))
        if self.zeta_u is not None:
            out.append(("budget_upper", cp.sum(x) / s <= self.zeta_u - 1.0))
        return out

    def rows(self, ch):
        ones = sp.csr_matrix(np.ones((1, ch.n_periods)))
        s = ch.forecast_sum
        # Divide by sum(P_f): the rows are then the paper's ratio, well scaled for any P_f.
        out = []
        if self.zeta_l is not None:
            out.append(("budget_lower", -ones / s, None, np.array([1.0 - self.zeta_l])))
        if self.zeta_u is not None:
            out.append(("budget_upper", ones / s, None, np.array([self.zeta_u - 1.0])))
        return out

    def contains(self, ch, x, tol):
        ratio = 1.0 + math.fsum(x.tolist()) / ch.forecast_sum
        return not ((self.zeta_l is not None and ratio < self.zeta_l - tol)
                    or (self.zeta_u is not None and ratio > self.zeta_u + tol))

    def scaled(self, ch, k):
        return Budget(None if self.zeta_l is None else 1.0 + k * (self.zeta_l - 1.0),
                      None if self.zeta_u is None else 1.0 + k * (self.zeta_u - 1.0))

    def precheck(self, ch):
        lo, hi = ch.deviation_bounds()
        s_lo, s_hi = math.fsum(lo.tolist()), math.fsum(hi.tolist())
        L, U = ch.deviation_sum_bounds()
        lower, upper = ("budget_lower", "budget_upper") if ch.forecast_sum > 0 else ("budget_upper", "budget_lower")
        numbers = f"(zeta_l={self.zeta_l!r}, zeta_u={self.zeta_u!r}, sum(forecast)={ch.forecast_sum!r})"
        if s_hi < L:
            raise infeasible([(ch.name, "box"), (ch.name, lower)],
                             f"sum(p_max - forecast)={s_hi!r} < required deviation sum={L!r} {numbers}")
        if s_lo > U:
            raise infeasible([(ch.name, "box"), (ch.name, upper)],
                             f"sum(p_min - forecast)={s_lo!r} > allowed deviation sum={U!r} {numbers}")


@register_family
@dataclass(frozen=True, slots=True)
class Ramp(ConstraintFamily):
    """``|P^t − P^{t−1}| ≤ r·τ`` with ``P^{−1} = initial``; ``step = r·τ`` [p.u.]."""

    group: ClassVar[str] = "ramp"
    step: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "step", _nonnegative("Ramp", "step", self.step))

    def cvxpy(self, ch, x):
        return [(self.group, cp.abs(_difference(ch, x)) <= self.step)]

    def rows(self, ch):
        D = difference_matrix(ch.n_periods)
        df = ch.forecast_increments
        return [(self.group, sp.vstack([D, -D], format="csr"), None,
                 np.concatenate([self.step - df, self.step + df]))]

    def contains(self, ch, x, tol):
        return not np.any(np.abs(ch.increments(x)) > self.step + tol)

    def scaled(self, ch, k):
        return Ramp(k * self.step)

    def relaxation_bound(self, ch, stats):
        # Σ_s max over d_s ∈ [−rτ − φ_s, rτ − φ_s] of d_s·C̃_s.
        return -stats.lin + self.step * stats.l1, self.step

    def precheck(self, ch):
        tl, tu = ch._tube()
        bad = np.flatnonzero(tl > tu)
        if bad.size:
            t = int(bad[0])
            raise infeasible([(ch.name, "box"), (ch.name, self.group)],
                             f"no power reachable in period {t} from initial={ch.initial!r} with "
                             f"ramp={ch.ramp!r} (needs P[{t}] in [{float(tl[t])!r}, {float(tu[t])!r}])")


@register_family
@dataclass(frozen=True, slots=True)
class TotalVariation(ConstraintFamily):
    """``Σ_t |P^t − P^{t−1}| ≤ V`` from ``initial`` [p.u.]; its LP form has one auxiliary
    ``s_t ≥ |P^t − P^{t−1}|`` per period."""

    group: ClassVar[str] = "total_variation"
    budget: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "budget", _nonnegative("TotalVariation", "budget", self.budget))

    def aux_count(self, ch):
        return ch.n_periods

    def cvxpy(self, ch, x):
        return [(self.group, cp.norm1(_difference(ch, x)) <= self.budget)]

    def rows(self, ch):
        n = ch.n_periods
        D = difference_matrix(n)
        df = ch.forecast_increments
        eye = sp.identity(n, format="csr")
        Gx = sp.vstack([D, -D, sp.csr_matrix((1, n))], format="csr")
        Gs = sp.vstack([-eye, -eye, sp.csr_matrix(np.ones((1, n)))], format="csr")
        return [(self.group, Gx, Gs, np.concatenate([-df, df, [self.budget]]))]

    def aux_bounds(self, ch):
        # A bound on |P^t − P^{t−1}| over box, ramp and TV keeps the dual bound finite.
        pmin, pmax = ch.p_min_array, ch.p_max_array
        prev_min = np.concatenate([[ch.initial], pmin[:-1]])
        prev_max = np.concatenate([[ch.initial], pmax[:-1]])
        bound = np.minimum(np.maximum(np.abs(pmax - prev_min), np.abs(pmin - prev_max)), self.budget)
        if ch.ramp is not None:
            bound = np.minimum(bound, ch.ramp_step)
        return np.zeros(ch.n_periods), bound

    def contains(self, ch, x, tol):
        return not np.sum(np.abs(ch.increments(x))) > self.budget + tol

    def scaled(self, ch, k):
        return TotalVariation(k * self.budget)

    def relaxation_bound(self, ch, stats):
        return -stats.lin + self.budget * stats.linf, self.budget


@register_family
@dataclass(frozen=True, slots=True, eq=False)
class LinearCoupling(ConstraintFamily):
    """Joint ``A x ≤ b`` on the stacked deviation of all channels [p.u. coefficients]."""

    group: ClassVar[str] = "linear"
    A: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float)
        b = np.array(self.b, dtype=float)
        if A.ndim != 2 or b.shape != (A.shape[0],):
            raise SetDefinitionError(
                f"LinearCoupling: A.shape={A.shape}, b.shape={b.shape}, expected (m, size) and (m,)")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise SetDefinitionError(f"LinearCoupling: A and b must be finite (A={A!r}, b={b!r})")
        A.setflags(write=False)
        b.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", b)

    def cvxpy(self, ch, x):
        return [(self.group, self.A @ x <= self.b)]

    def rows(self, ch):
        return [(self.group, sp.csr_matrix(self.A), None, np.array(self.b))]

    def contains(self, ch, x, tol):
        return not np.any(self.A @ x > self.b + tol)

    def scaled(self, ch, k):
        return LinearCoupling(self.A, k * self.b)


def check_family(owner: str, key: str, family: object) -> ConstraintFamily:
    """``family`` if it is an instance of a registered family, else a :class:`SetDefinitionError`."""
    if not isinstance(family, ConstraintFamily):
        raise SetDefinitionError(f"{owner}: {key}={family!r} must be a ConstraintFamily")
    if FAMILIES.get(type(family).group) is not type(family):
        raise SetDefinitionError(
            f"{owner}: {key}={family!r}: family group={type(family).group!r} is not registered "
            "(call worstcase.register_family)")
    if type(family).group in ("box", "budget", "ramp", "total_variation", "linear"):
        raise SetDefinitionError(
            f"{owner}: {key}={family!r} is a built-in family; set it through its BudgetSet field")
    return family

