"""Shared validation helpers for parameter dataclasses."""

from __future__ import annotations

import math

__all__ = ["ParameterError", "require_positive", "require_finite"]


class ParameterError(ValueError):
    """A physical parameter is outside its admissible range."""


def require_finite(owner: str, name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ParameterError(f"{owner}: {name}={value!r} must be a finite number")


def require_positive(owner: str, name: str, value: float) -> None:
    require_finite(owner, name, value)
    if value <= 0:
        raise ParameterError(f"{owner}: {name}={value!r} must be > 0")
