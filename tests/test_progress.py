"""The ETA smoother on fixed synthetic timings, and a paper run whose progress moves per test."""

import math
from pathlib import Path

import pytest
from test_store_cli import TINY_PAPER, WORST

from campaigns.progress import EtaSmoother, RunProgress
from campaigns.runner import run_campaign
from campaigns.spec import resolve_spec
from campaigns.kinds.table3 import TABLE3_TESTS


def test_constant_rate_gives_the_exact_eta_whatever_the_tick_spacing():
    # 2 work units per second, ticks at irregular times: ETA = work left / 2 (to rounding).
    eta = EtaSmoother(alpha=0.3)
    assert eta.update(10.0, 4.0, 40.0) is None  # baseline only (resumed work)
    for t in (10.5, 10.501, 13.0, 13.2, 17.0):
        got = eta.update(t, 4.0 + 2 * (t - 10.0), 40.0)
        assert got == pytest.approx((40.0 - 4.0 - 2 * (t - 10.0)) / 2, rel=1e-12)
    # Between ticks the ETA counts down with the clock.
    assert eta.eta(18.0) == pytest.approx((40.0 - 18.0) / 2 - 1.0, rel=1e-12)


def test_a_burst_of_ticks_does_not_make_the_eta_jump():
    # 1 unit/s for 10 s, then a task finishing 1 ms after the last: an average of per-tick rates
    # would see 1000 units/s; the ratio of moving averages moves by a fraction of α only.
    eta = EtaSmoother(alpha=0.3)
    for t in range(11):
        eta.update(float(t), float(t), 100.0)
    before = eta.eta(10.0)
    after = eta.update(10.001, 11.0, 100.0)
    assert before == pytest.approx(90.0, rel=1e-12)
    # W = 0.7·W + 1, T = 0.7·T + 0.001 with W = T = Σ 0.7^k (k < 10): rate = (0.7·S + 1)/(0.7·S + 0.001).
    s = sum(0.7 ** k for k in range(10))
    rate = (0.7 * s + 1) / (0.7 * s + 0.001)
    assert after == pytest.approx(89.0 / rate, rel=1e-12) and after > 0.6 * before


def test_the_rate_follows_a_slower_phase_with_weight_alpha():
    # α = 1: only the last interval counts, so the ETA is the last rate's.
    eta = EtaSmoother(alpha=1.0)
    eta.update(0.0, 0.0, 10.0)
    eta.update(1.0, 5.0, 10.0)
    assert eta.update(6.0, 6.0, 10.0) == pytest.approx(4.0 / 0.2, rel=1e-12)
    assert eta.update(7.0, 10.0, 10.0) == 0.0


def test_an_interval_that_is_not_a_sample_moves_the_baseline_only():
    # Unstable chunks skip their work: their 5 s (startup, or rows never simulated) must not
    # enter the rate; the next 1 unit/s interval alone sets it, and the ETA is known only then.
    eta = EtaSmoother(alpha=0.3)
    eta.update(0.0, 0.0, 20.0)
    assert eta.update(5.0, 0.1, 20.0, sample=False) is None
    assert eta.update(7.0, 2.1, 20.0) == pytest.approx(17.9, rel=1e-12)


@pytest.mark.parametrize("alpha", [0, -0.1, 1.5, "0.3"])
def test_bad_alpha_is_refused(alpha):
    with pytest.raises(ValueError, match="alpha="):
        EtaSmoother(alpha=alpha)


def test_work_beyond_the_total_grows_the_total_and_never_raises():
    # The crash of issue 18: an adaptive search (tune's polish) finished more than its planned
    # total. The run goes on: done = total, nothing left, ETA 0.
    eta = EtaSmoother(alpha=1.0)
    eta.update(0.0, 0.0, 10.0)
    eta.update(1.0, 5.0, 10.0)
    assert eta.update(2.0, 11.0, 10.0) == 0.0
    # The rate is still the last interval's (6 units in 1 s): with a larger total the ETA is
    # work left / 6.
    assert eta.update(3.0, 17.0, 29.0) == pytest.approx(12.0 / 6.0, rel=1e-12)


def test_time_or_work_going_backwards_is_no_sample_and_never_raises():
    eta = EtaSmoother(alpha=1.0)
    eta.update(0.0, 0.0, 10.0)
    eta.update(1.0, 2.0, 10.0)  # rate 2/s
    assert eta.update(0.5, 3.0, 10.0) == pytest.approx(7.0 / 2.0, rel=1e-12)  # clock backwards
    assert eta.update(1.5, 1.0, 10.0) == pytest.approx(9.0 / 2.0, rel=1e-12)  # work backwards
    assert eta.rate == pytest.approx(2.0, rel=1e-12)


@pytest.mark.parametrize("bad", [{"now": math.nan}, {"done": math.inf}, {"total": -math.inf}, {"done": math.nan}])
def test_a_non_finite_value_is_ignored(bad):
    eta = EtaSmoother(alpha=1.0)
    eta.update(0.0, 0.0, 10.0)
    eta.update(1.0, 2.0, 10.0)
    assert eta.update(**({"now": 2.0, "done": 4.0, "total": 10.0} | bad)) is None
    assert eta.eta(1.0) == pytest.approx(4.0, rel=1e-12)  # as after the last valid update
    assert eta.update(2.0, 4.0, 10.0) == pytest.approx(3.0, rel=1e-12)


class _Record(RunProgress):
    def __init__(self):
        self.ticks, self.work_seen = [], []

    def __call__(self, done, total):
        self.ticks.append((done, total))

    def work(self, done_s, total_s, sample=True):
        self.work_seen.append((done_s, total_s))


def test_a_paper_run_ticks_once_per_table3_test(tmp_path):
    spec_file = Path(tmp_path / "tiny3.toml")
    # Coarse settings (10 ms steps, 8 periods of 0.5 s): the 16 tests in seconds.
    spec_file.write_text(TINY_PAPER.replace('tables = ["table3"]', 'tables = ["table1", "table3"]'))
    rec = _Record()
    summary = run_campaign(resolve_spec(str(spec_file)), tmp_path / "out", workers=1, progress=rec)
    n_tasks = 1 + len(TABLE3_TESTS)  # table1, then one task per Table 3 test
    assert summary.total == n_tasks and len(rec.ticks) == n_tasks + 1  # the start, then every task
    assert [d for d, _ in rec.ticks] == list(range(n_tasks + 1))
    done = [d for d, _ in rec.work_seen]
    total = rec.work_seen[0][1]
    assert done == sorted(done) and done[-1] == pytest.approx(total, rel=1e-12) and done[1] < done[2]


# The one-worst-case sweep of the show-results tests, over an unstable and a stable inertia.
UNSTABLE_SWEEP = WORST.replace("[output]\ntraces = true\ntrace_every = 0.001\n",
                               "[grid]\nplant.H = [0.5, 2.0]\n\n[output]\nchunk_size = 1\n")


class _RecordSamples(_Record):
    def work(self, done_s, total_s, sample=True):
        self.work_seen.append((done_s, total_s, sample))


def test_an_unstable_chunk_leaves_the_eta_total_and_is_no_rate_sample(tmp_path):
    spec_file = tmp_path / "unstable.toml"
    assert "plant.H" in UNSTABLE_SWEEP
    spec_file.write_text(UNSTABLE_SWEEP)
    rec = _RecordSamples()
    run_campaign(resolve_spec(str(spec_file)), tmp_path / "out", workers=1, progress=rec)
    (_, planned, _), first, second = rec.work_seen
    # H = 0.5 s destabilises the droop loop (grid order: it runs first): it is never simulated, so
    # its planned worst-case search leaves the total and its interval is not a rate sample.
    assert first[2] is False and first[1] < planned and second[2] is True
    assert second[0] == pytest.approx(second[1], rel=1e-12)  # all work done at the end
