"""Exact worst case of peak-type objectives of a linear loop over a polyhedral set.

Every objective here is the maximum over a family of linear functionals of the deviation
x ("rows": the output at each sample, with either sign; its first difference for RoCoF).
The worst case is max over rows r of max_{x ∈ U} r·x, found by

* ``closed_form`` — box + budget sets: the fractional-knapsack maximum of every row at
  once (vectorised), exact; or
* ``lp`` — any set: one LP (cvxpy + Clarabel) per candidate row, in the order of a cheap
  upper bound. Each solved LP's dual multipliers y bound *every* row at once by weak
  duality, h·y + Σ max(r_i lo_i, r_i hi_i) with r = row − Gᵀy, and neighbouring samples
  have nearly equal rows, so a few LPs certify all others. The search stops when no
  unsolved row's bound exceeds the best value; the largest remaining bound is the
  certificate.

The returned trajectory is always re-simulated through :func:`controllers.simulate` and
must reproduce the value to 1e-6 relative.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from controllers import ClosedLoop, PiecewiseConstant, simulate

from .linear import LinearMaximizer, maximize_closed_form
from .response import PulseResponse, pulse_response, to_inputs
from .sets import JointSet

__all__ = ["WorstCase", "VerificationError", "worst_peak", "worst_nadir", "worst_rocof",
           "worst_functional", "maximize_rows", "RowMaximum", "OBJECTIVES", "GAP_RTOL", "LP_BUDGET"]

OBJECTIVES = ("peak", "nadir", "rocof")
_VERIFY_RTOL = 1e-6


class VerificationError(RuntimeError):
    """Re-simulating the returned trajectory did not reproduce the computed value."""


@dataclass(frozen=True, slots=True, eq=False)
class RowMaximum:
    """Best row of a family of linear functionals over a set."""

    row: int
    value: float
    bound: float
    x: np.ndarray
    method: str
    status: str
    n_solved: int
    solve_time: float


@dataclass(frozen=True, slots=True, eq=False)
class WorstCase:
    """Certified worst case of one objective.

    Attributes
    ----------
    objective : str
        ``"peak"`` (max |y|), ``"nadir"`` (min y), ``"rocof"`` (max |dy/dt|) or ``"functional"``.
    value : float
        Worst value [output unit; per second for RoCoF]; for the nadir the (negative) minimum.
    t_peak : float
        Time [s] at which it occurs.
    bound : float
        Certified bound on the objective over the whole set (≥ value; ≤ value for a nadir).
    x : tuple of numpy.ndarray
        Worst per-period deviations per channel [p.u.].
    inputs : dict[str, PiecewiseConstant]
        The worst trajectories as loop inputs.
    simulated : float
        The objective re-computed by simulating ``inputs`` through the loop.
    method, status, solver : str
        ``closed_form`` or ``lp``; solver status; ``closed_form`` or ``CLARABEL``.
    n_solved : int
        Number of rows solved exactly (LPs, or 1 for the closed form).
    solve_time : float
        Wall time of the whole worst-case search [s].
    """

    objective: str
    value: float
    t_peak: float
    bound: float
    x: tuple[np.ndarray, ...]
    inputs: dict[str, PiecewiseConstant]
    simulated: float
    method: str
    status: str
    solver: str
    n_solved: int
    solve_time: float


LP_BUDGET = 40
"""Default cap on LPs per search (one LP takes 5-20 ms at 2×190 periods). When it is reached the search stops with the best value found
(attained and re-simulated) and the largest open bound as certificate, status ``gap_limited``:
the gap is reported, never hidden."""

GAP_RTOL = 1e-4
"""Default optimality gap of the LP search: rows whose bound is within this relative
distance of the best value are not solved, and the certificate then exceeds the value by at
most this much. Total-variation sets have thousands of sample times whose worst values tie
to 1e-5, so a tighter gap costs one LP per tie; the box and budget paths are exact anyway."""


def _channel_closed_form(ch, c: np.ndarray) -> np.ndarray:
    """Exact max of every row c over one box + budget channel (vectorised fractional knapsack)."""
    lo, hi = ch.deviation_bounds()
    low_sum, high_sum = ch.deviation_sum_bounds()
    x = np.where(c >= 0.0, hi, lo)
    value = np.sum(c * x, axis=1)
    s = np.sum(x, axis=1)
    # A budget equal to the box sums exceeds it by round-off (3.6e-15 seen): not a binding budget.
    slack = 1e-12 * (1.0 + float(np.sum(np.abs(lo)) + np.sum(np.abs(hi))))
    for need, room, cost in ((s - high_sum, x - lo, c), (low_sum - s, hi - x, -c)):
        active = need > slack
        if not active.any():
            continue
        order = np.argsort(cost[active], axis=1, kind="stable")
        r = np.take_along_axis(room[active], order, axis=1)
        k = np.take_along_axis(cost[active], order, axis=1)
        before = np.cumsum(r, axis=1) - r
        fill = np.clip(need[active][:, None] - before, 0.0, r)
        value[active] -= np.sum(k * fill, axis=1)
    return value


def _channel_upper_bound(ch, c: np.ndarray) -> np.ndarray:
    """Valid upper bound of every row over one channel: the tightest of three relaxations.

    Box only: Σ max(c·lo, c·hi). With x = Σ increments d_s (x before t0 is 0) and the
    reverse cumulative sum C̃_s = Σ_{t≥s} c_t, c·x = Σ_s d_s·C̃_s, so a ramp alone gives
    Σ_s max over d_s ∈ [−rτ − φ_s, rτ − φ_s] of d_s·C̃_s (φ: forecast increments), and a
    total-variation budget alone gives −Σ φ_s C̃_s + V·max_s |C̃_s|.
    """
    lo, hi = ch.deviation_bounds()
    bound = np.sum(np.maximum(c * lo, c * hi), axis=1)
    if not ch.has_dynamics_limits():
        return np.minimum(bound, _channel_closed_form(ch, c))
    tail = np.cumsum(c[:, ::-1], axis=1)[:, ::-1]
    phi = ch.forecast_increments
    if ch.ramp is not None:
        rs = ch.ramp_step
        bound = np.minimum(bound, np.sum(np.maximum(tail * (-rs - phi), tail * (rs - phi)), axis=1))
    if ch.total_variation is not None:
        bound = np.minimum(bound, -tail @ phi + ch.total_variation * np.max(np.abs(tail), axis=1))
    return bound


def maximize_rows(joint: JointSet, rows: np.ndarray, method: str = "auto", gap_rtol: float = GAP_RTOL,
                  lp_budget: int = LP_BUDGET) -> RowMaximum:
    """max over rows r of max_{x ∈ joint} r·x, exact and certified.

    Parameters
    ----------
    joint : JointSet
        The uncertainty set.
    rows : numpy.ndarray
        Shape (n_rows, joint.size).
    method : str
        ``"closed_form"`` (box + budget only), ``"lp"``, or ``"auto"`` (closed form when it applies).
    gap_rtol : float
        Relative optimality gap at which the LP search stops (the certificate is then within
        this of the value); the closed form is exact.
    lp_budget : int
        Most LPs one search may solve (then status ``gap_limited``, the gap in the bound).
    """
    if not (isinstance(lp_budget, int) and lp_budget >= 1):
        raise ValueError(f"maximize_rows: lp_budget={lp_budget!r} must be an integer >= 1")
    if not (0 <= gap_rtol < 1):
        raise ValueError(f"maximize_rows: gap_rtol={gap_rtol!r} must be in [0, 1)")
    start = time.perf_counter()
    joint.feasibility()
    closed_ok = not joint.has_dynamics_limits()
    if method == "auto":
        method = "closed_form" if closed_ok else "lp"
    if method not in ("closed_form", "lp"):
        raise ValueError(f"maximize_rows: method={method!r} must be 'auto', 'closed_form' or 'lp'")
    if method == "closed_form":
        if not closed_ok:
            raise ValueError("maximize_rows: method='closed_form' needs a box + budget set (no ramp, TV or A x <= b)")
        best, value = _closed_form_search(joint, rows)
        res = maximize_closed_form(joint, rows[best])
        return RowMaximum(best, res.value, max(res.bound, value), res.stacked, "closed_form",
                          res.status, 1, time.perf_counter() - start)
    return _lp_search(joint, rows, start, gap_rtol, lp_budget)


_CHUNK = 1024


def _closed_form_search(joint: JointSet, rows: np.ndarray) -> tuple[int, float]:
    """Exact best row by the closed form, visiting rows in decreasing box bound.

    The box bound is cheap (no sorting); a binding budget needs a sort per row, so rows are
    solved in chunks until the next chunk's box bound cannot beat the best exact value.
    """
    lo, hi = joint.deviation_bounds()
    ub = np.sum(np.maximum(rows * lo, rows * hi), axis=1)
    ub = ub + 1e-9 * (np.abs(ub) + 1.0)
    order = np.argsort(-ub, kind="stable")
    best, best_value = int(order[0]), -math.inf
    for j in range(0, order.size, _CHUNK):
        idx = order[j:j + _CHUNK]
        if ub[idx[0]] <= best_value:
            break
        values = sum(_channel_closed_form(ch, c) for ch, c in zip(joint.channels, _split_rows(joint, rows[idx])))
        k = int(np.argmax(values))
        if values[k] > best_value:
            best, best_value = int(idx[k]), float(values[k])
    return best, best_value


def _split_rows(joint: JointSet, rows: np.ndarray) -> list[np.ndarray]:
    n = joint.n_periods
    return [rows[:, i * n:(i + 1) * n] for i in range(joint.n_channels)]


_DUAL_UPDATE_ROWS = 4000


def _lp_search(joint: JointSet, rows: np.ndarray, start: float, gap_rtol: float,
               lp_budget: int = LP_BUDGET) -> RowMaximum:
    """Solve rows by LP in decreasing order of an upper bound until none can beat the best.

    Initial bounds are per-channel relaxations (:func:`_channel_upper_bound`; they drop only
    the coupling ``A x <= b``). After each LP its multipliers y bound every still-open row by
    weak duality (:func:`_dual_bounds`); neighbouring sample times have nearly equal rows, so
    a few LPs close the others. The largest bound left open, or the best solved certificate,
    is the global certificate.
    """
    lm = LinearMaximizer(joint)
    parts = _split_rows(joint, rows)
    ub = sum(_channel_upper_bound(ch, c) for ch, c in zip(joint.channels, parts))
    ub = ub + 1e-9 * (np.abs(ub) + 1.0)  # floating-point slack of the vectorised sums
    open_rows = np.ones(rows.shape[0], dtype=bool)
    solved = np.zeros(rows.shape[0], dtype=bool)
    best_value, best, certificate = -math.inf, None, -math.inf
    n_solved = 0
    statuses = set()
    while True:
        if best is not None:
            open_rows &= ub > best_value + gap_rtol * abs(best_value) + 1e-12
        if not open_rows.any() or n_solved >= lp_budget:
            break
        candidates = np.flatnonzero(open_rows)
        i = int(candidates[np.argmax(ub[candidates])])
        res = lm.solve(rows[i])
        n_solved += 1
        statuses.add(res.status)
        open_rows[i] = False
        solved[i] = True
        certificate = max(certificate, res.bound)
        if res.value > best_value:
            best_value, best = res.value, (i, res)
        if res.dual is not None and res.dual.size:
            # Only the highest open bounds decide the next LP and the certificate; updating
            # all rows would cost a full (rows × size) product per LP.
            rest = np.flatnonzero(open_rows)
            if rest.size > _DUAL_UPDATE_ROWS:
                rest = rest[np.argpartition(-ub[rest], _DUAL_UPDATE_ROWS)[:_DUAL_UPDATE_ROWS]]
            ub[rest] = np.minimum(ub[rest], _dual_bounds(lm.form, rows[rest], res.dual))
    # Rows closed by the gap test still count: their bounds may exceed the best value by the gap.
    unsolved = ub[~solved]
    certificate = max(certificate, float(unsolved.max()) if unsolved.size else best_value, best_value)
    left = ub[open_rows]
    i, res = best
    status = "optimal" if statuses == {"optimal"} else ",".join(sorted(statuses))
    if left.size:
        status = "gap_limited"
    return RowMaximum(i, best_value, certificate, res.stacked, "lp", status, n_solved,
                      time.perf_counter() - start)


def _dual_bounds(form, rows: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Weak-duality bound h·y + Σ max(r·lo, r·hi), r = row − Gᵀy, of every row (y clipped ≥ 0)."""
    y = np.maximum(y, 0.0)
    g = form.G.T @ y
    nx = form.n_x
    r = rows - g[None, :nx]
    lo, hi = form.lo, form.hi
    aux = -g[nx:]
    b = (float(form.h @ y) + float(np.sum(np.maximum(aux * lo[nx:], aux * hi[nx:])))
         + np.sum(np.maximum(r * lo[:nx], r * hi[:nx]), axis=1))
    return b + 1e-9 * (np.abs(b) + 1.0)  # floating-point slack of the sums above


def _verify(row_value: float, simulated: float, bound: float, what: str) -> None:
    """The trajectory must attain the computed value and stay within the certificate (1e-6)."""
    tol = _VERIFY_RTOL * max(abs(row_value), abs(bound)) + 1e-12
    if simulated < row_value - tol or simulated > bound + tol:
        raise VerificationError(f"{what}: computed value={row_value!r}, certificate={bound!r}, but re-simulation "
                                f"gives {simulated!r} (rtol={_VERIFY_RTOL})")


def _finish(objective: str, loop: ClosedLoop, joint: JointSet, pr: PulseResponse, best: RowMaximum,
            horizon: float, reduce, sign: float = 1.0) -> WorstCase:
    """Re-simulate the worst trajectory; ``reduce(y, dt) -> (objective, sample index)`` in the
    maximised sense (``sign = -1`` turns the nadir's maximum of −y back into a minimum)."""
    x = joint.split(best.x)
    inputs = to_inputs(joint, x)
    y = simulate(loop, inputs, horizon, (pr.output,))[pr.output][0]
    k0 = round(joint.grid.t0 / loop.dt)
    simulated, k = reduce(y[k0 + 1:], loop.dt)
    _verify(best.value, float(simulated), best.bound, f"{objective} of {pr.output!r} for loop {loop.name!r}")
    # The trajectory's own worst sample can beat the row it was optimised for by up to the gap.
    value = max(best.value, float(simulated))
    solver = "closed_form" if best.method == "closed_form" else "CLARABEL"
    return WorstCase(objective, sign * value, float(pr.t[k]), sign * best.bound, x, inputs, sign * float(simulated),
                     best.method, best.status, solver, best.n_solved, best.solve_time)


def _peak_abs(y: np.ndarray, dt: float) -> tuple[float, int]:
    k = int(np.argmax(np.abs(y)))
    return float(abs(y[k])), k


def _max_neg(y: np.ndarray, dt: float) -> tuple[float, int]:
    k = int(np.argmin(y))
    return float(-y[k]), k


def _rocof(y: np.ndarray, dt: float) -> tuple[float, int]:
    d = np.abs(np.diff(y)) / dt
    k = int(np.argmax(d))
    return float(d[k]), k


def _check_loop(loop: ClosedLoop) -> None:
    from controllers import UnstableLoopError
    if not loop.stable:
        raise UnstableLoopError(f"loop {loop.name!r} is unstable (spectral radius={loop.spectral_radius:.6f}): "
                                "its worst case over any non-trivial set is unbounded")


def worst_peak(loop: ClosedLoop, joint: JointSet, output: str = "df", horizon: float | None = None,
               method: str = "auto", gap_rtol: float = GAP_RTOL, lp_budget: int = LP_BUDGET) -> WorstCase:
    """Worst peak |y(t)| over the set, t in (t0, horizon] (default: the grid's horizon).

    Returns the exact maximum over x ∈ joint of max_t |y(t)|, its time, a certificate and the
    trajectories, re-simulated and checked to 1e-6 relative.
    """
    _check_loop(loop)
    pr = pulse_response(loop, joint, output, horizon)
    h = joint.grid.horizon if horizon is None else horizon
    best = maximize_rows(joint, np.vstack([pr.matrix, -pr.matrix]), method, gap_rtol, lp_budget)
    return _finish("peak", loop, joint, pr, best, h, _peak_abs)


def worst_nadir(loop: ClosedLoop, joint: JointSet, output: str = "df", horizon: float | None = None,
                method: str = "auto", gap_rtol: float = GAP_RTOL, lp_budget: int = LP_BUDGET) -> WorstCase:
    """Lowest y(t) over the set (the frequency nadir); ``value`` and ``bound`` are minima (≤ 0 typically)."""
    _check_loop(loop)
    pr = pulse_response(loop, joint, output, horizon)
    h = joint.grid.horizon if horizon is None else horizon
    best = maximize_rows(joint, -pr.matrix, method, gap_rtol, lp_budget)
    return _finish("nadir", loop, joint, pr, best, h, _max_neg, sign=-1.0)


def worst_rocof(loop: ClosedLoop, joint: JointSet, output: str = "df", horizon: float | None = None,
                method: str = "auto", gap_rtol: float = GAP_RTOL, lp_budget: int = LP_BUDGET) -> WorstCase:
    """Worst rate of change max |y(t_{k+1}) − y(t_k)|/dt over the set [output unit/s]."""
    _check_loop(loop)
    pr = pulse_response(loop, joint, output, horizon)
    h = joint.grid.horizon if horizon is None else horizon
    d = np.diff(pr.matrix, axis=0) / loop.dt
    best = maximize_rows(joint, np.vstack([d, -d]), method, gap_rtol, lp_budget)
    return _finish("rocof", loop, joint, pr, best, h, _rocof)


def worst_functional(loop: ClosedLoop, joint: JointSet, t: float, output: str = "df", weight: float = 1.0,
                     method: str = "auto", gap_rtol: float = GAP_RTOL, lp_budget: int = LP_BUDGET) -> WorstCase:
    """Worst value of the linear functional weight·y(t) at one time t (t0 < t) [output unit]."""
    _check_loop(loop)
    pr = pulse_response(loop, joint, output, max(t, joint.grid.horizon))
    k = int(np.argmin(np.abs(pr.t - t)))
    if abs(pr.t[k] - t) > 1e-9:
        raise ValueError(f"worst_functional: t={t!r} is not a sample time after t0={joint.grid.t0!r}")
    best = maximize_rows(joint, weight * pr.matrix[[k]], method, gap_rtol, lp_budget)
    return _finish("functional", loop, joint, pr, best, max(t, joint.grid.horizon),
                   lambda y, dt: (float(weight * y[k]), k))
