"""Typed errors of the controllers package."""

__all__ = ["ControllerError", "FilterOrderError", "UnstableLoopError"]


class ControllerError(ValueError):
    """A controller parameter is invalid."""


class FilterOrderError(ControllerError):
    """The Q-filter order is below the relative degree of the nominal model."""


class UnstableLoopError(ValueError):
    """The assembled closed loop has a pole in the closed right half plane."""
