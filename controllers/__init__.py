"""Controllers (integral, PID, DOBC add-on), closed-loop assembly, batched simulation, metrics."""

from ._errors import ControllerError, FilterOrderError, NotALoopError, UnstableLoopError
from .dobc import DOBC, relative_degree
from .loops import (DEFAULT_DT, IDEAL_DERIVATIVE_N, ClosedLoop, avr_dobc, avr_loop, close_loop,
                    lab_dobc, lab_loop, lfc_dobc, lfc_loop, plant_loop, rename_signals, require_loop)
from .metrics import (MetricError, SettlingBand, iae, ise, itae, itse, max_overshoot, nadir, peak_abs, peak_time,
                      rocof, settling_time)
from .pid import AVR_PID_SETS, AVR_PID_UNAVAILABLE, PID, Integral, LiteraturePID
from .qfilter import QFilter
from .controller_types import CONTROLLER_TYPES, ControllerType, controller_type, register_controller
from .plant_types import (DEVIATION_METRICS, PLANT_TYPES, TRACKING_METRICS, PlantType, plant_type,
                          preset_plant_type, register_plant)
from .simulate import PiecewiseConstant, Response, SimulationError, simulate, step_input, step_responses

__all__ = [
    "ControllerError", "FilterOrderError", "NotALoopError", "UnstableLoopError", "require_loop", "SimulationError",
    "QFilter", "Integral", "PID", "LiteraturePID", "AVR_PID_SETS", "AVR_PID_UNAVAILABLE",
    "DOBC", "relative_degree",
    "ClosedLoop", "close_loop", "lfc_loop", "lfc_dobc", "avr_loop", "avr_dobc", "lab_loop", "lab_dobc",
    "plant_loop", "rename_signals",
    "DEFAULT_DT", "IDEAL_DERIVATIVE_N",
    "Response", "PiecewiseConstant", "simulate", "step_input", "step_responses",
    "ise", "itse", "iae", "itae", "peak_abs", "peak_time", "nadir", "max_overshoot", "rocof",
    "MetricError", "SettlingBand", "settling_time",
    "ControllerType", "CONTROLLER_TYPES", "controller_type", "register_controller",
    "PlantType", "PLANT_TYPES", "plant_type", "preset_plant_type", "register_plant", "DEVIATION_METRICS",
    "TRACKING_METRICS",
]
from .limits import (DIESEL_GOVERNOR_DEADBAND, DIESEL_GRC, DIESEL_LIMITS, DIESEL_OUTPUT_LIMIT, LIMIT_TYPES, Backlash,
                     ClipForm, Deadband, EnergyLimit, LimitElement, LimitError, RateLimit, Saturation, limit_type,
                     register_limit)
from .limited import (LFC_LIMIT_SIGNALS, LimitedLoop, LimitedResponse, correction_name, lfc_limited_loop,
                      limited_loop, raw_name, simulate_limited, tap_signals)

__all__ += [
    "LimitError", "ClipForm", "LimitElement", "Saturation", "RateLimit", "Deadband", "Backlash", "EnergyLimit",
    "LIMIT_TYPES", "register_limit", "limit_type",
    "DIESEL_GOVERNOR_DEADBAND", "DIESEL_GRC", "DIESEL_OUTPUT_LIMIT", "DIESEL_LIMITS",
    "LimitedLoop", "LimitedResponse", "LFC_LIMIT_SIGNALS", "tap_signals", "lfc_limited_loop", "limited_loop",
    "simulate_limited", "raw_name", "correction_name",
]
