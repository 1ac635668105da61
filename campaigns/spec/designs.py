"""Controller designs and the closed loops they make with a plant: what a spec's controllers mean.

A design is a base controller, or a DOBC and the base it wraps (:func:`designs`); its loop
with a plant spec at a sample time and delay is :func:`closed_loop`, built once per process
and loop. The spec builds each loop when it is checked, so ``validate`` refuses what a worker
would fail on; the kinds build the same loops to simulate them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from controllers import ControllerError

from .values import SpecError
from .controller_spec import ControllerSpec
from .plant_spec import PlantSpec

__all__ = ["CLOSED_LOOP_ROW", "Design", "closed_loop", "designs"]

CLOSED_LOOP_ROW = "model"
"""Controller column of the rows of a closed-loop user model (it has no [[controllers]])."""


@dataclass(frozen=True, slots=True)
class Design:
    """A controller resolved for one loop: the base controller and, for DOBC, the observer.

    Attributes
    ----------
    name : str
        Row label.
    base : ControllerSpec or None
        The base controller; None for a closed-loop model (no controller to add).
    dobc : ControllerSpec or None
        The DOBC spec (q_order, q_lambda, structure), None for a plain base controller.
    """

    name: str
    base: ControllerSpec | None
    dobc: ControllerSpec | None = None

    @property
    def uses(self) -> tuple[str, ...]:
        """Names of the controller specs this design depends on."""
        return (self.name,) if self.dobc is None else (self.name, self.base.name)


def designs(controllers: dict[str, ControllerSpec]) -> list[Design]:
    """The designs of a spec's controllers (name → spec), in their order: a DOBC with the base it names."""
    out = []
    for c in controllers.values():
        if c.wraps:
            out.append(Design(c.name, controllers[c.base], c))
        else:
            out.append(Design(c.name, c))
    return out


@lru_cache(maxsize=16)
def closed_loop(plant: PlantSpec, dt: float, delay: float, design: Design):
    """The closed loop of ``design`` on ``plant`` at sample time ``dt`` [s] and delay ``delay`` [s] (cached).

    Raises
    ------
    SpecError
        If the loop cannot be built (one line naming the controller or the plant model).
    """
    try:
        with warnings.catch_warnings():
            # An overflowing matrix exponential warns before it fails; the failure below is the
            # one line the user gets.
            warnings.simplefilter("ignore", RuntimeWarning)
            return _build_loop(plant, dt, delay, design)
    except (SpecError, ControllerError):
        raise  # these already say what is wrong and where
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        # Numerical failures (a gain of 1e30, a λ of 1e-300) surface deep in the LTI algebra:
        # name the design whose loop it is, so the one-line error points at the spec.
        spec = design.dobc or design.base
        key = f"controllers.{spec.name}" if spec is not None else "plant"
        value = dict(spec.values) if spec is not None else plant.model
        raise SpecError(f"its loop cannot be built at dt={dt!r}, delay={delay!r} "
                        f"({type(exc).__name__}: {exc})", key=key, value=value) from None


def _build_loop(plant: PlantSpec, dt: float, delay: float, design: Design):
    # Cached per worker process: consecutive chunks of one loop reuse the discretisation.
    ptype = plant.plant_type()
    p = plant.params()
    if design.base is None:  # a closed-loop user model: analysed as it is
        return ptype.loop(p, None, None, delay=delay, dt=dt)
    d = design.dobc
    dobc = ptype.dobc(p, d.q_order, d.q_lambda) if d else None
    return ptype.loop(p, design.base.build(), dobc, delay=delay, dt=dt, structure=d.structure if d else None)
