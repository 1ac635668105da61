"""A named registry: register a record once, look it up with a closest-name hint, list the names.

The ground floor of every table of named things (plant and controller types, constraint
families, objectives, campaign kinds, report sections): it imports nothing of the project, so
every package may use it. Each registry keeps its own record type; this class only keeps
the names, in registration order.
"""

from __future__ import annotations

import difflib
from typing import Generic, TypeVar

__all__ = ["Registry"]

R = TypeVar("R")


class Registry(dict[str, R], Generic[R]):
    """Name → record, in registration order (a ``dict``, so reading it is reading a dict).

    Parameters
    ----------
    what : str
        What a name names, for messages: ``"plant type"`` gives ``plant type='x': ...``.
    error : type of Exception
        Raised for a second registration and an unknown name (each package's own error type).
    """

    def __init__(self, what: str, error: type[Exception] = KeyError) -> None:
        super().__init__()
        if not isinstance(what, str) or not what:
            raise ValueError(f"Registry: what={what!r} must be a non-empty string")
        if not (isinstance(error, type) and issubclass(error, Exception)):
            raise TypeError(f"Registry: error={error!r} must be an Exception class")
        self.what = what
        self.error = error

    def register(self, name: str, record: R) -> R:
        """Add ``record`` under ``name``; a name can be registered once. Returns the record."""
        if not isinstance(name, str) or not name:
            raise self.error(f"{self.what}={name!r}: a name must be a non-empty string")
        if name in self:
            raise self.error(f"{self.what}={name!r} is already registered")
        self[name] = record
        return record

    def lookup(self, name: str) -> R:
        """The record of ``name``; an unknown name raises ``error`` naming the choices and the closest one."""
        try:
            return self[name]
        except (KeyError, TypeError):
            raise self.error(f"{self.what}={name!r}: not one of {', '.join(self)}{self.hint(name)}") from None

    def closest(self, name: object) -> str | None:
        """The registered name closest to ``name`` (difflib ratio >= 0.5), or None."""
        close = difflib.get_close_matches(str(name), list(self), n=1, cutoff=0.5)
        return close[0] if close else None

    def hint(self, name: object) -> str:
        """``"; did you mean 'x'?"`` for the closest registered name, else ``""``."""
        close = self.closest(name)
        return f"; did you mean {close!r}?" if close is not None and close != name else ""

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self)
