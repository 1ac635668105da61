"""The spec of ``kind = "tune"``: a sweep's tables and ``[tune]``, cross-checked against each other.

The handler that searches the ranges is :mod:`campaigns.kinds.tune`.
"""

from __future__ import annotations

from .values import SpecError, choice, hint
from .designs import CLOSED_LOOP_ROW
from .grid import check_grid_path
from .kind_spec import register_kind_spec
from .sources import InputWorstCase, StepSource, WorstCaseSource
from .sweep_kind import SWEEP_TABLES, SweepKindSpec
from .tune_spec import FALSIFIED_OBJECTIVE, TuneSpec, parse_tune

__all__ = ["TuneKindSpec", "tuned_design", "tuned_name"]


def tuned_name(spec) -> str:
    """The name of the tuned design: ``tune.controller``, else the last controller (the model row without one)."""
    if spec.tune.controller is not None:
        return spec.tune.controller
    return spec.controllers[-1].name if spec.controllers else CLOSED_LOOP_ROW


def tuned_design(spec):
    """The :class:`~campaigns.spec.ControllerSpec` of the tuned design; None for a closed-loop model."""
    return spec.controller(tuned_name(spec)) if spec.controllers else None


class TuneKindSpec(SweepKindSpec):
    """Robust tuning: a sweep's tables plus ``[tune]`` (ranges, objective, constraints)."""

    name = "tune"
    tables = SWEEP_TABLES + ("tune",)
    description = ("the controller parameters (ranges in [tune.parameters]) that minimise the certified worst "
                   "case over every worst-case source and grid loop, by differential evolution (with "
                   "[[plant.limits]]: the falsified or the certified worst case, tune.limited_objective)")

    def parse_extra(self, raw):
        if "tune" not in raw:
            raise SpecError("is required: [tune.parameters] PATH = [low, high]", key="tune", value=None)
        return {"tune": parse_tune(raw["tune"])}

    # ------------------------------------------------------------------ checks

    def check(self, spec):
        if not isinstance(spec.tune, TuneSpec):
            raise SpecError("kind='tune' needs a [tune] table", key="tune", value=None)
        super().check(spec)
        tune = spec.tune
        self._check_objective(spec, tune)
        self._check_limited(spec, tune)
        names = [c.name for c in spec.controllers]
        if tune.controller is not None and tune.controller not in names:
            raise SpecError(f"must name a [[controllers]] entry; {hint(tune.controller, names)}",
                            key="tune.controller", value=tune.controller)
        design = tuned_design(spec)
        uses = set() if design is None else {design.name, design.base or design.name}
        grid_paths = set(spec.grid.paths)
        for path, rng in tune.parameters:
            key = f"tune.parameters.{path}"
            try:
                check_grid_path(spec, path, list(rng))
            except SpecError as exc:
                raise SpecError(exc.what, key=key, value=list(rng)) from None
            if path in grid_paths:
                raise SpecError("is both tuned and a [grid] axis", key=key, value=list(rng))
            parts = path.split(".")
            if parts[0] == "controllers" and parts[1] not in uses:
                raise SpecError(f"does not change the tuned design {tuned_name(spec)!r}", key=key, value=list(rng))
        ptype = spec.plant.plant_type()
        for m, lim in tune.constraints:
            choice(f"tune.constraints.{m}", m, ptype.metrics)
            if not any(isinstance(s, StepSource) for s in spec.sources):
                raise SpecError("limits a nominal step metric: add a type = 'steps' source", key=f"tune.constraints.{m}",
                                value=lim)
        if tune.q_lambda_min is not None:
            tuned = set(tune.paths)
            for c in spec.controllers:
                lam = c.gains().get("q_lambda")
                if lam is not None and f"controllers.{c.name}.q_lambda" not in tuned and lam < tune.q_lambda_min:
                    raise SpecError(f"is below tune.constraints.q_lambda_min={tune.q_lambda_min!r}",
                                    key=f"controllers.{c.name}.q_lambda", value=lam)

    @staticmethod
    def _check_objective(spec, tune):
        from worstcase import objective, objective_names

        names = [n for n in objective_names(True) if objective(n).reduce is not None]
        choice("tune.objective", tune.objective, names)
        if not any(isinstance(s, (WorstCaseSource, InputWorstCase)) for s in spec.sources):
            raise SpecError("kind='tune' minimises a worst case: add a worstcase source", key="sources",
                            value=[s.name for s in spec.sources])

    @staticmethod
    def _check_limited(spec, tune):
        """Keys that only one of a linear or a limited plant uses, refused on the other."""
        default = TuneSpec.__dataclass_fields__
        if not spec.plant.limits:
            if tune.limited_objective != FALSIFIED_OBJECTIVE:
                raise SpecError("is only used with [[plant.limits]]", key="tune.limited_objective",
                                value=tune.limited_objective)
            return
        if tune.objective != "peak":
            raise SpecError("with [[plant.limits]] only objective = 'peak' is bounded (falsification and MILP)",
                            key="tune.objective", value=tune.objective)
        if tune.lp_budget != default["lp_budget"].default:
            raise SpecError("is not used with [[plant.limits]] (falsification and MILP bound the worst case; the "
                            "sources' max_simulations and milp_time_limit set their effort)", key="tune.lp_budget",
                            value=tune.lp_budget)

    def check_stress(self, spec):
        if spec.stress is not None:
            raise SpecError("is only used by kind='stress'", key="stress", value="{...}")

    def to_dict(self, spec, out):
        super().to_dict(spec, out)
        out["tune"] = spec.tune.as_dict()
        if spec.plant.limits:
            out["tune"]["limited_objective"] = spec.tune.limited_objective


register_kind_spec(TuneKindSpec())
