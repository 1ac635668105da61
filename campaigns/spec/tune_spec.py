"""``[tune]``: what a ``kind = "tune"`` campaign optimises, over which ranges, under which constraints.

The tuned parameters are addressed by the grid's paths (``controllers.DOBC.q_lambda``,
``controllers.Integral.K_i``, ``plant.H``, ...), each with a closed range ``[low, high]``::

    [tune]
    controller = "DOBC"
    objective = "peak"
    limit = 0.5

    [tune.parameters]
    "controllers.Integral.K_i" = [0.02, 0.5]
    "controllers.DOBC.q_lambda" = [0.003, 0.05]

    [tune.constraints]
    q_lambda_min = 0.003      # floor on every DOBC's λ [s]
    ISE = 0.05                # upper limit on the nominal step's ISE

A plant with ``[[plant.limits]]`` is not linear: each evaluation is its falsified worst case
(``limited_objective = "falsified"``, a lower bound, fast) or its MILP certificate
(``"certified"``, an upper bound, slow), see :mod:`campaigns.kinds.tune_limits`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .values import (SpecError, boolean, check_keys, choice, integer, label, number, optional, positive, string,
                      table_of)
from .grid import flatten  # bare dotted keys arrive as nested tables, as in [grid]

__all__ = ["CERTIFIED_OBJECTIVE", "FALSIFIED_OBJECTIVE", "LIMITED_OBJECTIVES", "MAX_COMPUTE_HOURS", "MIN_POPULATION",
           "TuneSpec", "parse_tune"]

FALSIFIED_OBJECTIVE = "falsified"
"""``limited_objective``: minimise the falsified worst case of a loop with limits (a lower bound)."""
CERTIFIED_OBJECTIVE = "certified"
"""``limited_objective``: minimise the MILP's certified upper bound of a loop with limits."""
LIMITED_OBJECTIVES = (FALSIFIED_OBJECTIVE, CERTIFIED_OBJECTIVE)
"""The values of ``limited_objective``."""
MIN_POPULATION = 5
"""Smallest population scipy's differential evolution draws, whatever ``popsize`` (its 'best2bin' needs 5)."""
MAX_COMPUTE_HOURS = 24.0
"""Default ``max_compute_hours``: the most single-worker compute a tune's size guard lets through [h]."""


def _range(key: str, value: object) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise SpecError("must be a range [low, high]", key=key, value=value)
    lo, hi = number(key, value[0]), number(key, value[1])
    if not lo < hi:
        raise SpecError("is an empty or inverted range (needs low < high)", key=key, value=list(value))
    return lo, hi


@dataclass(frozen=True, slots=True)
class TuneSpec:
    """The optimisation of a ``kind = "tune"`` campaign.

    Attributes
    ----------
    parameters : tuple of (str, (float, float))
        Tuned parameter path → search range [low, high] (grid path conventions).
    controller : str or None
        The tuned design: a ``[[controllers]]`` name whose worst case is minimised (None: the
        last controller of the spec).
    objective : str
        A registered exact peak-type objective of :mod:`worstcase.objectives` (``peak``,
        ``nadir``, ``rocof``); the maximised quantity is minimised.
    constraints : tuple of (str, float)
        Nominal step metric → upper limit [metric unit]: the largest value over the
        ``steps`` sources and grid loops must not exceed it.
    q_lambda_min : float or None
        Floor on the Q-filter time constant λ of every DOBC [s]: tuned ranges start at it,
        and a fixed λ below it is refused.
    limit : float
        Stated limit of the objective [objective unit]; the margin is limit − worst.
    penalty : float
        Finite value the optimiser sees instead of a worst case [objective unit]: a stable point
        that breaks a constraint scores penalty·(1 + relative excess), an unstable point
        2·penalty·ρ (ρ = largest spectral radius over the loops).
    popsize, maxiter : int
        Differential evolution population multiplier and generations (scipy's meaning).
    tol : float
        Relative convergence tolerance of the population's fitness spread [-].
    mutation : tuple of float
        Dithering range of the differential weight [-].
    recombination : float
        Crossover probability [-].
    polish : bool
        Finish with scipy's bounded L-BFGS-B from the best point (evaluations also stored).
    landscape : int
        Points per axis of a regular grid over the first two parameters, evaluated after the
        search for the report's heat map (0: none).
    lp_budget : int
        Most LPs per worst case of a set with ramp or total-variation limits (the engine's
        ``lp_budget``); a search stopped by it reports its gap, and the optimiser minimises the
        certified bound, never the attained value alone.
    limited_objective : str
        With ``[[plant.limits]]`` only: what an evaluation of the limited loop minimises,
        ``"falsified"`` (the falsified worst case, a lower bound: fast) or ``"certified"`` (the
        MILP's proved upper bound: slow). Either way the optimum is certified once afterwards.
    max_compute_hours : float
        Size guard [h]: ``validate`` and ``run`` refuse a tune whose estimated single-worker
        compute (most evaluations × the cost of one, :mod:`campaigns.kinds.tune_costs`) exceeds it.
    """

    parameters: tuple[tuple[str, tuple[float, float]], ...] = ()
    controller: str | None = None
    objective: str = "peak"
    constraints: tuple[tuple[str, float], ...] = ()
    q_lambda_min: float | None = None
    limit: float = 0.5
    penalty: float = 1000.0
    popsize: int = 10
    maxiter: int = 30
    tol: float = 0.01
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    polish: bool = False
    landscape: int = 0
    lp_budget: int = 40
    limited_objective: str = FALSIFIED_OBJECTIVE
    max_compute_hours: float = MAX_COMPUTE_HOURS

    KEYS: ClassVar[tuple[str, ...]] = ("parameters", "controller", "objective", "constraints", "limit", "penalty",
                                       "popsize", "maxiter", "tol", "mutation", "recombination", "polish",
                                       "landscape", "lp_budget", "limited_objective", "max_compute_hours")

    def __post_init__(self) -> None:
        if not self.parameters:
            raise SpecError("needs at least one tuned parameter: PATH = [low, high]", key="parameters", value={})
        params = tuple((string("parameters", p), _range(f"parameters.{p}", r)) for p, r in self.parameters)
        if len({p for p, _ in params}) != len(params):
            raise SpecError("lists a parameter twice", key="parameters", value=[p for p, _ in params])
        object.__setattr__(self, "parameters", params)
        if self.controller is not None:
            label("controller", self.controller)
        string("objective", self.objective)
        object.__setattr__(self, "constraints",
                           tuple((string("constraints", m), positive(f"constraints.{m}", v)) for m, v in self.constraints))
        object.__setattr__(self, "q_lambda_min", optional(positive, "constraints.q_lambda_min", self.q_lambda_min))
        choice("limited_objective", self.limited_objective, LIMITED_OBJECTIVES)
        for k in ("limit", "penalty", "tol", "recombination", "max_compute_hours"):
            object.__setattr__(self, k, positive(k, getattr(self, k)))
        if self.recombination > 1:
            raise SpecError("must be in (0, 1]", key="recombination", value=self.recombination)
        integer("popsize", self.popsize, 2)
        integer("maxiter", self.maxiter, 0)
        integer("landscape", self.landscape, 0)
        integer("lp_budget", self.lp_budget, 1)
        if self.landscape == 1:
            raise SpecError("must be 0 (no grid) or >= 2 points per axis", key="landscape", value=1)
        boolean("polish", self.polish)
        m = self.mutation
        if not isinstance(m, (list, tuple)) or len(m) != 2:
            raise SpecError("must be [low, high] (dithering range)", key="mutation", value=m)
        lo, hi = number("mutation", m[0]), number("mutation", m[1])
        if not 0 <= lo <= hi < 2:
            raise SpecError("must satisfy 0 <= low <= high < 2", key="mutation", value=list(m))
        object.__setattr__(self, "mutation", (lo, hi))

    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(p for p, _ in self.parameters)

    @property
    def bounds(self) -> tuple[tuple[float, float], ...]:
        """The search ranges, each λ range raised to ``q_lambda_min``."""
        return tuple(self.effective_range(p) for p in self.paths)

    def effective_range(self, path: str) -> tuple[float, float]:
        lo, hi = dict(self.parameters)[path]
        if self.q_lambda_min is not None and path.endswith(".q_lambda"):
            lo = max(lo, self.q_lambda_min)
        return lo, hi

    @property
    def population(self) -> int:
        """Members of the differential evolution's population (scipy's: popsize × parameters, at least
        :data:`MIN_POPULATION`)."""
        return max(MIN_POPULATION, self.popsize * len(self.parameters))

    def max_evaluations(self) -> int:
        """Most evaluations of the search, the landscape grid and the reference (scipy stops earlier at ``tol``)."""
        grid = self.landscape ** min(len(self.parameters), 2)
        return self.population * (self.maxiter + 1) + grid + 1

    def as_dict(self) -> dict[str, object]:
        """The ``[tune]`` table of the resolved spec."""
        out: dict[str, object] = {"parameters": {p: list(r) for p, r in self.parameters}}
        if self.controller is not None:
            out["controller"] = self.controller
        out |= {"objective": self.objective, "limit": self.limit, "penalty": self.penalty, "popsize": self.popsize,
                "maxiter": self.maxiter, "tol": self.tol, "mutation": list(self.mutation),
                "recombination": self.recombination, "polish": self.polish, "landscape": self.landscape,
                "lp_budget": self.lp_budget, "max_compute_hours": self.max_compute_hours}
        if self.limited_objective != FALSIFIED_OBJECTIVE:  # the default is filled in by the kind, for limited plants
            out["limited_objective"] = self.limited_objective
        constraints: dict[str, float] = dict(self.constraints)
        if self.q_lambda_min is not None:
            constraints["q_lambda_min"] = self.q_lambda_min
        if constraints:
            out["constraints"] = constraints
        return out


def parse_tune(raw: object) -> TuneSpec:
    """The ``[tune]`` table → :class:`TuneSpec` (errors keyed ``tune.…``)."""
    t = dict(table_of("tune", raw if raw is not None else {}))
    try:
        check_keys(t, TuneSpec.KEYS)
        params = table_of("parameters", t.pop("parameters", {}))
        constraints = dict(table_of("constraints", t.pop("constraints", {})))
        floor = constraints.pop("q_lambda_min", None)
        spec = TuneSpec(parameters=tuple(flatten(params).items()), constraints=tuple(constraints.items()),
                        q_lambda_min=floor, **t)
    except SpecError as exc:
        raise exc.within("tune") from None
    for path in spec.paths:
        lo, hi = spec.effective_range(path)
        if not lo < hi:
            raise SpecError(f"is empty above constraints.q_lambda_min={spec.q_lambda_min!r}",
                            key=f"tune.parameters.{path}", value=list(dict(spec.parameters)[path]))
    return spec
