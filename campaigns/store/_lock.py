"""An exclusive lock on a campaign folder, held by one run at a time.

The lock is ``flock`` on a small file that names its holder (pid, host, start time,
command). The kernel releases an ``flock`` when its holder dies, even by SIGKILL, so a
lock file left by a killed run is *stale*: the next run takes the lock, reports whose
lock it broke, and writes its own name. A live holder makes the next run fail at once
(never wait) with a message naming the holder.

Readers (``wc-campaign report``, ``show-results``) hold the lock *shared*: they keep runs
out and let each other in. A reader leaving last removes the file; a reader leaving takes the
lock exclusively for an instant to know it is last, so an attempt that meets such an instant
tries again for up to :data:`RETRY_S`.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
import weakref
from pathlib import Path

from . import interrupts
from .outputs import WriteError, file_mode, now_iso

__all__ = ["RETRY_S", "FolderLock", "LockError", "held_locks", "release_held"]

RETRY_S = 2.0
"""How long [s] an attempt retries a lock held exclusively by someone other than a run (a
reader making sure it leaves last holds it so for microseconds)."""
_RETRY_STEP_S = RETRY_S / 200

_HELD: weakref.WeakSet[FolderLock] = weakref.WeakSet()


class LockError(ValueError):
    """The folder is locked by another run (``DIR: lock=PATH: held by pid ...``)."""


class FolderLock:
    """The lock of one output folder.

    Parameters
    ----------
    path : Path
        The lock file (created when needed; removed on release).
    folder : Path
        The folder it protects (named in messages).
    """

    def __init__(self, path: Path, folder: Path) -> None:
        self.path = Path(path)
        self.folder = Path(folder)
        self._fd: int | None = None
        self._shared = False
        self.stale: dict | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self, *, shared: bool = False, **info: object) -> FolderLock:
        """Take the lock; an exclusive holder writes this process's name (plus ``info``) into the file.

        Sets :attr:`stale` to the previous holder's record when an exclusive lock finds a
        file left by a run that died without releasing it.

        Parameters
        ----------
        shared : bool
            Hold it shared with other readers (refused only while a run holds it).

        Raises
        ------
        LockError
            If a live run holds the lock (or, exclusive, any live holder).
        WriteError
            If the lock file cannot be written (a full disk): no lock file is left.
        """
        if self.held:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with interrupts.deferred():  # a Ctrl-C here would leave the file, its lock not yet recorded
            return self._take(shared, info)

    def _take(self, shared: bool, info: dict) -> FolderLock:
        fd = self._locked_fd(fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        self._shared = shared
        if shared:
            os.ftruncate(fd, 0)  # a record left by a dead run would name it as the holder
        else:
            previous = _read(fd)
            self.stale = previous if previous and previous.get("pid") != os.getpid() else None
            record = {"pid": os.getpid(), "host": socket.gethostname(), "started": now_iso(),
                      "command": " ".join(sys.argv), **info}
            try:
                os.ftruncate(fd, 0)
                os.pwrite(fd, json.dumps(record, sort_keys=True).encode(), 0)
                os.fsync(fd)
            except OSError as exc:
                self.path.unlink(missing_ok=True)
                os.close(fd)
                raise WriteError(exc.errno, exc.strerror, str(self.path)) from None
        self._fd = fd
        _HELD.add(self)
        return self

    def _locked_fd(self, mode: int) -> int:
        deadline = time.monotonic() + RETRY_S
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, file_mode())
            try:
                fcntl.flock(fd, mode | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read(fd)
                os.close(fd)
                if holder is None and time.monotonic() < deadline:
                    time.sleep(_RETRY_STEP_S)  # a reader leaving (a run writes its name at once)
                    continue
                raise LockError(f"{self.folder}: lock={str(self.path)!r}: in use by {describe(holder)}; wait for it "
                                "to finish, or use another --out") from None
            # A releasing holder unlinks the file before unlocking: make sure we locked the
            # file that is still at the path, not an unlinked one.
            if _same_file(self.path, fd):
                return fd
            os.close(fd)

    def release(self) -> None:
        """Remove the lock file (unless other readers hold it) and release the lock (idempotent)."""
        if self._fd is None:
            return
        with interrupts.deferred():  # a Ctrl-C here would leave the file behind
            self._drop(self._fd)

    def _drop(self, fd: int) -> None:
        try:
            if self._shared:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # the last reader out removes the file
                except BlockingIOError:
                    return
            if _same_file(self.path, fd):
                self.path.unlink(missing_ok=True)
        finally:
            self._fd = None
            _HELD.discard(self)
            os.close(fd)

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def held_locks() -> frozenset[FolderLock]:
    """The locks this process holds now."""
    return frozenset(_HELD)


def release_held(keep: frozenset[FolderLock] = frozenset()) -> None:
    """Release every lock this process holds but those in ``keep`` (the CLI's last step, whatever stopped it)."""
    for lock in list(_HELD):
        if lock not in keep:
            lock.release()


def _same_file(path: Path, fd: int) -> bool:
    try:
        return os.stat(path).st_ino == os.fstat(fd).st_ino
    except FileNotFoundError:
        return False


def describe(holder: dict | None) -> str:
    """``pid 123 on host since 2026-…T…Z (wc-campaign run …)`` from a lock record."""
    if not holder:
        return "a reader (wc-campaign report or show-results), or a run just starting"
    text = f"pid {holder.get('pid')} on {holder.get('host')} since {holder.get('started')}"
    return f"{text} ({holder['command']})" if holder.get("command") else text


def _read(fd: int) -> dict | None:
    try:
        data = os.pread(fd, 1 << 16, 0)
        record = json.loads(data) if data else None
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None
