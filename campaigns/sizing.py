"""Size guard: refuse a campaign too big for the machine, from its kind's estimate, before anything is allocated.

The estimate is the kind's (:meth:`campaigns.kinds.CampaignKind.estimate`, from the cost
constants of :mod:`campaigns.kinds.costs`); this module compares it with ``--max-memory``,
and its compute, with the limited-loop searches of ``[[plant.limits]]`` added
(:func:`limited_search_seconds`), with :data:`MAX_COMPUTE_S` per worker. The cost names are
re-exported here for the size guard's users.

Whole numbers that only cap or chunk work are not refused whatever their size: a
``chunk_size`` above the rows makes one chunk of them all (the estimate counts the rows a
chunk really holds), seeds are any integer numpy takes, and an ``lp_budget`` above the
LPs a search needs caps nothing.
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
    "MAX_COMPUTE_S",
    "SizeEstimate",
    "check_size",
    "default_max_memory",
    "estimate_size",
    "format_bytes",
    "item_seconds",
    "limited_search_seconds",
    "paper_estimate",
    "paper_table_seconds",
    "parse_memory",
    "sweep_estimate",
    "worst_case_bytes",
    "worst_case_seconds",
]

MAX_COMPUTE_S = 365 * 86400.0
"""Most compute [s] per worker a run may be estimated to need (a year): a whole number set far
too big (``search_seeds = 10**13``) is refused by ``validate`` instead of running for ever.
No campaign a machine can finish comes near it (the shipped ones take minutes)."""

_UNITS = {"": 1, "b": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}
_MEMORY_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:e[0-9]+)?)\s*([kmgt]?)(?:i?b)?\s*$", re.IGNORECASE)


def _format_seconds(s: float) -> str:
    for unit, size in (("yr", 3.15e7), ("d", 86400.0), ("h", 3600.0), ("min", 60.0)):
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


def limited_search_seconds(spec: CampaignSpec) -> tuple[float, str, int]:
    """Least compute of the limited-loop searches of ``spec`` [s], and the key and value that make it big.

    Every worst-case row of a plant with ``[[plant.limits]]`` falsifies with up to
    ``max_simulations`` simulations of its loop over the horizon (``search_seeds`` of them from
    random vertices, each found by an LP first); each simulation costs at least
    :data:`SECONDS_PER_SAMPLE` per sample. ``(0.0, "", 0)`` for a spec without such rows.
    """
    if spec.plant is None or not spec.plant.limits or spec.loop is None:
        return 0.0, "", 0
    samples = spec.loop.horizon / spec.loop.dt + 1
    rows = spec.grid.size * max(1, len(spec.controllers))
    total, key, value, top = 0.0, "", 0, -1.0
    for s in spec.sources:
        budget = getattr(s, "max_simulations", None)
        if budget is None:
            continue
        seconds = rows * budget * samples * SECONDS_PER_SAMPLE
        total += seconds
        if seconds > top:
            name = "search_seeds" if 2 * s.search_seeds >= budget else "max_simulations"
            top, key, value = seconds, f"sources.{s.name}.{name}", getattr(s, name)
    return total, key, value


def check_size(spec: CampaignSpec, max_memory: int | None = None, workers: int = 1) -> SizeEstimate:
    """Refuse a spec whose estimated memory exceeds ``max_memory`` (default: half the machine),
    or whose compute exceeds :data:`MAX_COMPUTE_S` per worker.

    Raises
    ------
    SpecError
        ``FILE: key=value: needs about … of memory (…), more than --max-memory=…``, naming the
        key that makes the dominating cost big; or ``… needs about … of compute …``.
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
    search_s, search_key, search_value = limited_search_seconds(spec)
    seconds = est.seconds + search_s
    if seconds > MAX_COMPUTE_S * workers:
        key, value = (search_key, search_value) if search_s >= est.seconds else (est.key, est.value)
        raise SpecError(f"the campaign needs about {_format_seconds(seconds)} of compute ({workers} workers: "
                        f"{_format_seconds(seconds / workers)} each), more than MAX_COMPUTE_S="
                        f"{_format_seconds(MAX_COMPUTE_S)} per worker; make it smaller",
                        key=key, value=value, file=spec.origin or None)
    return est
