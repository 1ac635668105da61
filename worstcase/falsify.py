"""A lower bound on the worst peak-type objective of a loop with limits: falsification by sequential LP.

The objective is one of the registry's peak-type objectives (:mod:`worstcase.objectives`):
``"peak"`` (max |y|), ``"nadir"`` (the depth −min y) or ``"rocof"`` (max |Δy|/dt), always in
the *maximised* sense. The search starts from the exact linear worst case of the loop's linear
part (:func:`worstcase.worst_case`) and from ``n_random_seeds`` further points: vertices of the
set that maximise a random linear objective drawn from ``numpy.random.default_rng(seed)``. From
the best start it improves by sequential linear programming. Each step is

1. one simulation of the limited loop (:func:`controllers.simulate_limited`), which fixes the
   active piece of every element at every sample and the peak sample k* with its sign;
2. the gradient of the objective at k* on those pieces, by one adjoint pass
   (:func:`controllers.limited.sample_gradient`; two for RoCoF), summed per period;
3. one LP over the set's own inequality form (:meth:`JointSet.inequality_form`) with a box
   trust region about the current point, solved by HiGHS. The LP is built once; a step
   changes only its cost and its column bounds, and the dual simplex restarts from the last
   basis. The periods after k* do not move y[k*]: their gradient is zero, every value in
   the trust region ties, and the LP would send them to an arbitrary vertex of the tie,
   which reshapes every later peak. They stay where they are (a zero-width trust region).

A step that raises the simulated objective is taken; when the model predicted it well (ratio
≥ :data:`TRUST_GOOD_RATIO`) the trust region doubles. A step that does not is rejected and the
trust region shrinks to the maximiser of the quadratic through the current value, the
predicted slope and the simulated value (the classical backtracking interpolation), kept
within [1/:data:`TRUST_SHRINK_MAX`, 1/:data:`TRUST_SHRINK`] of it: a step that lost much is
cut hard, without a simulation per halving. When the LP sees no ascent, or the trust region
falls below ``trust_min``, the search linearises the next of the trajectory's
``peak_candidates`` largest peaks instead (a later peak of a growing oscillation may be raised
where the largest cannot); when none is left, or after ``patience`` simulations without a new
best, or at ``max_simulations``, it stops. The LP's points satisfy the set's
constraints, so every iterate lies in the set (checked with :meth:`JointSet.contains`).
Deterministic for a seed. The result is a lower bound: the simulated objective of a point of
the set, never a worst case.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import highspy
import numpy as np

from controllers import LimitedLoop, LimitedResponse, simulate_limited
from controllers.limited import sample_gradient

from .linear import HIGHS_OPTIONS, HIGHS_THREADS, SolverError
from .objectives import Objective, peak_type_objective
from .peak import worst_case
from .response import to_inputs
from .sets import InequalityForm, JointSet

__all__ = ["Falsification", "falsify", "TRUST_MIN", "TRUST_GROWTH", "TRUST_SHRINK", "TRUST_SHRINK_MAX",
           "TRUST_GOOD_RATIO", "PEAK_CANDIDATES", "N_RANDOM_SEEDS", "PATIENCE", "SetExitError",
           "complete_auxiliaries"]

TRUST_MIN = 1e-3
"""Smallest trust region, as a fraction of each coordinate's box width; below it the search moves on."""
TRUST_GROWTH, TRUST_SHRINK = 2.0, 2.0
"""Trust-region factor after a well-predicted ascent (×2, at most 1), and the least cut after a
rejected step (÷2 at least)."""
TRUST_SHRINK_MAX = 10.0
"""The largest cut of the trust region after one rejected step (÷10 at most): the quadratic
interpolation is a model too, and a far-off step says little about the slope near the point."""
TRUST_GOOD_RATIO = 0.5
"""Simulated / predicted ascent at or above which an accepted step grows the trust region."""
PEAK_CANDIDATES = 2
"""Local maxima of the objective's series (largest first, one period apart) whose linearisation
the search tries in turn."""
PATIENCE = 10
"""Simulations without a new best after which the search stops: about one candidate's worth
(a trust region cut from 1 to :data:`TRUST_MIN` takes between log10(1000) = 3 and log2(1000)
≈ 10 rejected steps), so a search stops once it has spent a whole candidate's steps in vain."""
N_RANDOM_SEEDS = 2
"""Default random start vertices besides the linear worst case. The limits move the worst case
away from the linear one (on the paper's Integral loop a random vertex starts higher), so a
few cheap vertices hedge the start; each costs one simulation and one LP."""


class SetExitError(RuntimeError):
    """An iterate left the uncertainty set (an LP solver tolerance beyond the set's own)."""


@dataclass(frozen=True, slots=True, eq=False)
class Falsification:
    """A lower bound on the worst objective of a limited loop over a set.

    Attributes
    ----------
    value : float
        Simulated objective of ``x`` in the maximised sense [output unit; RoCoF: output unit/s]:
        peak |y|, nadir depth −min y, or max |Δy|/dt. A lower bound on the worst case.
    t_peak : float
        Time of the objective's sample [s] (RoCoF: the end of the steepest sample step).
    x : tuple of numpy.ndarray
        The per-channel deviations [p.u.] (a point of the set).
    inputs : dict
        ``x`` as loop inputs (:func:`worstcase.to_inputs`).
    trajectory : LimitedResponse
        The limited loop's response to ``x``.
    simulations : int
        Limited-loop simulations used (seeds and steps).
    solve_time : float
        Wall time [s], linear seed included.
    history : tuple of float
        The best value after each simulation.
    seed_values : dict[str, float]
        The value of each start point (``"linear"``, ``"random0"``...).
    objective : str
        The registry name of the objective (``"peak"``, ``"nadir"``, ``"rocof"``).
    time_split : dict[str, float]
        Wall time [s] of the parts of ``solve_time``: ``"linear_seed"`` (the linear engine's
        worst case), ``"simulate"`` (the limited-loop simulations), ``"gradient"`` (the adjoint
        passes) and ``"lp"`` (the HiGHS model, its solves and the random seeds' vertices).
    status : str
        ``"lower bound only"``.
    """

    value: float
    t_peak: float
    x: tuple[np.ndarray, ...]
    inputs: dict
    trajectory: LimitedResponse = field(repr=False)
    simulations: int
    solve_time: float
    history: tuple[float, ...]
    seed_values: dict[str, float]
    objective: str = "peak"
    time_split: dict[str, float] = field(default_factory=dict)
    status: str = "lower bound only"


def _series(obj: Objective, y: np.ndarray, dt: float) -> np.ndarray:
    """The quantity whose largest signed sample is maximised: y, or Δy/dt for a derivative objective."""
    return np.diff(y) / dt if obj.derivative else y


def _best_sample(obj: Objective, s: np.ndarray) -> tuple[float, int, float]:
    """(value, sample, sign) of max over samples and the objective's signs of sign·s."""
    best = (-np.inf, 0, 1.0)
    for sign in obj.signs:
        k = int(np.argmax(sign * s))
        if sign * s[k] > best[0]:
            best = (float(sign * s[k]), k, sign)
    return best


class _SetLP:
    """``max c·z`` over ``G z <= h``, ``lo <= z <= hi`` in one HiGHS model, built once: a step
    changes only the cost and the column bounds (the trust region), and the dual simplex
    restarts from the last basis."""

    __slots__ = ("_h", "_cols", "form")

    def __init__(self, form: InequalityForm) -> None:
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("threads", HIGHS_THREADS)
        for key, value in HIGHS_OPTIONS.items():  # tighter than the set's membership test (1e-9)
            h.setOptionValue(key, value)
        G = form.G.tocsc()
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = form.n_z, G.shape[0]
        lp.col_cost_, lp.col_lower_, lp.col_upper_ = np.zeros(form.n_z), form.lo, form.hi
        lp.row_lower_, lp.row_upper_ = np.full(G.shape[0], -highspy.kHighsInf), form.h
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = G.indptr, G.indices, G.data
        lp.sense_ = highspy.ObjSense.kMaximize
        h.passModel(lp)
        self._h, self.form = h, form
        self._cols = np.arange(form.n_z, dtype=np.int32)

    def solve(self, cost: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The maximiser, clipped to the set's boxes (HiGHS may overshoot a bound by its tolerance)."""
        h, n = self._h, self._cols.size
        h.changeColsCost(n, self._cols, np.asarray(cost, float))
        h.changeColsBounds(n, self._cols, np.asarray(lo, float), np.asarray(hi, float))
        h.run()
        status = h.getModelStatus()
        if status != highspy.HighsModelStatus.kOptimal:
            # The tight tolerances can stall from a warm basis (worstcase.linear): once more from scratch.
            h.clearSolver()
            h.run()
            status = h.getModelStatus()
        if status != highspy.HighsModelStatus.kOptimal:
            raise SolverError(f"falsify: LP status={h.modelStatusToString(status)!r}")
        return np.clip(np.array(h.getSolution().col_value), self.form.lo, self.form.hi)


def complete_auxiliaries(form: InequalityForm, x: np.ndarray) -> np.ndarray:
    """A point ``x`` of the set with feasible values of the set's auxiliaries (total variation), by one LP."""
    return _with_auxiliaries(_SetLP(form) if form.n_z > form.n_x else None, form, x)


def _with_auxiliaries(lp: _SetLP | None, form: InequalityForm, x: np.ndarray) -> np.ndarray:
    if form.n_z == form.n_x:
        return np.asarray(x, float)
    return lp.solve(np.zeros(form.n_z), np.concatenate([x, form.lo[form.n_x:]]), np.concatenate([x, form.hi[form.n_x:]]))


@dataclass(slots=True)
class _Search:
    """The bookkeeping of one search: the loop, the set, the objective, the evaluations so far."""

    loop: LimitedLoop
    joint: JointSet
    output: str
    obj: Objective
    lp: _SetLP
    n_seeds: int = 0
    sims: int = 0
    history: list = field(default_factory=list)
    best: tuple | None = None  # (value, z, response, k)
    times: dict = field(default_factory=lambda: dict.fromkeys(("linear_seed", "simulate", "gradient", "lp"), 0.0))

    def timed(self, part: str, fn, *args):
        """``fn(*args)``, its wall time added to ``times[part]``."""
        t0 = time.perf_counter()
        out = fn(*args)
        self.times[part] += time.perf_counter() - t0
        return out

    def evaluate(self, z: np.ndarray) -> tuple[float, LimitedResponse]:
        x = z[: self.joint.size]
        if not self.joint.contains(x):
            raise SetExitError(f"falsify: iterate {self.sims} leaves the set")
        r = self.timed("simulate", simulate_limited, self.loop, to_inputs(self.joint, x), self.joint.grid.horizon,
                       (self.output,))
        value, k, _ = _best_sample(self.obj, _series(self.obj, r[self.output][0], self.loop.dt))
        self.sims += 1
        if self.best is None or value > self.best[0]:
            self.best = (value, z, r, k)
        self.history.append(self.best[0])
        return value, r

    def stale(self, patience: int | None) -> bool:
        """Whether the last ``patience`` simulations (after the seeds) found no new best."""
        h = self.history
        return patience is not None and len(h) > patience + self.n_seeds and h[-1] == h[-1 - patience]

    def candidates(self, r: LimitedResponse, count: int) -> list[tuple[int, float]]:
        """The ``count`` largest local maxima of the objective's series, one period apart, largest
        first, with their signs."""
        s = _series(self.obj, r[self.output][0], self.loop.dt)
        spacing = round(self.joint.grid.tau / self.loop.dt)
        picks: list[tuple[float, int, float]] = []
        for sign in self.obj.signs:
            a = sign * s
            inner = (a[1:-1] >= a[:-2]) & (a[1:-1] >= a[2:])
            ks = np.concatenate([[0] if a.size > 1 and a[0] >= a[1] else [], np.flatnonzero(inner) + 1, [a.size - 1]])
            picks += [(float(a[k]), int(k), sign) for k in ks.astype(int) if a[k] > 0]
        out: list[tuple[int, float]] = []
        for _, k, sign in sorted(picks, key=lambda p: (-p[0], p[1])):
            if all(abs(k - j) >= spacing for j, _ in out):
                out.append((k, sign))
            if len(out) == count:
                break
        return out

    def gradient(self, r: LimitedResponse, k: int, sign: float) -> np.ndarray:
        """sign·∂ s[k]/∂ z (s the objective's series), per-sample gradients summed over each period
        (zeros for the auxiliaries)."""
        if self.obj.derivative:
            g = (self._sample_gradient(r, k + 1) - self._sample_gradient(r, k)) / self.loop.dt
        else:
            g = self._sample_gradient(r, k)
        n_p = self.joint.grid.n_periods
        idx = np.minimum((np.arange(g.shape[1]) - self.lead) // round(self.joint.grid.tau / self.loop.dt), n_p - 1)
        keep = idx >= 0
        out = np.zeros(self.lp.form.n_z)
        for c, name in enumerate(self.joint.names):
            row = g[self.loop.inputs.index(name)]
            out[c * n_p:(c + 1) * n_p] = np.bincount(idx[keep], weights=row[keep], minlength=n_p)
        return sign * out

    @property
    def lead(self) -> int:
        """Samples before the set's first period."""
        grid = self.joint.grid
        return round(grid.t0 / grid.tau) * round(grid.tau / self.loop.dt)

    def _sample_gradient(self, r: LimitedResponse, k: int) -> np.ndarray:
        return self.timed("gradient", sample_gradient, self.loop, r, self.output, k, 0, self.lead)

    def solve(self, cost: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """:meth:`_SetLP.solve`, timed."""
        return self.timed("lp", self.lp.solve, cost, lo, hi)


def _seeds(search: _Search, n_random: int, seed: int) -> dict[str, np.ndarray]:
    """Start points: the linear worst case, then vertices of random linear objectives."""
    form, joint = search.lp.form, search.joint
    wc = search.timed("linear_seed", worst_case, search.loop.linear, joint, search.obj.name, search.output)
    seeds = {"linear": search.timed("lp", _with_auxiliaries, search.lp, form, joint.stack(wc.x))}
    rng = np.random.default_rng(seed)
    for i in range(n_random):
        c = np.concatenate([rng.standard_normal(form.n_x), np.zeros(form.n_z - form.n_x)])
        seeds[f"random{i}"] = search.solve(c, form.lo, form.hi)
    return seeds


def _shrink(predicted: float, actual: float) -> float:
    """Factor of the trust region after a rejected step: the maximiser α* = P / (2 (P − A)) of the
    quadratic with slope P (predicted ascent) and value A (simulated change) at the full step,
    within [1/TRUST_SHRINK_MAX, 1/TRUST_SHRINK]."""
    alpha = predicted / (2.0 * (predicted - actual))
    return min(1.0 / TRUST_SHRINK, max(1.0 / TRUST_SHRINK_MAX, alpha))


def _check(loop: LimitedLoop, output: str, max_simulations, n_random_seeds, trust, trust_min, peak_candidates,
           patience) -> None:
    if patience is not None and not (isinstance(patience, int) and patience >= 1):
        raise ValueError(f"falsify: patience={patience!r} must be None or an int >= 1")
    if not (isinstance(n_random_seeds, int) and n_random_seeds >= 0):
        raise ValueError(f"falsify: n_random_seeds={n_random_seeds!r} must be an int >= 0")
    if not (isinstance(max_simulations, int) and max_simulations >= 1 + n_random_seeds):
        raise ValueError(f"falsify: max_simulations={max_simulations!r} must be an int >= 1 + n_random_seeds")
    if not 0 < trust <= 1 or not 0 < trust_min <= trust:
        raise ValueError(f"falsify: trust={trust!r}, trust_min={trust_min!r} must satisfy 0 < trust_min <= trust <= 1")
    if output not in loop.outputs:
        raise ValueError(f"falsify: output={output!r} not in loop outputs {list(loop.outputs)}")
    if not (isinstance(peak_candidates, int) and peak_candidates >= 1):
        raise ValueError(f"falsify: peak_candidates={peak_candidates!r} must be an int >= 1")


def falsify(loop: LimitedLoop, joint: JointSet, output: str = "df", *, objective: str = "peak",
            max_simulations: int = 400, n_random_seeds: int = N_RANDOM_SEEDS, seed: int = 0, trust: float = 1.0,
            trust_min: float = TRUST_MIN, peak_candidates: int = PEAK_CANDIDATES,
            patience: int | None = PATIENCE) -> Falsification:
    """A lower bound on the worst objective of ``output`` of a limited loop over ``joint`` (module docstring).

    Parameters
    ----------
    loop : LimitedLoop
        The loop with its limits.
    joint : JointSet
        The uncertainty set (on the loop's inputs; its grid sets the horizon).
    output : str
        The output whose objective is maximised.
    objective : str
        A peak-type objective of :mod:`worstcase.objectives`: ``"peak"``, ``"nadir"`` or ``"rocof"``.
    max_simulations : int
        Most limited-loop simulations, seeds included (>= 1 + n_random_seeds).
    n_random_seeds : int
        Random vertices tried besides the linear worst case (>= 0; :data:`N_RANDOM_SEEDS`).
    seed : int
        Seed of the random vertices.
    trust : float
        Initial trust region, a fraction of each coordinate's box width (0, 1].
    trust_min : float
        Move to the next peak candidate once the trust region falls below this fraction.
    peak_candidates : int
        Peaks of the current trajectory whose linearisation is tried in turn (>= 1).
    patience : int or None
        Stop after this many simulations without a new best (>= 1; :data:`PATIENCE`); None:
        only the candidates and ``max_simulations`` stop the search.

    Returns
    -------
    Falsification

    Raises
    ------
    ObjectiveNotSupportedError
        An energy objective (ISE, IAE) or another objective that is not peak-type.
    """
    obj = peak_type_objective(objective, "falsify")
    _check(loop, output, max_simulations, n_random_seeds, trust, trust_min, peak_candidates, patience)
    t0 = time.perf_counter()
    form = joint.inequality_form()
    t_lp = time.perf_counter()
    search = _Search(loop, joint, output, obj, _SetLP(form), 1 + n_random_seeds)
    search.times["lp"] += time.perf_counter() - t_lp
    seed_values = {name: search.evaluate(z)[0] for name, z in _seeds(search, n_random_seeds, seed).items()}
    value, z, r, _ = search.best
    width = form.hi - form.lo
    aux = np.arange(form.n_z) >= form.n_x
    start_trust = trust
    targets = search.candidates(r, peak_candidates)
    while search.sims < max_simulations and targets and not search.stale(patience):
        g = search.gradient(r, *targets[0])
        # Periods the linearised sample does not see (after it) stay put: the LP would move them
        # to any vertex of its tie, and they shape every later peak.
        radius = np.where(g != 0.0, trust * width, 0.0)
        lo = np.where(aux, form.lo, np.maximum(form.lo, z - radius))
        hi = np.where(aux, form.hi, np.minimum(form.hi, z + radius))
        z_new = search.solve(g, lo, hi)
        predicted = float(g @ (z_new - z))
        # No predicted ascent (a stationary point on these pieces) or no room left: the next peak.
        stalled = predicted <= 1e-12 * max(1.0, abs(value))
        if not stalled:
            new_value, r_new = search.evaluate(z_new)
            if new_value > value:
                if new_value - value >= TRUST_GOOD_RATIO * predicted:
                    trust = min(1.0, TRUST_GROWTH * trust)
                value, z, r = new_value, z_new, r_new
                targets = search.candidates(r, peak_candidates)
                continue
            trust *= _shrink(predicted, new_value - value)
        if stalled or trust < trust_min:
            targets, trust = targets[1:], start_trust
    value, z, r, k = search.best
    x = joint.split(z[: joint.size])
    t_k = r.t[k + 1] if obj.derivative else r.t[k]
    return Falsification(value, float(t_k), tuple(np.array(p) for p in x), to_inputs(joint, z[: joint.size]), r,
                         search.sims, time.perf_counter() - t0, tuple(search.history), seed_values, obj.name,
                         dict(search.times))
