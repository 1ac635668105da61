"""Atomic exchange of two folders (Linux ``renameat2(RENAME_EXCHANGE)``), with a fallback."""

from __future__ import annotations

import ctypes
import errno
import os
from pathlib import Path

__all__ = ["exchange", "fallback_old"]

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _renameat2():
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    fn.restype = ctypes.c_int
    return fn


_RENAMEAT2 = _renameat2()


def fallback_old(path: Path) -> Path:
    """Where the fallback exchange parks ``path`` between its two renames."""
    return path.with_name(f".{path.name}.wc-old")


def exchange(new: Path, current: Path) -> None:
    """Swap the folders at ``new`` and ``current`` in one step: readers see one or the other.

    Uses ``renameat2(RENAME_EXCHANGE)`` (one system call, atomic even against SIGKILL).
    Where the kernel or the file system lacks it, three renames are used instead; a kill
    between them leaves ``current`` missing and its old content at :func:`fallback_old`,
    which :class:`campaigns.store.Store` puts back on its next open.
    """
    if _RENAMEAT2 is not None:
        if _RENAMEAT2(_AT_FDCWD, os.fsencode(new), _AT_FDCWD, os.fsencode(current), _RENAME_EXCHANGE) == 0:
            return
        err = ctypes.get_errno()
        if err not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
            raise OSError(err, f"cannot exchange {new} and {current}: {os.strerror(err)}")
    old = fallback_old(current)
    os.rename(current, old)
    os.rename(new, current)
    os.rename(old, new)
