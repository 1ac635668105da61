"""Safe file names for names that come from campaign specs.

Scenario, controller and campaign names are chosen by whoever writes a spec.
They end up in file names (``traces/<scenario>.csv``) and must never be able
to point outside the campaign folder, whatever characters they contain.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path, PurePosixPath, PureWindowsPath

__all__ = ["UnsafePathError", "safe_name", "safe_child"]

# Characters kept verbatim; everything else becomes "_".  A small portable set
# (POSIX portable file name characters) so names also work on Windows and in URLs.
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")
# Longest component most file systems accept, minus room for a suffix.
_MAX_LEN = 200


class UnsafePathError(ValueError):
    """A name would resolve outside the folder it is meant for."""


def safe_name(name: str) -> str:
    """Neutralise an arbitrary name into one safe file-name component.

    Every character outside ``[A-Za-z0-9._-]`` (separators, spaces, ``<``,
    control characters) becomes ``_``; leading dots become ``_`` so the
    result is never ``.``, ``..`` or a hidden file.  Over-long names are cut
    and given a short hash suffix so distinct names stay distinct.

    Parameters
    ----------
    name : str
        Any name, e.g. a scenario name from a campaign spec.

    Returns
    -------
    str
        A non-empty single path component.

    Raises
    ------
    UnsafePathError
        If ``name`` is not a string or is empty.

    Examples
    --------
    >>> safe_name("a b")
    'a_b'
    >>> safe_name("../x")
    '___x'
    """
    if not isinstance(name, str) or name == "":
        raise UnsafePathError(f"name={name!r} must be a non-empty string")
    cleaned = _UNSAFE.sub("_", name)
    stripped = cleaned.lstrip(".")
    cleaned = "_" * (len(cleaned) - len(stripped)) + stripped
    if len(cleaned) > _MAX_LEN:
        digest = hashlib.sha256(name.encode("utf-8")).hexdigest()[:12]
        cleaned = f"{cleaned[:_MAX_LEN]}-{digest}"
    return cleaned


def safe_child(folder: Path, name: str) -> Path:
    """Return ``folder / name`` after checking that it stays inside ``folder``.

    A name that tries to leave the folder is rejected rather than silently
    rewritten, because that is a bug or an attack in the caller: absolute
    paths, drive letters, ``..``, ``.`` and any path separator.  Harmless
    characters (spaces, punctuation) are neutralised with :func:`safe_name`.

    Parameters
    ----------
    folder : Path
        The folder the result must stay in.
    name : str
        One path component, e.g. ``"report.html"`` or a scenario name.

    Returns
    -------
    Path
        ``folder / safe_name(name)``.

    Raises
    ------
    UnsafePathError
        If ``name`` is empty, absolute, contains a separator or a NUL, is
        ``.``/``..``, or resolves (through symlinks) outside ``folder``.
    """
    if not isinstance(name, str) or name in ("", ".", ".."):
        raise UnsafePathError(f"name={name!r} is not a file name")
    if "\x00" in name or "/" in name or "\\" in name:
        raise UnsafePathError(f"name={name!r} must not contain a path separator")
    if PurePosixPath(name).is_absolute() or PureWindowsPath(name).drive:
        raise UnsafePathError(f"name={name!r} must be relative")
    folder = Path(folder)
    child = folder / safe_name(name)
    # Symlinks inside the folder could still lead out: compare resolved paths.
    root = folder.resolve()
    if not child.resolve().is_relative_to(root):
        raise UnsafePathError(f"name={name!r} resolves outside folder={str(folder)!r}")
    return child
