"""A lower bound on the worst peak of a loop with limits: falsification by sequential LP.

The search starts from the exact linear worst case of the loop's linear part
(:func:`worstcase.worst_peak`) and from ``n_random_seeds`` further points: vertices of the set
that maximise a random linear objective drawn from ``numpy.random.default_rng(seed)``. From the
best start it improves by sequential linear programming. Each step is

1. one simulation of the limited loop (:func:`controllers.simulate_limited`), which fixes the
   active piece of every element at every sample and the peak sample k* with its sign;
2. the gradient of the output at k* on those pieces, by one adjoint pass
   (:func:`controllers.limited.sample_gradient`), summed per period;
3. one LP over the set's own inequality form (:meth:`JointSet.inequality_form`) with a box
   trust region about the current point, solved by HiGHS.

A step that raises the simulated peak is taken and doubles the trust region; one that does
not halves it. When the LP sees no ascent, or the trust region falls below ``trust_min``, the
search linearises the next of the trajectory's ``peak_candidates`` largest peaks instead (a
later peak of a growing oscillation may be raised where the largest cannot). The LP's points
satisfy the set's constraints, so every iterate lies in the set (checked with
:meth:`JointSet.contains`). Deterministic for a seed. The result is a lower bound: the
simulated peak of a point of the set, never a worst case.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog

from controllers import LimitedLoop, LimitedResponse, simulate_limited
from controllers.limited import sample_gradient

from .linear import SolverError
from .peak import worst_peak
from .response import to_inputs
from .sets import JointSet

__all__ = ["Falsification", "falsify", "TRUST_MIN", "TRUST_GROWTH", "TRUST_SHRINK", "PEAK_CANDIDATES", "SetExitError",
           "complete_auxiliaries"]

TRUST_MIN = 1e-3
"""Smallest trust region, as a fraction of each coordinate's box width; below it the search moves on."""
TRUST_GROWTH, TRUST_SHRINK = 2.0, 2.0
"""Trust-region factors after a step that raises the peak (×2, at most 1) and one that does not (÷2)."""
PEAK_CANDIDATES = 2
"""Local maxima of |y| (largest first, one period apart) whose linearisation the search tries in turn."""


class SetExitError(RuntimeError):
    """An iterate left the uncertainty set (an LP solver tolerance beyond the set's own)."""


@dataclass(frozen=True, slots=True, eq=False)
class Falsification:
    """A lower bound on the worst peak of a limited loop over a set.

    Attributes
    ----------
    value : float
        Simulated peak |output| of ``x`` [output unit]: a lower bound on the worst case.
    t_peak : float
        Time of the peak [s].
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
        The peak of each start point (``"linear"``, ``"random0"``...).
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
    status: str = "lower bound only"


@dataclass(slots=True)
class _Search:
    """The bookkeeping of one search: the loop, the set, the evaluations so far."""

    loop: LimitedLoop
    joint: JointSet
    output: str
    k0: int
    sims: int = 0
    history: list = field(default_factory=list)
    best: tuple | None = None  # (value, z, response, k, sign)

    def evaluate(self, z: np.ndarray) -> tuple[float, LimitedResponse, int, float]:
        x = z[: self.joint.size]
        if not self.joint.contains(x):
            raise SetExitError(f"falsify: iterate {self.sims} leaves the set")
        r = simulate_limited(self.loop, to_inputs(self.joint, x), self.joint.grid.horizon, (self.output,))
        y = r[self.output][0]
        k = self.k0 + int(np.argmax(np.abs(y[self.k0:])))
        value, sign = float(abs(y[k])), (1.0 if y[k] >= 0 else -1.0)
        self.sims += 1
        if self.best is None or value > self.best[0]:
            self.best = (value, z, r, k, sign)
        self.history.append(self.best[0])
        return value, r, k, sign


def _peak_candidates(y: np.ndarray, k0: int, count: int, spacing: int) -> list[tuple[int, float]]:
    """The ``count`` largest local maxima of |y| from sample k0 on, at least ``spacing`` samples apart,
    largest first, with their signs."""
    a = np.abs(y)
    ks = [k for k in range(k0, a.size) if a[k] >= a[k - 1] and (k + 1 == a.size or a[k] >= a[k + 1])]
    out: list[int] = []
    for k in sorted(ks, key=lambda k: -a[k]):
        if all(abs(k - j) >= spacing for j in out):
            out.append(k)
        if len(out) == count:
            break
    return [(k, 1.0 if y[k] >= 0 else -1.0) for k in out]


def _period_gradient(search: _Search, r: LimitedResponse, k: int, sign: float, n_z: int) -> np.ndarray:
    """sign·∂ y[k]/∂ z, the per-sample gradient summed over each period (zeros for auxiliaries)."""
    grid = search.joint.grid
    q = round(grid.tau / search.loop.dt)
    lead = round(grid.t0 / grid.tau) * q
    g = sample_gradient(search.loop, r, search.output, k, first=lead)
    n_p = grid.n_periods
    idx = np.minimum((np.arange(g.shape[1]) - lead) // q, n_p - 1)
    out = np.zeros(n_z)
    for c, name in enumerate(search.joint.names):
        row = g[search.loop.inputs.index(name)]
        keep = idx >= 0
        out[c * n_p:(c + 1) * n_p] = np.bincount(idx[keep], weights=row[keep], minlength=n_p)
    return sign * out


_LP_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
"""HiGHS tolerances tighter than the set's membership test (1e-9), so that LP points lie in the set."""


def _lp(form, cost: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """argmax cost·z over G z <= h, lo <= z <= hi (HiGHS dual simplex)."""
    res = linprog(-cost, A_ub=form.G if form.G.shape[0] else None, b_ub=form.h if form.G.shape[0] else None,
                  bounds=np.column_stack([lo, hi]), method="highs-ds", options=_LP_OPTIONS)
    if res.status != 0:
        raise SolverError(f"falsify: LP status={res.status} ({res.message})")
    return np.clip(res.x, form.lo, form.hi)


def complete_auxiliaries(form, x: np.ndarray) -> np.ndarray:
    """A point ``x`` of the set with feasible values of the set's auxiliaries (total variation), by one LP."""
    if form.n_z == form.n_x:
        return np.asarray(x, float)
    return _lp(form, np.zeros(form.n_z), np.concatenate([x, form.lo[form.n_x:]]),
               np.concatenate([x, form.hi[form.n_x:]]))


def _seeds(loop: LimitedLoop, joint: JointSet, form, output: str, n_random: int, seed: int) -> dict[str, np.ndarray]:
    """Start points: the linear worst case, then vertices of random linear objectives."""
    wc = worst_peak(loop.linear, joint, output)
    seeds = {"linear": complete_auxiliaries(form, joint.stack(wc.x))}
    rng = np.random.default_rng(seed)
    for i in range(n_random):
        c = np.concatenate([rng.standard_normal(form.n_x), np.zeros(form.n_z - form.n_x)])
        seeds[f"random{i}"] = _lp(form, c, form.lo, form.hi)
    return seeds


def falsify(loop: LimitedLoop, joint: JointSet, output: str = "df", *, max_simulations: int = 400,
            n_random_seeds: int = 2, seed: int = 0, trust: float = 1.0, trust_min: float = TRUST_MIN,
            peak_candidates: int = PEAK_CANDIDATES) -> Falsification:
    """A lower bound on the worst peak |output| of a limited loop over ``joint`` (module docstring).

    Parameters
    ----------
    loop : LimitedLoop
        The loop with its limits.
    joint : JointSet
        The uncertainty set (on the loop's inputs; its grid sets the horizon).
    output : str
        The output whose peak is maximised.
    max_simulations : int
        Most limited-loop simulations, seeds included (>= 1).
    n_random_seeds : int
        Random vertices tried besides the linear worst case (>= 0).
    seed : int
        Seed of the random vertices.
    trust : float
        Initial trust region, a fraction of each coordinate's box width (0, 1].
    trust_min : float
        Move to the next peak candidate once the trust region falls below this fraction.
    peak_candidates : int
        Peaks of the current trajectory whose linearisation is tried in turn (>= 1).

    Returns
    -------
    Falsification
    """
    if not (isinstance(max_simulations, int) and max_simulations >= 1 + n_random_seeds):
        raise ValueError(f"falsify: max_simulations={max_simulations!r} must be an int >= 1 + n_random_seeds")
    if not (isinstance(n_random_seeds, int) and n_random_seeds >= 0):
        raise ValueError(f"falsify: n_random_seeds={n_random_seeds!r} must be an int >= 0")
    if not 0 < trust <= 1 or not 0 < trust_min <= trust:
        raise ValueError(f"falsify: trust={trust!r}, trust_min={trust_min!r} must satisfy 0 < trust_min <= trust <= 1")
    if output not in loop.outputs:
        raise ValueError(f"falsify: output={output!r} not in loop outputs {list(loop.outputs)}")
    if not (isinstance(peak_candidates, int) and peak_candidates >= 1):
        raise ValueError(f"falsify: peak_candidates={peak_candidates!r} must be an int >= 1")
    t0 = time.perf_counter()
    form = joint.inequality_form()
    k0 = int(round(joint.grid.t0 / loop.dt)) + 1
    search = _Search(loop, joint, output, k0)
    seed_values = {}
    for name, z in _seeds(loop, joint, form, output, n_random_seeds, seed).items():
        seed_values[name] = search.evaluate(z)[0]
    value, z, r, k, sign = search.best
    width = form.hi - form.lo
    aux = np.arange(form.n_z) >= form.n_x
    start_trust = trust
    targets = _peak_candidates(r[output][0], k0, peak_candidates, round(joint.grid.tau / loop.dt))
    while search.sims < max_simulations and targets:
        k_t, sign_t = targets[0]
        g = _period_gradient(search, r, k_t, sign_t, form.n_z)
        lo = np.where(aux, form.lo, np.maximum(form.lo, z - trust * width))
        hi = np.where(aux, form.hi, np.minimum(form.hi, z + trust * width))
        z_new = _lp(form, g, lo, hi)
        # No predicted ascent (a stationary point on these pieces) or no room left: the next peak.
        stalled = g @ (z_new - z) <= 1e-12 * max(1.0, abs(value))
        if not stalled:
            new_value, r_new, k_new, sign_new = search.evaluate(z_new)
            if new_value > value:
                value, z, r, k, sign = new_value, z_new, r_new, k_new, sign_new
                trust = min(1.0, TRUST_GROWTH * trust)
                targets = _peak_candidates(r[output][0], k0, peak_candidates, round(joint.grid.tau / loop.dt))
                continue
            trust /= TRUST_SHRINK
        if stalled or trust < trust_min:
            targets, trust = targets[1:], start_trust
    value, z, r, k, _ = search.best
    x = joint.split(z[: joint.size])
    return Falsification(value, float(r.t[k]), tuple(np.array(p) for p in x), to_inputs(joint, z[: joint.size]), r,
                         search.sims, time.perf_counter() - t0, tuple(search.history), seed_values)

