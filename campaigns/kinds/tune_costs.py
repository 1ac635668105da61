"""The size guard of ``kind = "tune"``: most evaluations × the cost of one, refused above ``max_compute_hours``.

A tune's evaluation count is known before the run: at most the population × (generations + 1),
the landscape grid, the reference and, with ``[[plant.limits]]``, the optimum's certificate
(:meth:`campaigns.spec.tune_spec.TuneSpec.max_evaluations`; the polish adds a few). One
evaluation costs what one grid point of the tuned design costs as a sweep
(:func:`campaigns.kinds.costs.sweep_estimate`) plus what that estimate does not see:

* a linear worst case over a set with ramp or total-variation limits solves up to
  ``lp_budget`` LPs (:data:`LP_SECONDS_PER_PERIOD` each, per period of one channel);
* a loop with limits is falsified (``max_simulations`` steps of
  :data:`FALSIFY_SECONDS_PER_SIMULATION` + :data:`FALSIFY_SECONDS_PER_SAMPLE` per time sample) and, for the certified objective
  and the optimum's certificate, bounded by a MILP of at most ``milp_time_limit`` [s].

The product is an upper bound of the single-worker compute (the search may stop early at
``tol``, an LP search when its gap closes). :func:`tune_estimate` refuses a tune above
``[tune] max_compute_hours`` with one line naming the key that makes it big (the
:class:`~campaigns.spec.SpecError` that ``validate`` and ``run`` print, exit 2), and
counts the evaluations' records and the population in its memory estimate, which the size
guard of :mod:`campaigns.sizing` compares with ``--max-memory``.
"""

from __future__ import annotations

from ..spec.sources import InputWorstCase, WorstCaseSource
from ..spec.tune_spec import CERTIFIED_OBJECTIVE, MIN_POPULATION, TuneSpec
from ..spec.values import SpecError
from .costs import BYTES_PER_ROW, SizeEstimate, sweep_estimate

__all__ = ["FALSIFY_SECONDS_PER_SAMPLE", "FALSIFY_SECONDS_PER_SIMULATION", "LP_SECONDS_PER_PERIOD", "LP_SETS", "POPULATION_BYTES_PER_VALUE",
           "evaluation_seconds", "tune_estimate"]

LP_SECONDS_PER_PERIOD = 1e-3
"""One LP of a linear worst-case search, per period of one channel [s] (measured 0.4 s per LP at
190 periods x 2 channels and 30 001 samples, ``tune_tv``'s set, with other jobs on the 2 cores)."""
FALSIFY_SECONDS_PER_SIMULATION = 0.02
"""One falsification step (a limited simulation and its trust-region LP), independent of its size [s]
(measured 0.024 s per step at 21 samples and 3 periods x 2 channels, tests/test_tune.py's loop)."""
FALSIFY_SECONDS_PER_SAMPLE = 2.5e-5
"""One falsification step, per time sample [s] (measured 0.044–0.050 s per step at 1 001 samples and
190 periods x 2 channels, ``table3_limits``'s DOBC loop; both with other jobs on the 2 cores)."""
POPULATION_BYTES_PER_VALUE = 32
"""scipy's differential evolution, per member and parameter: population, trial and scaled copies [B]."""
LP_SETS = ("ramp", "tv")
"""Worst-case sets the linear engine searches by LPs (``lp_budget`` of them at most); the others by the closed form."""

_DEFAULT = TuneSpec.__dataclass_fields__


def _worst_sources(spec):
    return [s for s in spec.sources if isinstance(s, (WorstCaseSource, InputWorstCase))]


def _samples(spec) -> float:
    return spec.loop.horizon / spec.loop.dt + 1


def _search_seconds(spec, s, certify: bool) -> float:
    """Cost of one worst case of ``s`` beyond the sweep estimate's (module docstring) [s]."""
    if spec.plant.limits:
        step = FALSIFY_SECONDS_PER_SIMULATION + _samples(spec) * FALSIFY_SECONDS_PER_SAMPLE
        return s.max_simulations * step + (s.milp_time_limit if certify else 0.0)
    if s.set not in LP_SETS:
        return 0.0
    channels = 2 if isinstance(s, WorstCaseSource) else 1  # PV and load, or the one loop input
    return spec.tune.lp_budget * LP_SECONDS_PER_PERIOD * (s.set_horizon - s.t0) / s.tau * channels


def evaluation_seconds(spec, certify: bool = False) -> float:
    """Single-worker compute of one evaluation of the tuned design over the grid [s] (an upper bound).

    ``certify``: the optimum's certificate (or every evaluation of the certified objective) on a
    plant with limits, one MILP per worst case.
    """
    sweep = sweep_estimate(spec, 1).seconds / max(1, len(spec.controllers))  # the sweep counts every design
    certify = certify or spec.tune.limited_objective == CERTIFIED_OBJECTIVE
    return sweep + spec.grid.size * sum(_search_seconds(spec, s, certify) for s in _worst_sources(spec))


def _culprit(spec) -> tuple[str, object]:
    """The key (and value) that makes a tune's compute big: the one farthest above its default, by ratio."""
    tune = spec.tune
    n = len(tune.parameters)
    default_search = max(MIN_POPULATION, _DEFAULT["popsize"].default * n) * (_DEFAULT["maxiter"].default + 1)
    factors = [("tune.popsize", tune.popsize, tune.popsize / _DEFAULT["popsize"].default),
               ("tune.maxiter", tune.maxiter, (tune.maxiter + 1) / (_DEFAULT["maxiter"].default + 1)),
               ("tune.landscape", tune.landscape, tune.landscape ** min(n, 2) / default_search)]
    for s in _worst_sources(spec):
        if spec.plant.limits:
            factors.append((f"sources.{s.name}.max_simulations", s.max_simulations,
                            s.max_simulations / type(s).__dataclass_fields__["max_simulations"].default))
            if tune.limited_objective == CERTIFIED_OBJECTIVE:
                factors.append((f"sources.{s.name}.milp_time_limit", s.milp_time_limit,
                                s.milp_time_limit / type(s).__dataclass_fields__["milp_time_limit"].default))
        elif s.set in LP_SETS:
            factors.append(("tune.lp_budget", tune.lp_budget, tune.lp_budget / _DEFAULT["lp_budget"].default))
    key, value, ratio = max(factors, key=lambda f: f[2])
    if ratio <= 1.0:  # every tune setting at or below its default: the loop itself is big
        est = sweep_estimate(spec, 1)
        return est.key, est.value
    return key, value


def tune_estimate(spec, workers: int) -> SizeEstimate:
    """Memory and single-worker time of a tune (module docstring).

    Raises
    ------
    SpecError
        ``KEY=VALUE: needs about … h of single-worker compute (N evaluations x S s each), more
        than tune.max_compute_hours=…``, naming the key farthest above its default.
    """
    tune = spec.tune
    limited = bool(spec.plant.limits)
    evaluations = tune.max_evaluations()
    one = evaluation_seconds(spec)
    seconds = evaluations * one + (evaluation_seconds(spec, certify=True) if limited else 0.0)
    if seconds > tune.max_compute_hours * 3600.0:
        key, value = _culprit(spec)
        raise SpecError(f"the tune needs about {seconds / 3600.0:.3g} h of single-worker compute (at most "
                        f"{evaluations:.6g} evaluations x {one:.3g} s each), more than tune.max_compute_hours="
                        f"{tune.max_compute_hours!r}; make it smaller or raise tune.max_compute_hours", key=key,
                        value=value)
    sweep = sweep_estimate(spec, workers)
    rows = spec.grid.size * len(spec.sources)
    kept = evaluations * (rows + 1) * BYTES_PER_ROW  # every evaluated point's record and rows, for tune.csv
    population = tune.population * len(tune.parameters) * POPULATION_BYTES_PER_VALUE
    costs = [(sweep.bytes, sweep.key, sweep.value, sweep.what),
             (kept, *_culprit(spec), f"{evaluations:.6g} evaluations x {rows + 1} records kept"),
             (population, "tune.popsize", tune.popsize, f"a population of {tune.population:.6g}")]
    _, key, value, what = max(costs, key=lambda c: c[0])
    return SizeEstimate(sum(c[0] for c in costs), seconds, int(evaluations * rows), key, value, what)
