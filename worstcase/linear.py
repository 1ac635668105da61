"""Linear worst case over a joint uncertainty set, with a certified upper bound.

For a linear loop, the output at a fixed time is ``y = c . x`` with ``c`` the impulse
response sampled per period [output unit / p.u.] and ``x`` the stacked disturbance deviation
[p.u.]. The worst disturbance maximises ``c . x`` over a :class:`~worstcase.sets.JointSet`.

Three tools, from cheap to exact:

* :func:`upper_bound_box`: box-only relaxation, a valid bound for pruning candidate times;
* :func:`maximize_closed_form`: exact sorted-coefficient (fractional-knapsack) solution when
  every channel has only box and budget constraints;
* :func:`maximize_lp` / :class:`LinearMaximizer`: an LP for any set (cvxpy + Clarabel, or HiGHS
  through highspy, the dual simplex warm-started from the last basis when only the objective
  changes), with the bound certified by weak duality from the solver's multipliers,
  independently of the solver's own accuracy.

The certificate: for any ``y >= 0`` and every ``z`` with ``G z <= h``, ``lo <= z <= hi``,

.. math::  c^T z = y^T G z + r^T z \\le h^T y + \\sum_i \\max(r_i lo_i, r_i hi_i),
           \\quad r = c - G^T y,

then widened by a floating-point error bound so that the computed number is an upper bound.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from worstcase.sets import JOINT_GROUP, InequalityForm, InfeasibleSetError, JointSet

__all__ = [
    "HIGHS_OPTIONS",
    "HIGHS_THREADS",
    "LP_SOLVERS",
    "SOLVER_OPTIONS",
    "box_budget_max",
    "LinearMaximizer",
    "LinearWorstCase",
    "SolverError",
    "maximize_closed_form",
    "maximize_lp",
    "upper_bound_box",
]

_EPS = float(np.finfo(float).eps)
# Clarabel settings for the worst-case LP. Defaults stop at 1e-8; 1e-10 costs about one more
# interior-point iteration (~5 %, measured on the 2 x 190-period paper grid) and shrinks the
# gap between the attained value and the certified bound by two decades.
SOLVER_OPTIONS: dict[str, float] = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


LP_SOLVERS = ("CLARABEL", "HIGHS")
"""LP backends of :class:`LinearMaximizer`. Clarabel (interior point, through cvxpy) is the
default; HiGHS (dual simplex, through highspy, installed with cvxpy) re-solves from the last
optimal basis when only the objective changes: 8× faster per LP than Clarabel on 50 channels ×
190 periods with a per-period budget across channels (38 ms vs 310 ms, measured)."""


HIGHS_OPTIONS: dict[str, float] = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
"""HiGHS settings for the worst-case LP. Its defaults (1e-7) are absolute: on rows of order
0.01 with boxes of ±0.01 p.u. the returned vertex and multipliers were 1e-5 relative from
optimal, so every dual bound exceeded a 1e-6 gap and nearly every row needed its own LP
(3 185 of 3 800 on 2 channels × 190 periods with a per-period budget)."""


HIGHS_THREADS = 1
"""Threads of every HiGHS instance of this package (LPs and the MILP certificate). HiGHS starts one
task scheduler per process with the first instance's count and refuses to run (status "Not Set")
an instance that asks another, so all must ask the same; one thread also keeps results the same
bits on any machine, as BLAS is pinned (:mod:`campaigns.threads`)."""

HIGHS_DEFAULT_TOLERANCE = 1e-7
"""HiGHS's own default feasibility tolerances, the fallback when the tight ones stall."""


class SolverError(RuntimeError):
    """The LP solver did not return an optimal solution (message names solver and status)."""


@dataclass(frozen=True, slots=True, eq=False)
class LinearWorstCase:
    """Worst case of ``c . x`` over a joint set.

    Equality is identity (``eq=False``): the fields hold numpy arrays.

    Attributes
    ----------
    value : float
        ``c . x`` at the returned point [output unit].
    x : tuple of numpy.ndarray
        Worst deviation ``P - P_f`` per channel [p.u.], each shape ``(n_periods,)``.
    bound : float
        Certified upper bound on ``max c . x`` over the set [output unit]; ``bound >= value``
        up to the solver's feasibility tolerance on ``x``.
    status : str
        Solver status (``"optimal"``, ``"optimal_inaccurate"``).
    solver : str
        ``"CLARABEL"`` or ``"closed_form"``.
    solve_time : float
        Wall time of the solve [s].
    method : str
        ``"lp"`` or ``"closed_form"``.
    dual : numpy.ndarray or None
        LP multipliers of ``G z <= h`` (``None`` for the closed form): any y ≥ 0 bounds
        every other objective by weak duality, which prunes candidate peak times.
    """

    value: float
    x: tuple[np.ndarray, ...]
    bound: float
    status: str
    solver: str
    solve_time: float
    method: str
    dual: np.ndarray | None = None

    @property
    def gap(self) -> float:
        """``bound - value`` [output unit]; how far the value may be from the true maximum."""
        return self.bound - self.value

    @property
    def stacked(self) -> np.ndarray:
        """The worst deviation as one stacked vector [p.u.]."""
        return np.concatenate(self.x)


# --------------------------------------------------------------------------- helpers


def _coefficients(joint: JointSet, c: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    """Stacked coefficient vector of length ``joint.size`` from stacked or per-channel input."""
    try:
        arr = np.asarray(c, dtype=float)
    except (TypeError, ValueError) as exc:
        # Ragged per-channel lists end up here.
        raise ValueError(
            f"c={c!r} must be a stacked array of shape ({joint.size},) or per-channel arrays "
            f"of shape ({joint.n_channels}, {joint.n_periods})"
        ) from exc
    if arr.shape == (joint.n_channels, joint.n_periods):
        arr = arr.reshape(-1)
    if arr.shape != (joint.size,):
        raise ValueError(
            f"c has shape={arr.shape}, expected stacked ({joint.size},) or per-channel "
            f"({joint.n_channels}, {joint.n_periods})"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"c has non-finite entries at indices={np.flatnonzero(~np.isfinite(arr)).tolist()}")
    return arr


def _box_term(r: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``max(r lo, r hi)`` per entry: the exact maximum of ``r_i z_i`` over the box."""
    return np.maximum(r * lo, r * hi)


def _rounding_margin(terms: np.ndarray) -> float:
    """Upper bound on the rounding error of summing ``terms`` (each already rounded once).

    Standard recursive-summation error bound ``(n + 1) eps sum |t_i|``; doubled for the
    one rounding in each term.
    """
    n = terms.size
    return 2.0 * (n + 1) * _EPS * math.fsum(np.abs(terms).tolist())


def _certificate_parts(form: InequalityForm) -> tuple:
    """Gᵀ, |G|ᵀ and the most nonzeros of a column of G: what every certificate of one LP needs."""
    # Each entry of Gᵀy is a dot product of at most k + 1 terms.
    k = int(np.max(np.diff(form.G.tocsc().indptr))) if form.G.shape[0] else 0
    return form.G.T, abs(form.G).T, k


def _certified_bound(
    form: InequalityForm, cz: np.ndarray, y: np.ndarray, parts: tuple | None = None
) -> float:
    """Weak-duality bound ``h^T y + sum max(r lo, r hi)`` with ``r = c - G^T y``, widened
    by a floating-point error bound so that the returned float is >= the exact value.
    ``parts``: :func:`_certificate_parts` of ``form``, when many bounds share it."""
    y = np.maximum(y, 0.0)  # any y >= 0 is a valid multiplier; solver noise can be < 0
    g_t, abs_g_t, k = _certificate_parts(form) if parts is None else parts
    r = cz - g_t @ y
    # Error of the computed residual: each entry is a dot product of at most k + 1 terms.
    r_err = (k + 2) * _EPS * (np.abs(cz) + abs_g_t @ y)
    terms = np.concatenate([form.h * y, _box_term(r, form.lo, form.hi)])
    widen = r_err * np.maximum(np.abs(form.lo), np.abs(form.hi))
    return math.fsum(terms.tolist()) + _rounding_margin(terms) + math.fsum(widen.tolist()) * (
        1.0 + 4.0 * _EPS * widen.size
    )


def _require_finite_box(form: InequalityForm, joint: JointSet) -> None:
    # BudgetSet rejects non-finite bounds, so this only guards against future changes to
    # the set classes: without a finite box the dual bound is not finite.
    if not (np.all(np.isfinite(form.lo)) and np.all(np.isfinite(form.hi))):
        raise ValueError(
            f"certification needs finite box bounds on every variable (channels={joint.names!r})"
        )


# --------------------------------------------------------------------------- LP


class LinearMaximizer:
    """Maximise ``c . x`` over a fixed joint set for many ``c`` (LP built once).

    The LP ``max c . x  s.t.  G z <= h,  lo <= z <= hi`` is built once with ``c`` as a
    ``cvxpy.Parameter``, so later solves skip most of cvxpy's canonicalisation: the intended
    use is one solve per candidate peak time.

    Parameters
    ----------
    joint : JointSet
        The uncertainty set (any mix of box, budget, ramp, TV and ``A x <= b``).
    solver : str
        ``"CLARABEL"`` (default) or ``"HIGHS"`` (see :data:`LP_SOLVERS`); with HiGHS the model
        is passed once and each solve changes only the objective.

    Examples
    --------
    >>> lm = LinearMaximizer(joint)                            # doctest: +SKIP
    >>> worst = [lm.solve(c_t) for c_t in impulse_rows]       # doctest: +SKIP
    """

    __slots__ = ("_c", "_cert", "_free", "_highs", "_ineq", "_problem", "_z", "form", "joint", "solver")

    def __init__(self, joint: JointSet, solver: str = "CLARABEL") -> None:
        if not isinstance(joint, JointSet):
            raise TypeError(f"LinearMaximizer: joint={joint!r} must be a JointSet")
        if solver not in LP_SOLVERS:
            raise ValueError(f"LinearMaximizer: solver={solver!r} must be one of {list(LP_SOLVERS)}")
        self.joint = joint
        self.solver = solver
        self.form = joint.inequality_form()
        _require_finite_box(self.form, joint)
        f = self.form
        self._cert = _certificate_parts(f)
        self._highs = _HighsModel(f) if solver == "HIGHS" else None
        if self._highs is not None:
            self._c = self._z = self._ineq = self._problem = None
            self._free = np.zeros(0, dtype=np.int64)
            return
        # Presolve: variables with lo == hi (a degenerate box, a zero ramp or TV) are
        # constants. Interior-point methods stall on boxes without interior, so they are
        # substituted; G's rows (and so the dual vector) are unchanged.
        free = f.hi > f.lo
        self._free = np.flatnonzero(free)
        n_free_x = int(np.count_nonzero(free[: f.n_x]))
        self._c = cp.Parameter(n_free_x) if n_free_x else None
        self._z = cp.Variable(self._free.size) if self._free.size else None
        self._ineq = None
        self._problem = None
        if self._z is None:
            return
        cons: list[cp.Constraint] = []
        if f.G.shape[0]:
            G_free = f.G[:, self._free]
            h_free = f.h - f.G[:, ~free] @ f.lo[~free]
            # The whole G z <= h block is one constraint: one dual vector, in G's row order.
            self._ineq = G_free @ self._z <= h_free
            cons.append(self._ineq)
        cons += [self._z >= f.lo[self._free], self._z <= f.hi[self._free]]
        objective = cp.Maximize(self._c @ self._z[:n_free_x] if self._c is not None else 0.0)
        self._problem = cp.Problem(objective, cons)

    def solve(self, c: Sequence[np.ndarray] | np.ndarray) -> LinearWorstCase:
        """Maximise ``c . x`` over the set.

        Parameters
        ----------
        c : array_like
            Stacked coefficients, shape ``(n_channels * n_periods,)``, or per channel,
            shape ``(n_channels, n_periods)`` [output unit / p.u.].

        Returns
        -------
        LinearWorstCase
            ``method="lp"``, ``solver`` as chosen at construction.

        Raises
        ------
        InfeasibleSetError
            If the set is empty (groups named by :meth:`JointSet.feasibility`).
        SolverError
            On any other non-optimal solver status.
        """
        cvec = _coefficients(self.joint, c)
        f = self.form
        start = time.perf_counter()
        z = f.lo.copy()  # fixed variables stay at lo == hi
        if self._highs is not None:
            z, y, status = self._highs.solve(cvec, self.joint)
        elif self._problem is None:
            # Every variable is fixed: the set is one point, if G z <= h holds there.
            if f.G.shape[0] and np.any(f.G @ z > f.h + 1e-9):
                self.joint.feasibility()  # raises InfeasibleSetError naming the groups
            status = cp.OPTIMAL
            y = np.zeros(f.G.shape[0])
        else:
            if self._c is not None:
                self._c.value = cvec[self._free[self._free < f.n_x]]
            status = self._run(SOLVER_OPTIONS)
            if status == cp.OPTIMAL_INACCURATE:
                # Tight tolerances can stall on near-degenerate boxes (width ~1e-9); Clarabel's
                # defaults then usually converge. Rare, so the second solve is cheap.
                status = self._run({})
            if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
                self.joint.feasibility()  # raises InfeasibleSetError naming the groups
                raise SolverError(
                    f"solver={cp.CLARABEL!r} status={status!r}, but the elastic LP finds the "
                    f"set feasible (numerically borderline set)"
                )
            # optimal_inaccurate is kept: the bound below is certified whatever the accuracy.
            if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                raise SolverError(f"solver={cp.CLARABEL!r} status={status!r}")
            z[self._free] = np.asarray(self._z.value, dtype=float)
            y = np.zeros(0) if self._ineq is None else np.asarray(self._ineq.dual_value, dtype=float)
            y = np.maximum(np.atleast_1d(y), 0.0)  # any y >= 0 is valid; noise can be < 0
        elapsed = time.perf_counter() - start
        # Clipping to the box only removes solver infeasibility (interior-point iterates sit
        # ~1e-9 outside active bounds); it never moves a point that satisfied the box.
        x = np.clip(z[: f.n_x], f.lo[: f.n_x], f.hi[: f.n_x])
        cz = np.concatenate([cvec, np.zeros(f.n_z - f.n_x)])
        # Both are valid bounds; the box one wins when c is ~0 and the solver's multipliers
        # are pure noise (interior-point duals never vanish exactly).
        bound = min(_certified_bound(f, cz, y, self._cert), upper_bound_box(self.joint, cvec))
        return LinearWorstCase(
            value=float(cvec @ x),
            x=self.joint.split(x),
            bound=bound,
            status=str(status),
            solver=self.solver,
            solve_time=elapsed,
            method="lp",
            dual=y,
        )

    def _run(self, options: dict[str, float]) -> str:
        """Solve once with the given Clarabel options; return the cvxpy status."""
        try:
            with warnings.catch_warnings():
                # cvxpy warns on optimal_inaccurate; the status is returned and reported in
                # the result, and the bound is certified independently of the accuracy.
                warnings.filterwarnings(
                    "ignore", message="Solution may be inaccurate", category=UserWarning
                )
                self._problem.solve(solver=cp.CLARABEL, **options)
        except cp.error.SolverError as exc:
            raise SolverError(f"solver={cp.CLARABEL!r} failed: {exc}") from exc
        return str(self._problem.status)


class _HighsModel:
    """The LP ``max c·x, G z ≤ h, lo ≤ z ≤ hi`` held in one highspy model: a new objective keeps
    the last optimal basis primal feasible, so the simplex restarts from it."""

    __slots__ = ("_cols", "_h", "_n_z")

    def __init__(self, f: InequalityForm) -> None:
        import highspy

        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("threads", HIGHS_THREADS)
        for key, value in HIGHS_OPTIONS.items():
            h.setOptionValue(key, value)
        lp = highspy.HighsLp()
        G = f.G.tocsc()
        lp.num_col_, lp.num_row_ = f.n_z, G.shape[0]
        lp.col_cost_ = np.zeros(f.n_z)
        lp.col_lower_, lp.col_upper_ = f.lo, f.hi
        lp.row_lower_ = np.full(G.shape[0], -highspy.kHighsInf)
        lp.row_upper_ = f.h
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = G.indptr, G.indices, G.data
        lp.sense_ = highspy.ObjSense.kMaximize
        h.passModel(lp)
        self._h, self._n_z = h, f.n_z
        self._cols = np.arange(f.n_x, dtype=np.int32)

    @staticmethod
    def _retry(h, highspy):
        h.clearSolver()
        h.run()
        status = h.getModelStatus()
        if status == highspy.HighsModelStatus.kOptimal:
            return status
        for key in HIGHS_OPTIONS:
            h.setOptionValue(key, HIGHS_DEFAULT_TOLERANCE)
        h.clearSolver()
        h.run()
        for key, value in HIGHS_OPTIONS.items():
            h.setOptionValue(key, value)
        return h.getModelStatus()

    def solve(self, cvec: np.ndarray, joint: JointSet) -> tuple[np.ndarray, np.ndarray, str]:
        """Optimal z, the multipliers y ≥ 0 of G z ≤ h, and the status (``"optimal"``)."""
        import highspy

        h = self._h
        h.changeColsCost(self._cols.size, self._cols, cvec)
        h.run()
        status = h.getModelStatus()
        if status not in (highspy.HighsModelStatus.kOptimal, highspy.HighsModelStatus.kInfeasible):
            # The tight tolerances can stall from a warm basis (status "unknown"): solve this
            # objective again from scratch, then with HiGHS's defaults. The bound is certified
            # from the multipliers whatever the accuracy, so a looser solve only widens it.
            status = self._retry(h, highspy)
        if status == highspy.HighsModelStatus.kInfeasible:
            joint.feasibility()  # raises InfeasibleSetError naming the groups
            raise SolverError("solver='HIGHS' status='infeasible', but the elastic LP finds the set "
                              "feasible (numerically borderline set)")
        if status != highspy.HighsModelStatus.kOptimal:
            raise SolverError(f"solver='HIGHS' status={h.modelStatusToString(status)!r}")
        sol = h.getSolution()
        # Maximisation: HiGHS's row duals of the ≤ rows are the nonnegative multipliers y.
        return np.asarray(sol.col_value, dtype=float), np.maximum(np.asarray(sol.row_dual, dtype=float), 0.0), \
            cp.OPTIMAL


def maximize_lp(joint: JointSet, c: Sequence[np.ndarray] | np.ndarray) -> LinearWorstCase:
    """Maximise ``c . x`` over ``joint`` by LP; one-shot wrapper of :class:`LinearMaximizer`.

    Parameters
    ----------
    joint : JointSet
        The uncertainty set.
    c : array_like
        Stacked ``(n_channels * n_periods,)`` or per-channel ``(n_channels, n_periods)``
        coefficients [output unit / p.u.].

    Returns
    -------
    LinearWorstCase
    """
    return LinearMaximizer(joint).solve(c)


# --------------------------------------------------------------------------- closed form


def box_budget_max(
    c: np.ndarray, lo: np.ndarray, hi: np.ndarray, L: float, U: float, name: str = "channel"
) -> tuple[np.ndarray, float, float]:
    """Maximise ``c . x`` s.t. ``lo <= x <= hi``, ``L <= sum x <= U`` (fractional knapsack).

    Start at the best box vertex; if the sum leaves ``[L, U]``, move coordinates back in
    the order of the least objective loss per unit, the last one fractionally.

    Returns
    -------
    x : numpy.ndarray
        A maximiser.
    mu_lower, mu_upper : float
        KKT multipliers of ``sum x >= L`` and ``sum x <= U`` (at most one is nonzero).
    """
    # Zero coefficients start at hi: free to move down at no cost if the sum is too large,
    # and already maximal if it is too small.
    x = np.where(c >= 0.0, hi, lo)
    total = math.fsum(x.tolist())
    if total > U:
        room, cost, direction, need = x - lo, c, -1.0, total - U
    elif total < L:
        room, cost, direction, need = hi - x, -c, 1.0, L - total
    else:
        return x, 0.0, 0.0
    order = np.argsort(cost, kind="stable")
    order = order[room[order] > 0.0]
    cum = np.cumsum(room[order])
    if cum.size == 0 or need > cum[-1] * (1.0 + 1e-12):
        group = "budget_upper" if direction < 0 else "budget_lower"
        raise InfeasibleSetError(
            f"infeasible set: {name}: box vs {group}: need={need!r} > room={float(cum[-1]) if cum.size else 0.0!r}",
            groups=(f"{name}: box", f"{name}: {group}"),
        )
    k = min(int(np.searchsorted(cum, need, side="left")), cum.size - 1)
    full = order[:k]
    x[full] = lo[full] if direction < 0 else hi[full]
    moved = cum[k - 1] if k > 0 else 0.0
    j = order[k]
    x[j] = x[j] + direction * (need - moved)
    mu = float(cost[j])
    return (x, 0.0, mu) if direction < 0 else (x, mu, 0.0)


def maximize_closed_form(joint: JointSet, c: Sequence[np.ndarray] | np.ndarray) -> LinearWorstCase:
    """Exact maximum of ``c . x`` when every channel has only box and budget constraints.

    The channels are then independent; each is a fractional knapsack (see
    :func:`box_budget_max`), solved in ``O(n log n)``. The bound is built from the KKT
    multiplier of the budget by the same weak-duality formula as the LP, so it equals the
    value up to rounding and is then widened by a floating-point error bound.

    Parameters
    ----------
    joint : JointSet
        Box + budget channels only, no ``A x <= b``.
    c : array_like
        Stacked or per-channel coefficients [output unit / p.u.].

    Returns
    -------
    LinearWorstCase
        ``method="closed_form"``, ``solver="closed_form"``, ``status="optimal"``.

    Raises
    ------
    ValueError
        If a channel has a ramp or TV limit, or the set has ``A x <= b`` (naming the group).
    InfeasibleSetError
        If box and budget conflict.
    """
    if joint.A is not None:
        raise ValueError(
            f"maximize_closed_form: joint: {JOINT_GROUP} (A.shape={joint.A.shape}) is set; "
            "closed form handles box and budget only, use maximize_lp"
        )
    for ch in joint.channels:
        for family in ch.families:
            if not family.closed_form:
                raise ValueError(
                    # Built-ins are named by their BudgetSet field (ramp=0.1), extras by themselves.
                    f"maximize_closed_form: {ch.name}: {family.group}={getattr(ch, family.group, family)!r} is set; "
                    "closed form handles box and budget only, use maximize_lp"
                )
    cvec = _coefficients(joint, c)
    start = time.perf_counter()
    joint.precheck()  # exact emptiness test for box + budget, names the groups
    n = joint.n_periods
    xs: list[np.ndarray] = []
    terms: list[np.ndarray] = []
    widen: list[np.ndarray] = []
    for i, ch in enumerate(joint.channels):
        ci = cvec[i * n : (i + 1) * n]
        lo, hi = ch.deviation_bounds()
        L, U = ch.deviation_sum_bounds()
        x, mu_l, mu_u = box_budget_max(ci, lo, hi, L, U, ch.name)
        xs.append(x)
        # Weak duality with multipliers mu_l (sum x >= L) and mu_u (sum x <= U):
        # c.x <= mu_u U - mu_l L + sum max(r lo, r hi),  r = c - mu_u + mu_l.
        r = ci - mu_u + mu_l
        dual = [mu_u * U] if mu_u > 0 else []
        dual += [-mu_l * L] if mu_l > 0 else []
        terms.append(np.concatenate([np.array(dual, dtype=float), _box_term(r, lo, hi)]))
        # r = c - mu_u + mu_l is two roundings per entry, each <= eps (|c| + mu_u + mu_l).
        widen.append(2.0 * _EPS * (np.abs(ci) + mu_u + mu_l) * np.maximum(np.abs(lo), np.abs(hi)))
    all_terms = np.concatenate(terms)
    bound = (
        math.fsum(all_terms.tolist())
        + _rounding_margin(all_terms)
        + math.fsum(np.concatenate(widen).tolist())
    )
    x_all = np.concatenate(xs)
    elapsed = time.perf_counter() - start
    return LinearWorstCase(
        value=math.fsum((cvec * x_all).tolist()),
        x=tuple(xs),
        bound=bound,
        status="optimal",
        solver="closed_form",
        solve_time=elapsed,
        method="closed_form",
    )


def upper_bound_box(joint: JointSet, c: Sequence[np.ndarray] | np.ndarray) -> float:
    """Cheap valid upper bound on ``max c . x``: the box-only relaxation.

    ``sum_i max(c_i lo_i, c_i hi_i)`` [output unit], widened by a rounding margin. Dropping
    every constraint but the box can only raise the maximum, so this bounds the LP value
    and prunes candidate peak times whose bound is below the best value found.

    Parameters
    ----------
    joint : JointSet
        The uncertainty set (only its box is used).
    c : array_like
        Stacked or per-channel coefficients [output unit / p.u.].

    Returns
    -------
    float
    """
    cvec = _coefficients(joint, c)
    lo, hi = joint.deviation_bounds()
    terms = _box_term(cvec, lo, hi)
    return math.fsum(terms.tolist()) + _rounding_margin(terms)
