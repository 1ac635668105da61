"""Progress of a run: an ETA from finished work, smoothed, and the rich bar of ``wc-campaign run``.

The runner reports two measures after every finished task: units (rows or tasks, what the
bar counts) and *work*, the expected compute time of the finished tasks
(:attr:`campaigns.kinds.KindPlan.seconds`, from the per-row costs of
:mod:`campaigns.sizing`). The ETA divides the work left by a smoothed work rate, so a run
whose first tasks are cheap (unstable rows, a quick table) does not promise an early end,
and a task finishing right after another does not make the ETA jump. Intervals that are not
samples of the compute rate (the first task's, which holds the workers' start-up; a task
whose loops were unstable and never simulated) move the baseline only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeElapsedColumn
from rich.text import Text

__all__ = ["EtaSmoother", "RichProgress", "RunProgress"]


@dataclass(slots=True)
class EtaSmoother:
    """Remaining time from the rate of finished work, an exponential moving average.

    The rate is the ratio of two moving averages, of work done and of time taken between
    updates: ``W ← (1−α)·W + Δwork``, ``T ← (1−α)·T + Δt``, rate = W / T. Unlike an average
    of per-update rates ``Δwork/Δt``, a burst of updates a millisecond apart cannot make it
    explode. The first update only sets the baseline (work found finished, e.g. resumed
    chunks, was not done at this rate).

    Parameters
    ----------
    alpha : float
        Weight of the newest interval, in (0, 1]; 1 keeps only the last interval, smaller
        values remember longer (the weight of an interval decays as (1−α)^k).
    """

    alpha: float = 0.3
    _last: tuple[float, float] | None = field(default=None, init=False, repr=False)
    _work: float = field(default=0.0, init=False, repr=False)
    _time: float = field(default=0.0, init=False, repr=False)
    _remaining: float = field(default=math.inf, init=False, repr=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.alpha, (int, float)) and 0 < self.alpha <= 1):
            raise ValueError(f"alpha={self.alpha!r}: must be in (0, 1]")

    @property
    def rate(self) -> float | None:
        """Smoothed work rate [work units / s], None before two updates with time between them."""
        return self._work / self._time if self._time > 0 and self._work > 0 else None

    def update(self, now: float, done: float, total: float, sample: bool = True) -> float | None:
        """Record that ``done`` of ``total`` work is finished at time ``now`` [s]; returns :meth:`eta`.

        With ``sample=False`` the interval since the last update is not a sample of the rate
        (a task that skipped most of its planned work): the baseline moves, the rate stays.

        A progress value outside its range never raises (it would end the run it reports on):
        ``done`` above ``total`` grows the total to ``done`` (an adaptive search that found
        more work than planned), and an update with time or work before the last one, or with
        a value that is not a finite number (then ignored), is no sample of the rate.
        """
        if not all(math.isfinite(v) for v in (now, done, total)):
            return None
        done = max(0.0, float(done))
        self._remaining = max(0.0, float(total) - done)
        if self._last is not None and sample and now >= self._last[0] and done >= self._last[1]:
            t0, w0 = self._last
            a = self.alpha
            self._work = (1 - a) * self._work + (done - w0)
            self._time = (1 - a) * self._time + (now - t0)
        self._last = (now, done)
        return self.eta(now)

    def eta(self, now: float) -> float | None:
        """Seconds left at ``now`` [s]: work left / rate, counting down since the last update."""
        if self._remaining == 0:
            return 0.0
        rate = self.rate
        if rate is None or self._last is None:
            return None
        return max(0.0, self._remaining / rate - (now - self._last[0]))


class RunProgress:
    """A progress callback that also takes the work measure (see the module docstring).

    :func:`campaigns.runner.run_campaign` calls any callable with ``(done, total)``; an
    instance of this class is also given ``work(done_s, total_s, sample)`` first: the expected
    compute time of the finished tasks and of all tasks [s], and whether the last task is a
    sample of the rate (see :meth:`EtaSmoother.update`).
    """

    def __call__(self, done: int, total: int) -> None:
        raise NotImplementedError

    def work(self, done_s: float, total_s: float, sample: bool = True) -> None:
        raise NotImplementedError


class RichProgress(RunProgress):
    """A rich progress bar on stderr: units done / total, elapsed time and the smoothed ETA.

    Parameters
    ----------
    label : str
        Text before the bar (the campaign name).
    unit : str
        What the bar counts (``rows`` or ``tasks``).
    alpha : float
        Smoothing of the work rate (:class:`EtaSmoother`).
    clock : callable
        Monotonic time [s].
    """

    def __init__(self, label: str, unit: str, alpha: float = 0.3, clock=time.monotonic) -> None:
        self.smoother = EtaSmoother(alpha)
        self._clock = clock
        self._progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                  TextColumn(unit), TimeElapsedColumn(), TextColumn("ETA"), _EtaColumn(self),
                                  console=Console(stderr=True), transient=False)
        self._label = label
        self._task = None
        self.events = 0
        """Updates received (the bar moved this many times)."""

    def work(self, done_s: float, total_s: float, sample: bool = True) -> None:
        self.smoother.update(self._clock(), done_s, total_s, sample)

    def __call__(self, done: int, total: int) -> None:
        self.events += 1
        if self._task is None:
            self._progress.start()
            self._task = self._progress.add_task(self._label, total=max(total, done), completed=done)
        else:
            self._progress.update(self._task, completed=done, total=max(total, done))

    def eta(self) -> float | None:
        """Seconds left now, None while unknown."""
        return self.smoother.eta(self._clock())

    def close(self) -> None:
        if self._task is not None:
            self._progress.stop()


def _format_eta(seconds: float | None) -> str:
    if seconds is None:
        return "-:--:--"
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class _EtaColumn(ProgressColumn):
    """The smoothed ETA of a :class:`RichProgress`, counting down between updates."""

    def __init__(self, owner: RichProgress) -> None:
        super().__init__()
        self._owner = owner

    def render(self, task) -> Text:
        return Text(_format_eta(self._owner.eta()), style="progress.remaining")
