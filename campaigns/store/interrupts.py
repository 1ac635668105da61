"""Ctrl-C that is never lost: a SIGINT handler that remembers, and blocks that hold it.

Python runs a signal handler between any two bytecodes, also inside a finalizer (``__del__``,
a weakref callback), where the ``KeyboardInterrupt`` it raises is printed as "Exception
ignored" and dropped: the run goes on as if nothing was pressed. :func:`catch_ctrl_c`
installs a handler that also counts the press, so :func:`raise_if_interrupted` stops the run
at the next checkpoint (the swap of the new results, the end of a command) even then.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["catch_ctrl_c", "deferred", "forget", "raise_if_interrupted", "was_interrupted"]

_presses = 0


def _on_sigint(signum, frame) -> None:
    global _presses
    _presses += 1
    raise KeyboardInterrupt


def _on_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def catch_ctrl_c() -> None:
    """Make SIGINT raise ``KeyboardInterrupt`` and remember that it came (main thread only).

    A press dropped in a finalizer or a weakref callback (the import system's module locks
    have one) is not printed as "Exception ignored": it is counted, and
    :func:`raise_if_interrupted` reports it as the interrupt it is.
    """
    global _unraisable_hook
    if _on_main_thread():
        signal.signal(signal.SIGINT, _on_sigint)
        if sys.unraisablehook is not _quiet_about_a_counted_press:
            _unraisable_hook, sys.unraisablehook = sys.unraisablehook, _quiet_about_a_counted_press


_unraisable_hook = sys.unraisablehook


def _quiet_about_a_counted_press(unraisable) -> None:
    if not (isinstance(unraisable.exc_value, KeyboardInterrupt) and was_interrupted()):
        _unraisable_hook(unraisable)


def was_interrupted() -> bool:
    """True once a Ctrl-C reached :func:`catch_ctrl_c`'s handler (even if its exception was dropped)."""
    return _presses > 0


def forget() -> None:
    """Clear the record of earlier presses (a new command in the same process)."""
    global _presses
    _presses = 0


def raise_if_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` when a Ctrl-C came whose exception a finalizer dropped."""
    if was_interrupted():
        raise KeyboardInterrupt


@contextmanager
def deferred() -> Iterator[None]:
    """Hold a Ctrl-C until the block is done, then raise it: for steps that must not stop half-way.

    A lock is taken and its name written, or the new results swapped in, as a whole. Call
    :func:`raise_if_interrupted` first where a press dropped earlier must keep the block from
    starting at all.
    """
    if not _on_main_thread():
        yield
        return
    hits = []
    previous = signal.signal(signal.SIGINT, lambda *_: hits.append(1))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if hits:
        if previous is _on_sigint:
            _on_sigint(signal.SIGINT, None)
        raise KeyboardInterrupt
