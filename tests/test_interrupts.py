"""Ctrl-C is never lost: a press whose KeyboardInterrupt a finalizer dropped still stops the run."""

from __future__ import annotations

import os
import signal

import pytest

from campaigns.store import interrupts


@pytest.fixture()
def caught():
    previous = signal.getsignal(signal.SIGINT)
    interrupts.forget()
    interrupts.catch_ctrl_c()
    yield signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, previous)
    interrupts.forget()


def _press_and_drop() -> None:
    # What a finalizer (``__del__``) does with the KeyboardInterrupt raised inside it: drops it.
    try:
        os.kill(os.getpid(), signal.SIGINT)
        signal.pthread_sigmask(signal.SIG_BLOCK, set())  # a call into C: the handler runs by now
        for _ in range(10**6):
            pass
    except KeyboardInterrupt:
        pass


def test_a_dropped_press_is_raised_at_the_next_checkpoint(caught):
    assert not interrupts.was_interrupted()
    _press_and_drop()
    assert interrupts.was_interrupted()
    with pytest.raises(KeyboardInterrupt):
        interrupts.raise_if_interrupted()  # before the swap: the new results are never swapped in
    cleaned = []
    with interrupts.deferred():
        cleaned.append("lock released")  # clean-up after the press still runs whole, without a second raise
    assert cleaned == ["lock released"]


def test_a_press_inside_a_deferred_block_waits_for_its_end(caught):
    done = []
    with pytest.raises(KeyboardInterrupt), interrupts.deferred():
        os.kill(os.getpid(), signal.SIGINT)
        signal.pthread_sigmask(signal.SIG_BLOCK, set())
        done.append("the whole block ran")
    assert done == ["the whole block ran"] and interrupts.was_interrupted()
    assert signal.getsignal(signal.SIGINT) is caught  # catch_ctrl_c's handler is back


def test_no_press_no_interrupt(caught):
    with interrupts.deferred():
        pass
    interrupts.raise_if_interrupted()
    assert not interrupts.was_interrupted()
