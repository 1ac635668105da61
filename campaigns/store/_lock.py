"""An exclusive lock on a campaign folder, held by one run at a time.

The lock is ``flock`` on a small file that names its holder (pid, host, start time,
command). The kernel releases an ``flock`` when its holder dies, even by SIGKILL, so a
lock file left by a killed run is *stale*: the next run takes the lock, reports whose
lock it broke, and writes its own name. A live holder makes the next run fail at once
(never wait) with a message naming the holder.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
from pathlib import Path

from .outputs import file_mode, now_iso

__all__ = ["FolderLock", "LockError"]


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
        self.stale: dict | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self, **info: object) -> FolderLock:
        """Take the lock and write this process's name (plus ``info``) into the file.

        Sets :attr:`stale` to the previous holder's record when the lock file was left by a
        run that died without releasing it.

        Raises
        ------
        LockError
            If another live process holds the lock.
        """
        if self.held:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, file_mode())
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read(fd)
                os.close(fd)
                raise LockError(f"{self.folder}: lock={str(self.path)!r}: in use by {describe(holder)}; wait for it "
                                "to finish, or use another --out") from None
            # A releasing holder unlinks the file before unlocking: make sure we locked the
            # file that is still at the path, not an unlinked one.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        previous = _read(fd)
        self.stale = previous if previous and previous.get("pid") != os.getpid() else None
        record = {"pid": os.getpid(), "host": socket.gethostname(), "started": now_iso(),
                  "command": " ".join(sys.argv), **info}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(record, sort_keys=True).encode(), 0)
        os.fsync(fd)
        self._fd = fd
        return self

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent)."""
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def describe(holder: dict | None) -> str:
    """``pid 123 on host since 2026-…T…Z (wc-campaign run …)`` from a lock record."""
    if not holder:
        return "another process (its lock file is empty)"
    text = f"pid {holder.get('pid')} on {holder.get('host')} since {holder.get('started')}"
    return f"{text} ({holder['command']})" if holder.get("command") else text


def _read(fd: int) -> dict | None:
    try:
        data = os.pread(fd, 1 << 16, 0)
        record = json.loads(data) if data else None
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None
