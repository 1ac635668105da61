"""Typed readers of spec values and the one-line :class:`SpecError` (shared by the spec modules)."""

from __future__ import annotations

import difflib
import math
import re

__all__ = ["SpecError", "NAME_RE", "MAX_MAGNITUDE", "MIN_MAGNITUDE", "hint", "check_keys", "number", "positive", "nonnegative", "optional",
           "integer", "string", "boolean", "choice", "label", "table_of", "array_of_tables", "entry_prefix",
           "build", "on_dt_grid", "format_bytes"]

MAX_MAGNITUDE = 1e12
"""Largest magnitude of a spec number [its key's unit]. No quantity of a campaign (p.u., s, Hz,
gains, counts) comes near it, and everything the engine derives from one number stays far
from float64 overflow: squares (ISE), reciprocals, and sample counts ``value / dt``."""
MIN_MAGNITUDE = 1e-12
"""Smallest magnitude of a nonzero spec number [its key's unit]: below it, reciprocals
(1/dt, 1/tau, 1/T) and their products leave the range of float64 or of any meaningful model."""
NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+-]*$")
_MISSING = object()
_REPR_MAX = 80


class SpecError(ValueError):
    """A campaign spec is invalid: prints as ``FILE: key=value: what is wrong``.

    Parameters
    ----------
    what : str
        What is wrong.
    key : str, optional
        Dotted key, e.g. ``controllers.DOBC.q_lambda``.
    value : object, optional
        The offending value (printed with ``repr``).
    file : str, optional
        The spec file (or shipped campaign name).
    """

    def __init__(self, what: str, *, key: str | None = None, value: object = _MISSING,
                 file: str | None = None) -> None:
        self.what, self.key, self.value, self.file = what, key, value, file
        super().__init__(str(self))

    def __str__(self) -> str:
        head = f"{self.file}: " if self.file else ""
        if self.key is None:
            return f"{head}{self.what}"
        value = "" if self.value is _MISSING else repr(self.value)
        if len(value) > _REPR_MAX:  # a whole mistyped table must not flood the one line
            value = value[:_REPR_MAX - 3] + "..."
        return f"{head}{self.key}={value}: {self.what}"

    def __reduce__(self):
        # Custom __init__ signature: pickle (process pools) needs the keywords back.
        return (_rebuild_spec_error, (self.what, self.key, self.value, self.file))

    def within(self, prefix: str) -> SpecError:
        """The same error with ``prefix.`` in front of the key."""
        key = prefix if self.key is None else f"{prefix}.{self.key}"
        return SpecError(self.what, key=key, value=self.value, file=self.file)

    def in_file(self, file: str) -> SpecError:
        """The same error attributed to ``file``."""
        return SpecError(self.what, key=self.key, value=self.value, file=file)


def _rebuild_spec_error(what, key, value, file):
    return SpecError(what, key=key, value=value, file=file)


def hint(word: str, options) -> str:
    options = sorted(options)
    close = difflib.get_close_matches(str(word), options, n=1, cutoff=0.5)
    if close:
        return f"did you mean {close[0]!r}?"
    return f"valid: {', '.join(options)}" if options else "no keys are valid here"


def check_keys(table: dict, allowed, prefix: str = "") -> None:
    for key, value in table.items():
        if key not in allowed:
            raise SpecError(f"unknown key; {hint(key, allowed)}", key=f"{prefix}{key}", value=value)


def number(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"must be a number, not {type(value).__name__}", key=key, value=value)
    if not math.isfinite(value):
        raise SpecError("must be finite", key=key, value=value)
    if not (value == 0 or MIN_MAGNITUDE <= abs(value) <= MAX_MAGNITUDE):
        raise SpecError(f"must be 0 or of magnitude in [{MIN_MAGNITUDE:g}, {MAX_MAGNITUDE:g}] (derived quantities "
                        f"would overflow float64)", key=key, value=value)
    return float(value)


def positive(key: str, value: object) -> float:
    v = number(key, value)
    if v <= 0:
        raise SpecError("must be > 0", key=key, value=value)
    return v


def nonnegative(key: str, value: object) -> float:
    v = number(key, value)
    if v < 0:
        raise SpecError("must be >= 0", key=key, value=value)
    return v


def optional(conv, key: str, value: object):
    return None if value is None else conv(key, value)


def integer(key: str, value: object, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SpecError(f"must be an integer, not {type(value).__name__}", key=key, value=value)
    if minimum is not None and value < minimum:
        raise SpecError(f"must be >= {minimum}", key=key, value=value)
    return value


def string(key: str, value: object) -> str:
    if not isinstance(value, str):
        raise SpecError(f"must be a string, not {type(value).__name__}", key=key, value=value)
    return value


def boolean(key: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise SpecError(f"must be true or false, not {type(value).__name__}", key=key, value=value)
    return value


def choice(key: str, value: object, options) -> str:
    v = string(key, value)
    if v not in options:
        raise SpecError(f"must be one of {', '.join(options)}; {hint(v, options)}", key=key, value=value)
    return v


def label(key: str, value: object) -> str:
    v = string(key, value)
    if not NAME_RE.fullmatch(v):  # match() would let "name\n" through ($ matches before a final newline)
        raise SpecError("must be a non-empty name of letters, digits and _ . + -", key=key, value=value)
    return v


def table_of(key: str, value: object) -> dict:
    if not isinstance(value, dict):
        raise SpecError(f"must be a table, not {type(value).__name__}", key=key, value=value)
    return value



def array_of_tables(raw: dict, key: str) -> list[dict]:
    value = raw.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise SpecError(f"must be an array of tables ([[{key}]])", key=key, value=value)
    return value


def entry_prefix(key: str, i: int, entry: dict) -> str:
    name = entry.get("name")
    return f"{key}.{name}" if isinstance(name, str) and NAME_RE.match(name) else f"{key}[{i}]"


def build(cls, kwargs: dict, prefix: str):
    """``cls(**kwargs)`` with a SpecError's key prefixed by ``prefix``."""
    try:
        return cls(**kwargs)
    except SpecError as exc:
        raise exc.within(prefix) from None


def on_dt_grid(key: str, value: float, dt: float) -> None:
    """Require ``value`` to be a positive integer multiple of the loop's ``dt``."""
    q = round(value / dt)
    if q < 1 or abs(q * dt - value) > 1e-9 * max(1.0, value):
        raise SpecError(f"must be an integer multiple of loop.dt={dt!r}", key=key, value=value)


def format_bytes(n: float) -> str:
    """``1.5 GiB``-style size."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")
