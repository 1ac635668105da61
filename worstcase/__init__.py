"""Polyhedral uncertainty sets and the exact, certified worst case through a linear loop."""

from .families import (FAMILIES, Box, Budget, ConstraintFamily, IncrementStats, LinearCoupling, Ramp, TotalVariation,
                       register_family)
from .couplings import Coupling, MoveTogether, SumLimit, coupled
from .energy import ENERGY_OBJECTIVES, EnergyLowerBound, worst_energy
from .gain import PEAK_GAIN_RTOL, PeakGain, PeakGainSizeError, peak_gain, peak_gain_bytes
from .linear import (LP_SOLVERS, LinearMaximizer, LinearWorstCase, SolverError, maximize_closed_form, maximize_lp,
                     upper_bound_box)
from .objectives import (OBJECTIVE_REGISTRY, Objective, ObjectiveNotSupportedError, objective, objective_names,
                         peak_type_names, peak_type_objective, register)
from .peak import (GAP_RTOL, LP_BUDGET, OBJECTIVES, PeriodShift, RowMaximum, VerificationError, WorstCase, lp_solver_for,
                   lp_budget_for, maximize_rows, needs_many_lps, output_names, worst_case, worst_functional, worst_nadir, worst_peak, worst_rocof)
from .response import PulseResponse, pulse_response, to_inputs
from .sets import BudgetSet, InfeasibleSetError, JointSet, PeriodGrid, SetDefinitionError

__all__ = [
    "PeriodGrid", "BudgetSet", "JointSet", "InfeasibleSetError", "SetDefinitionError",
    "Coupling", "SumLimit", "MoveTogether", "coupled",
    "LP_SOLVERS", "lp_solver_for", "lp_budget_for", "needs_many_lps", "output_names", "PeriodShift",
    "LinearMaximizer", "LinearWorstCase", "SolverError", "maximize_lp", "maximize_closed_form", "upper_bound_box",
    "PulseResponse", "pulse_response", "to_inputs",
    "WorstCase", "RowMaximum", "VerificationError", "maximize_rows", "worst_case", "worst_peak", "worst_nadir", "worst_rocof",
    "worst_functional", "OBJECTIVES", "GAP_RTOL", "LP_BUDGET",
    "EnergyLowerBound", "worst_energy", "ENERGY_OBJECTIVES",
    "PeakGain", "PeakGainSizeError", "peak_gain", "peak_gain_bytes", "PEAK_GAIN_RTOL",
    "Objective", "OBJECTIVE_REGISTRY", "ObjectiveNotSupportedError", "objective", "objective_names", "register",
    "peak_type_names", "peak_type_objective",
    "ConstraintFamily", "IncrementStats", "Box", "Budget", "Ramp", "TotalVariation", "LinearCoupling", "FAMILIES",
    "register_family",
]

from .falsify import (N_RANDOM_SEEDS, PATIENCE, PEAK_CANDIDATES, TRUST_GOOD_RATIO, TRUST_GROWTH, TRUST_MIN,
                      TRUST_SHRINK, TRUST_SHRINK_MAX, Falsification, SetExitError, complete_auxiliaries, falsify)

__all__ += ["Falsification", "falsify", "TRUST_MIN", "TRUST_GROWTH", "TRUST_SHRINK", "TRUST_SHRINK_MAX", "TRUST_GOOD_RATIO",
            "PEAK_CANDIDATES", "N_RANDOM_SEEDS", "PATIENCE", "SetExitError"]

from .milp import CERTIFIED_GAP, NO_TIME_LEFT, Certificate, CertificateError, certify

__all__ += ["Certificate", "certify", "CERTIFIED_GAP", "NO_TIME_LEFT", "CertificateError", "complete_auxiliaries"]
