"""Shared validation helpers for parameter dataclasses."""

from __future__ import annotations

import math

__all__ = ["ParameterError", "PARAMETER_MAX", "PARAMETER_MIN", "require_parameters", "require_positive", "require_finite"]

PARAMETER_MAX = 1e12
"""Largest admissible plant parameter [its unit]: beyond it the discretised model's
coefficients (products of time constants and gains) overflow float64 or lose every digit."""
PARAMETER_MIN = 1e-12
"""Smallest admissible positive plant parameter [its unit] (reciprocals stay well inside float64)."""


class ParameterError(ValueError):
    """A physical parameter is outside its admissible range."""


def require_finite(owner: str, name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ParameterError(f"{owner}: {name}={value!r} must be a finite number")


def require_positive(owner: str, name: str, value: float) -> None:
    require_finite(owner, name, value)
    if value <= 0:
        raise ParameterError(f"{owner}: {name}={value!r} must be > 0")
    if not PARAMETER_MIN <= value <= PARAMETER_MAX:
        raise ParameterError(f"{owner}: {name}={value!r} must be in [{PARAMETER_MIN:g}, {PARAMETER_MAX:g}]")


def require_parameters(owner: str, value: object, cls: type) -> None:
    """Refuse (``ParameterError`` naming ``p``) anything but a ``cls`` parameter set."""
    if not isinstance(value, cls):
        raise ParameterError(f"{owner}: p={value!r} must be a {cls.__name__}")
