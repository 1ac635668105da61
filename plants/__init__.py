"""Plant models of the paper: islanded LFC, AVR and the laboratory rig."""

from ._validate import ParameterError
from .avr import APPENDIX_A_AVR, AVRParameters, avr_forward, avr_open_loop, avr_sensor
from .lab import PAPER_LAB, LabParameters, lab_plant
from .lfc import APPENDIX_A_LFC, LFCParameters, lfc_nominal_model, lfc_plant
from .registry import Registry

__all__ = [
    "ParameterError",
    "LFCParameters",
    "APPENDIX_A_LFC",
    "lfc_plant",
    "lfc_nominal_model",
    "AVRParameters",
    "APPENDIX_A_AVR",
    "avr_forward",
    "avr_sensor",
    "avr_open_loop",
    "LabParameters",
    "PAPER_LAB",
    "lab_plant",
    "Registry",
]
