"""``[[controllers]]``: one entry per controller, its keys given by the controller-type registry.

The keys of each ``type`` are those of its :class:`controllers.ControllerType` record;
values are validated by building the controller (a bad gain names ``key=value``).
"""

from __future__ import annotations

from dataclasses import dataclass

from controllers import CONTROLLER_TYPES, ControllerError, controller_type

from .values import SpecError, build, check_keys, choice, entry_prefix, hint, integer, label, number, positive, string

__all__ = ["ControllerSpec", "parse_controller"]

_CONVERT = {"q_order": lambda k, v: integer(k, v, 1), "q_lambda": positive, "base": label, "structure": string}
"""Value type of the non-gain keys (every other key is a number)."""


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """One controller of a campaign.

    Attributes
    ----------
    name : str
        Label of the controller in results (e.g. ``"DOBC"``).
    type : str
        A registered controller type: ``"integral"`` (K_i/s), ``"pid"`` (K_p + K_i/s + K_d·s,
        derivative filter N [rad/s]) or ``"dobc"`` (Q(s) = 1/(λs+1)ⁿ, λ = q_lambda [s],
        n = q_order, around the controller named ``base``; ``structure`` for the AVR).
    values : tuple of (str, object)
        The type's keys → validated values, in the record's key order. Each is also an
        attribute (``spec.K_i``; None when not given).
    """

    name: str
    type: str
    values: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        label("name", self.name)
        choice("type", self.type, tuple(CONTROLLER_TYPES))
        record = controller_type(self.type)
        given = dict(self.values)
        for key, value in given.items():
            if key not in record.keys:
                raise SpecError(f"not a key of type={self.type!r}; {hint(key, record.keys)}", key=key, value=value)
        for key in record.required:
            if given.get(key) is None:
                raise SpecError(f"is required for type={self.type!r}", key=key, value=None)
        clean = {k: _CONVERT.get(k, number)(k, given[k]) for k in record.keys if given.get(k) is not None}
        object.__setattr__(self, "values", tuple(clean.items()))
        try:
            record.build(clean)
        except ControllerError as exc:
            key = next((k for k in clean if f"{k}=" in str(exc) or f"{k.removeprefix('q_')}=" in str(exc)),
                       next(iter(clean)))
            raise SpecError(str(exc), key=key, value=clean[key]) from None

    def __getattr__(self, key: str):
        # Only reached for names that are not slots: the type's keys read as attributes.
        if any(key in r.keys for r in CONTROLLER_TYPES.values()):
            return dict(self.values).get(key)
        raise AttributeError(f"ControllerSpec has no attribute {key!r}")

    @property
    def wraps(self) -> bool:
        """True for an add-on (DOBC) around the controller named ``base``."""
        return controller_type(self.type).wraps

    def build(self):
        """The controller object (Integral, PID, or the DOBC's QFilter)."""
        return controller_type(self.type).build(dict(self.values))

    def with_value(self, key: str, value: object) -> ControllerSpec:
        """A copy with one key replaced (validated)."""
        return ControllerSpec(self.name, self.type, tuple({**dict(self.values), key: value}.items()))

    def gains(self) -> dict[str, object]:
        """Every given key other than name and type."""
        return dict(self.values)


def parse_controller(i: int, t: dict) -> ControllerSpec:
    """The ``i``-th ``[[controllers]]`` table → :class:`ControllerSpec`."""
    prefix = entry_prefix("controllers", i, t)
    ctype = t.get("type")
    types = tuple(CONTROLLER_TYPES)
    if ctype is None:
        raise SpecError(f"is required ({', '.join(types)})", key=f"{prefix}.type", value=None)
    choice(f"{prefix}.type", ctype, types)
    check_keys(t, ("name", "type") + controller_type(ctype).keys, f"{prefix}.")
    if "name" not in t:
        raise SpecError("is required", key=f"{prefix}.name", value=None)
    values = tuple((k, v) for k, v in t.items() if k not in ("name", "type"))
    return build(ControllerSpec, {"name": t["name"], "type": ctype, "values": values}, prefix)
