"""Plant types a campaign can name: one record per plant, registered in one place.

A record bundles what the campaign layer needs to know of a plant: its parameters class
and presets, the disturbance (or reference) inputs and outputs of its closed loop, the
metrics of its step responses, its loop defaults, the loop builder and the DOBC builder
(nominal model + Q-filter). Records live here, not in :mod:`plants`, because the loop and
DOBC builders need the controllers (``plants`` ← ``controllers``). A new plant type is one
module (its physics and loop builder) and one :func:`register_plant` call.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from plants import APPENDIX_A_AVR, APPENDIX_A_LFC, PAPER_LAB, AVRParameters, LabParameters, LFCParameters
from plants.registry import Registry

from ._errors import ControllerError
from .dobc import DOBC
from .loops import ClosedLoop, avr_dobc, avr_loop, lab_dobc, lab_loop, lfc_dobc, lfc_loop

__all__ = ["DEVIATION_METRICS", "TRACKING_METRICS", "PlantType", "PLANT_TYPES", "plant_type", "register_plant",
           "preset_plant_type"]

DEVIATION_METRICS = ("df_max", "ISE", "ITSE", "IAE", "ITAE", "peak_time", "nadir", "rocof", "settling_time")
"""Metrics of a regulation loop: indices on the output deviation itself (LFC, lab)."""
TRACKING_METRICS = ("ISE", "ITSE", "IAE", "ITAE", "MO", "settling_time")
"""Metrics of a tracking loop: indices on the error reference − sensed output, MO on the output (AVR)."""

LoopBuilder = Callable[..., ClosedLoop]


@dataclass(frozen=True, slots=True)
class PlantType:
    """One plant type of the campaign spec.

    Attributes
    ----------
    name : str
        Short name (``"lfc"``); also the ``[plant]`` kind shown in errors.
    parameters : type
        The frozen parameters dataclass (units in its docstring).
    presets : mapping of str to parameters
        Named parameter sets (the spec's ``preset``), e.g. ``APPENDIX_A_LFC``.
    inputs : tuple of str
        Disturbance / reference inputs of the closed loop [p.u.].
    output : str
        The analysed output (Δf [Hz], V_t [p.u.], y [Hz]).
    dt, horizon : float
        Default sample time and horizon [s] (the paper's).
    loop : callable
        ``loop(params, base, dobc, *, delay, dt, structure) -> ClosedLoop``.
    dobc : callable
        ``dobc(params, q_order, q_lambda) -> DOBC`` with the plant's nominal model.
    tracking : str or None
        Sensed output of a tracking loop (indices on reference − it), None for regulation.
    base_types : tuple of str
        Controller types a DOBC may wrap and a row may use on this plant.
    structures : tuple of str
        DOBC structures (first is the default); empty when the plant has one.
    outputs : tuple of str
        Every output of the closed loop (default: just ``output``).
    closed : bool
        True for a model that is already a closed loop: ``loop`` ignores the controllers.
    metrics : tuple of str
        Metrics of step and noise rows (default by ``tracking``).
    """

    name: str
    parameters: type
    presets: Mapping[str, object]
    inputs: tuple[str, ...]
    output: str
    dt: float
    horizon: float
    loop: LoopBuilder
    dobc: Callable[[object, int, float], DOBC]
    tracking: str | None = None
    base_types: tuple[str, ...] = ("integral", "pid")
    structures: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    closed: bool = False
    metrics: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.inputs:
            raise ControllerError(f"PlantType {self.name}: inputs=() must name at least one input")
        for name, p in self.presets.items():
            if not isinstance(p, self.parameters):
                raise ControllerError(f"PlantType {self.name}: preset {name}={p!r} is not a {self.parameters.__name__}")
        if not self.outputs:
            object.__setattr__(self, "outputs", (self.output,))
        if not self.metrics:
            object.__setattr__(self, "metrics", TRACKING_METRICS if self.tracking else DEVIATION_METRICS)

    @property
    def default_preset(self) -> str:
        return next(iter(self.presets))


PLANT_TYPES: Registry[PlantType] = Registry("plant type", ControllerError)
"""Plant type name → record (in registration order)."""


def register_plant(record: PlantType) -> PlantType:
    """Add a plant type; names and preset names can be registered once."""
    taken = {p for r in PLANT_TYPES.values() for p in r.presets} & set(record.presets)
    if taken:
        raise ControllerError(f"plant type={record.name!r}: presets={sorted(taken)} are already registered")
    return PLANT_TYPES.register(record.name, record)


def plant_type(name: str) -> PlantType:
    """The record of ``name``."""
    return PLANT_TYPES.lookup(name)


def preset_plant_type(preset: str) -> PlantType:
    """The record that owns the preset ``preset`` (e.g. ``"APPENDIX_A_LFC"``)."""
    for r in PLANT_TYPES.values():
        if preset in r.presets:
            return r
    names = [p for r in PLANT_TYPES.values() for p in r.presets]
    raise ControllerError(f"preset={preset!r}: not one of {', '.join(names)}")


def _lfc(params, base, dobc, *, delay, dt, structure=None):
    return lfc_loop(params, base, dobc, delay=delay, dt=dt)


def _lab(params, base, dobc, *, delay, dt, structure=None):
    return lab_loop(params, base, dobc, delay=delay, dt=dt)


def _avr(params, base, dobc, *, delay, dt, structure=None):
    return avr_loop(params, base, dobc, structure=structure or "feedforward", delay=delay, dt=dt)


# Loop defaults are the paper's (campaigns.PaperSettings: dt, lfc/avr/lab horizons).
register_plant(PlantType("lfc", LFCParameters, {"APPENDIX_A_LFC": APPENDIX_A_LFC}, ("dP_pv", "dP_L"), "df",
                         1e-3, 30.0, _lfc, lfc_dobc,
                         outputs=("df", "u", "dP_DG", "dP_pv_inj", "d_actual")))
register_plant(PlantType("avr", AVRParameters, {"APPENDIX_A_AVR": APPENDIX_A_AVR}, ("V_ref",), "Vt",
                         1e-3, 10.0, _avr, avr_dobc, tracking="Vs", base_types=("pid",),
                         structures=("feedforward", "observer"), outputs=("Vt", "Vs", "u", "e", "dVt")))
register_plant(PlantType("lab", LabParameters, {"PAPER_LAB": PAPER_LAB}, ("d",), "y_out",
                         1e-4, 10.0, _lab, lab_dobc, outputs=("y_out", "u", "d_actual")))
