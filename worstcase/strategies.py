"""Hypothesis strategies for property tests of loops and uncertainty sets.

A property of a controller, such as *"over every disturbance in this set, |Δf| stays under
0.5 Hz"*, is tested by drawing disturbances from the set and simulating them; the exact worst
case (:func:`worstcase.worst_peak`) is the oracle that says whether a counterexample exists at
all. This module supplies the draws:

=============================  ======================================================================
strategy                       draws
=============================  ======================================================================
:func:`period_grids`           small :class:`~worstcase.PeriodGrid` (τ = 0.1 … 0.5 s, ≤ 5 s)
:func:`budgets`                ``(zeta_l, zeta_u)`` with ``zeta_l <= 1 <= zeta_u``
:func:`budget_sets`            one channel's :class:`~worstcase.BudgetSet`: box, budget, ramp, TV
:func:`joint_sets`             a non-empty :class:`~worstcase.JointSet` (forecast always inside)
:func:`trajectories`           deviations ``x`` *inside* a given set: steps, bang-bang, vertices,
                               interior points (every draw satisfies ``joint.contains(x)``)
:func:`lfc_parameters`         :class:`~plants.LFCParameters` in physical ranges (:data:`LFC_RANGES`)
:func:`lfc_loops`              LFC closed loops (integral or DOBC), stable or not
:func:`stable_lfc_loops`       the same, only asymptotically stable loops
:func:`load_profile`           loads this project's hypothesis profile ``dev`` or ``ci`` (not a strategy)
=============================  ======================================================================

Campaign-spec strategies live beside the spec code, in :mod:`campaigns.spec.spec_strategies`.

Everything is drawn on coarse, fast grids by default (loop ``dt = 0.01`` s, periods of
0.1 … 0.5 s over at most 5 s) so that a property runs in milliseconds per example.

This module imports hypothesis (the ``test`` extra); :mod:`worstcase` itself does not.

Examples
--------
A property of one's own loop, with the exact worst case as the oracle (see
``docs/property-testing.md``)::

    from hypothesis import given, strategies as st
    from controllers import PID, lfc_loop, peak_abs, simulate
    from worstcase import to_inputs, worst_peak
    from worstcase.strategies import joint_sets, trajectories

    LOOP = lfc_loop(base=PID(0.05, 0.2, 0.0), dt=0.01)

    @given(st.data())
    def test_no_sampled_disturbance_beats_the_worst_case(data):
        joint = data.draw(joint_sets())
        x = data.draw(trajectories(joint))
        r = simulate(LOOP, to_inputs(joint, x), joint.grid.horizon, ("df",))
        assert peak_abs(r["df"][0]) <= worst_peak(LOOP, joint).bound
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from functools import lru_cache

import numpy as np
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument
from hypothesis.strategies import SearchStrategy

from controllers import ClosedLoop, Integral, lfc_dobc, lfc_loop
from plants import APPENDIX_A_LFC, LFCParameters

from ._profiles import PROFILES, load_profile
from .linear import LinearMaximizer, maximize_closed_form
from .sets import BudgetSet, JointSet, PeriodGrid

__all__ = [
    "argument_error",
    "check_choice",
    "CONTROLLER_KINDS",
    "GRID_TAUS",
    "LFC_RANGES",
    "PAPER_BUDGET_DEVIATIONS",
    "PROFILES",
    "TRAJECTORY_KINDS",
    "budget_sets",
    "budgets",
    "joint_sets",
    "lfc_loops",
    "lfc_parameters",
    "load_profile",
    "period_grids",
    "stable_lfc_loops",
    "trajectories",
]

GRID_TAUS: tuple[float, ...] = (0.1, 0.2, 0.25, 0.5)
"""Default period lengths τ [s] of :func:`period_grids` (the paper's grid uses 0.1 s)."""

PAPER_BUDGET_DEVIATIONS: tuple[float, ...] = (0.1, 0.2, 0.3, 0.4)
"""|ζ − 1| of the 16 Table 3 budgets [-]: each channel has ζˡ = 1 − d, ζᵘ = 1 + d."""

LFC_RANGES: dict[str, tuple[float, float]] = {
    "H": (0.5, 10.0),
    "D": (0.003, 0.03),
    "R": (1.0, 5.0),
    "T_g": (0.03, 0.3),
    "T_d": (0.1, 1.0),
}
"""Default ranges of :func:`lfc_parameters`, around Appendix A (H = 1 s, D = 0.0067 p.u./Hz,
R = 2.4 Hz/p.u., T_g = 0.0728 s, T_d = 0.273 s): inertia H [s] of small diesel units to a
stiffer islanded grid, damping D [p.u./Hz], droop R [Hz/p.u.] (2 % … 10 % on 50 Hz), governor
and diesel time constants [s]. About one draw in six gives an unstable droop or integral loop
(e.g. H = 0.5 s with the other values of Appendix A, docs/reproduction.md)."""

TRAJECTORY_KINDS: tuple[str, ...] = ("step", "bang_bang", "vertex", "interior")
"""Kinds of :func:`trajectories`, in the order hypothesis shrinks towards (steps first)."""

CONTROLLER_KINDS: tuple[str, ...] = ("integral", "dobc")
"""Controllers of :func:`lfc_loops`: integral K_i/s, or DOBC around it (docs/reproduction.md)."""


# --------------------------------------------------------------------------- argument checks


def argument_error(owner: str, message: str) -> InvalidArgument:
    """The error a strategy factory raises for a bad argument: ``OWNER: message`` (hypothesis' InvalidArgument)."""
    return InvalidArgument(f"{owner}: {message}")


def check_choice(owner: str, key: str, value: object, options: Sequence[str]) -> None:
    """Refuse ``value`` unless it is one of ``options``, naming the closest one (:func:`argument_error`)."""
    if value not in options:
        close = difflib.get_close_matches(str(value), options, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else f"; valid: {', '.join(options)}"
        raise argument_error(owner, f"{key}={value!r} is not valid{hint}")


def _check_flag(owner: str, key: str, value: object) -> None:
    if value is not None and not isinstance(value, bool):
        raise argument_error(owner, f"{key}={value!r} must be True, False or None (hypothesis chooses)")


def _on_dt(value: float, dt: float) -> bool:
    q = round(value / dt)
    return q >= 1 and abs(q * dt - value) <= 1e-9 * max(1.0, value)


def _float_range(owner: str, key: str, value: object, lo_limit: float = 0.0) -> SearchStrategy[float]:
    """A float strategy from a fixed number, a ``(lo, hi)`` pair, or a strategy."""
    if isinstance(value, SearchStrategy):
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not (math.isfinite(value) and value > lo_limit):
            raise argument_error(owner, f"{key}={value!r} must be a finite number > {lo_limit:g}")
        return st.just(float(value))
    if isinstance(value, tuple) and len(value) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        lo, hi = map(float, value)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo_limit < lo <= hi):
            raise argument_error(owner, f"{key}={value!r} must be (lo, hi) with {lo_limit:g} < lo <= hi, finite")
        return st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    raise argument_error(owner, f"{key}={value!r} must be a number, a (lo, hi) tuple or a strategy")


def _flag(value: bool | None) -> SearchStrategy[bool]:
    return st.booleans() if value is None else st.just(value)


# --------------------------------------------------------------------------- grids and sets


def period_grids(*, taus: Sequence[float] = GRID_TAUS, max_horizon: float = 5.0, max_t0: float = 1.0,
                 min_periods: int = 1, max_periods: int | None = None,
                 dt: float = 0.01) -> SearchStrategy[PeriodGrid]:
    """Small period grids that fit a loop sampled at ``dt``.

    Parameters
    ----------
    taus : sequence of float
        Candidate period lengths τ [s]; each a multiple of ``dt``.
    max_horizon : float
        Largest grid horizon (end of the last period) [s].
    max_t0 : float
        Largest start of the first period [s]; ``t0`` is a multiple of τ (as
        :func:`worstcase.to_inputs` needs), from 0 up to this.
    min_periods, max_periods : int
        Number of periods drawn (``max_periods=None``: as many as fit in ``max_horizon``).
    dt : float
        Sample time [s] of the loops the grid will be used with.

    Returns
    -------
    SearchStrategy[PeriodGrid]
        Shrinks towards the first τ, ``t0 = 0`` and ``min_periods`` periods.
    """
    owner = "period_grids"
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise argument_error(owner, f"dt={dt!r} must be a finite number > 0 [s]")
    if not (isinstance(min_periods, int) and min_periods >= 1):
        raise argument_error(owner, f"min_periods={min_periods!r} must be an integer >= 1")
    if max_periods is not None and not (isinstance(max_periods, int) and max_periods >= min_periods):
        raise argument_error(owner, f"max_periods={max_periods!r} must be an integer >= min_periods={min_periods!r}")
    if not (math.isfinite(max_t0) and max_t0 >= 0):
        raise argument_error(owner, f"max_t0={max_t0!r} must be a finite number >= 0 [s]")
    options = []
    for tau in taus:
        if not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0 and _on_dt(tau, dt)):
            raise argument_error(owner, f"taus contains tau={tau!r}, which is not a positive multiple of dt={dt!r}")
        max_lead = min(math.floor(max_t0 / tau + 1e-9), math.floor(max_horizon / tau + 1e-9) - min_periods)
        if max_lead >= 0:
            options.append((float(tau), max_lead))
    if not options:
        raise argument_error(owner, f"no tau in taus={tuple(taus)!r} fits min_periods={min_periods!r} periods "
                           f"within max_horizon={max_horizon!r}")

    @st.composite
    def draw_grid(draw) -> PeriodGrid:
        tau, max_lead = draw(st.sampled_from(options))
        lead = draw(st.integers(0, max_lead))
        n_fit = math.floor(max_horizon / tau + 1e-9) - lead
        n_max = n_fit if max_periods is None else min(n_fit, max_periods)
        n = draw(st.integers(min_periods, n_max))
        return PeriodGrid(round(lead * tau, 12), round((lead + n) * tau, 12), tau)

    return draw_grid()


_SIDES = ("both", "lower", "upper")


def budgets(*, side: str = "both", max_deviation: float = 0.5,
            paper: bool = True) -> SearchStrategy[tuple[float, float]]:
    """Valid budgets ``(zeta_l, zeta_u)`` with ``zeta_l <= 1 <= zeta_u`` [-].

    Parameters
    ----------
    side : {"both", "lower", "upper"}
        ``"lower"``: ``zeta_u = 1`` (a PV drop only); ``"upper"``: ``zeta_l = 1`` (a load
        rise only); ``"both"``: either side may deviate.
    max_deviation : float
        Largest ``|zeta - 1|`` [-]; at most 1 when the lower side deviates (``P >= 0``).
    paper : bool
        Also draw the Table 3 budgets ``1 ± d``, d in :data:`PAPER_BUDGET_DEVIATIONS`.

    Returns
    -------
    SearchStrategy[tuple[float, float]]
        Shrinks towards ``(1, 1)`` (a fixed total: the sum of P equals the forecast's).
    """
    owner = "budgets"
    check_choice(owner, "side", side, _SIDES)
    limit = 1.0 if side != "upper" else math.inf
    if not (isinstance(max_deviation, (int, float)) and 0 <= max_deviation <= limit):
        raise argument_error(owner, f"max_deviation={max_deviation!r} must be in [0, {limit:g}] for side={side!r}")
    dev = st.floats(0.0, float(max_deviation), allow_nan=False)
    lower = dev if side != "upper" else st.just(0.0)
    upper = dev if side != "lower" else st.just(0.0)
    generic = st.tuples(lower, upper).map(lambda d: (1.0 - d[0], 1.0 + d[1]))
    if not paper:
        return generic
    picks = [d for d in PAPER_BUDGET_DEVIATIONS if d <= max_deviation]
    if not picks:
        return generic
    table3 = st.sampled_from(picks).map(
        lambda d: (1.0 - d if side != "upper" else 1.0, 1.0 + d if side != "lower" else 1.0))
    return st.one_of(generic, table3)


_BOXES = ("paper", "wide")


def budget_sets(name: str, grid: PeriodGrid, *, forecast: float | tuple[float, float] = (0.05, 0.5),
                side: str = "both", max_deviation: float = 0.5, budget: bool | None = None,
                box: str | None = None, ramp: bool | None = None,
                total_variation: bool | None = None) -> SearchStrategy[BudgetSet]:
    """One channel's uncertainty set that contains its (constant) forecast.

    Parameters
    ----------
    name : str
        Channel name (the loop input), e.g. ``"dP_pv"``.
    grid : PeriodGrid
        The period grid.
    forecast : float or (float, float) or strategy
        Constant forecast P_f [p.u.], > 0 (default drawn from 0.05 … 0.5 p.u.; Table 3 uses
        0.165 PV and 0.333 load).
    side, max_deviation
        Passed to :func:`budgets`.
    budget : bool or None
        Impose the budget ``zeta_l <= sum P / sum P_f <= zeta_u`` (None: hypothesis decides).
    box : {"paper", "wide"} or None
        ``"paper"``: per-period box = budget bounds, ``zeta_l P_f <= P <= zeta_u P_f`` (the
        paper's set); ``"wide"``: per-period bounds drawn independently in [0, 2 P_f]
        around the forecast, so that the budget binds (degenerate periods included).
    ramp : bool or None
        Add a ramp limit of 0.02 … 2 P_f per second [p.u./s].
    total_variation : bool or None
        Add a total-variation budget of 0.25 … 4 full swings (P_max − P_min) [p.u.].

    Returns
    -------
    SearchStrategy[BudgetSet]
        Every set contains the forecast (deviation ``x = 0``), so it is never empty.
    """
    owner = "budget_sets"
    if not isinstance(grid, PeriodGrid):
        raise argument_error(owner, f"grid={grid!r} must be a PeriodGrid")
    if box is not None:
        check_choice(owner, "box", box, _BOXES)
    for key, value in (("budget", budget), ("ramp", ramp), ("total_variation", total_variation)):
        _check_flag(owner, key, value)
    forecasts = _float_range(owner, "forecast", forecast)
    zetas = budgets(side=side, max_deviation=max_deviation)
    n = grid.n_periods
    unit = st.floats(0.0, 1.0, allow_nan=False)

    @st.composite
    def draw_set(draw) -> BudgetSet:
        f = draw(forecasts)
        zl, zu = draw(zetas)
        kind = box if box is not None else draw(st.sampled_from(_BOXES))
        if kind == "paper":
            p_min, p_max = zl * f, zu * f
            swing = p_max - p_min
        else:
            below = draw(st.lists(unit, min_size=n, max_size=n))
            above = draw(st.lists(unit, min_size=n, max_size=n))
            p_min = tuple(f - f * b for b in below)
            p_max = tuple(f + f * a for a in above)
            swing = max(hi - lo for lo, hi in zip(p_min, p_max))
        has_budget = draw(_flag(budget))
        r = f * draw(st.floats(0.02, 2.0)) if draw(_flag(ramp)) else None
        tv = None
        if draw(_flag(total_variation)) and swing > 0:
            tv = swing * draw(st.floats(0.25, 4.0))
        return BudgetSet(name=name, grid=grid, forecast=f, p_min=p_min, p_max=p_max,
                         zeta_l=zl if has_budget else None, zeta_u=zu if has_budget else None,
                         ramp=r, total_variation=tv)

    return draw_set()


_PAPER_SIDES = {"dP_pv": "lower", "dP_L": "upper"}


def joint_sets(grid: PeriodGrid | None = None, *, channels: Sequence[str] = ("dP_pv", "dP_L"),
               sides: Mapping[str, str] | None = None, forecast: float | tuple[float, float] = (0.05, 0.5),
               max_deviation: float = 0.5, budget: bool | None = None, box: str | None = None,
               ramp: bool | None = None, total_variation: bool | None = None, coupling: bool | None = False,
               dt: float = 0.01, max_horizon: float = 5.0) -> SearchStrategy[JointSet]:
    """Non-empty joint uncertainty sets over a small grid.

    Parameters
    ----------
    grid : PeriodGrid or None
        The grid; None draws one from :func:`period_grids` (``dt``, ``max_horizon``).
    channels : sequence of str
        Channel names = loop inputs (default the LFC loop's ``dP_pv``, ``dP_L``).
    sides : mapping or None
        Budget side per channel (see :func:`budgets`); default ``"lower"`` for ``dP_pv``
        (a PV drop, as in the paper), ``"upper"`` for ``dP_L`` (a load rise), else ``"both"``.
    forecast, max_deviation, budget, box, ramp, total_variation
        Passed to :func:`budget_sets` for every channel. ``ramp=False,
        total_variation=False`` keeps to box + budget sets (the closed form applies).
    coupling : bool or None
        Add one or two coupling rows ``A x <= b`` with ``b >= 0`` (default False).
    dt, max_horizon : float
        For the drawn grid [s].

    Returns
    -------
    SearchStrategy[JointSet]
        Every set contains ``x = 0`` (the forecast).
    """
    owner = "joint_sets"
    channels = tuple(channels)
    if not channels or len(set(channels)) != len(channels) or not all(isinstance(c, str) and c for c in channels):
        raise argument_error(owner, f"channels={channels!r} must be distinct non-empty names")
    sides = dict(sides or {})
    for key, value in sides.items():
        check_choice(owner, f"sides[{key!r}]", value, _SIDES)
        check_choice(owner, "sides key", key, channels)
    _check_flag(owner, "coupling", coupling)
    grids = st.just(grid) if grid is not None else period_grids(dt=dt, max_horizon=max_horizon)

    @st.composite
    def draw_joint(draw) -> JointSet:
        g = draw(grids)
        chs = tuple(draw(budget_sets(c, g, forecast=forecast, side=sides.get(c, _PAPER_SIDES.get(c, "both")),
                                     max_deviation=max_deviation, budget=budget, box=box, ramp=ramp,
                                     total_variation=total_variation)) for c in channels)
        A = b = None
        if draw(_flag(coupling)):
            size = len(chs) * g.n_periods
            m = draw(st.integers(1, 2))
            A = np.array(draw(st.lists(st.lists(st.floats(-1.0, 1.0), min_size=size, max_size=size),
                                       min_size=m, max_size=m)))
            reach = np.concatenate([np.maximum(-lo, hi) for lo, hi in (c.deviation_bounds() for c in chs)])
            frac = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=m, max_size=m)))
            b = frac * (np.abs(A) @ reach)
        return JointSet(chs, A, b)

    return draw_joint()


# --------------------------------------------------------------------------- trajectories

_CACHE_SIZE = 32
# id(joint) -> (joint, anchor, tol, [maximizer]). The value holds the joint itself, so an id
# cannot be reused by another set while its entry lives; the cache is bounded (FIFO).
_SET_CACHE: dict[int, tuple[JointSet, np.ndarray, float, list]] = {}


def _set_info(joint: JointSet) -> tuple[np.ndarray, float, list]:
    """An anchor point of the set, the membership tolerance it meets, a maximizer slot."""
    hit = _SET_CACHE.get(id(joint))
    if hit is not None and hit[0] is joint:
        return hit[1], hit[2], hit[3]
    slot: list = [None]  # the LinearMaximizer, built on first use
    anchor = np.zeros(joint.size)
    if not joint.contains(anchor):
        joint.feasibility()  # raises InfeasibleSetError naming the groups if empty
        anchor = _optimum(joint, anchor, slot)
        if not joint.contains(anchor):
            raise InvalidArgument(f"trajectories: found no point inside joint={joint!r} to start from "
                                  f"(the LP point violates the set by more than 1e-9)")
    # Exact membership (tol = 0) whenever the anchor allows it, as x = 0 does for every set of
    # joint_sets: draws then stay inside after scaling, where a 1e-9 slack would grow.
    tol = 0.0 if joint.contains(anchor, tol=0.0) else 1e-9
    if len(_SET_CACHE) >= _CACHE_SIZE:
        _SET_CACHE.pop(next(iter(_SET_CACHE)))
    _SET_CACHE[id(joint)] = (joint, anchor, tol, slot)
    return anchor, tol, slot


def _closed_form_ok(joint: JointSet) -> bool:
    return not joint.has_dynamics_limits()


def _optimum(joint: JointSet, c: np.ndarray, slot: list) -> np.ndarray:
    """A maximiser of ``c . x`` over the set (exact closed form, or the LP)."""
    if _closed_form_ok(joint):
        return maximize_closed_form(joint, c).stacked
    if slot[0] is None:
        slot[0] = LinearMaximizer(joint)
    return slot[0].solve(c).stacked


def _pull_in(joint: JointSet, anchor: np.ndarray, tol: float, y: np.ndarray) -> np.ndarray:
    """``y`` if it is in the set, else the farthest point of the segment anchor → y that is.

    The set is convex and contains ``anchor``, so the points of the segment inside it form an
    interval from the anchor; bisection finds its end. Every point returned passed
    ``joint.contains(point, tol)``.
    """
    if joint.contains(y, tol=tol):
        return y
    best, lo, hi = anchor, 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        trial = anchor + mid * (y - anchor)
        if joint.contains(trial, tol=tol):
            best, lo = trial, mid
        else:
            hi = mid
    return best


def _coeffs(size: int) -> SearchStrategy[np.ndarray]:
    return st.lists(st.floats(-1.0, 1.0), min_size=size, max_size=size).map(np.array)


@st.composite
def _vertex(draw, joint: JointSet, anchor: np.ndarray, tol: float, slot: list) -> np.ndarray:
    return _pull_in(joint, anchor, tol, _optimum(joint, draw(_coeffs(joint.size)), slot))


@st.composite
def _bang_bang(draw, joint: JointSet, anchor: np.ndarray, tol: float, slot: list) -> np.ndarray:
    n = joint.n_periods
    signs = []
    for _ in range(joint.n_channels):
        switches = draw(st.lists(st.integers(1, n - 1), max_size=min(4, n - 1), unique=True)) if n > 1 else []
        s = np.full(n, 1.0 if draw(st.booleans()) else -1.0)
        for k in sorted(switches):
            s[k:] = -s[k:]
        # A tiny ramp breaks ties so that the LP lands on a vertex, not the middle of a face.
        signs.append(s * (1.0 + 1e-3 * np.arange(n) / n))
    return _pull_in(joint, anchor, tol, _optimum(joint, np.concatenate(signs), slot))


@st.composite
def _step(draw, joint: JointSet, anchor: np.ndarray, tol: float, slot: list) -> np.ndarray:
    n = joint.n_periods
    parts = list(joint.split(anchor))
    for i, ch in enumerate(joint.channels):
        lo, hi = ch.deviation_bounds()
        k = draw(st.integers(0, n - 1))
        a = draw(st.floats(-1.0, 1.0))
        base = parts[i]
        room = (hi - base)[k:].min() if a >= 0 else (base - lo)[k:].min()
        level = a * max(room, 0.0)
        ramp = np.zeros(n)
        if ch.ramp_step is not None and ch.ramp_step > 0:
            # The steepest step the ramp limit allows: a saturated ramp.
            ramp[k:] = np.sign(level) * np.minimum(abs(level), ch.ramp_step * np.arange(1, n - k + 1))
        else:
            ramp[k:] = level
        parts[i] = base + ramp
    return _pull_in(joint, anchor, tol, np.concatenate(parts))


@st.composite
def _interior(draw, joint: JointSet, anchor: np.ndarray, tol: float, slot: list) -> np.ndarray:
    m = draw(st.integers(1, 3))
    points = [anchor] + [_optimum(joint, draw(_coeffs(joint.size)), slot) for _ in range(m)]
    w = np.array(draw(st.lists(st.integers(1, 100), min_size=m + 1, max_size=m + 1)), dtype=float)
    return _pull_in(joint, anchor, tol, (w / w.sum()) @ np.vstack(points))


_KIND_STRATEGIES = {"step": _step, "bang_bang": _bang_bang, "vertex": _vertex, "interior": _interior}


def trajectories(joint: JointSet, kinds: Sequence[str] = TRAJECTORY_KINDS,
                 seeds: Sequence[np.ndarray] = ()) -> SearchStrategy[np.ndarray]:
    """Disturbance deviations ``x = P - P_f`` inside ``joint``, stacked, shape ``(joint.size,)`` [p.u.].

    Kinds (:data:`TRAJECTORY_KINDS`):

    ``"step"``
        a step per channel at a drawn period (a saturated ramp under a ramp limit);
    ``"bang_bang"``
        the point of the set that best follows a switching sign pattern (≤ 4 switches per
        channel): between the box bounds, exactly so without ramp/TV/coupling limits;
    ``"vertex"``
        a maximiser of a random linear functional ``c . x`` (closed form or LP);
    ``"interior"``
        a convex combination of vertices and the set's anchor point.

    Candidates that leave the set (a step against the budget, solver round-off) are pulled
    back along the segment to an anchor point of the set (the forecast ``x = 0`` when it is
    inside), so **every drawn x satisfies** ``joint.contains(x)``; exactly
    (``joint.contains(x, tol=0)``) when the anchor does, as for every set of
    :func:`joint_sets`.

    Parameters
    ----------
    joint : JointSet
        The set, non-empty.
    kinds : sequence of str
        The kinds to draw from (default all, shrinking towards steps).
    seeds : sequence of numpy.ndarray
        Extra points to draw as they are, e.g. the worst case ``np.concatenate(wc.x)`` of
        :func:`worstcase.worst_peak` when testing a non-linear variant of a loop. Each must be
        in the set.

    Returns
    -------
    SearchStrategy[numpy.ndarray]
        Use :func:`worstcase.to_inputs` to turn a draw into loop inputs.

    Raises
    ------
    hypothesis.errors.InvalidArgument
        On an unknown kind or a seed outside the set.
    worstcase.InfeasibleSetError
        When the set is empty (on the first draw).
    """
    owner = "trajectories"
    if not isinstance(joint, JointSet):
        raise argument_error(owner, f"joint={joint!r} must be a JointSet")
    kinds = tuple(kinds)
    if not kinds and not seeds:
        raise argument_error(owner, "kinds=() and seeds=(): nothing to draw")
    for k in kinds:
        check_choice(owner, "kinds", k, TRAJECTORY_KINDS)
    points = []
    for i, s in enumerate(seeds):
        x = joint.stack(np.asarray(s, dtype=float))
        if not joint.contains(x):
            raise argument_error(owner, f"seeds[{i}] is not in the set (joint.contains is False)")
        points.append(x)

    @st.composite
    def draw_x(draw) -> np.ndarray:
        anchor, tol, slot = _set_info(joint)
        options = list(kinds) + (["seed"] if points else [])
        kind = draw(st.sampled_from(options))
        if kind == "seed":
            return draw(st.sampled_from(points)).copy()
        return draw(_KIND_STRATEGIES[kind](joint, anchor, tol, slot))

    return draw_x()


# --------------------------------------------------------------------------- plants and loops


def lfc_parameters(base: LFCParameters | None = None,
                   **ranges: float | tuple[float, float] | SearchStrategy[float]) -> SearchStrategy[LFCParameters]:
    """LFC plant parameters in physical ranges.

    Parameters
    ----------
    base : LFCParameters or None
        None: fields not given in ``ranges`` take :data:`LFC_RANGES` (H, D, R, T_g, T_d) or
        their Appendix A value (f0, T_vsc, T_lc). A parameter set (e.g.
        :data:`~plants.APPENDIX_A_LFC`): fields not given are fixed at its values.
    **ranges
        Any field of :class:`~plants.LFCParameters` (``R, T_g, T_d, f0, H, D, T_vsc, T_lc``)
        as a fixed number, a ``(lo, hi)`` range or a float strategy.

    Returns
    -------
    SearchStrategy[LFCParameters]
        Some draws make unstable loops; :func:`stable_lfc_loops` filters them.

    Examples
    --------
    Only the inertia varies, everything else as in Appendix A:

    >>> params = lfc_parameters(APPENDIX_A_LFC, H=(2.0, 8.0))  # doctest: +SKIP
    """
    owner = "lfc_parameters"
    if base is not None and not isinstance(base, LFCParameters):
        raise argument_error(owner, f"base={base!r} must be LFCParameters or None")
    names = LFCParameters.__dataclass_fields__
    for key in ranges:
        check_choice(owner, "parameter", key, tuple(names))
    fields = {}
    for key in names:
        default = getattr(base, key) if base is not None else LFC_RANGES.get(key, getattr(APPENDIX_A_LFC, key))
        fields[key] = _float_range(owner, key, ranges.get(key, default))
    return st.builds(LFCParameters, **fields)


@lru_cache(maxsize=64)
def _build_loop(params: LFCParameters, controller: str, K_i: float, q_order: int, q_lambda: float,
                delay: float, dt: float) -> ClosedLoop:
    dobc = lfc_dobc(params, q_order, q_lambda) if controller == "dobc" else None
    return lfc_loop(params, Integral(K_i), dobc, delay=delay, dt=dt)


def lfc_loops(params: LFCParameters | SearchStrategy[LFCParameters] | None = None, *,
              controller: str | None = None, K_i: float | tuple[float, float] | SearchStrategy[float] = 0.2,
              q_order: int = 3, q_lambda: float | tuple[float, float] | SearchStrategy[float] = 0.01,
              delay: float | Sequence[float] = 0.0, dt: float = 0.01) -> SearchStrategy[ClosedLoop]:
    """LFC closed loops (paper Fig. LFC): integral, or DOBC + integral; stable or not.

    Parameters
    ----------
    params : LFCParameters, strategy or None
        The plant (default :func:`lfc_parameters`).
    controller : {"integral", "dobc"} or None
        None draws either.
    K_i : float, (lo, hi) or strategy
        Integral gain [p.u./(Hz·s)] (default 0.2, docs/reproduction.md).
    q_order, q_lambda
        DOBC Q-filter 1/(λs+1)ⁿ (default n = 3, λ = 0.01 s).
    delay : float or sequence of float
        Measurement delay [s] (a sequence: drawn from it); multiples of ``dt``.
    dt : float
        Sample time [s] (default 0.01 s: coarse and fast; the paper's runs use 1 ms).

    Returns
    -------
    SearchStrategy[ClosedLoop]
        Loops are cached by their parameters (64 most recent), so shrinking is cheap.
    """
    owner = "lfc_loops"
    if params is None:
        params = lfc_parameters()
    if isinstance(params, LFCParameters):
        params = st.just(params)
    if not isinstance(params, SearchStrategy):
        raise argument_error(owner, f"params={params!r} must be LFCParameters, a strategy or None")
    if controller is not None:
        check_choice(owner, "controller", controller, CONTROLLER_KINDS)
    delays = (delay,) if isinstance(delay, (int, float)) else tuple(delay)
    for d in delays:
        if not (isinstance(d, (int, float)) and math.isfinite(d) and d >= 0 and (d == 0 or _on_dt(d, dt))):
            raise argument_error(owner, f"delay={d!r} must be 0 or a positive multiple of dt={dt!r} [s]")
    gains = _float_range(owner, "K_i", K_i)
    lams = _float_range(owner, "q_lambda", q_lambda)
    kinds = st.sampled_from(CONTROLLER_KINDS) if controller is None else st.just(controller)

    @st.composite
    def draw_loop(draw) -> ClosedLoop:
        kind = draw(kinds)
        lam = draw(lams) if kind == "dobc" else 0.0
        return _build_loop(draw(params), kind, draw(gains), q_order, lam, draw(st.sampled_from(delays)), dt)

    return draw_loop()


def stable_lfc_loops(params: LFCParameters | SearchStrategy[LFCParameters] | None = None,
                     **kwargs) -> SearchStrategy[ClosedLoop]:
    """:func:`lfc_loops` restricted to asymptotically stable loops (``loop.stable``).

    Unstable draws are rejected (hypothesis ``filter``), which the default ranges keep rare;
    narrow the ranges if hypothesis reports too many filtered examples.
    """
    return lfc_loops(params, **kwargs).filter(lambda loop: loop.stable)


# --------------------------------------------------------------------------- campaign specs
