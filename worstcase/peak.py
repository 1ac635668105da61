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
  certificate. Sets coupled across channels, and TV sets outside the per-row Lagrangian, use
  HiGHS (one warm-started model) without an LP cap by default (:func:`needs_many_lps`,
  :func:`lp_solver_for`, :func:`lp_budget_for`), and each LP's multipliers moved by whole periods
  (:class:`PeriodShift`) also bound the rows whole periods later and earlier: late sample
  times of a long grid have nearly equal worst values, which only a time-shifted dual closes.

The rows are never stored as a matrix: for a loop they are the Toeplitz rows of a
:class:`~worstcase.response.PulseResponse`, whose box bound at every sample costs a few
convolutions, and rows are extracted on demand (in chunks of bounded memory) only for the
sample times whose bound can still beat the best value.

The returned trajectory is always re-simulated through :func:`controllers.simulate` and
must reproduce the value to 1e-6 relative.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from controllers import ClosedLoop, PiecewiseConstant, SimulationError, require_loop, simulate

from ._lagrange import PhaseLagrangian, channel_bounds, tv_lagrangian_applies
from .families import IncrementStats
from .linear import LP_SOLVERS, LinearMaximizer, box_budget_max, maximize_closed_form
from .objectives import Objective, objective, peak_type_names
from .response import PulseResponse, pulse_response, to_inputs
from .sets import JointSet, PeriodGrid

__all__ = ["WorstCase", "VerificationError", "worst_case", "worst_peak", "worst_nadir", "worst_rocof",
           "worst_functional", "maximize_rows", "RowMaximum", "OBJECTIVES", "GAP_RTOL", "LP_BUDGET",
           "lp_solver_for", "lp_budget_for", "needs_many_lps", "output_names",
           "PeriodShift"]

OBJECTIVES = ("peak", "nadir", "rocof")
"""The peak-type objectives of :func:`worst_peak`, :func:`worst_nadir`, :func:`worst_rocof`
(the full registry, with units and columns, is :data:`worstcase.OBJECTIVE_REGISTRY`)."""
_VERIFY_RTOL = 1e-6
_EPS = float(np.finfo(float).eps)
# Rows extracted at once are capped at this many floats (16 MB): memory O(samples + periods).
_CHUNK_FLOATS = 2_000_000
EXACT_WORK = 40_000_000
"""Most row coefficients [floats] the closed-form search solves exactly per worst case (all
2 × 19 000 rows of a 2 × 190-period grid fit). Long horizons have hundreds of thousands of
sample times whose bounds tie to round-off; past this work the certificate is the largest
bound left unsolved, within its floating-point error bound (~1e-11 relative) of the value."""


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
    solver: str = "closed_form"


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
    grid : PeriodGrid or None
        The period grid of ``x`` (for :meth:`to_frame`).
    output : str
        The loop output the objective is taken of; over several outputs, the one that
        attains the worst value (``x`` and ``inputs`` are then its worst trajectories).
    by_output : tuple of (str, float, float)
        ``(output, value, bound)`` of every analysed output, in the order asked for; the
        worst case over them is the largest value (the lowest for a nadir), certified by the
        largest bound.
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
    grid: PeriodGrid | None = None
    output: str = "df"
    by_output: tuple[tuple[str, float, float], ...] = ()

    @property
    def gap(self) -> float:
        """|bound − value| [objective unit]: how far the value may be from the true worst case."""
        return abs(self.bound - self.value)

    def to_frame(self):
        """The worst disturbance as a tidy :class:`pandas.DataFrame`.

        One row per channel and period: ``channel``, ``period``, ``t_start_s``, ``t_end_s``,
        ``deviation_pu`` (the worst deviation from the forecast [p.u.]). ``DataFrame.attrs``
        holds ``objective``, ``output``, ``value``, ``bound``, ``gap``, ``t_peak_s``,
        ``simulated``, ``method``, ``status``, ``solver``, ``n_solved`` and ``solve_s``.
        """
        import pandas as pd

        if self.grid is None:
            raise ValueError("WorstCase.to_frame: grid=None (built without a period grid)")
        names = list(self.inputs)
        n = self.grid.n_periods
        frame = pd.DataFrame({
            "channel": np.repeat(names, n),
            "period": np.tile(np.arange(n), len(names)),
            "t_start_s": np.tile(self.grid.starts, len(names)),
            "t_end_s": np.tile(self.grid.ends, len(names)),
            "deviation_pu": np.concatenate(self.x),
        })
        frame.attrs.update({"objective": self.objective, "output": self.output, "value": self.value,
                            "bound": self.bound, "gap": self.gap, "t_peak_s": self.t_peak,
                            "simulated": self.simulated, "method": self.method, "status": self.status,
                            "solver": self.solver, "n_solved": self.n_solved, "solve_s": self.solve_time})
        return frame


LP_BUDGET = 80
"""Cap on LPs per search that ``lp_budget="auto"`` gives the sets the Clarabel search closes in a
few LPs (one LP takes 5-20 ms at 2×190 periods; see :func:`lp_budget_for`). When it is reached the
search stops with the best value found (attained and re-simulated) and the largest open bound as
certificate, status ``gap_limited``: the gap is reported, never hidden. TV sets within the per-row
Lagrangian close after 2-3 LPs; the Table 3 ramp set of test 1 with the Integral loop needs 70."""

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
    stats = IncrementStats.of_rows(ch, c)
    for family in ch.families:
        relaxed = family.relaxation_bound(ch, stats)
        if relaxed is not None:
            bound = np.minimum(bound, relaxed[0])
    return bound


class _DenseRows:
    """Rows given as an explicit (n_rows, size) array (small problems, tests)."""

    def __init__(self, rows: np.ndarray) -> None:
        self.rows = np.asarray(rows, dtype=float)
        self.n_rows = self.rows.shape[0]

    def take(self, idx: np.ndarray) -> np.ndarray:
        return self.rows[idx]

    def box_bound(self, joint: JointSet) -> np.ndarray:
        lo, hi = joint.deviation_bounds()
        ub = np.sum(np.maximum(self.rows * lo, self.rows * hi), axis=1)
        return ub + 1e-9 * (np.abs(ub) + 1.0)

    def relaxation_bound(self, joint: JointSet) -> np.ndarray:
        ub = sum(_channel_upper_bound(ch, c) for ch, c in zip(joint.channels, _split_rows(joint, self.rows)))
        return ub + 1e-9 * (np.abs(ub) + 1.0)  # floating-point slack of the vectorised sums


class _ToeplitzRows:
    """Rows ±R[k] (one block per sign) of a :class:`PulseResponse`, never materialised whole."""

    def __init__(self, pr: PulseResponse, signs: tuple[float, ...]) -> None:
        self.pr, self.signs = pr, signs
        self.n_rows = pr.n_rows * len(signs)
        self._box_parts: dict[int, tuple[np.ndarray, np.ndarray, float]] = {}

    def take(self, idx: np.ndarray) -> np.ndarray:
        idx = np.asarray(idx, dtype=np.int64)
        block, k = np.divmod(idx, self.pr.n_rows)
        out = self.pr.rows(k)
        out *= np.asarray(self.signs)[block][:, None]
        return out

    def _per_channel(self, joint: JointSet, bound) -> np.ndarray:
        """Σ over channels of ``bound(channel index, BudgetSet, sign) -> (values, abs error)``,
        stacked over the signs, widened by the error bounds and a 1e-9 relative slack."""
        total = np.zeros(self.n_rows)
        err = 0.0
        for c, ch in enumerate(joint.channels):
            parts = [bound(c, ch, sg) for sg in self.signs]
            total += np.concatenate([p[0] for p in parts])
            err += max(p[1] for p in parts)
        # err bounds the convolutions' rounding; 16 eps covers the few sums and minima after them.
        return total + err + 16 * _EPS * (np.abs(total) + 1e-300)

    def _box(self, c: int, ch, sg: float) -> tuple[np.ndarray, float]:
        if c not in self._box_parts:  # shared by both signs
            self._box_parts[c] = self.pr.center_and_spread(*ch.deviation_bounds(), c)
        center, spread, err = self._box_parts[c]
        return sg * center + spread, err

    def ends(self, idx: np.ndarray) -> np.ndarray:
        """Last period with a nonzero coefficient in each row (causality: s_i ≤ k)."""
        k = self.pr.first + np.asarray(idx) % self.pr.n_rows
        return np.minimum((k - self.pr.k0) // self.pr.period, self.pr.n_periods - 1)

    def window(self, joint: JointSet, tolerance: float) -> int:
        """Fewest trailing periods W such that every row's coefficients older than W periods
        have box bound Σ|r_t|·max(|lo|, |hi|) ≤ ``tolerance`` (from the decayed pulse)."""
        pr, p, n = self.pr, self.pr.period, self.pr.n_periods
        w_max = 1
        for c, ch in enumerate(joint.channels):
            lo, hi = ch.deviation_bounds()
            big = float(np.max(np.maximum(np.abs(lo), np.abs(hi))))
            pulse = pr.abs_pulse(c)
            q = -(-pulse.size // p)
            a = np.zeros(q * p)
            a[:pulse.size] = pulse
            # tail[m] = max over phases of Σ_{m' ≥ m} |pulse(r + m' p)|: the mass older than m periods.
            tail = np.max(np.cumsum(a.reshape(q, p)[::-1], axis=0)[::-1], axis=1) * big
            fits = np.flatnonzero(tail <= tolerance)
            w_max = max(w_max, int(fits[0]) + 1 if fits.size else n)
        return min(w_max, n)

    def box_bound(self, joint: JointSet) -> np.ndarray:
        center, spread, err = 0.0, 0.0, 0.0
        for c, ch in enumerate(joint.channels):
            cc, ss, e = self.pr.center_and_spread(*ch.deviation_bounds(), c)
            center, spread, err = center + cc, spread + ss, err + e
        ub = np.empty((len(self.signs), center.size))
        for i, sg in enumerate(self.signs):
            np.add(sg * center, spread, out=ub[i])
        ub = ub.reshape(-1)
        # err bounds the convolutions' rounding; 16 eps covers the few sums after them. In
        # place, same operation order as ub + err + 16 eps (|ub| + 2 max|spread| + 1e-300).
        slack = np.abs(ub)
        slack += 2 * np.max(np.abs(spread), initial=0.0)
        slack += 1e-300
        slack *= 16 * _EPS
        ub += err
        ub += slack
        return ub

    def relaxation_bound(self, joint: JointSet) -> np.ndarray:
        """Σ over channels of the tightest of box, ramp-only and TV-only relaxations
        (see :func:`_channel_upper_bound`; here C̃_s = ±g(k − s_s), the step response)."""

        def bound(c: int, ch, sg: float) -> tuple[np.ndarray, float]:
            b, err = self._box(c, ch, sg)
            if not ch.has_dynamics_limits():
                return b, err
            lin, total, peak, e = self.pr.step_terms(c, ch.forecast_increments)
            stats = IncrementStats(sg * lin, total, peak)
            weight = 1.0
            for family in ch.families:
                relaxed = family.relaxation_bound(ch, stats)
                if relaxed is not None:
                    b = np.minimum(b, relaxed[0])
                    weight += relaxed[1]
            return b, err + e * weight

        return self._per_channel(joint, bound)


WINDOW_RTOL = 1e-7
"""Box bound of the coefficients left out of a TV row's DP window, relative to the best value."""


def _as_rows(rows) -> _DenseRows | _ToeplitzRows:
    return rows if isinstance(rows, (_DenseRows, _ToeplitzRows)) else _DenseRows(rows)


def _chunk_rows(joint: JointSet) -> int:
    return max(1, _CHUNK_FLOATS // max(joint.size, 1))


def needs_many_lps(joint: JointSet) -> bool:
    """Whether the LP search over ``joint`` certifies its rows by LP multipliers alone, a few
    rows per LP: sets coupled across channels (``A x ≤ b``), and total-variation sets outside
    the per-row Lagrangian (:func:`~worstcase._lagrange.tv_lagrangian_applies`: time-varying
    boxes or forecast, or a ramp on any channel). Time-varying boxes with a TV budget on 2 × 190
    periods need 373 LPs to close a 1e-6 gap; the paper's ramp and TV sets need 1-70."""
    if joint.A is not None:
        return True
    return (any(ch.total_variation is not None for ch in joint.channels)
            and not all(tv_lagrangian_applies(ch) for ch in joint.channels))


def lp_solver_for(joint: JointSet, lp_solver: str = "auto") -> str:
    """The LP backend a search over ``joint`` uses: ``lp_solver`` itself, or for ``"auto"``
    HiGHS on the sets of :func:`needs_many_lps` (many LPs of one model, which the warm-started
    simplex re-solves 8× faster than Clarabel) and Clarabel otherwise (the paper's ramp and TV
    sets, whose few LPs are certified tightly by interior-point duals)."""
    if lp_solver == "auto":
        return "HIGHS" if needs_many_lps(joint) else "CLARABEL"
    if lp_solver not in LP_SOLVERS:
        raise ValueError(f"lp_solver={lp_solver!r} must be 'auto' or one of {list(LP_SOLVERS)}")
    return lp_solver


def lp_budget_for(joint: JointSet, lp_budget: int | None | str = "auto") -> int | None:
    """The LP cap of a search over ``joint``: ``lp_budget`` itself (an integer ≥ 1, or ``None``:
    no cap), or for ``"auto"`` no cap on the sets of :func:`needs_many_lps` (they close only
    uncapped: with 80 LPs a 2 × 190-period TV set with time-varying boxes stopped at a 7 % gap)
    and :data:`LP_BUDGET` otherwise.

    Raises
    ------
    ValueError
        Any other ``lp_budget``.
    """
    if lp_budget == "auto":
        return None if needs_many_lps(joint) else LP_BUDGET
    if not (lp_budget is None or (isinstance(lp_budget, int) and not isinstance(lp_budget, bool)
                                  and lp_budget >= 1)):
        raise ValueError(f"maximize_rows: lp_budget={lp_budget!r} must be 'auto', an integer >= 1 or None")
    return lp_budget


def maximize_rows(joint: JointSet, rows, method: str = "auto", gap_rtol: float = GAP_RTOL,
                  lp_budget: int | None | str = "auto", lp_solver: str = "auto") -> RowMaximum:
    """max over rows r of max_{x ∈ joint} r·x, exact and certified.

    Parameters
    ----------
    joint : JointSet
        The uncertainty set.
    rows : numpy.ndarray
        Shape (n_rows, joint.size) (the worst-case functions pass Toeplitz rows instead).
    method : str
        ``"closed_form"`` (box + budget only), ``"lp"``, or ``"auto"`` (closed form when it applies).
    gap_rtol : float
        Relative optimality gap at which the LP search stops (the certificate is then within
        this of the value); the closed form is exact.
    lp_budget : int, None or "auto"
        Most LPs one search may solve (then status ``gap_limited``, the gap in the bound);
        ``None``: no cap, the search runs until no open row's bound exceeds the best value
        by more than the gap; ``"auto"``: see :func:`lp_budget_for`.
    lp_solver : str
        ``"auto"`` (see :func:`lp_solver_for`), ``"CLARABEL"`` or ``"HIGHS"``.
    """
    lp_budget = lp_budget_for(joint, lp_budget)
    if not (0 <= gap_rtol < 1):
        raise ValueError(f"maximize_rows: gap_rtol={gap_rtol!r} must be in [0, 1)")
    start = time.perf_counter()
    joint.feasibility()
    src = _as_rows(rows)
    closed_ok = not joint.has_dynamics_limits()
    if method == "auto":
        method = "closed_form" if closed_ok else "lp"
    if method not in ("closed_form", "lp"):
        raise ValueError(f"maximize_rows: method={method!r} must be 'auto', 'closed_form' or 'lp'")
    if method == "closed_form":
        if not closed_ok:
            raise ValueError("maximize_rows: method='closed_form' needs a box + budget set (no ramp, TV or A x <= b)")
        best, value, row, left = _closed_form_search(joint, src)
        res = maximize_closed_form(joint, row)
        return RowMaximum(best, res.value, max(res.bound, value, left), res.stacked, "closed_form",
                          res.status, 1, time.perf_counter() - start)
    return _lp_search(joint, src, start, gap_rtol, math.inf if lp_budget is None else lp_budget,
                      lp_solver_for(joint, lp_solver))


_FIRST_CHUNK = 16


def _closed_form_search(joint: JointSet, src) -> tuple[int, float, np.ndarray, float]:
    """Exact best row by the closed form, visiting rows in decreasing box bound.

    The box bound of every row is a few convolutions; a binding budget needs a sort per row,
    so rows are extracted and solved in growing chunks of the highest bounds until no
    unsolved row's bound can beat the best exact value, or :data:`EXACT_WORK` is spent.
    Returns the best row's index, exact value and coefficients, and the largest bound of
    the rows left unsolved (−inf when none can beat the value).
    """
    ub = src.box_bound(joint)
    done = np.zeros(ub.size, dtype=bool)
    best, best_value, best_row = int(np.argmax(ub)), -math.inf, None
    chunk, cap, work = _FIRST_CHUNK, _chunk_rows(joint), 0
    # A budget no box point can violate leaves every row's exact value equal to its box bound
    # up to the bound's rounding slack: past one chunk, solving tied rows only trades work for
    # that slack, so large problems stop there (small ones are solved in full, as before).
    limit = _FIRST_CHUNK * joint.size if _budgets_redundant(joint) and src.n_rows * joint.size > EXACT_WORK \
        else EXACT_WORK
    while True:
        if best_row is None and not done.any():  # first pass, every row open: no mask, no gather
            cand = np.argpartition(ub, -chunk)[-chunk:] if ub.size > chunk else np.arange(ub.size)
        else:
            cand = np.flatnonzero((ub > best_value) & ~done)
        if cand.size == 0:
            return best, best_value, best_row, -math.inf
        if work >= limit:
            return best, best_value, best_row, float(ub[cand].max())
        if cand.size > chunk:
            cand = cand[np.argpartition(-ub[cand], chunk)[:chunk]]
        done[cand] = True
        rows = src.take(cand)
        work += rows.size
        if best_row is not None:
            # The best row's budget multipliers bound every row without a sort (weak duality).
            beat = _budget_lagrangian(joint, rows, best_row) > best_value
            cand, rows = cand[beat], rows[beat]
            if not cand.size:
                continue
        values = sum(_channel_closed_form(ch, c) for ch, c in zip(joint.channels, _split_rows(joint, rows)))
        k = int(np.argmax(values))
        if values[k] > best_value:
            best, best_value, best_row = int(cand[k]), float(values[k]), rows[k]
        chunk = min(4 * chunk, cap)


def _budgets_redundant(joint: JointSet) -> bool:
    """Whether every channel's budget holds at every box point (Σ lo ≥ L and Σ hi ≤ U)."""
    for ch in joint.channels:
        lo, hi = ch.deviation_bounds()
        L, U = ch.deviation_sum_bounds()
        slack = 1e-12 * (1.0 + float(np.sum(np.abs(lo)) + np.sum(np.abs(hi))))  # as _channel_closed_form
        if math.fsum(lo.tolist()) < L - slack or math.fsum(hi.tolist()) > U + slack:
            return False
    return True


def _budget_lagrangian(joint: JointSet, rows: np.ndarray, best_row: np.ndarray) -> np.ndarray:
    """Upper bound of every row over box + budget with the best row's KKT multipliers μ of
    L ≤ Σx ≤ U: μ_u U − μ_l L + Σ max((r − μ_u + μ_l) lo, (r − μ_u + μ_l) hi), per channel."""
    total = np.zeros(rows.shape[0])
    for ch, r, c in zip(joint.channels, _split_rows(joint, rows), _split_rows(joint, best_row[None, :])):
        lo, hi = ch.deviation_bounds()
        L, U = ch.deviation_sum_bounds()
        _, mu_l, mu_u = box_budget_max(c[0], lo, hi, L, U, ch.name)
        shifted = r - (mu_u - mu_l)
        total += np.sum(np.maximum(shifted * lo, shifted * hi), axis=1)
        total += (mu_u * U if mu_u > 0 else 0.0) - (mu_l * L if mu_l > 0 else 0.0)
        # n-term sums and the shift: 4 n eps of the magnitudes involved bounds the rounding.
        mag = np.sum(np.abs(r) + abs(mu_u) + abs(mu_l), axis=1) * float(np.max(np.maximum(np.abs(lo), np.abs(hi))))
        total += 4 * (r.shape[1] + 2) * _EPS * (mag + abs(mu_u * U if mu_u > 0 else 0.0) + abs(mu_l * L if mu_l > 0 else 0.0))
    return total


def _split_rows(joint: JointSet, rows: np.ndarray) -> list[np.ndarray]:
    n = joint.n_periods
    return [rows[:, i * n:(i + 1) * n] for i in range(joint.n_channels)]


_DUAL_UPDATE_ROWS = {"CLARABEL": 4000, "HIGHS": 400}
"""Open rows (highest bounds first) re-bounded by each LP's multipliers, per LP backend. A
warm-started HiGHS LP costs about as much as re-bounding 400 rows of 50 channels × 190
periods; 4 000 rows made the search 1.7× slower for 5 % fewer LPs, 64 rows 30 % more LPs
(measured on a per-period budget across 50 channels)."""


def _lp_search(joint: JointSet, src, start: float, gap_rtol: float,
               lp_budget: float = LP_BUDGET, lp_solver: str = "CLARABEL") -> RowMaximum:
    """Solve rows by LP in decreasing order of an upper bound until none can beat the best.

    Initial bounds are per-channel relaxations (:func:`_channel_upper_bound`; they drop only
    the coupling ``A x <= b``). After each LP its multipliers y bound every still-open row by
    weak duality (:func:`_dual_bounds`); neighbouring sample times have nearly equal rows, so
    a few LPs close the others. The largest bound left open, or the best solved certificate,
    is the global certificate.
    """
    lm = LinearMaximizer(joint, lp_solver)
    ub = src.relaxation_bound(joint)
    shift = PeriodShift(lm.form, joint.n_periods) if lp_solver == "HIGHS" and isinstance(src, _ToeplitzRows) \
        else None
    # TV sets: after the first LP, one Lagrangian bound per row and TV budget (exact for the LP).
    lagrange = (joint.A is None and any(ch.total_variation is not None for ch in joint.channels)
                and all(tv_lagrangian_applies(ch) for ch in joint.channels))
    # Toeplitz rows of constant-box TV sets: all rows of a phase share one DP per λ.
    phase = PhaseLagrangian(src.pr, joint, src.signs) if lagrange and isinstance(src, _ToeplitzRows) \
        and PhaseLagrangian.applies(joint) else None
    seeds = None
    open_rows = np.ones(src.n_rows, dtype=bool)
    solved = np.zeros(src.n_rows, dtype=bool)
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
        res = lm.solve(src.take(np.array([i]))[0])
        n_solved += 1
        statuses.add(res.status)
        open_rows[i] = False
        solved[i] = True
        certificate = max(certificate, res.bound)
        if res.value > best_value:
            best_value, best = res.value, (i, res)
        threshold = best_value + gap_rtol * abs(best_value) + 1e-12
        rest = open_rows
        if phase is not None:
            # A few levels per LP: the next LP raises the threshold and closes most rows anyway.
            phase.tighten(ub, open_rows, threshold, PHASE_LEVELS_PER_LP)
            rest = open_rows & ~phase.covered
        if lagrange and res.dual is not None:
            # Stage 1 (after the first LP): every open row at that LP's TV multipliers; the
            # next LP is then at a near-best row. Stage 2 (after it): golden section over λ
            # for the rows that still beat the best value.
            _lagrangian_pass(joint, src, ub, rest, threshold, seeds or _tv_seeds(joint, lm.form, res.dual),
                             golden=seeds is not None)
            lagrange = seeds is None
            seeds = seeds or _tv_seeds(joint, lm.form, res.dual)
            continue
        if res.dual is not None and res.dual.size:
            # Only the highest open bounds decide the next LP and the certificate; updating
            # all rows would cost a full (rows × size) product per LP.
            rest = np.flatnonzero(open_rows)
            keep = _DUAL_UPDATE_ROWS[lm.solver]
            if rest.size > keep:
                rest = rest[np.argpartition(-ub[rest], keep)[:keep]]
            for part in np.array_split(rest, max(1, -(-rest.size // _chunk_rows(joint)))):
                if part.size:
                    ub[part] = np.minimum(ub[part], _dual_bounds(lm.form, src.take(part), res.dual))
            if shift is not None and shift.applies():
                _close_shifted(lm.form, shift, src, ub, open_rows, i, res.dual, threshold)
    if phase is not None and best is not None:
        # Polish the certificate: the rows closed by the gap test, down to the best value.
        phase.tighten(ub, ~solved, best_value)
    # Rows closed by the gap test still count: their bounds may exceed the best value by the gap.
    unsolved = ub[~solved]
    certificate = max(certificate, float(unsolved.max()) if unsolved.size else best_value, best_value)
    left = ub[open_rows]
    i, res = best
    status = "optimal" if statuses == {"optimal"} else ",".join(sorted(statuses))
    if left.size:
        status = "gap_limited"
    return RowMaximum(i, best_value, certificate, res.stacked, "lp", status, n_solved,
                      time.perf_counter() - start, lm.solver)


class PeriodShift:
    """Multipliers of one LP moved by whole periods, to bound the rows one period later or earlier.

    Toeplitz rows are time invariant: row k + p is row k moved one period later (up to the
    decayed oldest period). When a constraint row moved one period later is again a row of
    ``G z ≤ h`` with the same right-hand side (per-period couplings, boxes, ramps), the LP's
    multipliers moved the same way are nearly optimal for the later row; rows without an
    image lose their multiplier (any y ≥ 0 is valid, so every bound stays certified). The LP's
    columns must come in blocks of one per period (the deviations of each channel, and
    auxiliaries per period such as TV magnitudes or a :class:`~worstcase.couplings.MoveTogether`
    band); otherwise nothing moves."""

    def __init__(self, form, n_periods: int) -> None:
        G = form.G.tocsr()
        n = n_periods
        self.n_rows = G.shape[0]
        self.later = np.full(self.n_rows, -1)
        if form.n_z % n:  # columns in blocks of one per period: deviations, TV magnitudes, bands
            return
        keys = {}
        rows = []
        for r in range(G.shape[0]):
            cols, vals = G.indices[G.indptr[r]:G.indptr[r + 1]], G.data[G.indptr[r]:G.indptr[r + 1]]
            order = np.argsort(cols)
            rows.append((cols[order], vals[order], form.h[r]))
            keys[(cols[order].tobytes(), vals[order].tobytes(), float(form.h[r]))] = r
        for r, (cols, vals, hr) in enumerate(rows):
            if cols.size and np.all(cols % n < n - 1):
                self.later[r] = keys.get(((cols + 1).tobytes(), vals.tobytes(), float(hr)), -1)

    def applies(self) -> bool:
        return bool(np.any(self.later >= 0))

    def moved(self, y: np.ndarray, d: int) -> np.ndarray:
        """y moved ``d`` periods later (d < 0: earlier)."""
        out = y
        for _ in range(abs(d)):
            nxt = np.zeros_like(out)
            ok = self.later >= 0
            if d > 0:
                nxt[self.later[ok]] = out[ok]
            else:
                nxt[ok] = out[self.later[ok]]
            out = nxt
        return out


SHIFT_FIRST_STEPS = 4
"""Periods bounded at once by the first batch of a :func:`_close_shifted` walk; each further batch
doubles (one row extraction and one product per batch instead of one per period)."""


def _close_shifted(form, shift: PeriodShift, src, ub: np.ndarray, open_rows: np.ndarray, i: int, y: np.ndarray,
                   threshold: float) -> None:
    """Bound the open rows whole periods after and before the solved row ``i`` by its moved
    multipliers (:class:`PeriodShift`), walking while each step closes its row. The steps are
    bounded in batches of growing size; a batch may tighten rows past the walk's end (valid
    bounds all), but only the walk closes rows."""
    pr = src.pr
    block, p = pr.n_rows, pr.period
    first, last = (i // block) * block, (i // block + 1) * block
    for step in (1, -1):
        y_d, d, size = y, 0, SHIFT_FIRST_STEPS
        while True:
            js = i + step * p * np.arange(d + 1, d + size + 1)
            js = js[(js >= first) & (js < last)]
            if not js.size:
                break
            ys = []
            for _ in js:
                y_d = shift.moved(y_d, step)
                ys.append(y_d)
            d += js.size
            bounds = _dual_bounds_each(form, src.take(js), np.array(ys))
            ub[js] = np.minimum(ub[js], bounds)
            beyond = open_rows[js] & (ub[js] > threshold)
            if beyond.any():
                stop = int(np.argmax(beyond))
                open_rows[js[:stop]] = False
                break
            open_rows[js] = False
            size *= 2


def _dual_bounds_each(form, rows: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """:func:`_dual_bounds` of row k at its own multipliers ``ys[k]`` (shape (rows, len(h)));
    ``rows`` is overwritten."""
    ys = np.maximum(ys, 0.0)
    g = (form.G.T @ ys.T).T
    nx = form.n_x
    lo, hi = form.lo, form.hi
    aux = -g[:, nx:]
    r = np.subtract(rows, g[:, :nx], out=rows)
    b = (ys @ form.h + np.sum(np.maximum(aux * lo[nx:], aux * hi[nx:]), axis=1)
         + r @ ((lo[:nx] + hi[:nx]) / 2) + np.abs(r, out=r) @ ((hi[:nx] - lo[:nx]) / 2))
    return b + 1e-9 * (np.abs(b) + 1.0)  # floating-point slack of the sums above


def _tv_seeds(joint: JointSet, form, y: np.ndarray) -> dict[int, list]:
    """Each TV channel's multiplier of Σ s ≤ V in the LP dual y (the λ of its Lagrangian)."""
    seeds = {}
    for c, ch in enumerate(joint.channels):
        for name, group, rows in form.row_groups:
            if name == ch.name and group == "total_variation":
                seeds[c] = [float(max(y[rows.stop - 1], 0.0))]
    return seeds


PHASE_LEVELS_PER_LP = 3
"""λ zoom levels of the per-phase TV Lagrangian after each LP (the final polish runs them all)."""

LAGRANGE_STRIDE = 4
"""Golden section over λ runs on every this-many-th open row (in time order); the others try
their sampled neighbours' λ, and only those still open get their own golden section."""


def _lagrangian_pass(joint: JointSet, src, ub: np.ndarray, open_rows: np.ndarray, threshold: float,
                     seeds: dict[int, list], golden: bool) -> None:
    """Tighten ``ub`` of the open rows above ``threshold`` by the per-row TV Lagrangian
    (:mod:`worstcase._lagrange`): at the ``seeds`` multipliers (one DP pass), or minimised
    over λ. The optimal λ varies slowly with the sample time, so golden section runs on a
    stride of the rows, the rest try the neighbours' λ first. Toeplitz rows run the DP over a
    window of the periods whose pulse responses have not decayed (the rest costs ≤
    :data:`WINDOW_RTOL` of the value)."""
    window = src.window(joint, WINDOW_RTOL * abs(threshold)) if isinstance(src, _ToeplitzRows) else None

    def tighten(rows_idx: np.ndarray, row_seeds, gold: bool) -> dict[int, np.ndarray]:
        lams: dict[int, list] = {}
        chunk = _chunk_rows(joint)
        for lo in range(0, rows_idx.size, chunk):
            part = rows_idx[lo:lo + chunk]
            ends = src.ends(part) if window is not None else None
            sl = {c: [v[lo:lo + chunk] if np.ndim(v) else v for v in vals] for c, vals in row_seeds.items()}
            b, lam = channel_bounds(joint, src.take(part), sl, gold, ends, window)
            ub[part] = np.minimum(ub[part], b)
            for c, v in lam.items():
                lams.setdefault(c, []).append(v)
        return {c: np.concatenate(v) for c, v in lams.items()}

    rest = np.flatnonzero(open_rows & (ub > threshold))
    if not golden or rest.size <= 2 * LAGRANGE_STRIDE:
        tighten(rest, seeds, golden)
        return
    sample = rest[::LAGRANGE_STRIDE]
    lam = tighten(sample, seeds, True)
    rest = np.flatnonzero(open_rows & (ub > threshold))
    pos = np.clip(np.searchsorted(sample, rest), 1, sample.size - 1)
    w = np.clip((rest - sample[pos - 1]) / (sample[pos] - sample[pos - 1]), 0.0, 1.0)
    tighten(rest, {c: [(1 - w) * v[pos - 1] + w * v[pos]] for c, v in lam.items()}, False)
    rest = np.flatnonzero(open_rows & (ub > threshold))
    tighten(rest, seeds, True)


def _dual_bounds(form, rows: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Weak-duality bound h·y + Σ max(r·lo, r·hi), r = row − Gᵀy, of every row (y clipped ≥ 0).

    ``rows`` is overwritten (it is a fresh extraction): max(r lo, r hi) = r·c + |r|·w with the
    box centre c and half-width w, two matrix-vector products instead of three temporaries."""
    y = np.maximum(y, 0.0)
    g = form.G.T @ y
    nx = form.n_x
    lo, hi = form.lo, form.hi
    aux = -g[nx:]
    r = np.subtract(rows, g[None, :nx], out=rows)
    b = (float(form.h @ y) + float(np.sum(np.maximum(aux * lo[nx:], aux * hi[nx:])))
         + r @ ((lo[:nx] + hi[:nx]) / 2) + np.abs(r, out=r) @ ((hi[:nx] - lo[:nx]) / 2))
    return b + 1e-9 * (np.abs(b) + 1.0)  # floating-point slack of the sums above


def _verify(row_value: float, simulated: float, bound: float, what: str) -> None:
    """The trajectory must attain the computed value and stay within the certificate (1e-6)."""
    tol = _VERIFY_RTOL * max(abs(row_value), abs(bound)) + 1e-12
    if simulated < row_value - tol or simulated > bound + tol:
        raise VerificationError(f"{what}: computed value={row_value!r}, certificate={bound!r}, but re-simulation "
                                f"gives {simulated!r} (rtol={_VERIFY_RTOL})")


def _finish(obj: Objective, loop: ClosedLoop, joint: JointSet, pr: PulseResponse, best: RowMaximum,
            horizon: float, reduce=None) -> WorstCase:
    """Re-simulate the worst trajectory; ``reduce(y, dt) -> (objective, sample index)`` in the
    maximised sense (``obj.sign = -1`` turns the nadir's maximum of −y back into a minimum)."""
    reduce = obj.reduce if reduce is None else reduce
    x = joint.split(best.x)
    inputs = to_inputs(joint, x)
    y = simulate(loop, inputs, horizon, (pr.output,))[pr.output][0]
    k0 = round(joint.grid.t0 / loop.dt)
    simulated, k = reduce(y[k0 + 1:], loop.dt)
    _verify(best.value, float(simulated), best.bound, f"{obj.name} of {pr.output!r} for loop {loop.name!r}")
    # The trajectory's own worst sample can beat the row it was optimised for by up to the gap.
    value = max(best.value, float(simulated))
    sign = obj.sign
    return WorstCase(obj.name, sign * value, float(pr.t[k]), sign * best.bound, x, inputs, sign * float(simulated),
                     best.method, best.status, best.solver, best.n_solved, best.solve_time, joint.grid, pr.output,
                     ((pr.output, sign * value, sign * best.bound),))


def _check_loop(loop: ClosedLoop, owner: str) -> None:
    from controllers import UnstableLoopError
    require_loop(loop, owner)
    if not loop.stable:
        raise UnstableLoopError(f"loop {loop.name!r} is unstable (spectral radius={loop.spectral_radius:.6f}): "
                                "its worst case over any non-trivial set is unbounded")


def output_names(loop: ClosedLoop, output: str | Sequence[str]) -> tuple[str, ...]:
    """``output`` as a tuple of loop output names, checked: one name, or several (no duplicates).

    Raises
    ------
    controllers.SimulationError
        (a ValueError) An empty selection, a duplicate, or a name that is not a loop output (with the closest).
    """
    names = (output,) if isinstance(output, str) else tuple(output)
    if not names or not all(isinstance(o, str) for o in names):
        raise SimulationError(f"worst_case: output={output!r} must be an output name or a non-empty sequence of them")
    for i, o in enumerate(names):
        if o in names[:i]:
            raise SimulationError(f"worst_case: output[{i}]={o!r} is a duplicate")
        if o not in loop.outputs:
            close = difflib.get_close_matches(o, loop.outputs, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise SimulationError(f"worst_case: output={o!r} is not an output of loop {loop.name!r} "
                             f"{list(loop.outputs)}{hint}")
    return names


def worst_case(loop: ClosedLoop, joint: JointSet, objective_name: str = "peak",
               output: str | Sequence[str] = "df", horizon: float | None = None, method: str = "auto",
               gap_rtol: float = GAP_RTOL, lp_budget: int | None | str = "auto", lp_solver: str = "auto") -> WorstCase:
    """Exact, certified worst case of a registered peak-type objective (``"peak"``, ``"nadir"``,
    ``"rocof"``; see :mod:`worstcase.objectives`) of ``output`` over the set, t in
    (t0, horizon] (default: the grid's horizon), re-simulated and checked to 1e-6 relative.

    ``joint`` names the disturbance channels (any number, each a loop input with its own set,
    optionally coupled, see :mod:`worstcase.couplings`). ``output`` is one loop output or a
    sequence of them: the worst case is then the worst over all of them, and the result names
    the output that attains it (``output``) with every output's value (``by_output``). Each
    output is searched once; the searches share nothing but the loop's step responses.
    """
    obj = objective(objective_name)
    if not obj.exact or obj.reduce is None:
        raise ValueError(f"worst_case: objective={objective_name!r} is not a peak-type objective; "
                         f"choose one of {list(peak_type_names())}")
    _check_loop(loop, "worst_case")
    names = output_names(loop, output)
    h = joint.grid.horizon if horizon is None else horizon
    results = []
    for name in names:
        pr = pulse_response(loop, joint, name, horizon)
        rows_of = pr.derivative(loop.dt) if obj.derivative else pr
        best = maximize_rows(joint, _ToeplitzRows(rows_of, obj.signs), method, gap_rtol, lp_budget, lp_solver)
        results.append(_finish(obj, loop, joint, pr, best, h))
    return results[0] if len(results) == 1 else _worst_over(obj, results)


def _worst_over(obj: Objective, results: list[WorstCase]) -> WorstCase:
    """The worst of per-output worst cases (in the maximised sense), certified by the largest bound."""
    sign = obj.sign
    worst = max(results, key=lambda w: sign * w.value)
    statuses = sorted({w.status for w in results})
    return dataclasses.replace(
        worst, bound=sign * max(sign * w.bound for w in results),
        status="gap_limited" if "gap_limited" in statuses else ",".join(statuses),
        n_solved=sum(w.n_solved for w in results), solve_time=sum(w.solve_time for w in results),
        by_output=tuple(b for w in results for b in w.by_output))


def worst_peak(loop: ClosedLoop, joint: JointSet, output: str | Sequence[str] = "df", horizon: float | None = None,
               method: str = "auto", gap_rtol: float = GAP_RTOL, lp_budget: int | None | str = "auto",
               lp_solver: str = "auto") -> WorstCase:
    """Worst peak |y(t)| over the set, t in (t0, horizon] (default: the grid's horizon).

    Returns the exact maximum over x ∈ joint of max_t |y(t)|, its time, a certificate and the
    trajectories, re-simulated and checked to 1e-6 relative. Several outputs: the worst over them.
    """
    return worst_case(loop, joint, "peak", output, horizon, method, gap_rtol, lp_budget, lp_solver)


def worst_nadir(loop: ClosedLoop, joint: JointSet, output: str | Sequence[str] = "df", horizon: float | None = None,
                method: str = "auto", gap_rtol: float = GAP_RTOL, lp_budget: int | None | str = "auto",
                lp_solver: str = "auto") -> WorstCase:
    """Lowest y(t) over the set (the frequency nadir); ``value`` and ``bound`` are minima (≤ 0 typically)."""
    return worst_case(loop, joint, "nadir", output, horizon, method, gap_rtol, lp_budget, lp_solver)


def worst_rocof(loop: ClosedLoop, joint: JointSet, output: str | Sequence[str] = "df", horizon: float | None = None,
                method: str = "auto", gap_rtol: float = GAP_RTOL, lp_budget: int | None | str = "auto",
                lp_solver: str = "auto") -> WorstCase:
    """Worst rate of change max |y(t_{k+1}) − y(t_k)|/dt over the set [output unit/s]."""
    return worst_case(loop, joint, "rocof", output, horizon, method, gap_rtol, lp_budget, lp_solver)


def worst_functional(loop: ClosedLoop, joint: JointSet, t: float, output: str = "df", weight: float = 1.0,
                     method: str = "auto", gap_rtol: float = GAP_RTOL, lp_budget: int | None | str = "auto",
                     lp_solver: str = "auto") -> WorstCase:
    """Worst value of the linear functional weight·y(t) at one time t (t0 < t) [output unit]."""
    _check_loop(loop, "worst_functional")
    h = max(t, joint.grid.horizon)
    pr = pulse_response(loop, joint, output, h)
    k = int(np.argmin(np.abs(pr.t - t)))
    if abs(pr.t[k] - t) > 1e-9:
        raise ValueError(f"worst_functional: t={t!r} is not a sample time after t0={joint.grid.t0!r}")
    best = maximize_rows(joint, weight * pr.rows(np.array([k])), method, gap_rtol, lp_budget, lp_solver)
    return _finish(objective("functional"), loop, joint, pr, best, h, lambda y, dt: (float(weight * y[k]), k))
