"""The memory every size guard of the project measures against by default."""

from __future__ import annotations

import os

__all__ = ["default_max_memory"]


def default_max_memory() -> int:
    """Half of this machine's physical memory [B].

    The default limit of every size guard (the delayed-loop builder, ``worstcase.peak_gain``,
    the campaigns' ``--max-memory``), so that one computation never takes the whole machine.
    """
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
