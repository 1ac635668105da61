"""Typed errors of the controllers package."""

__all__ = ["ControllerError", "FilterOrderError", "NotALoopError", "UnstableLoopError"]


class ControllerError(ValueError):
    """A controller parameter is invalid."""


class FilterOrderError(ControllerError):
    """The Q-filter order is below the relative degree of the nominal model."""


class UnstableLoopError(ValueError):
    """The assembled closed loop has a pole in the closed right half plane."""


class NotALoopError(TypeError):
    """An argument that must be a :class:`controllers.ClosedLoop` is something else (a bare
    python-control system: wrap it with ``ClosedLoop.from_system``)."""
