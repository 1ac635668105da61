"""Writing a campaign folder: results, paper comparison, traces and provenance."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import platform
import tempfile
from datetime import UTC, datetime
from functools import lru_cache
from importlib import import_module, metadata
from pathlib import Path

import pandas as pd


__all__ = [
    "RESULT_KEY_COLUMNS",
    "WriteError",
    "code_version",
    "csv_bytes",
    "file_mode",
    "now_iso",
    "package_versions",
    "sha256_bytes",
    "sort_results",
    "spec_hash",
    "study_hash",
    "write_bytes_atomic",
    "write_csv_atomic",
    "write_json_atomic",
    "write_table_outputs",
]

RESULT_KEY_COLUMNS = ["campaign", "case", "scenario", "controller"]
_VERSIONED = ("wc-dobc", "numpy", "scipy", "control", "cvxpy", "clarabel", "pandas", "dask", "hypothesis")
_CODE_PACKAGES = ("plants", "controllers", "worstcase", "campaigns")
"""Packages whose source decides a chunk's rows (hashed into :func:`code_version`)."""


class WriteError(OSError):
    """A file could not be written (a full disk, a read-only folder): ``PATH: errno=ENOSPC: why``.

    Built as ``WriteError(errno, strerror, filename)``; its text is one line naming the path.
    """

    def __str__(self) -> str:
        code = errno.errorcode.get(self.errno, self.errno) if self.errno is not None else None
        return f"{self.filename}: errno={code}: cannot write: {self.strerror}"


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _umask()


def file_mode(directory: bool = False) -> int:
    """Permissions of a new file (0644) or folder (0755) under the process umask.

    ``mkstemp``/``mkdtemp`` create 0600/0700 entries; outputs are meant to be shared like
    ``report.html`` (group- and world-readable unless the umask says otherwise).
    """
    return (0o777 if directory else 0o666) & ~_UMASK


def sha256_bytes(data: bytes) -> str:
    """Hex SHA-256 of ``data`` (the store's checksum of chunks and output files)."""
    return hashlib.sha256(data).hexdigest()


@lru_cache(maxsize=1)
def code_version() -> str:
    """``wc-dobc`` version plus a hash of the source that computes rows.

    Part of every chunk's identity: chunks of an edited code base are never merged with
    chunks computed before the edit (the package version alone would not change).
    """
    h = hashlib.sha256()
    for name in _CODE_PACKAGES:
        root = Path(import_module(name).__file__).parent
        for path in sorted(root.rglob("*.py")):
            h.update(path.relative_to(root.parent).as_posix().encode())
            h.update(path.read_bytes())
    try:
        version = metadata.version("wc-dobc")
    except metadata.PackageNotFoundError:
        version = "unknown"
    return f"{version}+src.{h.hexdigest()[:12]}"


def write_bytes_atomic(data: bytes, path: Path) -> bytes:
    """Write bytes by write-then-rename (fsync before the rename), mode :func:`file_mode`.

    A reader (or a run killed at any moment) sees the old file or the new one, never half.
    The temporary file (``.NAME.<random>.tmp`` beside ``path``) is this call's alone and is
    removed when anything fails. Returns ``data`` (callers checksum what they wrote).

    Raises
    ------
    WriteError
        Naming ``path`` when the folder or the file cannot be written (e.g. a full disk).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise WriteError(exc.errno, exc.strerror, str(exc.filename or path)) from None
    try:
        os.fchmod(fd, file_mode())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError) and not isinstance(exc, WriteError):
            raise WriteError(exc.errno, exc.strerror, str(path)) from None
        raise
    return data


def csv_bytes(df: pd.DataFrame) -> bytes:
    """The CSV form of every table the store writes.

    Floats are written as ``repr`` writes them: the shortest decimal that reads back as the
    same float64 (at most 17 significant digits), so a stored worst case can be checked to
    the last bit; pandas reads them back exactly, a spreadsheet reads them as numbers.
    """
    return df.to_csv(index=False).encode("utf-8")


def write_csv_atomic(df: pd.DataFrame, path: Path) -> bytes:
    """Write a CSV by write-then-rename, so a killed run never leaves half a file."""
    return write_bytes_atomic(csv_bytes(df), path)


def write_json_atomic(obj: dict, path: Path) -> bytes:
    """Write JSON by write-then-rename."""
    return write_bytes_atomic(json.dumps(obj, indent=2, sort_keys=True, default=str).encode("utf-8"), path)


def package_versions() -> dict[str, str]:
    """Versions of the packages that decide the numbers, plus Python and the platform."""
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in _VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def spec_hash(spec: dict) -> str:
    """SHA-256 of a canonical JSON form of a resolved spec (first 16 hex digits)."""
    blob = json.dumps(spec, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def study_hash(spec: dict) -> str:
    """:func:`spec_hash` of a resolved spec without the contents of the files it loads (``plant.files``, and
    the ``replay_files`` of its sources).

    Two runs with the same study hash and different spec hashes ask the same question of an
    edited model or data file: ``--resume`` recomputes every chunk of such a run instead of
    refusing it as another spec's.
    """
    plant = {k: v for k, v in spec.get("plant", {}).items() if k != "files"}
    sources = [{k: v for k, v in s.items() if k != "replay_files"} if isinstance(s, dict) else s
               for s in spec.get("sources", [])]
    return spec_hash({**spec, "plant": plant} | ({"sources": sources} if "sources" in spec else {}))


def sort_results(df: pd.DataFrame) -> pd.DataFrame:
    """Deterministic row order: by the key columns present, then the remaining columns' order."""
    keys = [c for c in RESULT_KEY_COLUMNS if c in df.columns]
    return df.sort_values(keys, kind="mergesort").reset_index(drop=True) if keys else df


def write_table_outputs(folder: Path, results: list[dict], comparison: pd.DataFrame | None,
                        traces: dict[str, pd.DataFrame], extra: dict[str, pd.DataFrame]) -> None:
    """Write results.csv, paper_comparison.csv (unless ``comparison`` is None), traces/*.csv and extra tables.

    The comparison's columns are its owner's (the paper kind's); the store writes the frame as given.
    """
    folder = Path(folder)
    write_csv_atomic(sort_results(pd.DataFrame(results)), folder / "results.csv")
    if comparison is not None:
        write_csv_atomic(comparison, folder / "paper_comparison.csv")
    for name, df in traces.items():
        write_csv_atomic(df, folder / "traces" / f"{name}.csv")
    for name, df in extra.items():
        write_csv_atomic(df, folder / f"{name}.csv")


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")
