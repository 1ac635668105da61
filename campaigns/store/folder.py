"""The results store of one campaign folder: chunk files, manifest, final tables.

Layout of ``DIR`` (a complete run, and nothing else)::

    manifest.json                    provenance, status; sha256 of every file below (files, chunk_files)
    chunks/<chunk>.<tag>.csv         rows of one chunk (sweep/stress)
    chunks/<table>.<tag>.pkl         output of one paper table (paper)
    chunks/<chunk>.<tag>.seal.json   a chunk's completion mark: its files and their sha256
    chunks/traces/<item>.<tag>.csv   traces of one item (when the spec asks for traces)
    results.csv, margins.csv, ...    the final tables; traces/<scenario>.csv
    results_long.csv                 results.csv in long form: scenario, metric, value, unit
    report.html                      rendered from the files above

``tag`` hashes the spec hash, the seed and :func:`campaigns.store.outputs.code_version`: a chunk
of another spec, seed or code base is never merged.

Safety rules
------------
* **Only its own files.** A folder is used only when every entry in it is listed in its
  ``manifest.json`` (or is the report). A folder with any other file is refused, even with
  ``--force``, and left byte for byte.
* **Build beside, swap at the end.** A run writes into the hidden sibling
  ``.DIR.wc-staging`` and, once every table (and the report) is written, exchanges it with
  ``DIR`` in one ``renameat2(RENAME_EXCHANGE)``. A run stopped at any moment (even SIGKILL)
  leaves ``DIR`` as it was: the previous complete results, report included. ``--resume``
  continues the staging folder; a fresh run of a complete folder starts from its chunks
  when ``--resume`` is given.
* **One run at a time.** ``.DIR.wc-lock`` (``flock``) names the run holding it; a second run
  is refused, a lock left by a dead run is broken (see :mod:`campaigns.store._lock`).
* **Checksums.** Every chunk file and output file has its sha256 in the manifest (chunk
  seals during a run). Damaged chunks are recomputed on ``--resume``, never merged;
  :meth:`Store.verify` (``wc-campaign report``) refuses a folder whose files do not match.
  ``report.html`` is the one file without a checksum: it shows the manifest's own checksum.
  The manifest holds the checksum of its own content (``manifest_sha256``): an edited seed,
  row count or status is refused as a changed file is.
* **Readers share, a run excludes.** ``wc-campaign report`` and ``show-results`` hold the
  folder's lock shared (:meth:`Store.reading`): a run cannot swap in new results while a
  report describes the old ones, and two reports run side by side.
"""

from __future__ import annotations

import csv
import errno
import io
import json
import logging
import os
import pickle
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path, PurePosixPath

import pandas as pd

from . import interrupts
from ._fs import exchange, fallback_old
from ._lock import FolderLock, describe
from .outputs import code_version, file_mode, sha256_bytes, write_bytes_atomic, write_csv_atomic, write_json_atomic

__all__ = ["MANIFEST", "MANIFEST_CHECKSUM", "REPORT", "STORE_FORMAT", "TEXT_COLUMNS", "Store", "StoreError",
           "manifest_checksum", "order_columns"]

TEXT_COLUMNS = ("campaign", "case", "scenario", "controller", "item", "source", "set", "budget", "method", "status")
"""Columns read back as text (ids like ``012345678901`` must not turn into numbers)."""

MANIFEST = "manifest.json"
REPORT = "report.html"
STORE_FORMAT = 3
"""Manifest layout version (2: file and chunk checksums, staged runs; 3: the manifest's own checksum)."""
MANIFEST_CHECKSUM = "manifest_sha256"
"""Manifest key holding :func:`manifest_checksum` of the rest of the manifest."""

_CHUNKS = "chunks"
_MARKER = ".wc-staging"
_REPORT_TMP = f"{REPORT}.tmp"
_LEADING = ("campaign", "case", "scenario", "controller", "seq", "item", "source", "set", "delay")
_METRIC_ORDER = ("replicate", "budget", "scale", "stable", "spectral_radius", "df_max", "ISE", "ITSE", "IAE", "ITAE",
                 "MO", "settling_time", "peak_time", "nadir", "rocof", "bound", "method", "status", "margin")

log = logging.getLogger(__name__)


class StoreError(ValueError):
    """The output folder cannot be used as asked (``DIR: key=value: what``)."""


def order_columns(df: pd.DataFrame, grid_paths: tuple[str, ...] = ()) -> pd.DataFrame:
    """Fixed column order: keys, grid columns, metrics, then the rest alphabetically."""
    first = [c for c in (*_LEADING, *grid_paths, *_METRIC_ORDER) if c in df.columns]
    rest = sorted(c for c in df.columns if c not in first)
    return df[first + rest]


def manifest_checksum(manifest: dict) -> str:
    """sha256 of a manifest's canonical JSON (sorted keys, compact), without :data:`MANIFEST_CHECKSUM`."""
    doc = {k: v for k, v in manifest.items() if k != MANIFEST_CHECKSUM}
    return sha256_bytes(json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str).encode())


def chunk_tag(spec_hash: str, seed: int) -> str:
    """Identity of a run's chunks: spec hash, seed and code version (12 hex digits)."""
    return sha256_bytes(json.dumps([spec_hash, seed, code_version()]).encode())[:12]


class Store:
    """One campaign folder.

    Parameters
    ----------
    folder : Path
        The output folder ``DIR`` (created when the first run completes).

    Attributes
    ----------
    target : Path
        ``DIR`` as given.
    staging : Path
        Where a run is built (``.DIR.wc-staging`` beside ``DIR``).
    folder : Path
        Where the current run writes: :attr:`staging`.
    """

    def __init__(self, folder: Path) -> None:
        self.target = Path(folder)
        self._real = Path(os.path.realpath(self.target))
        parent, name = self._real.parent, self._real.name
        self.staging = parent / f".{name}.wc-staging"
        self.folder = self.staging
        self._lock = FolderLock(parent / f".{name}.wc-lock", self.target)
        self._tag: str | None = None
        self._seals: dict[str, dict] = {}
        self._traces: dict[str, tuple[str, str]] = {}

    # ---------------------------------------------------------------- manifest

    @property
    def manifest_path(self) -> Path:
        return self.staging / MANIFEST

    def read_manifest(self) -> dict | None:
        """The manifest of ``DIR`` (the last complete run), or None when there is none."""
        return _read_json(self._real / MANIFEST)

    def write_manifest(self, manifest: dict) -> None:
        """Write the manifest of the run being built (in :attr:`staging`), with its own checksum."""
        doc = json.loads(json.dumps(manifest, default=str))  # as a reader will parse it
        write_json_atomic({**doc, MANIFEST_CHECKSUM: manifest_checksum(doc)}, self.manifest_path)

    def unfinished_chunks(self) -> int:
        """Finished chunks of an unfinished run waiting in :attr:`staging` for ``--resume``."""
        return len(list((self.staging / _CHUNKS).glob("*.seal.json"))) if self.staging.is_dir() else 0

    # ---------------------------------------------------------------- opening

    def open(self, spec_hash: str, *, seed: int = 0, resume: bool, force: bool,
             study: str | None = None) -> tuple[set[str], dict | None]:
        """Lock the folder, prepare the staging folder and return (finished chunk ids, previous manifest).

        Without ``resume`` or ``force``, a folder holding a *complete* run of the same spec is
        recomputed (beside it: the old results stay until the new ones are complete); an
        unfinished run, or another spec's results, is refused. ``resume`` continues an
        unfinished run, or starts from the verified chunks of a complete one. ``force``
        discards this store's earlier results (never files it did not write). With ``resume``, a
        run of the same ``study`` (:func:`campaigns.store.outputs.study_hash`: the same spec with an
        edited model or data file) is recomputed in full: none of its chunks carries this spec's tag.

        Raises
        ------
        StoreError
            When the folder is in use, holds files the store did not write, or holds
            results that the options do not allow to replace.
        """
        self._check_place()
        try:
            self._lock.acquire(staging=str(self.staging))
            if self._lock.stale:
                log.warning("wc-campaign: broke the stale lock of %s", describe(self._lock.stale))
            self._recover()
            current = self._check_owned(self._real)
            self._tag = chunk_tag(spec_hash, seed)
            previous = self._prepare(current, spec_hash, resume=resume, force=force, study=study)
            return self._verified_chunks(), previous
        except BaseException:
            self._lock.release()
            raise

    def close(self) -> None:
        """Release the folder (the staging folder stays for ``--resume``)."""
        self._lock.release()

    def _check_place(self) -> None:
        real = self._real
        if real.exists() and not real.is_dir():
            raise StoreError(f"{self.target}: out={str(self.target)!r}: exists and is not a folder")
        above = next(p for p in real.parents if p.exists())
        if not above.is_dir():
            raise StoreError(f"{self.target}: out={str(self.target)!r}: {above} is a file, not a folder")
        if real.is_dir() and os.path.ismount(real):
            raise StoreError(f"{self.target}: out={str(self.target)!r}: is a mount point; a run replaces its output "
                             "folder as a whole, so use a folder inside it")
        cwd = Path(os.path.realpath(os.getcwd()))
        if cwd == real or real in cwd.parents:
            raise StoreError(f"{self.target}: out={str(self.target)!r}: is the current folder (or holds it); a run "
                             "replaces its output folder as a whole, so run from outside it")

    def _recover(self) -> None:
        """Undo what a killed run left beside ``DIR`` (never touching ``DIR``'s content)."""
        old = fallback_old(self._real)
        if old.is_dir() and not self._real.exists():
            os.rename(old, self._real)  # killed between the fallback exchange's renames
        for leftover in self._real.parent.glob(f".{self._real.name}.wc-new-*"):
            if (leftover / _MARKER).is_file() and len(os.listdir(leftover)) == 1:
                shutil.rmtree(leftover)
        for remnant in (old, self.staging):
            if remnant.is_dir() and not (remnant / _MARKER).is_file():
                # The previous results, swapped out by a run killed before it removed them.
                self._remove_owned(remnant)

    def _prepare(self, current: dict | None, spec_hash: str, *, resume: bool, force: bool,
                 study: str | None) -> dict | None:
        staged = _read_json(self.staging / MANIFEST) if self.staging.is_dir() else None
        n_done = len(current.get("chunk_files", {})) if current else 0
        if resume and self._model_edited(staged, spec_hash, study):
            self._remove_owned(self.staging)
            staged = None
        if resume and self._model_edited(current, spec_hash, study):
            current = None
        if self.staging.is_dir() and not force:
            other = staged is not None and staged.get("spec_hash") != spec_hash
            if resume and not other:
                return staged
            if other:
                raise StoreError(f"{self.target}: staging={self.staging.name!r}: the folder holds an unfinished run of "
                                 "another spec; pass --force to discard it, or another --out")
            raise StoreError(f"{self.target}: staging={self.staging.name!r}: the folder holds an unfinished run of "
                             "this spec; pass --resume to continue it, --force to discard it, or another --out")
        if current is not None and not force:
            same = current.get("spec_hash") == spec_hash
            if resume and not same:
                raise StoreError(f"{self.target}: spec_hash={current.get('spec_hash')!r}: the folder holds another "
                                 f"spec's results (this spec: {spec_hash!r}); use another --out or --force to "
                                 "discard them")
            if not same:
                raise StoreError(f"{self.target}: chunks={n_done}: the folder holds results of another spec; pass "
                                 "--force to discard them, or another --out")
            if current.get("status") != "complete":
                raise StoreError(f"{self.target}: chunks={n_done}: the folder holds an unfinished run of this spec; "
                                 "pass --resume to continue it, --force to discard it, or another --out")
        shutil.rmtree(self.staging, ignore_errors=True)
        self._new_staging()
        if resume and current is not None:
            self._seed_from(current)
            return current
        return None

    def _model_edited(self, manifest: dict | None, spec_hash: str, study: str | None) -> bool:
        """Whether ``manifest`` is a run of this study whose model or data files have changed since."""
        edited = (manifest is not None and study is not None and manifest.get("study_hash") == study
                  and manifest.get("spec_hash") != spec_hash)
        if edited:
            log.warning("wc-campaign: %s: a file the model loads has changed since run %s; recomputing every chunk",
                        self.target, manifest.get("spec_hash"))
        return edited

    def _new_staging(self) -> None:
        # Made under a temporary name, marked, then renamed: a staging folder always has its mark.
        tmp = Path(tempfile.mkdtemp(dir=self._real.parent, prefix=f".{self._real.name}.wc-new-"))
        os.chmod(tmp, file_mode(directory=True))
        write_bytes_atomic(json.dumps({"target": str(self._real)}).encode(), tmp / _MARKER)
        os.rename(tmp, self.staging)

    def _seed_from(self, current: dict) -> None:
        """Link the verified chunks of the complete run in ``DIR`` into the staging folder."""
        for cid, entry in sorted(current.get("chunk_files", {}).items()):
            if entry.get("tag") != self._tag or not self._intact(self._real, cid, entry["files"]):
                continue
            for rel in entry["files"]:
                _link(self._real / rel, self.staging / rel)
            self._write_seal(cid, entry)

    # ---------------------------------------------------------------- ownership

    def _check_owned(self, root: Path) -> dict | None:
        """``root``'s manifest, after checking that the store wrote every entry of ``root``."""
        if not root.is_dir():
            return None
        entries = _walk(root)
        if not entries:
            return None
        manifest = _read_json(root / MANIFEST)
        if manifest is None or not isinstance(manifest.get("files"), dict):
            why = "no readable manifest.json" if manifest is None else "its manifest.json lists no files"
            raise StoreError(f"{self.target}: file={entries[0]!r}: the folder holds files wc-campaign did not write "
                             f"({why}); nothing was changed; use another --out")
        foreign = [e for e in entries if not _is_owned(e, _owned_paths(manifest))]
        if foreign:
            more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
            raise StoreError(f"{self.target}: file={foreign[0]!r}{more}: not written by wc-campaign (not in "
                             "manifest.json); nothing was changed; move it away or use another --out")
        return manifest

    def _remove_owned(self, root: Path) -> None:
        """Delete the files ``root``'s manifest lists, then its empty folders; refuse anything else."""
        owned = _owned_paths(_read_json(root / MANIFEST) or {"files": {}})
        for rel in _walk(root):
            path = root / rel
            if _is_owned(rel, owned) and not path.is_dir():
                path.unlink()
        for dirpath, _, _ in sorted(os.walk(root), key=lambda d: -len(d[0])):
            try:
                os.rmdir(dirpath)
            except OSError:
                pass
        if root.exists():
            raise StoreError(f"{self.target}: file={_walk(root)[0]!r}: left in {root} (not written by wc-campaign); "
                             "move it away and rerun")

    # ---------------------------------------------------------------- chunks

    def _verified_chunks(self) -> set[str]:
        done = set()
        for seal_path in sorted((self.staging / _CHUNKS).glob(f"*.{self._tag}.seal.json")):
            seal = _read_json(seal_path)
            cid = seal_path.name[: -len(f".{self._tag}.seal.json")]
            if not seal or not isinstance(seal.get("files"), dict) or not self._intact(self.staging, cid,
                                                                                       seal["files"]):
                continue
            self._remember(cid, seal)
            done.add(cid)
        return done

    def _intact(self, root: Path, cid: str, files: dict[str, str]) -> bool:
        bad = _damaged(root, files)
        if bad:
            log.warning("wc-campaign: %s: chunk %s: %s does not match its sha256; recomputing it", self.target, cid, bad)
        return bad is None

    def _remember(self, cid: str, seal: dict) -> None:
        self._seals[cid] = seal
        for rel, sha in seal["files"].items():
            if rel.startswith(f"{_CHUNKS}/traces/"):
                self._traces[PurePosixPath(rel).name.split(".")[0]] = (rel, sha)

    def _write_seal(self, cid: str, seal: dict) -> None:
        seal = {"tag": self._tag, **{k: seal[k] for k in ("data", "files", "rows")}}
        write_json_atomic(seal, self.staging / _CHUNKS / f"{cid}.{self._tag}.seal.json")
        self._remember(cid, seal)

    def _chunk_rel(self, name: str, suffix: str, sub: str = "") -> str:
        if self._tag is None:
            raise StoreError(f"{self.target}: open=False: the store writes chunks only after open()")
        return f"{_CHUNKS}/{sub}{name}.{self._tag}{suffix}"

    def write_rows(self, chunk_id: str, rows: list[dict], traces: dict[str, pd.DataFrame]) -> None:
        """Write one finished chunk: its traces, its rows, then its seal (the completion mark)."""
        files = {}
        for item_id, frame in traces.items():
            rel = self._chunk_rel(item_id, ".csv", "traces/")
            files[rel] = sha256_bytes(write_csv_atomic(frame, self.staging / rel))
        rel = self._chunk_rel(chunk_id, ".csv")
        files[rel] = sha256_bytes(write_csv_atomic(pd.DataFrame(rows), self.staging / rel))
        self._write_seal(chunk_id, {"data": rel, "files": files, "rows": len(rows)})

    def write_blob(self, chunk_id: str, obj: object) -> None:
        """Write one finished paper table (pickled: resume-only cache, never a published file)."""
        rel = self._chunk_rel(chunk_id, ".pkl")
        data = write_bytes_atomic(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL), self.staging / rel)
        self._write_seal(chunk_id, {"data": rel, "files": {rel: sha256_bytes(data)}, "rows": None})

    def _chunk_bytes(self, chunk_id: str) -> bytes:
        seal = self._seals.get(chunk_id)
        if seal is None:
            raise StoreError(f"{self.target}: chunk={chunk_id!r}: not finished in this run")
        return self._verified_bytes(seal["data"], seal["files"][seal["data"]], f"chunk={chunk_id!r}")

    def _verified_bytes(self, rel: str, sha: str, what: str) -> bytes:
        data = (self.staging / rel).read_bytes()
        if sha256_bytes(data) != sha:
            raise StoreError(f"{self.target}: {what}: {rel} changed after it was written (sha256 mismatch); it is "
                             "not merged; rerun with --resume to recompute it")
        return data

    def read_blob(self, chunk_id: str) -> object:
        """A paper table written by :meth:`write_blob` (checksum verified before unpickling)."""
        return pickle.loads(self._chunk_bytes(chunk_id))

    def read_rows(self, chunk_ids: list[str]) -> pd.DataFrame:
        """Concatenate chunk files (in the given order, each checksum verified) into one frame."""
        frames = [pd.read_csv(io.BytesIO(self._chunk_bytes(cid)), dtype={c: str for c in TEXT_COLUMNS})
                  for cid in chunk_ids]
        if not frames:
            return pd.DataFrame()
        return pd.concat(frames, ignore_index=True, sort=False)

    def item_trace(self, item_id: str) -> pd.DataFrame | None:
        """The traces of one item, or None when it has none (checksum verified)."""
        if item_id not in self._traces:
            return None
        rel, sha = self._traces[item_id]
        return pd.read_csv(io.BytesIO(self._verified_bytes(rel, sha, f"trace={item_id!r}")))

    # ---------------------------------------------------------------- final tables

    def write_table(self, name: str, frame: pd.DataFrame) -> Path:
        path = self.staging / name
        write_csv_atomic(frame, path)
        return path

    def commit(self, manifest: dict, finalize: Callable[[Path], object] | None = None) -> Path:
        """Publish the staged run: checksum it, write its manifest, ``finalize``, swap it in.

        Parameters
        ----------
        manifest : dict
            The complete run's manifest; ``files``, ``chunk_files``, ``code_version`` and
            ``store_format`` are added here.
        finalize : callable, optional
            Called with the staging folder after the manifest is written and before the
            swap (``wc-campaign run`` renders ``report.html`` there), so the report is
            swapped in with the results it shows.

        Returns
        -------
        Path
            The output folder.
        """
        files = {rel: _file_entry(self.staging / rel) for rel in _walk(self.staging)
                 if not rel.startswith(f"{_CHUNKS}/") and rel not in (MANIFEST, REPORT, _MARKER)
                 and not (self.staging / rel).is_dir() and not PurePosixPath(rel).name.startswith(".")}
        chunks = {cid: {"tag": s["tag"], "data": s["data"], "files": s["files"], "rows": s["rows"]}
                  for cid, s in sorted(self._seals.items())}
        manifest = {**manifest, "files": files, "chunk_files": chunks, "code_version": code_version(),
                    "store_format": STORE_FORMAT}
        self.write_manifest(manifest)
        if finalize is not None:
            finalize(self.staging)
        self._prune(manifest)
        interrupts.raise_if_interrupted()  # a press a finalizer dropped: the previous results stay
        with interrupts.deferred():
            self._check_owned(self._real)
            # Unmarked from here on: a leftover of this folder is the previous run, never this one.
            (self.staging / _MARKER).unlink()
            if self._real.is_dir():
                os.chmod(self.staging, self._real.stat().st_mode & 0o7777)
                exchange(self.staging, self._real)
                self._remove_owned(self.staging)
            else:
                os.rename(self.staging, self._real)
        return self.target

    def _prune(self, manifest: dict) -> None:
        # The staging folder holds only the store's files; keep exactly what the manifest lists.
        owned = _owned_paths(manifest) | {_MARKER}
        for rel in _walk(self.staging):
            path = self.staging / rel
            if not path.is_dir() and rel not in owned:
                path.unlink()

    # ---------------------------------------------------------------- reading a finished folder

    @contextmanager
    def reading(self) -> Iterator[dict | None]:
        """Hold the folder's lock shared while the block reads ``DIR``; yield :meth:`verify`'s manifest.

        Runs are kept out (a run refuses to start, and no swap happens) while the block
        reads, so what it reads is one run's results; other readers share the lock.

        Raises
        ------
        LockError
            If a run holds the folder.
        StoreError
            As :meth:`verify`.
        """
        try:
            self._lock.acquire(shared=True)
        except OSError as exc:
            if exc.errno not in (errno.EACCES, errno.EPERM, errno.EROFS):
                raise
            # A folder this process cannot write beside: no run of it can swap results in either.
        try:
            yield self.verify()
        finally:
            self._lock.release()

    def verify(self) -> dict | None:
        """Check every file of ``DIR`` against its manifest (``wc-campaign report``).

        Returns
        -------
        dict or None
            The manifest (None when there is none; folders not written by the store, whose
            manifest lists no files, are returned unchecked).

        Raises
        ------
        StoreError
            Naming the first file that is missing, has another checksum, or (CSV) another
            row count than the manifest records, or a manifest that fails its own checksum.
        """
        manifest = self.read_manifest()
        if manifest is None or not isinstance(manifest.get("files"), dict):
            return manifest
        stored = manifest.get(MANIFEST_CHECKSUM)
        if stored != manifest_checksum(manifest):
            why = "has no checksum of its own" if stored is None else "does not match its own checksum"
            raise StoreError(f"{self.target}: file='{MANIFEST}': {MANIFEST_CHECKSUM}={stored!r}: the manifest {why} "
                             "(edited after the run wrote it, or written before store format 3); rerun the "
                             "campaign to rebuild it")
        for rel, entry in manifest["files"].items():
            path = self._real / rel
            if not path.is_file():
                raise StoreError(f"{self.target}: file={rel!r}: listed in manifest.json but missing; rerun the "
                                 "campaign with --resume to rebuild it")
            data = path.read_bytes()
            if sha256_bytes(data) == entry.get("sha256"):
                continue
            rows = _csv_rows(data) if rel.endswith(".csv") else None
            counted = f"rows={rows}: manifest.json records rows={entry.get('rows')}; " if rows != entry.get("rows") \
                else ""
            raise StoreError(f"{self.target}: file={rel!r}: {counted}the file changed after the run wrote it "
                             "(sha256 mismatch); rerun the campaign with --resume to rebuild it")
        for cid, entry in manifest.get("chunk_files", {}).items():
            bad = _damaged(self._real, entry.get("files", {}))
            if bad:
                raise StoreError(f"{self.target}: chunk={cid!r}: {bad} changed after the run wrote it (sha256 "
                                 "mismatch); rerun the campaign with --resume to recompute it")
        return manifest


# --------------------------------------------------------------------------- helpers

def _read_json(path: Path) -> dict | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _walk(root: Path) -> list[str]:
    """Every file, symlink and folder under ``root`` (relative POSIX paths, sorted)."""
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        rel = Path(dirpath).relative_to(root)
        out += [(rel / n).as_posix() for n in (*dirnames, *filenames)]
    return sorted(out)


def _owned_paths(manifest: dict) -> set[str]:
    owned = {MANIFEST, REPORT, *manifest.get("files", {})}
    for entry in manifest.get("chunk_files", {}).values():
        owned.update(entry.get("files", {}))
    for cid, entry in manifest.get("chunk_files", {}).items():
        owned.add(f"{_CHUNKS}/{cid}.{entry.get('tag')}.seal.json")
    for rel in list(owned):
        owned.update(p.as_posix() for p in PurePosixPath(rel).parents if str(p) != ".")
    return owned


def _is_owned(rel: str, owned: set[str]) -> bool:
    if rel in owned or rel == _REPORT_TMP:
        return True
    # A temporary of the store's atomic writer: ".<owned name>.<random>.tmp" beside it.
    p = PurePosixPath(rel)
    if p.name.startswith(".") and p.name.endswith(".tmp"):
        target = (p.parent / p.name[1:].rsplit(".", 2)[0]).as_posix()
        return target in owned
    return False


def _damaged(root: Path, files: dict[str, str]) -> str | None:
    """The first of ``files`` (relative path → sha256) missing or changed under ``root``."""
    for rel, sha in files.items():
        try:
            if sha256_bytes((root / rel).read_bytes()) != sha:
                return rel
        except OSError:
            return rel
    return None


def _link(src: Path, dst: Path) -> None:
    # Chunk files are never modified in place (write-then-rename), so a hard link is a copy.
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def _csv_rows(data: bytes) -> int:
    return max(0, sum(1 for _ in csv.reader(io.StringIO(data.decode("utf-8", "replace")))) - 1)


def _file_entry(path: Path) -> dict:
    data = path.read_bytes()
    entry = {"sha256": sha256_bytes(data), "bytes": len(data)}
    if path.suffix == ".csv":
        entry["rows"] = _csv_rows(data)
    return entry
