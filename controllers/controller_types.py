"""Controller types a campaign can name: one record per type, registered in one place.

A record holds the spec keys of the type, which of them are required, and a builder that
turns validated values into the controller object (:class:`~controllers.Integral`,
:class:`~controllers.PID`, or the Q-filter of a DOBC add-on, which wraps another
controller named by ``base``). A new controller type is one module with its class and one
:func:`register_controller` call.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from plants.registry import Registry

from ._errors import ControllerError
from .pid import PID, Integral
from .qfilter import QFilter

__all__ = ["ControllerType", "CONTROLLER_TYPES", "controller_type", "register_controller"]


@dataclass(frozen=True, slots=True)
class ControllerType:
    """One controller type of the campaign spec.

    Attributes
    ----------
    name : str
        The spec's ``type`` value, e.g. ``"integral"``.
    keys : tuple of str
        Every spec key of the type besides ``name`` and ``type``.
    required : tuple of str
        Keys without a default.
    build : callable
        ``build(values) -> object``: the controller from a mapping key → validated value;
        raises :class:`~controllers.ControllerError` naming ``key=value``.
    wraps : bool
        True for an add-on that wraps another controller (its ``base`` key).
    description : str
        One line for the spec reference.
    """

    name: str
    keys: tuple[str, ...]
    required: tuple[str, ...]
    build: Callable[[Mapping[str, object]], object]
    wraps: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ControllerError(f"ControllerType: name={self.name!r} must be an identifier")
        missing = set(self.required) - set(self.keys)
        if missing:
            raise ControllerError(f"ControllerType {self.name}: required={sorted(missing)} not among keys")
        if self.wraps and "base" not in self.keys:
            raise ControllerError(f"ControllerType {self.name}: wraps=True needs a 'base' key")


CONTROLLER_TYPES: Registry[ControllerType] = Registry("controller type", ControllerError)
"""Controller type name → record (in registration order)."""


def register_controller(record: ControllerType) -> ControllerType:
    """Add a controller type; a name can be registered once."""
    return CONTROLLER_TYPES.register(record.name, record)


def controller_type(name: str) -> ControllerType:
    """The record of ``name``."""
    return CONTROLLER_TYPES.lookup(name)


register_controller(ControllerType(
    "integral", ("K_i",), ("K_i",), lambda v: Integral(v["K_i"]),
    description="K_i/s on the control error [plant units/s]"))
register_controller(ControllerType(
    "pid", ("K_p", "K_i", "K_d", "N"), ("K_p", "K_i", "K_d"),
    lambda v: PID(v["K_p"], v["K_i"], v["K_d"], v.get("N")),
    description="K_p + K_i/s + K_d·s·N/(s+N); N [rad/s] omitted: ideal derivative"))
register_controller(ControllerType(
    "dobc", ("base", "q_order", "q_lambda", "structure"), ("base", "q_order", "q_lambda"),
    lambda v: QFilter(v["q_order"], v["q_lambda"]), wraps=True,
    description="disturbance observer Q(s) = 1/(λs+1)ⁿ around the controller named base"))
