"""The results store of one campaign folder: chunk files, manifest, final tables.

Layout of ``DIR``::

    manifest.json            provenance: spec (resolved), spec hash, seed, versions, start/end, status
    chunks/<chunk>.csv       rows of one finished chunk (sweep/stress), written atomically
    chunks/<table>.pkl       output of one finished paper table (paper), written atomically
    chunks/traces/<item>.csv traces of finished items (when the spec asks for traces)
    results.csv              every row, sorted by ``seq`` (the spec's grid order), then controller
    margins.csv              stress campaigns
    traces/<scenario>.csv    per scenario: t and one column per controller and signal

A chunk file exists only once its chunk is complete (write-then-rename), so after a crash
(even SIGKILL) the folder holds whole chunks only; ``--resume`` recomputes exactly the
chunks whose files are missing, and the final tables are rebuilt from the chunk files, so a
resumed run and an uninterrupted one write the same bytes.
"""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import pandas as pd

from .outputs import _atomic_bytes, write_csv_atomic, write_json_atomic

__all__ = ["TEXT_COLUMNS", "Store", "StoreError", "order_columns"]

TEXT_COLUMNS = ("campaign", "case", "scenario", "controller", "item", "source", "set", "budget", "method", "status")
"""Columns read back as text (ids like ``012345678901`` must not turn into numbers)."""

_LEADING = ("campaign", "case", "scenario", "controller", "seq", "item", "source", "set", "delay")
_METRIC_ORDER = ("replicate", "budget", "scale", "stable", "spectral_radius", "df_max", "ISE", "ITSE", "IAE", "ITAE",
                 "MO", "settling_time", "peak_time", "nadir", "rocof", "bound", "method", "status", "margin")


class StoreError(ValueError):
    """The output folder cannot be used as asked (``DIR: key=value: what``)."""


def order_columns(df: pd.DataFrame, grid_paths: tuple[str, ...] = ()) -> pd.DataFrame:
    """Fixed column order: keys, grid columns, metrics, then the rest alphabetically."""
    first = [c for c in (*_LEADING, *grid_paths, *_METRIC_ORDER) if c in df.columns]
    rest = sorted(c for c in df.columns if c not in first)
    return df[first + rest]


class Store:
    """One campaign folder.

    Parameters
    ----------
    folder : Path
        The output folder (created when needed).
    """

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.chunks = self.folder / "chunks"
        self.chunk_traces = self.chunks / "traces"

    # ---------------------------------------------------------------- manifest

    @property
    def manifest_path(self) -> Path:
        return self.folder / "manifest.json"

    def read_manifest(self) -> dict | None:
        """The manifest, or None when there is none (or it is unreadable)."""
        try:
            return json.loads(self.manifest_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None

    def write_manifest(self, manifest: dict) -> None:
        write_json_atomic(manifest, self.manifest_path)

    # ---------------------------------------------------------------- opening

    def finished(self) -> set[str]:
        """Ids of the chunks whose files are complete."""
        if not self.chunks.is_dir():
            return set()
        return {p.stem for p in self.chunks.iterdir() if p.suffix in (".csv", ".pkl") and not p.name.startswith(".")}

    def open(self, spec_hash: str, *, resume: bool, force: bool) -> tuple[set[str], dict | None]:
        """Prepare the folder for a run and return (finished chunk ids, previous manifest).

        Without ``resume`` or ``force``, a folder holding a *complete* run of the same spec is
        recomputed from scratch (the same spec gives the same rows, so nothing is lost, and a
        changed code base is picked up); an unfinished run, or another spec's run, is refused.

        Raises
        ------
        StoreError
            When the folder holds an unfinished run or another spec's chunks and neither
            ``resume`` nor ``force`` is given (nothing is ever deleted silently), or when
            ``resume`` meets chunks of a different spec.
        """
        if self.folder.exists() and not self.folder.is_dir():
            raise StoreError(f"{self.folder}: out={str(self.folder)!r}: exists and is not a folder")
        previous = self.read_manifest()
        done = self.finished()
        same = previous is not None and previous.get("spec_hash") == spec_hash
        if resume:
            if previous is not None and not same:
                raise StoreError(f"{self.folder}: spec_hash={previous.get('spec_hash')!r}: the folder holds "
                                 f"another spec's results (this spec: {spec_hash!r}); use another --out "
                                 "or --force to discard them")
            if previous is None and done:
                raise StoreError(f"{self.folder}: manifest.json=None: chunks without a manifest cannot be "
                                 "matched to a spec; use another --out or --force")
            self._clean_temporaries()
            return done, previous
        if done and not force:
            if not same:
                raise StoreError(f"{self.folder}: chunks={len(done)}: the folder holds results of another spec; "
                                 "pass --force to discard them, or another --out")
            if previous.get("status") != "complete":
                raise StoreError(f"{self.folder}: chunks={len(done)}: the folder holds an unfinished run of this "
                                 "spec; pass --resume to continue it, --force to discard it, or another --out")
        shutil.rmtree(self.chunks, ignore_errors=True)
        for name in ("results.csv", "margins.csv"):
            (self.folder / name).unlink(missing_ok=True)
        shutil.rmtree(self.folder / "traces", ignore_errors=True)
        return set(), None

    def _clean_temporaries(self) -> None:
        # Leftovers of a write killed between mkstemp and rename; never complete files.
        for d in (self.chunks, self.chunk_traces, self.folder):
            if d.is_dir():
                for p in d.glob(".*.tmp"):
                    p.unlink(missing_ok=True)

    # ---------------------------------------------------------------- chunks

    def write_rows(self, chunk_id: str, rows: list[dict], traces: dict[str, pd.DataFrame]) -> None:
        """Write one finished chunk: its traces first, then the chunk file (the completion mark)."""
        for item_id, frame in traces.items():
            write_csv_atomic(frame, self.chunk_traces / f"{item_id}.csv")
        write_csv_atomic(pd.DataFrame(rows), self.chunks / f"{chunk_id}.csv")

    def write_blob(self, chunk_id: str, obj: object) -> None:
        """Write one finished paper table (pickled: resume-only cache, never a published file)."""
        _atomic_bytes(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL), self.chunks / f"{chunk_id}.pkl")

    def read_blob(self, chunk_id: str) -> object:
        return pickle.loads((self.chunks / f"{chunk_id}.pkl").read_bytes())

    def read_rows(self, chunk_ids: list[str]) -> pd.DataFrame:
        """Concatenate chunk files (in the given order) into one frame."""
        frames = []
        for cid in chunk_ids:
            path = self.chunks / f"{cid}.csv"
            frame = pd.read_csv(path, dtype={c: str for c in TEXT_COLUMNS})
            frames.append(frame)
        if not frames:
            return pd.DataFrame()
        return pd.concat(frames, ignore_index=True, sort=False)

    def item_trace(self, item_id: str) -> pd.DataFrame | None:
        path = self.chunk_traces / f"{item_id}.csv"
        return pd.read_csv(path) if path.is_file() else None

    # ---------------------------------------------------------------- final tables

    def write_table(self, name: str, frame: pd.DataFrame) -> Path:
        path = self.folder / name
        write_csv_atomic(frame, path)
        return path
