"""The costs of a campaign's work: memory and time, estimated from its spec before anything is allocated.

The estimate never expands the grid (a 10⁴ × 10⁴ grid or 10⁸ noise replicates would take
hours and gigabytes just to list), it multiplies the spec's numbers: rows = grid points ×
Σ replicates × controllers, samples = horizon / dt + 1, worst-case periods =
(set_horizon − t0) / tau per channel. Every cost is one named constant below, measured on
this code base (``tracemalloc`` peaks of :func:`campaigns.kinds.scenarios.plan`,
:func:`campaigns.kinds.scenarios.run_chunk` and :func:`worstcase.worst_peak`); change it here when
the engine changes. Each campaign kind's handler estimates its own spec
(:meth:`campaigns.kinds.CampaignKind.estimate`, with :func:`sweep_estimate` or
:func:`paper_estimate`); the size guard that refuses a spec too big for the machine asks it
(:mod:`campaigns.sizing`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..spec.values import format_bytes, number
from ..spec.campaign_spec import CampaignSpec
from ..spec.loop_spec import LOOP_BYTES_PER_STATE_SQUARED, check_delay_states
from ..spec.sources import ChannelWorstCase, InputWorstCase, NoiseSource, WorstCaseSource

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
    "format_bytes",
    "item_seconds",
    "paper_estimate",
    "paper_table_seconds",
    "sweep_estimate",
    "worst_case_bytes",
    "worst_case_seconds",
]

BASE_BYTES = 400 * 2**20
"""Resident size of one process that has imported the engine (numpy, scipy, cvxpy) [B]."""
BYTES_PER_ROW = 4096
"""Planned item (≈1.4 kB) plus its row in the final table (≈1 kB), sorted and reordered once [B]."""
SECONDS_PER_ROW = 2e-3
"""Planning one item (hashing its scenario and design) [s]."""
SIM_BYTES_PER_SAMPLE = 48
"""Batched lifted simulation, per scenario and time sample (measured 34 B; the lifted
simulator keeps one block state, so the loop's state count does not multiply this) [B]."""
SECONDS_PER_SAMPLE = 7e-7
"""Batched simulation time per scenario and time sample (measured 6.6e-7 s) [s]."""

# The worst-case engine (worstcase.peak) never builds the pulse-response matrix: it keeps the
# step responses of each channel (O(samples)), the set's data (O(periods)) and extracts the
# Toeplitz rows it still needs in chunks of at most 2e6 floats. tracemalloc peaks, DOBC loop,
# Table 3 test 16, box set: 20 001 samples x 190 periods x 2 channels 2.4 MiB by the closed
# form, 61 MiB by LPs; 200 001 samples x 1990 periods 24 MiB (closed form) and 99 MiB (LPs);
# 20 001 samples x 3800 periods 78 MiB (LPs); 20 001 samples x 9500 periods 10 MiB (closed form).
WORST_CASE_BASE_BYTES = 80 * 2**20
"""One worst-case search, independent of its size: the row chunk (16 MB) and the LP data of
cvxpy/Clarabel (measured 58–75 MiB beyond the per-sample and per-period costs) [B]."""
WORST_CASE_BYTES_PER_SAMPLE = 128
"""One worst-case search, per time sample (measured 123–128 B: step responses, per-sample
bounds and signs) [B]."""
WORST_CASE_BYTES_PER_PERIOD = 512
"""One worst-case search, per period of one channel (measured ≈440 B) [B]."""
WORST_CASE_BASE_SECONDS = 0.5
"""One worst-case search by LPs, independent of its size (measured 0.4–0.7 s at 190 periods) [s]."""
WORST_CASE_SECONDS_PER_PERIOD_SAMPLE = 2e-8
"""Worst-case search time per period of one channel and time sample (measured 6e-9 s by the
closed form, 2e-8 s by LPs at 3800 periods) [s]."""

_LOOP_DT, _LOOP_HORIZON, _CHUNK = 1e-3, 30.0, 32
_TABLE3_SEARCHES = 2 * 16 * 5  # 2 loops x 16 tests x (4 sets + the LP check of the box)
_WORST_CASE_CHANNELS = {WorstCaseSource: 2, InputWorstCase: 1}


def _search_channels(source) -> int | None:
    """Channels one worst-case search of ``source`` costs as (a channels source: channels x outputs searched)."""
    if isinstance(source, ChannelWorstCase):
        return len(source.channels) * len(source.outputs)
    return _WORST_CASE_CHANNELS.get(type(source))
"""Worst-case source type → channels of its set (PV and load; one loop input)."""


def worst_case_bytes(periods: float, samples: float, channels: int = 2) -> float:
    """Memory of one worst-case search over ``periods`` per channel and ``samples`` [B]."""
    return (WORST_CASE_BASE_BYTES + WORST_CASE_BYTES_PER_SAMPLE * samples
            + WORST_CASE_BYTES_PER_PERIOD * periods * channels)


def worst_case_seconds(periods: float, samples: float, channels: int = 2) -> float:
    """Time of one worst-case search [s]."""
    return WORST_CASE_BASE_SECONDS + WORST_CASE_SECONDS_PER_PERIOD_SAMPLE * periods * samples * channels


def _periods_dominate(periods: float, samples: float, channels: int) -> bool:
    return WORST_CASE_BYTES_PER_PERIOD * periods * channels > WORST_CASE_BYTES_PER_SAMPLE * samples


@dataclass(frozen=True, slots=True)
class SizeEstimate:
    """What a campaign will need.

    Attributes
    ----------
    bytes : float
        Peak memory of the run with ``workers`` workers [B].
    seconds : float
        Compute time on one worker [s].
    rows : int
        Result rows (an upper bound: rows two grid points share are computed once).
    key, value : str, object
        The spec key (and its value) that makes the dominating cost big.
    what : str
        The dominating cost, in words.
    """

    bytes: float
    seconds: float
    rows: int
    key: str
    value: object
    what: str


def _grid_values(spec: CampaignSpec, path: str) -> list:
    """The numbers of a grid axis, refused (by the spec reader) if they would overflow the estimate."""
    axes = spec.grid.cartesian + tuple(a for g in spec.grid.zipped for a in g)
    return [number(f"grid.{p}", v) for p, values in axes if p == path for v in values
            if isinstance(v, (int, float)) and not isinstance(v, bool)]


def _extreme(spec: CampaignSpec, path: str, base: float, pick) -> tuple[float, str]:
    """The largest (``max``) or smallest (``min``) value of a key over the grid, and its key."""
    values = _grid_values(spec, path)
    if values and pick(values) == pick([*values, base]) and pick(values) != base:
        return float(pick(values)), f"grid.{path}"
    return float(base), path


def _largest(factors: list[tuple[str, object, float]]) -> tuple[str, object]:
    key, value, _ = max(factors, key=lambda f: f[2])
    return key, value


def _worst_case_periods(spec: CampaignSpec, s) -> tuple[float, tuple[str, object]]:
    """Most periods per channel of a worst-case source over the grid, and the key that makes them many."""
    tau, tau_key = _extreme(spec, f"sources.{s.name}.tau", s.tau, min)
    end, end_key = _extreme(spec, f"sources.{s.name}.set_horizon", s.set_horizon, max)
    return (end - s.t0) / tau, _largest([(tau_key, tau, 0.1 / tau), (end_key, end, (end - s.t0) / (20.0 - 1.0))])


def sweep_estimate(spec: CampaignSpec, workers: int) -> SizeEstimate:
    """Estimate of a sweep (or stress) spec: planned rows, batched simulations, worst-case searches.

    Every source type is counted: steps one row, noise ``replicates`` rows, each worst-case
    type one row and one search over its channels; a type added later counts as a step until
    it is given a cost here.
    """
    n_ctrl = max(1, len(spec.controllers))  # a closed-loop user model has one row per scenario
    axes = spec.grid.cartesian + tuple(g[0] for g in spec.grid.zipped)
    factors: list[tuple[str, object, float]] = [(f"grid.{p}", list(v), len(v)) for p, v in axes]
    factors.append(("controllers", [c.name for c in spec.controllers], n_ctrl))
    replicates = 0
    searches = []  # (bytes, seconds, key, what) of each worst-case source's search
    horizon, h_key = _extreme(spec, "loop.horizon", spec.loop.horizon, max)
    dt, dt_key = _extreme(spec, "loop.dt", spec.loop.dt, min)
    samples = horizon / dt + 1
    sample_key = _largest([(h_key, horizon, horizon / _LOOP_HORIZON), (dt_key, dt, _LOOP_DT / dt)])
    delay, delay_key = _extreme(spec, "loop.delay", spec.loop.delay, max)
    states = check_delay_states(delay_key, delay, dt)  # each delay register is a state of every loop
    for s in spec.sources:
        if isinstance(s, NoiseSource):
            r, key = _extreme(spec, f"sources.{s.name}.replicates", s.replicates, max)
            factors.append((key, int(r), r))
            replicates += r
            continue
        replicates += 1
        channels = _search_channels(s)
        if channels is None:  # steps (and, until costed here, a new source type): simulated rows
            continue
        periods, wc_key = _worst_case_periods(spec, s)
        searches.append((worst_case_bytes(periods, samples, channels), worst_case_seconds(periods, samples, channels),
                         wc_key if _periods_dominate(periods, samples, channels) else sample_key,
                         f"{periods:.3g} periods x {channels} channel(s) x {samples:.3g} samples per worst case"))
    rows = spec.grid.size * replicates * n_ctrl
    batch = min(spec.output.chunk_size, max(1, rows))
    chunk_key = ("output.chunk_size", spec.output.chunk_size, batch / _CHUNK)
    costs = [
        (rows * BYTES_PER_ROW, _largest(factors), f"{rows:.3g} rows"),
        (workers * batch * samples * SIM_BYTES_PER_SAMPLE,
         _largest([(*sample_key, samples / (_LOOP_HORIZON / _LOOP_DT)), chunk_key]),
         f"{batch} scenarios x {samples:.3g} samples per chunk"),
    ]
    if states:
        costs.append((workers * LOOP_BYTES_PER_STATE_SQUARED * float(states) ** 2, (delay_key, delay),
                      f"{states} delay states per loop"))
    if searches:
        wc_bytes, _, key, what = max(searches, key=lambda c: c[0])
        costs.append((workers * wc_bytes, key, what))
    n_worst = spec.grid.size * n_ctrl * len(searches)
    seconds = (rows * SECONDS_PER_ROW + (rows - n_worst) * samples * SECONDS_PER_SAMPLE
               + spec.grid.size * n_ctrl * sum(c[1] for c in searches))
    return _estimate(costs, workers, seconds, rows)


def _paper_sims(s) -> dict[str, list[tuple[int, float, tuple[str, object]]]]:
    """Per table: (scenarios, samples, the key that makes the samples many) of its batched simulations."""
    lfc = s.lfc_horizon / s.dt + 1
    lfc_key = _largest([("settings.lfc_horizon", s.lfc_horizon, s.lfc_horizon / 30.0),
                        ("settings.dt", s.dt, 1e-3 / s.dt)])
    lab = s.lab_horizon / s.lab_dt + 1
    # Scenarios per table: Table 4 simulates 4 cases x 2 controllers, the others a handful.
    return {"table1": [], "table2": [(8, s.avr_horizon / s.dt + 1, ("settings.avr_horizon", s.avr_horizon))],
            "table3": [(8, lfc, lfc_key)], "table4": [(8, lfc, lfc_key)],
            "lab": [(4, lab, _largest([("settings.lab_horizon", s.lab_horizon, s.lab_horizon / 10.0),
                                       ("settings.lab_dt", s.lab_dt, 1e-4 / s.lab_dt)]))]}


def paper_estimate(spec: CampaignSpec, workers: int) -> SizeEstimate:
    """Estimate of a ``kind = "paper"`` spec from its settings: each table's simulations, Table 3's searches."""
    s = spec.settings
    sims = _paper_sims(s)
    costs = []
    seconds = sum(paper_table_seconds(s, table) for table in spec.tables)
    for table in spec.tables:
        for batch, samples, key in sims[table]:
            costs.append((batch * samples * SIM_BYTES_PER_SAMPLE, key, f"{batch} scenarios x {samples:.3g} samples"))
    if "table3" in spec.tables:
        periods, wc = _table3_search_size(s)
        wc_key = _largest([("settings.wc_tau", s.wc_tau, 0.1 / s.wc_tau),
                           ("settings.wc_horizon", s.wc_horizon, (s.wc_horizon - s.wc_t0) / 19.0)])
        key = wc_key if _periods_dominate(periods, wc, 2) else _largest(
            [("settings.wc_horizon", s.wc_horizon, s.wc_horizon / 20.0), ("settings.dt", s.dt, 1e-3 / s.dt)])
        costs.append((worst_case_bytes(periods, wc), key,
                      f"{periods:.3g} periods x 2 channels x {wc:.3g} samples per worst case"))
    costs.append((0.0, ("campaign.tables", list(spec.tables)), "the tables"))
    return _estimate(costs, min(workers, len(spec.tables)), seconds, len(spec.tables))


def _table3_search_size(s) -> tuple[float, float]:
    """Periods per channel and samples of one Table 3 search (over the worst-case horizon)."""
    return (s.wc_horizon - s.wc_t0) / s.wc_tau, s.wc_horizon / s.dt + 1


def paper_table_seconds(settings, table: str) -> float:
    """Compute time of one paper table on one worker [s]: its simulations and, for Table 3, its searches.

    Table 3 is 2 loops x 16 tests x (4 sets + the LP check of the box), one search after the other.
    """
    seconds = sum(batch * samples * SECONDS_PER_SAMPLE for batch, samples, _ in _paper_sims(settings).get(table, []))
    if table == "table3":
        seconds += _TABLE3_SEARCHES * worst_case_seconds(*_table3_search_size(settings))
    return seconds


def item_seconds(item) -> float:
    """Expected compute time of one planned row (:class:`campaigns.kinds.scenarios.Item`) [s].

    A worst-case row costs one search over its set's periods; any other row its share of a
    batched simulation. The progress bar weighs finished work by these times.
    """
    sc = item.scenario
    samples = sc.loop.horizon / sc.loop.dt + 1
    channels = _search_channels(sc.source)
    if channels is None:
        return SECONDS_PER_ROW + samples * SECONDS_PER_SAMPLE
    periods = (sc.source.set_horizon - sc.source.t0) / sc.source.tau
    # With limits the MILP certificate dominates; its time limit bounds it.
    limited = sc.source.milp_time_limit if sc.plant.limits else 0.0
    return SECONDS_PER_ROW + worst_case_seconds(periods, samples, channels) + limited


def _estimate(costs, workers: int, seconds: float, rows: int) -> SizeEstimate:
    total = BASE_BYTES * (1 + workers) + sum(c[0] for c in costs)
    _, (key, value), what = max(costs, key=lambda c: c[0])
    return SizeEstimate(total, seconds, int(rows), key, value, what)
