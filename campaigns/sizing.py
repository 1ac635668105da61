"""Size guard: refuse a campaign too big for the machine, from its kind's estimate, before anything is allocated.

The estimate is the kind's (:meth:`campaigns.kinds.CampaignKind.estimate`, from the cost
constants of :mod:`campaigns.kinds.costs`); this module compares it with ``--max-memory``.
The cost names are re-exported here for the size guard's users.
"""

from __future__ import annotations

import re

from controllers.memory import default_max_memory

from .kinds import kind_handler
from .kinds.costs import (BASE_BYTES, BYTES_PER_ROW, SECONDS_PER_ROW, SECONDS_PER_SAMPLE, SIM_BYTES_PER_SAMPLE,
                          WORST_CASE_BASE_BYTES, WORST_CASE_BASE_SECONDS, WORST_CASE_BYTES_PER_PERIOD,
                          WORST_CASE_BYTES_PER_SAMPLE, WORST_CASE_SECONDS_PER_PERIOD_SAMPLE, SizeEstimate, item_seconds,
                          paper_estimate, paper_table_seconds, sweep_estimate, worst_case_bytes, worst_case_seconds)
from .spec.values import SpecError, format_bytes
from .spec.campaign_spec import CampaignSpec

__all__ = [
    "BASE_BYTES",
    "BYTES_PER_ROW",
    "SECONDS_PER_ROW",
    "SECONDS_PER_SAMPLE",
    "SIM_BYTES_PER_SAMPLE",
    "WORST_CASE_BASE_BYTES",
    "WORST_CASE_BASE_SECONDS",
    "WORST_CASE_BYTES_PER_PERIOD",
    "WORST_CASE_BYTES_PER_SAMPLE",
    "WORST_CASE_SECONDS_PER_PERIOD_SAMPLE",
    "SizeEstimate",
    "check_size",
    "default_max_memory",
    "estimate_size",
    "format_bytes",
    "item_seconds",
    "paper_estimate",
    "paper_table_seconds",
    "parse_memory",
    "sweep_estimate",
    "worst_case_bytes",
    "worst_case_seconds",
]

_UNITS = {"": 1, "b": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}
_MEMORY_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:e[0-9]+)?)\s*([kmgt]?)(?:i?b)?\s*$", re.IGNORECASE)


def _format_seconds(s: float) -> str:
    for unit, size in (("years", 3.15e7), ("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s:.3g} s"


def parse_memory(text: str) -> int:
    """Bytes of ``--max-memory``: ``8G``, ``512MiB``, ``1.5 TB`` (binary units) or plain bytes.

    Raises
    ------
    ValueError
        If ``text`` is not a positive size.
    """
    m = _MEMORY_RE.match(str(text))
    if not m or float(m.group(1)) <= 0:
        raise ValueError(f"max_memory={text!r}: expected a size like 8G, 512M or 1.5T")
    return int(float(m.group(1)) * _UNITS[m.group(2).lower()])


def estimate_size(spec: CampaignSpec, workers: int = 1) -> SizeEstimate:
    """Estimate memory and time of ``spec`` on ``workers`` workers, without expanding it (its kind's estimate)."""
    return kind_handler(spec.kind).estimate(spec, workers)


def check_size(spec: CampaignSpec, max_memory: int | None = None, workers: int = 1) -> SizeEstimate:
    """Refuse a spec whose estimated memory exceeds ``max_memory`` (default: half the machine).

    Raises
    ------
    SpecError
        ``FILE: key=value: needs about … of memory (…), more than --max-memory=…``, naming the
        key that makes the dominating cost big.
    """
    limit = default_max_memory() if max_memory is None else max_memory
    try:
        est = estimate_size(spec, workers)
    except SpecError as exc:
        raise exc.in_file(spec.origin) if spec.origin and not exc.file else exc from None
    if est.bytes > limit:
        raise SpecError(f"the campaign needs about {format_bytes(est.bytes)} of memory ({est.what}, {workers} "
                        f"workers) and {_format_seconds(est.seconds)} of compute, more than "
                        f"--max-memory={format_bytes(limit)}; make it smaller or raise --max-memory",
                        key=est.key, value=est.value, file=spec.origin or None)
    return est
