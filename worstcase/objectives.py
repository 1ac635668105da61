"""Registry of worst-case objectives: one name → how to maximise it, its unit and its column.

Every peak-type objective is a maximum over a family of linear functionals of the deviation
x ("rows"): the output at every sample with one or both signs, or its first difference.
An :class:`Objective` says which rows (:attr:`Objective.rows`), how the re-simulated output
is reduced to the objective (:attr:`Objective.reduce`), the sign that turns the maximised
quantity back into the reported one (the nadir is reported as the minimum), and the unit
and output column a campaign or report labels it with. The energy objectives (ISE, IAE) are
registered with ``exact=False``: their worst case is a lower bound from
:func:`worstcase.worst_energy`.

Adding an objective is one :func:`register` call::

    register(Objective("peak_pos", "max y(t)", "{unit}", "y_max", rows=(1.0,), reduce=_max_pos))
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from plants.registry import Registry

__all__ = ["Objective", "OBJECTIVE_REGISTRY", "ObjectiveNotSupportedError", "register", "objective", "objective_names",
           "peak_type_names", "peak_type_objective"]


def _peak_abs(y: np.ndarray, dt: float) -> tuple[float, int]:
    k = int(np.argmax(np.abs(y)))
    return float(abs(y[k])), k


def _max_neg(y: np.ndarray, dt: float) -> tuple[float, int]:
    k = int(np.argmin(y))
    return float(-y[k]), k


def _rocof(y: np.ndarray, dt: float) -> tuple[float, int]:
    d = np.abs(np.diff(y)) / dt
    k = int(np.argmax(d))
    return float(d[k]), k


@dataclass(frozen=True, slots=True)
class Objective:
    """One worst-case objective.

    Parameters
    ----------
    name : str
        Registry key, as written in a spec (``objective = "rocof"``).
    description : str
        What is maximised, e.g. ``"max |y(t)|"``.
    unit : str
        Unit template; ``{unit}`` is replaced by the output's unit (``"{unit}/s"`` for RoCoF).
    column : str
        Result column of a campaign row (``"df_max"``, ``"df_nadir"``, ...).
    signs : tuple of float
        Signs of the output rows that are maximised (``(1, -1)``: |y|; ``(-1,)``: the nadir).
    derivative : bool
        Rows are the first difference of the output divided by dt.
    sign : float
        Reported value = sign × maximised value (−1 for the nadir, reported as a minimum).
    reduce : callable or None
        ``reduce(y, dt) -> (value, sample index)`` of a re-simulated output (maximised sense);
        ``None`` when it depends on the call (the functional's time and weight).
    exact : bool
        Whether the engine returns the exact maximum with a certificate (False: lower bound).
    """

    name: str
    description: str
    unit: str
    column: str
    signs: tuple[float, ...] = (1.0, -1.0)
    derivative: bool = False
    sign: float = 1.0
    reduce: Callable[[np.ndarray, float], tuple[float, int]] | None = None
    exact: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise ValueError(f"Objective: name={self.name!r} must be an identifier")
        if not self.signs or any(s not in (1.0, -1.0) for s in self.signs):
            raise ValueError(f"Objective {self.name!r}: signs={self.signs!r} must be a non-empty tuple of ±1")
        if self.sign not in (1.0, -1.0):
            raise ValueError(f"Objective {self.name!r}: sign={self.sign!r} must be ±1")

    def unit_of(self, output_unit: str) -> str:
        """The objective's unit for an output measured in ``output_unit`` (e.g. ``"Hz"`` → ``"Hz/s"``)."""
        return self.unit.format(unit=output_unit)


OBJECTIVE_REGISTRY: Registry[Objective] = Registry("objective", ValueError)
"""Name → :class:`Objective`; filled by :func:`register`."""


def register(obj: Objective) -> Objective:
    """Add ``obj`` to :data:`OBJECTIVE_REGISTRY` (a name may be registered once)."""
    if obj.name in OBJECTIVE_REGISTRY:
        raise ValueError(f"register: objective name={obj.name!r} is already registered")
    return OBJECTIVE_REGISTRY.register(obj.name, obj)


def objective(name: str) -> Objective:
    """The registered objective ``name`` (case-insensitive); a clear error naming the choices."""
    key = name.lower() if isinstance(name, str) else name
    for k, v in OBJECTIVE_REGISTRY.items():
        if k.lower() == key:
            return v
    raise KeyError(f"objective={name!r} is not registered; choose one of {objective_names()}"
                   f"{OBJECTIVE_REGISTRY.hint(name)}")


def objective_names(exact_only: bool = False) -> tuple[str, ...]:
    """Registered names, in registration order."""
    return tuple(k for k, v in OBJECTIVE_REGISTRY.items() if v.exact or not exact_only)


def peak_type_names() -> tuple[str, ...]:
    """Names :func:`worstcase.worst_case` accepts: exact objectives with a ``reduce``."""
    return tuple(k for k, v in OBJECTIVE_REGISTRY.items() if v.exact and v.reduce is not None)


class ObjectiveNotSupportedError(ValueError):
    """An objective a limited-loop search does not bound: unregistered, an energy objective, or
    not peak-type (``functional``)."""


def peak_type_objective(name: str, caller: str) -> Objective:
    """The registered peak-type objective ``name`` for ``caller`` (``"falsify"``, ``"certify"``).

    Raises
    ------
    ObjectiveNotSupportedError
        One line naming ``caller``, the objective and the choices.
    """
    try:
        obj = objective(name)
    except KeyError as exc:
        raise ObjectiveNotSupportedError(f"{caller}: {exc.args[0]}") from None
    choices = list(peak_type_names())
    if not obj.exact:
        raise ObjectiveNotSupportedError(f"{caller}: objective={name!r} is an energy objective (a lower bound "
                                         f"only); {caller} bounds one of {choices}")
    if obj.name not in choices:
        raise ObjectiveNotSupportedError(f"{caller}: objective={name!r} is not a peak-type objective; "
                                         f"choose one of {choices}")
    return obj


register(Objective("peak", "max |y(t)|", "{unit}", "df_max", reduce=_peak_abs))
register(Objective("nadir", "min y(t)", "{unit}", "df_nadir", signs=(-1.0,), sign=-1.0, reduce=_max_neg))
register(Objective("rocof", "max |y(t_{k+1}) − y(t_k)|/dt", "{unit}/s", "rocof_max", derivative=True,
                   reduce=_rocof))
register(Objective("functional", "w·y(t) at one time t", "{unit}", "df_functional", signs=(1.0,)))
register(Objective("ISE", "∫ y² dt (lower bound)", "{unit}²·s", "ise", exact=False))
register(Objective("IAE", "∫ |y| dt (lower bound)", "{unit}·s", "iae", exact=False))
