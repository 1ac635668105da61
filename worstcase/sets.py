"""Polyhedral uncertainty sets for disturbance channels (PV power drop, load rise).

The paper (Eqs. (17)-(18)) describes the PV output and the load by polyhedral sets

.. math::

    U = \\{ P \\in \\mathbb{R}^n : P^t_{min} \\le P^t \\le P^t_{max}\\ \\forall t,\\;
        \\zeta^l \\le \\textstyle\\sum_t P^t / \\sum_t P^t_f \\le \\zeta^u \\}

over ``n`` periods of a piecewise-constant signal. This module represents one such set per
channel (:class:`BudgetSet`), optionally tightened by physically motivated limits (a ramp
limit and a total-variation budget), and the joint set of several channels with extra linear
coupling constraints (:class:`JointSet`).

Everything downstream works on the *deviation* ``x = P - P_f`` from the forecast [p.u.], so
that ``x = 0`` is the nominal (forecast) disturbance. Constraint groups carry fixed names,
``"box"``, ``"budget_lower"``, ``"budget_upper"``, ``"ramp"``, ``"total_variation"`` (per
channel) and ``"linear"`` (the joint ``A x <= b``), which infeasibility reports use.

Each limit is a constraint family of :mod:`worstcase.families` (``BudgetSet.families``,
``JointSet.families``) that supplies its LP rows, membership test, scaling, relaxation bound
and emptiness precheck; this module keeps the paper's parameters and assembles the families.
Further registered families enter through ``BudgetSet(..., extra=(...))``.
"""

from __future__ import annotations

import difflib
import math
import numbers
import warnings
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ._set_errors import InfeasibleSetError, SetDefinitionError, infeasible
from .families import Box, Budget, ConstraintFamily, LinearCoupling, Ramp, TotalVariation, check_family

__all__ = [
    "MAX_PERIODS",
    "CHANNEL_GROUPS",
    "JOINT_GROUP",
    "BudgetSet",
    "InequalityForm",
    "InfeasibleSetError",
    "JointSet",
    "PeriodGrid",
    "SetDefinitionError",
]

#: Names of the per-channel constraint groups, in the order they are emitted.
CHANNEL_GROUPS: tuple[str, ...] = ("box", "budget_lower", "budget_upper", "ramp", "total_variation")
#: Name of the joint ``A x <= b`` group (reported with the pseudo-channel ``"joint"``).
JOINT_GROUP = LinearCoupling.group

# Relative tolerance for "tau divides horizon - t0": 19 s / 0.1 s is 190.00000000000003 in
# binary floating point, so an exact test would reject the paper's own grid.
_GRID_RTOL = 1e-9
MAX_PERIODS = 10_000_000
"""Most periods of a :class:`PeriodGrid`: every set keeps a few floats per period and channel
(≈440 B measured in the worst-case search, 4.4 GB at this limit), beyond any LP or closed form."""
# Slack above which the elastic LP declares a constraint group violated (the brief's value;
# [p.u.] for box/ramp/TV rows, [-] for the budget ratio rows). Clarabel is run with tolerances
# well below it so that feasible sets come back with slack ~1e-12.
_SLACK_TOL = 1e-9
# A group is part of the infeasibility certificate when its dual weight exceeds this; in the
# elastic LP the weights lie in [0, 1], so 1e-6 is far above solver noise (~1e-10).
_DUAL_TOL = 1e-6


# --------------------------------------------------------------------------- helpers


def _is_real(value: object) -> bool:
    # bool is an int subclass; True as a power or a tolerance is always a mistake.
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _finite_scalar(owner: str, key: str, value: object) -> float:
    if not _is_real(value) or not math.isfinite(float(value)):
        raise SetDefinitionError(f"{owner}: {key}={value!r} must be a finite real number")
    return float(value)


def _optional_scalar(owner: str, key: str, value: object) -> float | None:
    return None if value is None else _finite_scalar(owner, key, value)


def _per_period(owner: str, key: str, value: object, n: int) -> tuple[float, ...]:
    """Normalise a scalar or a length-``n`` sequence to a tuple of ``n`` finite floats."""
    if _is_real(value):
        v = _finite_scalar(owner, key, value)
        return (v,) * n
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise SetDefinitionError(
            f"{owner}: {key}={value!r} must be a real number or a sequence of n_periods={n} numbers"
        )
    arr = np.asarray(value)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise SetDefinitionError(
            f"{owner}: {key} has shape={arr.shape}, expected (n_periods,)=({n},)"
        )
    out = []
    for i, item in enumerate(arr.tolist()):
        out.append(_finite_scalar(owner, f"{key}[{i}]", item))
    return tuple(out)


# --------------------------------------------------------------------------- PeriodGrid


def _read_only(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """The arrays, made read-only: cached on a frozen set and shared by every caller."""
    for a in arrays:
        a.setflags(write=False)
    return arrays


@dataclass(frozen=True, slots=True)
class PeriodGrid:
    """Equal periods of a piecewise-constant disturbance.

    Parameters
    ----------
    t0 : float
        Start of the first period [s], >= 0 (the loop starts from rest at t = 0).
    horizon : float
        End of the last period [s]; must exceed ``t0``.
    tau : float
        Period length [s]; must divide ``horizon - t0`` (to 1e-9 relative) into at most
        :data:`MAX_PERIODS` periods.

    Examples
    --------
    The grid of docs/reproduction.md: 0.1 s periods from 1 s to 20 s.

    >>> PeriodGrid(1.0, 20.0, 0.1).n_periods
    190
    """

    t0: float
    horizon: float
    tau: float

    def __post_init__(self) -> None:
        owner = "PeriodGrid"
        t0 = _finite_scalar(owner, "t0", self.t0)
        horizon = _finite_scalar(owner, "horizon", self.horizon)
        tau = _finite_scalar(owner, "tau", self.tau)
        if tau <= 0:
            raise SetDefinitionError(f"{owner}: tau={tau!r} must be > 0")
        if t0 < 0:
            raise SetDefinitionError(f"{owner}: t0={t0!r} must be >= 0 (the loop starts from rest at t = 0)")
        if horizon <= t0:
            raise SetDefinitionError(f"{owner}: horizon={horizon!r} must be > t0={t0!r}")
        ratio = (horizon - t0) / tau
        if ratio > MAX_PERIODS * (1 + _GRID_RTOL):
            raise SetDefinitionError(f"{owner}: tau={tau!r} makes (horizon - t0)/tau={ratio:.4g} periods, more "
                                     f"than MAX_PERIODS={MAX_PERIODS}")
        if abs(ratio - round(ratio)) > _GRID_RTOL * ratio or round(ratio) < 1:
            raise SetDefinitionError(
                f"{owner}: tau={tau!r} does not divide horizon - t0 "
                f"(horizon={horizon!r}, t0={t0!r}, ratio={ratio!r})"
            )
        # Store plain floats so that equality and hashing do not depend on numpy scalar types.
        object.__setattr__(self, "t0", t0)
        object.__setattr__(self, "horizon", horizon)
        object.__setattr__(self, "tau", tau)

    @property
    def n_periods(self) -> int:
        """Number of periods [-]."""
        return round((self.horizon - self.t0) / self.tau)

    @property
    def starts(self) -> np.ndarray:
        """Start time of each period [s], shape ``(n_periods,)``."""
        return self.t0 + self.tau * np.arange(self.n_periods)

    @property
    def ends(self) -> np.ndarray:
        """End time of each period [s], shape ``(n_periods,)``."""
        return self.t0 + self.tau * np.arange(1, self.n_periods + 1)


# --------------------------------------------------------------------------- BudgetSet

_PAPER_KWARGS = ("ramp", "total_variation", "initial", "extra")


@dataclass(frozen=True, slots=True)
class BudgetSet:
    """One channel's polyhedral uncertainty set (paper Eqs. (17)-(18)) plus optional limits.

    All powers are absolute [p.u.]; per-period values may be given as a scalar (constant)
    or a sequence of ``grid.n_periods`` numbers and are stored as tuples.

    Parameters
    ----------
    name : str
        Channel name used in messages, e.g. ``"dP_pv"``.
    grid : PeriodGrid
        Period grid of the piecewise-constant signal.
    forecast : float or sequence of float
        Forecast power ``P_f^t`` [p.u.], inside its box: ``P_min^t <= P_f^t <= P_max^t``.
    p_min, p_max : float or sequence of float
        Box bounds ``P_min^t <= P^t <= P_max^t`` [p.u.]; finite, so that every worst case
        can be certified by a dual bound.
    zeta_l, zeta_u : float or None
        Budget ``zeta_l <= sum_t P^t / sum_t P_f^t <= zeta_u`` [-]; ``None`` drops that side.
    ramp : float or None
        Ramp limit ``r`` [p.u./s]: ``|P^t - P^{t-1}| <= r * tau`` with ``P^{-1} = initial``.
    total_variation : float or None
        Total-variation budget ``V`` [p.u.]: ``sum_t |P^t - P^{t-1}| <= V`` (from ``initial``).
    initial : float or None
        Power before ``t0`` [p.u.]; ``None`` means the forecast of the first period.
    extra : tuple of ConstraintFamily
        Further registered constraint families (:mod:`worstcase.families`), e.g. an energy
        budget; each adds its LP rows, membership test, scaling and relaxation bound.

    Raises
    ------
    SetDefinitionError
        On non-finite numbers, wrong lengths, ``zeta_l > zeta_u``, ``p_min > p_max``, a
        forecast outside its box, negative ``ramp``/``total_variation``, or a budget with ``sum(forecast) == 0``.
    """

    name: str
    grid: PeriodGrid
    forecast: float | tuple[float, ...]
    p_min: float | tuple[float, ...]
    p_max: float | tuple[float, ...]
    zeta_l: float | None = None
    zeta_u: float | None = None
    ramp: float | None = None
    total_variation: float | None = None
    initial: float | None = None
    extra: tuple[ConstraintFamily, ...] = ()
    # Derived values (bounds, sums, families), computed once: the set is frozen, and the
    # worst-case search asks for them many times per call. Not part of equality or repr.
    _derived: dict = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise SetDefinitionError(f"BudgetSet: name={self.name!r} must be a non-empty string")
        owner = f"BudgetSet {self.name!r}"
        if not isinstance(self.grid, PeriodGrid):
            raise SetDefinitionError(f"{owner}: grid={self.grid!r} must be a PeriodGrid")
        n = self.grid.n_periods
        forecast = _per_period(owner, "forecast", self.forecast, n)
        p_min = _per_period(owner, "p_min", self.p_min, n)
        p_max = _per_period(owner, "p_max", self.p_max, n)
        for i, (lo, f, hi) in enumerate(zip(p_min, forecast, p_max)):
            if lo > hi:
                raise SetDefinitionError(f"{owner}: p_min[{i}]={lo!r} > p_max[{i}]={hi!r}")
            if not lo <= f <= hi:
                raise SetDefinitionError(f"{owner}: forecast[{i}]={f!r} must lie in its box [p_min, p_max]="
                                         f"[{lo!r}, {hi!r}]")
        zeta_l = _optional_scalar(owner, "zeta_l", self.zeta_l)
        zeta_u = _optional_scalar(owner, "zeta_u", self.zeta_u)
        if zeta_l is not None and zeta_u is not None and zeta_l > zeta_u:
            raise SetDefinitionError(f"{owner}: zeta_l={zeta_l!r} > zeta_u={zeta_u!r}")
        if (zeta_l is not None or zeta_u is not None) and math.fsum(forecast) == 0.0:
            # The budget is a ratio to sum(P_f); it has no meaning for a zero forecast.
            raise SetDefinitionError(
                f"{owner}: sum(forecast)={math.fsum(forecast)!r} must be nonzero with a budget "
                f"(zeta_l={zeta_l!r}, zeta_u={zeta_u!r})"
            )
        ramp = _optional_scalar(owner, "ramp", self.ramp)
        if ramp is not None and ramp < 0:
            raise SetDefinitionError(f"{owner}: ramp={ramp!r} must be >= 0")
        tv = _optional_scalar(owner, "total_variation", self.total_variation)
        if tv is not None and tv < 0:
            raise SetDefinitionError(f"{owner}: total_variation={tv!r} must be >= 0")
        initial = _optional_scalar(owner, "initial", self.initial)
        if initial is None:
            initial = forecast[0]
        extra = self.extra
        if isinstance(extra, ConstraintFamily):
            extra = (extra,)
        if isinstance(extra, (str, bytes)) or not hasattr(extra, "__iter__"):
            raise SetDefinitionError(f"{owner}: extra={extra!r} must be a tuple of ConstraintFamily")
        extra = tuple(check_family(owner, f"extra[{i}]", f) for i, f in enumerate(extra))
        groups = [type(f).group for f in extra]
        for i, g in enumerate(groups):
            if g in groups[:i]:
                raise SetDefinitionError(f"{owner}: extra[{i}] group={g!r} is a duplicate")
        for key, value in (
            ("forecast", forecast),
            ("p_min", p_min),
            ("p_max", p_max),
            ("zeta_l", zeta_l),
            ("zeta_u", zeta_u),
            ("ramp", ramp),
            ("total_variation", tv),
            ("initial", initial),
            ("extra", extra),
        ):
            object.__setattr__(self, key, value)

    # ------------------------------------------------------------------ constructors

    @classmethod
    def paper(
        cls,
        name: str,
        grid: PeriodGrid,
        forecast: float | Sequence[float],
        zeta_l: float,
        zeta_u: float,
        p_min: float | Sequence[float] | None = None,
        p_max: float | Sequence[float] | None = None,
        **kw: object,
    ) -> BudgetSet:
        """The paper's set with the box defaulting to the budget bounds.

        Parameters
        ----------
        name, grid, forecast, zeta_l, zeta_u
            As for :class:`BudgetSet`.
        p_min, p_max : float or sequence of float, optional
            Box bounds [p.u.]; default ``zeta_l * P_f`` and ``zeta_u * P_f`` per period
            (ordered per period, so a negative forecast still gives ``p_min <= p_max``).
        **kw
            ``ramp``, ``total_variation``, ``initial`` or ``extra``, passed through.

        Raises
        ------
        TypeError
            On an unknown keyword (the message names the closest valid one).
        """
        for key, value in kw.items():
            if key not in _PAPER_KWARGS:
                close = difflib.get_close_matches(key, _PAPER_KWARGS, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise TypeError(f"BudgetSet.paper: unknown keyword {key}={value!r}{hint}")
        if not isinstance(grid, PeriodGrid):
            raise SetDefinitionError(f"BudgetSet {name!r}: grid={grid!r} must be a PeriodGrid")
        n = grid.n_periods
        f = np.asarray(_per_period(f"BudgetSet {name!r}", "forecast", forecast, n))
        zl = _finite_scalar(f"BudgetSet {name!r}", "zeta_l", zeta_l)
        zu = _finite_scalar(f"BudgetSet {name!r}", "zeta_u", zeta_u)
        if p_min is None:
            p_min = tuple(np.minimum(zl * f, zu * f).tolist())
        if p_max is None:
            p_max = tuple(np.maximum(zl * f, zu * f).tolist())
        return cls(
            name=name,
            grid=grid,
            forecast=tuple(f.tolist()),
            p_min=p_min,
            p_max=p_max,
            zeta_l=zl,
            zeta_u=zu,
            **kw,
        )

    # ------------------------------------------------------------------ arrays

    @property
    def n_periods(self) -> int:
        """Number of periods [-]."""
        return self.grid.n_periods

    @property
    def forecast_array(self) -> np.ndarray:
        """Forecast ``P_f`` [p.u.], shape ``(n_periods,)``."""
        return np.array(self.forecast, dtype=float)

    @property
    def p_min_array(self) -> np.ndarray:
        """Lower box bound ``P_min`` [p.u.], shape ``(n_periods,)``."""
        return np.array(self.p_min, dtype=float)

    @property
    def p_max_array(self) -> np.ndarray:
        """Upper box bound ``P_max`` [p.u.], shape ``(n_periods,)``."""
        return np.array(self.p_max, dtype=float)

    def _memo(self, key: str, make):
        d = self._derived
        if key not in d:
            d[key] = make()
        return d[key]

    @property
    def forecast_sum(self) -> float:
        """``sum_t P_f^t`` [p.u.] (exactly rounded)."""
        return self._memo("forecast_sum", lambda: math.fsum(self.forecast))

    @property
    def forecast_increments(self) -> np.ndarray:
        """``P_f^t - P_f^{t-1}`` with ``P_f^{-1} = initial`` [p.u.], shape ``(n_periods,)``."""
        f = self.forecast_array
        return np.diff(f, prepend=self.initial)

    @property
    def ramp_step(self) -> float | None:
        """Largest change per period ``r * tau`` [p.u.], or ``None`` without a ramp limit."""
        return None if self.ramp is None else self.ramp * self.grid.tau

    def deviation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds of the deviation ``x = P - P_f``.

        Returns
        -------
        lo, hi : numpy.ndarray
            ``P_min - P_f`` and ``P_max - P_f`` [p.u.], shape ``(n_periods,)``, read-only
            (computed once per set).
        """
        return self._memo("deviation_bounds", self._deviation_bounds)

    def _deviation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        f = self.forecast_array
        return _read_only(self.p_min_array - f, self.p_max_array - f)

    def deviation_sum_bounds(self) -> tuple[float, float]:
        """Budget translated to the deviation sum: ``L <= sum_t x_t <= U`` [p.u.].

        A missing side is ``-inf`` / ``+inf``. For a negative ``sum(P_f)`` the ratio
        inequalities flip, which is handled here.
        """
        return self._memo("deviation_sum_bounds", self._deviation_sum_bounds)

    def _deviation_sum_bounds(self) -> tuple[float, float]:
        s = self.forecast_sum
        lo, hi = -math.inf, math.inf
        # sum P / s >= zeta_l  <=>  sum x / s >= zeta_l - 1
        if self.zeta_l is not None:
            v = (self.zeta_l - 1.0) * s
            lo, hi = (max(lo, v), hi) if s > 0 else (lo, min(hi, v))
        if self.zeta_u is not None:
            v = (self.zeta_u - 1.0) * s
            lo, hi = (lo, min(hi, v)) if s > 0 else (max(lo, v), hi)
        return lo, hi

    def increments(self, x: np.ndarray) -> np.ndarray:
        """Power changes ``P^t - P^{t-1}`` [p.u.] of the deviation ``x`` (``P^{-1} = initial``)."""
        x = np.asarray(x, dtype=float)
        return np.diff(x, prepend=0.0) + self.forecast_increments

    @property
    def families(self) -> tuple[ConstraintFamily, ...]:
        """The set as constraint families: box, budget, ramp, TV (those set), then ``extra``."""
        return self._memo("families", self._families)

    def _families(self) -> tuple[ConstraintFamily, ...]:
        out: list[ConstraintFamily] = [Box()]
        if self.zeta_l is not None or self.zeta_u is not None:
            out.append(Budget(self.zeta_l, self.zeta_u))
        if self.ramp is not None:
            out.append(Ramp(cast(float, self.ramp_step)))
        if self.total_variation is not None:
            out.append(TotalVariation(self.total_variation))
        return (*out, *self.extra)

    def has_dynamics_limits(self) -> bool:
        """Whether a family beyond box and budget is set (ramp, TV or an ``extra`` one):
        then only the LP search applies."""
        return any(not f.closed_form for f in self.families)

    # ------------------------------------------------------------------ membership

    def contains(self, x_deviation: np.ndarray, tol: float = 1e-9) -> bool:
        """Numeric membership test of a deviation trajectory.

        Parameters
        ----------
        x_deviation : array_like
            Deviation ``x = P - P_f`` [p.u.], shape ``(n_periods,)``.
        tol : float, default 1e-9
            Absolute slack on every inequality ([p.u.]; [-] for the budget ratio).

        Returns
        -------
        bool
        """
        x = np.asarray(x_deviation, dtype=float)
        if x.shape != (self.n_periods,):
            raise ValueError(
                f"BudgetSet {self.name!r}: x_deviation.shape={x.shape}, "
                f"expected ({self.n_periods},)"
            )
        if not np.all(np.isfinite(x)):
            return False
        return all(f.contains(self, x, tol) for f in self.families)

    # ------------------------------------------------------------------ transforms

    def scaled(self, k: float) -> BudgetSet:
        """The set with deviations scaled by ``k`` about the forecast.

        ``x`` is in ``self`` if and only if ``k * x`` is in ``self.scaled(k)``, so a linear
        worst case scales by ``k``.

        Parameters
        ----------
        k : float
            Scale factor [-], finite and > 0.

        Raises
        ------
        ValueError
            If ``k`` is not a positive finite number, or if a ramp/TV limit is set and the
            forecast is not constant over the periods (the forecast's own increments would
            not scale, so the scaled set is not of this form).
        """
        if not _is_real(k) or not math.isfinite(float(k)) or k <= 0:
            raise ValueError(f"BudgetSet.scaled: k={k!r} must be a finite number > 0")
        k = float(k)
        f = self.forecast_array
        lo, hi = self.deviation_bounds()
        if self.has_dynamics_limits() and np.any(np.diff(f) != 0.0):
            raise ValueError(
                f"BudgetSet {self.name!r}: scaled(k={k!r}) with ramp={self.ramp!r}, "
                f"total_variation={self.total_variation!r} or extra={self.extra!r} needs a constant forecast"
            )
        fam = {type(fm): fm.scaled(self, k) for fm in self.families}
        budget = cast(Budget, fam.get(Budget, Budget()))
        return BudgetSet(
            name=self.name,
            grid=self.grid,
            forecast=self.forecast,
            p_min=tuple((f + k * lo).tolist()),
            p_max=tuple((f + k * hi).tolist()),
            zeta_l=budget.zeta_l,
            zeta_u=budget.zeta_u,
            ramp=None if Ramp not in fam else k * cast(float, self.ramp),
            total_variation=None if TotalVariation not in fam else cast(TotalVariation, fam[TotalVariation]).budget,
            # x_{-1} = initial - f_0 is a deviation too, so it scales.
            initial=f[0] + k * (self.initial - f[0]),
            extra=tuple(fam[type(fm)] for fm in self.extra),
        )

    # ------------------------------------------------------------------ cvxpy / matrix forms

    def constraints(self, x: cp.Expression) -> list[tuple[str, cp.Constraint]]:
        """cvxpy constraints of the set on a deviation variable.

        Parameters
        ----------
        x : cvxpy.Expression
            Deviation ``x = P - P_f`` [p.u.], shape ``(n_periods,)``.

        Returns
        -------
        list of (str, cvxpy.Constraint)
            ``(group, constraint)`` pairs; groups from :data:`CHANNEL_GROUPS`, then those of
            the ``extra`` families.
        """
        if tuple(x.shape) != (self.n_periods,):
            raise ValueError(
                f"BudgetSet {self.name!r}: x.shape={tuple(x.shape)}, expected ({self.n_periods},)"
            )
        return [pair for f in self.families for pair in f.cvxpy(self, x)]

    def _tube(self) -> tuple[np.ndarray, np.ndarray]:
        """Outer bounds ``l <= P <= u`` implied by box and ramp [p.u.] (exact for box + ramp).

        One forward sweep (reachable from ``initial``) and one backward sweep (must still be
        able to reach later boxes); each step is a valid implication, so ``l_t > u_t``
        proves the box and the ramp limit conflict.
        """
        lo, hi = self.p_min_array.copy(), self.p_max_array.copy()
        if self.ramp is None:
            return lo, hi
        rs = self.ramp_step
        prev_lo = prev_hi = self.initial
        for t in range(self.n_periods):
            lo[t] = max(lo[t], prev_lo - rs)
            hi[t] = min(hi[t], prev_hi + rs)
            prev_lo, prev_hi = lo[t], hi[t]
        for t in range(self.n_periods - 2, -1, -1):
            lo[t] = max(lo[t], lo[t + 1] - rs)
            hi[t] = min(hi[t], hi[t + 1] + rs)
        return lo, hi


# --------------------------------------------------------------------------- JointSet


@dataclass(frozen=True, slots=True, eq=False)
class InequalityForm:
    """Matrix form ``G z <= h``, ``lo <= z <= hi`` of a :class:`JointSet`.

    ``z = [x_ch0; x_ch1; ...; s_aux]`` stacks the channel deviations [p.u.] and the
    total-variation auxiliaries [p.u.]. The box on ``z`` is kept out of ``G`` so that its
    multipliers follow in closed form from the residual of a dual certificate.

    Attributes
    ----------
    G : scipy.sparse.csr_matrix
        Inequality matrix, shape ``(m, n_z)``.
    h : numpy.ndarray
        Right-hand side, shape ``(m,)``.
    lo, hi : numpy.ndarray
        Finite bounds of ``z``, shape ``(n_z,)``.
    n_x : int
        Length of the stacked deviation part of ``z``.
    row_groups : tuple of (str, str, slice)
        ``(channel, group, rows)``; channel ``"joint"`` for ``A x <= b``.
    box_groups : tuple of (str, slice)
        ``(channel, columns)`` of each channel's deviation block.
    """

    G: sp.csr_matrix
    h: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n_x: int
    row_groups: tuple[tuple[str, str, slice], ...]
    box_groups: tuple[tuple[str, slice], ...]

    @property
    def n_z(self) -> int:
        """Number of LP variables (deviations plus auxiliaries)."""
        return self.lo.shape[0]


@dataclass(frozen=True, slots=True, eq=False, weakref_slot=True)
class JointSet:
    """Joint uncertainty set of several channels over the stacked deviation vector.

    ``x = [x_ch0; x_ch1; ...]`` [p.u.] lies in the set when every block lies in its
    channel's :class:`BudgetSet` and ``A x <= b`` — with auxiliaries, when some ``w`` with
    ``0 <= w <= aux_upper`` gives ``A [x; w] <= b`` (a coupling such as
    :class:`~worstcase.couplings.MoveTogether` then needs O(channels) rows per period instead
    of one per pair). Equality is identity (``eq=False``): the arrays ``A``, ``b`` have no
    single truth value.

    Parameters
    ----------
    channels : tuple of BudgetSet
        At least one channel; all on the same :class:`PeriodGrid`, names unique.
    A : numpy.ndarray or None
        Coupling matrix, shape ``(m, n_channels * n_periods + n_aux)`` [p.u. coefficients].
    b : numpy.ndarray or None
        Right-hand side, shape ``(m,)``; given together with ``A``.
    aux_upper : numpy.ndarray or None
        Upper bounds [p.u.] of the ``n_aux`` nonnegative auxiliaries ``w`` (finite, ≥ 0);
        ``None``: no auxiliaries. Only with ``A``.

    Raises
    ------
    SetDefinitionError
        On mismatched grids, duplicate names, or shapes of ``A``/``b``.
    """

    channels: tuple[BudgetSet, ...]
    A: np.ndarray | None = None
    b: np.ndarray | None = None
    aux_upper: np.ndarray | None = None
    _derived: dict = field(init=False, repr=False, compare=False, default_factory=dict)  # as BudgetSet's

    def __post_init__(self) -> None:
        owner = "JointSet"
        channels = self.channels
        if isinstance(channels, BudgetSet):
            channels = (channels,)
        if isinstance(channels, (str, bytes)) or not hasattr(channels, "__iter__"):
            raise SetDefinitionError(f"{owner}: channels={channels!r} must be a tuple of BudgetSet")
        channels = tuple(channels)
        if not channels:
            raise SetDefinitionError(f"{owner}: channels={channels!r} must not be empty")
        for i, ch in enumerate(channels):
            if not isinstance(ch, BudgetSet):
                raise SetDefinitionError(f"{owner}: channels[{i}]={ch!r} is not a BudgetSet")
        names = [ch.name for ch in channels]
        for i, nm in enumerate(names):
            if nm in names[:i]:
                raise SetDefinitionError(f"{owner}: channels[{i}].name={nm!r} is a duplicate")
        grid0 = channels[0].grid
        for i, ch in enumerate(channels[1:], start=1):
            if ch.grid != grid0:
                raise SetDefinitionError(
                    f"{owner}: channels[{i}].grid={ch.grid!r} differs from "
                    f"channels[0].grid={grid0!r}"
                )
        object.__setattr__(self, "channels", channels)
        if (self.A is None) != (self.b is None):
            raise SetDefinitionError(
                f"{owner}: A and b go together (A is None={self.A is None}, "
                f"b is None={self.b is None})"
            )
        if self.aux_upper is not None:
            upper = np.array(self.aux_upper, dtype=float)
            if self.A is None or upper.ndim != 1 or not np.all(np.isfinite(upper)) or np.any(upper < 0):
                raise SetDefinitionError(f"{owner}: aux_upper={self.aux_upper!r} must be a 1-D array of finite "
                                         f"numbers >= 0, given with A (A is None={self.A is None})")
            upper.setflags(write=False)
            object.__setattr__(self, "aux_upper", upper)
        if self.A is not None:
            n_x = len(channels) * grid0.n_periods
            n_aux = 0 if self.aux_upper is None else self.aux_upper.size
            A = np.array(self.A, dtype=float)
            if A.ndim != 2 or A.shape[1] != n_x + n_aux:
                raise SetDefinitionError(
                    f"{owner}: A.shape={A.shape}, expected (m, n_channels*n_periods + n_aux)=(m, {n_x + n_aux})"
                )
            # The family checks b and finiteness and keeps read-only copies (the set is frozen).
            coupling = LinearCoupling(A, cast(np.ndarray, self.b))
            object.__setattr__(self, "A", coupling.A)
            object.__setattr__(self, "b", coupling.b)

    # ------------------------------------------------------------------ shapes

    @property
    def grid(self) -> PeriodGrid:
        """The shared period grid."""
        return self.channels[0].grid

    @property
    def n_periods(self) -> int:
        """Periods per channel [-]."""
        return self.grid.n_periods

    @property
    def n_channels(self) -> int:
        """Number of channels [-]."""
        return len(self.channels)

    @property
    def size(self) -> int:
        """Length of the stacked deviation vector, ``n_channels * n_periods``."""
        return self.n_channels * self.n_periods

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names."""
        return tuple(ch.name for ch in self.channels)

    @property
    def n_aux(self) -> int:
        """Number of auxiliaries ``w`` of ``A [x; w] <= b`` [-]."""
        return 0 if self.aux_upper is None else self.aux_upper.size

    @property
    def families(self) -> tuple[ConstraintFamily, ...]:
        """The joint families: ``A x <= b`` as :class:`~worstcase.families.LinearCoupling`, if set."""
        return () if self.A is None else (LinearCoupling(self.A, cast(np.ndarray, self.b)),)

    def has_dynamics_limits(self) -> bool:
        """Whether any channel has a family beyond box and budget, or ``A x <= b`` is present."""
        return bool(self.families) or any(ch.has_dynamics_limits() for ch in self.channels)

    def stack(self, xs: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
        """Stack per-channel arrays (or check a stacked one) to shape ``(size,)``."""
        if isinstance(xs, np.ndarray) and xs.ndim == 1:
            if xs.shape != (self.size,):
                raise ValueError(f"JointSet: x.shape={xs.shape}, expected ({self.size},)")
            return xs.astype(float)
        parts = [np.asarray(p, dtype=float) for p in xs]
        if len(parts) != self.n_channels or any(p.shape != (self.n_periods,) for p in parts):
            raise ValueError(
                f"JointSet: per-channel shapes={[p.shape for p in parts]}, expected "
                f"{self.n_channels} arrays of shape ({self.n_periods},)"
            )
        return np.concatenate(parts)

    def split(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """Split a stacked vector into per-channel arrays."""
        x = self.stack(x)
        return tuple(np.array(p) for p in np.split(x, self.n_channels))

    def deviation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Stacked box bounds of the deviation [p.u.], each shape ``(size,)``, read-only."""
        d = self._derived
        if "deviation_bounds" not in d:
            bounds = [ch.deviation_bounds() for ch in self.channels]
            d["deviation_bounds"] = _read_only(np.concatenate([b[0] for b in bounds]),
                                               np.concatenate([b[1] for b in bounds]))
        return d["deviation_bounds"]

    def contains(self, x: Sequence[np.ndarray] | np.ndarray, tol: float = 1e-9) -> bool:
        """Numeric membership test of a stacked or per-channel deviation [p.u.].

        ``tol`` is the absolute slack on every inequality (see :meth:`BudgetSet.contains`).
        """
        parts = self.split(x)
        if not all(ch.contains(p, tol) for ch, p in zip(self.channels, parts)):
            return False
        x_all = np.concatenate(parts)
        if self.n_aux:
            return self._auxiliaries_exist(x_all, tol)
        return all(f.contains(self, x_all, tol) for f in self.families)

    def _auxiliaries_exist(self, x: np.ndarray, tol: float) -> bool:
        """Whether some ``0 <= w <= aux_upper`` gives ``A [x; w] <= b + tol`` (an LP, HiGHS via scipy)."""
        from scipy.optimize import linprog

        A, n_x = cast(np.ndarray, self.A), self.size
        res = linprog(np.zeros(self.n_aux), A[:, n_x:], cast(np.ndarray, self.b) - A[:, :n_x] @ x + tol,
                      bounds=np.column_stack([np.zeros(self.n_aux), cast(np.ndarray, self.aux_upper)]),
                      method="highs")
        return bool(res.status == 0)

    def scaled(self, k: float) -> JointSet:
        """Every channel scaled by ``k`` about its forecast (``b`` and ``aux_upper`` scale too)."""
        channels = tuple(ch.scaled(k) for ch in self.channels)
        coupling = [f.scaled(self, k) for f in self.families]
        return JointSet(channels, self.A, coupling[0].b if coupling else None,
                        None if self.aux_upper is None else k * self.aux_upper)

    def constraints(self, x: cp.Expression) -> list[tuple[str, cp.Constraint]]:
        """cvxpy constraints on a stacked deviation variable, labelled ``"<channel>: <group>"``."""
        n = self.n_periods
        out: list[tuple[str, cp.Constraint]] = []
        for i, ch in enumerate(self.channels):
            out += [(f"{ch.name}: {g}", c) for g, c in ch.constraints(x[i * n : (i + 1) * n])]
        if self.n_aux:
            w = cp.Variable(self.n_aux, nonneg=True)
            x = cp.hstack([x, w])
            out.append(("joint: auxiliaries", w <= cast(np.ndarray, self.aux_upper)))
        out += [(f"joint: {g}", c) for f in self.families for g, c in f.cvxpy(self, x)]
        return out

    def inequality_form(self) -> InequalityForm:
        """The set as ``G z <= h``, ``lo <= z <= hi`` (see :class:`InequalityForm`)."""
        n, n_ch = self.n_periods, self.n_channels
        n_x = n * n_ch
        # Auxiliaries follow the deviations, per channel and family in order.
        families = [ch.families for ch in self.channels]
        aux: list[tuple[int, int, int, int]] = []  # (channel, family index, first column, count)
        n_z = n_x
        for i, ch in enumerate(self.channels):
            for j, f in enumerate(families[i]):
                k = f.aux_count(ch)
                if k:
                    aux.append((i, j, n_z, k))
                    n_z += k
        n_z += self.n_aux  # the joint auxiliaries come last
        offset = {(i, j): (start, k) for i, j, start, k in aux}
        blocks: list[sp.csr_matrix] = []
        hs: list[np.ndarray] = []
        row_groups: list[tuple[str, str, slice]] = []
        row = 0

        def add(name: str, group: str, G: sp.spmatrix, h: np.ndarray) -> None:
            nonlocal row
            blocks.append(G.tocsr())
            hs.append(np.asarray(h, dtype=float))
            row_groups.append((name, group, slice(row, row + G.shape[0])))
            row += G.shape[0]

        for i, ch in enumerate(self.channels):
            for j, f in enumerate(families[i]):
                for group, Gx, Gs, h in f.rows(ch):
                    G = sp.lil_matrix((Gx.shape[0], n_z))
                    G[:, i * n : (i + 1) * n] = Gx
                    if Gs is not None:
                        start, k = offset[(i, j)]
                        G[:, start : start + k] = Gs
                    add(ch.name, group, G, h)
        for f in self.families:
            for group, Gx, _, h in f.rows(self):
                # Gx holds the deviations' columns, then the joint auxiliaries' (if any).
                gap = sp.csr_matrix((Gx.shape[0], n_z - n_x - self.n_aux))
                add("joint", group, sp.hstack([Gx[:, :n_x], gap, Gx[:, n_x:]]), h)
        G = sp.vstack(blocks, format="csr") if blocks else sp.csr_matrix((0, n_z))
        h = np.concatenate(hs) if hs else np.zeros(0)
        lo_x, hi_x = self.deviation_bounds()
        bounds = [families[i][j].aux_bounds(self.channels[i]) for i, j, _, _ in aux]
        lo = np.concatenate([lo_x] + [b[0] for b in bounds] + [np.zeros(self.n_aux)])
        hi = np.concatenate([hi_x] + [b[1] for b in bounds] + [np.zeros(0) if self.aux_upper is None
                                                                 else self.aux_upper])
        box_groups = tuple((ch.name, slice(i * n, (i + 1) * n)) for i, ch in enumerate(self.channels))
        return InequalityForm(G, h, lo, hi, n_x, tuple(row_groups), box_groups)

    # ------------------------------------------------------------------ feasibility

    def precheck(self) -> None:
        """Closed-form emptiness tests (no solver): box vs budget, box vs ramp.

        Raises
        ------
        InfeasibleSetError
            Naming both groups and the numbers that conflict.
        """
        for ch in self.channels:
            for f in ch.families:
                f.precheck(ch)

    def feasibility(self) -> None:
        """Check that the set is non-empty; name the conflicting groups if it is empty.

        First the closed-form :meth:`precheck`, which is exact for box + budget sets; with
        ramp, TV or coupling constraints then an elastic LP (cvxpy + Clarabel): every
        constraint group gets one nonnegative slack and the total slack is minimised. The
        set is empty when the optimal total slack exceeds 1e-9. A set found non-empty is
        remembered (sets are immutable), so repeated calls are free.

        Slack alone would name only the cheapest group to relax, not what it conflicts
        with, so the groups reported are found from the elastic LP's dual (its support is a
        Farkas certificate: an infeasible subsystem), then shrunk by a deletion filter (drop
        a group, keep it dropped if the rest is still infeasible) to an irreducible
        conflict. The filter costs one LP per candidate group and runs only when empty.

        Raises
        ------
        InfeasibleSetError
            If the set is empty.
        """
        if self in _FEASIBLE:
            return
        self.precheck()
        if not self.has_dynamics_limits():
            # Box + budget only: the precheck is exact (the sum of a box point takes every
            # value between sum(lo) and sum(hi)), so no LP is needed.
            _FEASIBLE[self] = True
            return
        form = self.inequality_form()
        labels = [(name, "box") for name, _ in form.box_groups] + [
            (name, group) for name, group, _ in form.row_groups
        ]
        total, slack, weight = _elastic_lp(form, set(labels))
        if total <= _SLACK_TOL:
            _FEASIBLE[self] = True
            return
        keep = [lab for lab in labels if weight[lab] > _DUAL_TOL or slack[lab] > _SLACK_TOL]
        for lab in list(keep):
            trial = [k for k in keep if k != lab]
            if trial and _elastic_lp(form, set(trial))[0] > _SLACK_TOL:
                keep = trial
        detail = ", ".join(
            f"slack[{c}: {g}]={slack[(c, g)]:.3g}" for c, g in labels if slack[(c, g)] > _SLACK_TOL
        )
        raise infeasible(keep, f"elastic LP total slack={total:.3g} ({detail})")


# Sets already proven non-empty. A JointSet is immutable (frozen, read-only arrays) and
# hashed by identity, so the answer can be reused; weak keys let the sets be collected.
_FEASIBLE: weakref.WeakKeyDictionary[JointSet, bool] = weakref.WeakKeyDictionary()


def _elastic_lp(
    form: InequalityForm, active: set[tuple[str, str]]
) -> tuple[float, dict[tuple[str, str], float], dict[tuple[str, str], float]]:
    """Minimise the total slack of the ``active`` groups (others dropped).

    Returns
    -------
    total : float
        Optimal total slack (0 when the active subsystem is feasible).
    slack, weight : dict
        Per-group slack and dual weight (sum of the groups' multipliers, in [0, 1]).
    """
    z = cp.Variable(form.n_z)
    entries: list[tuple[tuple[str, str], cp.Variable, list[cp.Constraint]]] = []
    cons: list[cp.Constraint] = []
    for name, cols in form.box_groups:
        if (name, "box") in active:
            # One scalar slack per group; a channel's lower and upper box share it.
            sig = cp.Variable(nonneg=True)
            pair = [z[cols] >= form.lo[cols] - sig, z[cols] <= form.hi[cols] + sig]
            entries.append(((name, "box"), sig, pair))
    for name, group, rows in form.row_groups:
        if (name, group) in active:
            sig = cp.Variable(nonneg=True)
            entries.append(((name, group), sig, [form.G[rows] @ z <= form.h[rows] + sig]))
    for _, _, group_cons in entries:
        cons += group_cons
    if form.n_z > form.n_x:
        # TV auxiliaries are magnitudes, joint ones nonnegative: part of their definition, not a group.
        cons.append(z[form.n_x :] >= 0.0)
    prob = cp.Problem(cp.Minimize(cp.sum(cp.hstack([sig for _, sig, _ in entries]))), cons)
    # Tight tolerances: the 1e-9 slack threshold must sit well above the solver's noise.
    with warnings.catch_warnings():
        # At 1e-12 tolerances a near-degenerate box makes cvxpy warn that the solution "may be
        # inaccurate"; only the slack pattern is used, and the status is checked below.
        warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise RuntimeError(
            f"JointSet.feasibility: elastic LP solver={cp.CLARABEL!r} status={prob.status!r}"
        )
    slack = {lab: max(float(sig.value), 0.0) for lab, sig, _ in entries}
    weight = {
        lab: float(sum(np.sum(np.abs(c.dual_value)) for c in group_cons))
        for lab, _, group_cons in entries
    }
    for lab in set(active) - set(slack):
        slack[lab], weight[lab] = 0.0, 0.0
    return float(prob.value), slack, weight
