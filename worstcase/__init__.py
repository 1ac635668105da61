"""Polyhedral uncertainty sets and the exact, certified worst case through a linear loop."""

from .families import (FAMILIES, Box, Budget, ConstraintFamily, IncrementStats, LinearCoupling, Ramp, TotalVariation,
                       register_family)
from .couplings import Coupling, MoveTogether, SumLimit, coupled
from .energy import ENERGY_OBJECTIVES, EnergyLowerBound, worst_energy
from .gain import PEAK_GAIN_RTOL, PeakGain, PeakGainSizeError, peak_gain, peak_gain_bytes
from .linear import (LP_SOLVERS, LinearMaximizer, LinearWorstCase, SolverError, maximize_closed_form, maximize_lp,
                     upper_bound_box)
from .objectives import OBJECTIVE_REGISTRY, Objective, objective, objective_names, register
from .peak import (GAP_RTOL, LP_BUDGET, OBJECTIVES, PeriodShift, RowMaximum, VerificationError, WorstCase, lp_solver_for,
                   maximize_rows, output_names, worst_case, worst_functional, worst_nadir, worst_peak, worst_rocof)
from .response import PulseResponse, pulse_response, to_inputs
from .sets import BudgetSet, InfeasibleSetError, JointSet, PeriodGrid, SetDefinitionError

__all__ = [
    "PeriodGrid", "BudgetSet", "JointSet", "InfeasibleSetError", "SetDefinitionError",
    "Coupling", "SumLimit", "MoveTogether", "coupled",
    "LP_SOLVERS", "lp_solver_for", "output_names", "PeriodShift",
    "LinearMaximizer", "LinearWorstCase", "SolverError", "maximize_lp", "maximize_closed_form", "upper_bound_box",
    "PulseResponse", "pulse_response", "to_inputs",
    "WorstCase", "RowMaximum", "VerificationError", "maximize_rows", "worst_case", "worst_peak", "worst_nadir", "worst_rocof",
    "worst_functional", "OBJECTIVES", "GAP_RTOL", "LP_BUDGET",
    "EnergyLowerBound", "worst_energy", "ENERGY_OBJECTIVES",
    "PeakGain", "PeakGainSizeError", "peak_gain", "peak_gain_bytes", "PEAK_GAIN_RTOL",
    "Objective", "OBJECTIVE_REGISTRY", "objective", "objective_names", "register",
    "ConstraintFamily", "IncrementStats", "Box", "Budget", "Ramp", "TotalVariation", "LinearCoupling", "FAMILIES",
    "register_family",
]

from .falsify import (PEAK_CANDIDATES, TRUST_GROWTH, TRUST_MIN, TRUST_SHRINK, Falsification, SetExitError,
                      complete_auxiliaries, falsify)

__all__ += ["Falsification", "falsify", "TRUST_MIN", "TRUST_GROWTH", "TRUST_SHRINK", "PEAK_CANDIDATES", "SetExitError"]

from .milp import CERTIFIED_GAP, Certificate, CertificateError, certify

__all__ += ["Certificate", "certify", "CERTIFIED_GAP", "CertificateError", "complete_auxiliaries"]
