"""Ctrl-C is never lost: a press whose KeyboardInterrupt a finalizer dropped still stops the run."""

from __future__ import annotations

import os
import signal

import pytest

from campaigns import interrupts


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


def test_a_dropped_press_stops_the_next_deferred_block_before_it_starts(caught):
    assert not interrupts.was_interrupted()
    _press_and_drop()
    assert interrupts.was_interrupted()
    entered = []
    with pytest.raises(KeyboardInterrupt), interrupts.deferred():
        entered.append(1)
    assert entered == []  # the swap this block guards never starts
    with pytest.raises(KeyboardInterrupt):
        interrupts.raise_if_interrupted()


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
