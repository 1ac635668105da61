"""The store's parts: the folder lock, the atomic exchange and its fallback, ownership, verify."""

from __future__ import annotations

import errno
import io
import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from campaigns.store import _fs
from campaigns.store._lock import FolderLock, LockError, held_locks, release_held
from campaigns.store.folder import MANIFEST_CHECKSUM, Store, StoreError, _is_owned, chunk_tag
from campaigns.store.outputs import WriteError, csv_bytes, sha256_bytes, write_bytes_atomic


def _open(tmp_path, **kw) -> Store:
    store = Store(tmp_path / "out")
    store.open("h" * 16, seed=1, resume=kw.get("resume", False), force=kw.get("force", False))
    return store


def _complete(store: Store) -> None:
    store.write_rows("00000-aa", [{"item": "a", "seq": 0, "x": 1.5}], {"a": pd.DataFrame({"t": [0.0], "y": [1.0]})})
    store.write_table("results.csv", store.read_rows(["00000-aa"]))
    store.commit({"spec_hash": "h" * 16, "status": "complete"})
    store.close()


def test_lock_is_exclusive_names_its_holder_and_is_removed_on_release(tmp_path):
    a = FolderLock(tmp_path / ".lock", tmp_path / "out").acquire(staging="s")
    record = json.loads((tmp_path / ".lock").read_text())
    assert record["pid"] == os.getpid() and record["staging"] == "s"
    # flock is per open file: a second lock object in this process is refused like another run.
    with pytest.raises(LockError, match=rf"lock=.*: in use by pid {os.getpid()} on "):
        FolderLock(tmp_path / ".lock", tmp_path / "out").acquire()
    a.release()
    assert not (tmp_path / ".lock").exists()
    with FolderLock(tmp_path / ".lock", tmp_path / "out") as b:
        assert b.held and b.stale is None


def test_a_lock_left_by_a_killed_process_is_stale(tmp_path):
    code = ("import sys, os; from campaigns.store._lock import FolderLock; from pathlib import Path; "
            "FolderLock(Path(sys.argv[1]), Path('x')).acquire(); os._exit(0)")  # exits without release
    subprocess.run([sys.executable, "-c", code, str(tmp_path / ".lock")], check=True)
    lock = FolderLock(tmp_path / ".lock", tmp_path / "out").acquire()
    assert lock.stale is not None and lock.stale["pid"] != os.getpid()
    lock.release()


@pytest.mark.parametrize("native", [True, False])
def test_exchange_swaps_two_folders(tmp_path, monkeypatch, native):
    if not native:
        monkeypatch.setattr(_fs, "_RENAMEAT2", None)  # the three-rename fallback
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "new").write_text("new")
    (b / "old").write_text("old")
    _fs.exchange(a, b)
    assert os.listdir(b) == ["new"] and os.listdir(a) == ["old"]
    assert not _fs.fallback_old(b).exists()


def test_a_run_killed_inside_the_fallback_exchange_gets_its_folder_back(tmp_path):
    store = _open(tmp_path)
    _complete(store)
    before = {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir() if p.is_file()}
    # Killed after the fallback's first rename: the folder is missing, its content parked.
    os.rename(tmp_path / "out", _fs.fallback_old(tmp_path / "out"))
    store = _open(tmp_path, resume=True)
    store.close()
    assert {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir() if p.is_file()} == before


def test_commit_publishes_only_listed_files_with_checksums(tmp_path):
    store = _open(tmp_path)
    _complete(store)
    out = tmp_path / "out"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["files"]["results.csv"]["sha256"] == sha256_bytes((out / "results.csv").read_bytes())
    assert manifest["files"]["results.csv"]["rows"] == 1
    tag = chunk_tag("h" * 16, 1)
    assert manifest["chunk_files"]["00000-aa"]["tag"] == tag
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()) == sorted([
        "manifest.json", "results.csv", f"chunks/00000-aa.{tag}.csv", f"chunks/00000-aa.{tag}.seal.json",
        f"chunks/traces/a.{tag}.csv"])
    assert Store(out).verify() == manifest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging, no lock


def test_chunk_identity_depends_on_spec_hash_and_seed():
    tags = {chunk_tag("a" * 16, 1), chunk_tag("b" * 16, 1), chunk_tag("a" * 16, 2)}
    assert len(tags) == 3


def test_writing_before_open_is_refused(tmp_path):
    with pytest.raises(StoreError, match=r"open=False"):
        Store(tmp_path / "out").write_rows("00000-aa", [{"item": "a"}], {})


@pytest.mark.parametrize(("rel", "owned"), [
    ("results.csv", True), ("chunks", True), (".results.csv.k3j2h1.tmp", True), ("report.html.tmp", True),
    ("notes.txt", False), (".notes.txt.abc.tmp", False), ("traces/mine.csv", False), (".hidden", False),
])
def test_ownership(rel, owned):
    assert _is_owned(rel, {"manifest.json", "report.html", "results.csv", "chunks", "chunks/x.csv"}) is owned


def test_verify_names_a_missing_file(tmp_path):
    store = _open(tmp_path)
    _complete(store)
    (tmp_path / "out" / "results.csv").unlink()
    with pytest.raises(StoreError, match=r"file='results.csv': listed in manifest.json but missing"):
        Store(tmp_path / "out").verify()


def test_verify_leaves_folders_of_other_writers_to_the_report(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"campaign": "x"}))
    assert Store(tmp_path).verify() == {"campaign": "x"}


def test_a_file_that_appears_during_a_run_stops_the_swap_and_keeps_the_run(tmp_path):
    _complete(_open(tmp_path))
    store = _open(tmp_path, force=True)
    store.write_rows("00000-aa", [{"item": "a", "seq": 0, "x": 2.5}], {})
    (tmp_path / "out" / "mine.txt").write_text("written while the run was going")
    with pytest.raises(StoreError, match=r"file='mine.txt': not written by wc-campaign"):
        store.commit({"spec_hash": "h" * 16, "status": "complete"})
    store.close()
    assert (tmp_path / "out" / "mine.txt").read_text() == "written while the run was going"
    (tmp_path / "out" / "mine.txt").unlink()
    store = Store(tmp_path / "out")
    done, _ = store.open("h" * 16, seed=1, resume=True, force=False)
    assert done == {"00000-aa"}  # the finished chunk waits in the staging folder
    store.close()


# --------------------------------------------------------------------------- readers, manifest, precision

def test_readers_share_the_lock_keep_runs_out_and_the_last_one_out_removes_it(tmp_path):
    path, out = tmp_path / ".lock", tmp_path / "out"
    first = FolderLock(path, out).acquire(shared=True)
    second = FolderLock(path, out).acquire(shared=True)  # two reports side by side
    with pytest.raises(LockError, match=r"in use by a reader"):
        FolderLock(path, out).acquire()  # a run would swap the results the readers describe
    first.release()
    assert path.exists()  # the second reader still holds it
    second.release()
    assert not path.exists()
    run = FolderLock(path, out).acquire()
    with pytest.raises(LockError, match=rf"in use by pid {os.getpid()} "):
        FolderLock(path, out).acquire(shared=True)  # no report of a folder a run is writing
    run.release()


def test_release_held_releases_every_lock_of_the_process(tmp_path):
    kept = FolderLock(tmp_path / ".kept", tmp_path / "out").acquire()
    locks = [FolderLock(tmp_path / f".lock{i}", tmp_path / "out").acquire(shared=i == 1) for i in range(2)]
    assert held_locks() == {kept, *locks}
    release_held(keep=frozenset({kept}))
    assert not any(lock.held for lock in locks) and [p.name for p in tmp_path.iterdir()] == [".kept"]
    kept.release()


def test_an_edited_manifest_field_is_refused_as_a_changed_file(tmp_path):
    _complete(_open(tmp_path))
    out = tmp_path / "out"
    manifest = json.loads((out / "manifest.json").read_text())
    assert Store(out).verify() == manifest
    for edit in ({"seed": 2}, {"rows": 99}, {"status": "interrupted"}, {MANIFEST_CHECKSUM: None}):
        (out / "manifest.json").write_text(json.dumps({**manifest, **edit}, indent=2))
        with pytest.raises(StoreError, match=rf"file='manifest.json': {MANIFEST_CHECKSUM}="):
            Store(out).verify()
    # The checksum is of the content, not of its layout: the same manifest re-indented passes.
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert Store(out).verify() == manifest


def test_csv_floats_read_back_bit_for_bit_with_at_most_17_digits():
    rng = np.random.default_rng(18)
    x = np.concatenate([rng.standard_normal(2000) * 10.0 ** rng.integers(-300, 300, 2000), rng.random(2000),
                        [3.2601805460671174, 3.260180546069426, 0.1, 5e-324, 1.7976931348623157e308, -0.0]])
    data = csv_bytes(pd.DataFrame({"x": x}))
    back = pd.read_csv(io.BytesIO(data))["x"].to_numpy()
    assert np.array_equal(back.view(np.uint64), x.view(np.uint64))  # every bit, the sign of -0.0 included
    cells = data.decode().split()[1:]
    # A spreadsheet reads plain decimals: each cell is a float literal of at most 17 significant digits.
    assert all(float(c) == v and len(c.lower().split("e")[0].strip("-").replace(".", "").lstrip("0")) <= 17
               for c, v in zip(cells, x, strict=True))


def _full_disk(monkeypatch) -> None:
    def fsync(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", fsync)


def test_a_full_disk_names_the_path_and_leaves_no_temporary(tmp_path, monkeypatch):
    _full_disk(monkeypatch)
    with pytest.raises(WriteError) as info:
        write_bytes_atomic(b"x,y\n1,2\n", tmp_path / "results.csv")
    assert str(info.value) == f"{tmp_path / 'results.csv'}: errno=ENOSPC: cannot write: No space left on device"
    assert not list(tmp_path.iterdir())


def test_a_full_disk_while_locking_leaves_no_lock_file(tmp_path, monkeypatch):
    _full_disk(monkeypatch)
    with pytest.raises(WriteError, match=r"\.lock: errno=ENOSPC"):
        FolderLock(tmp_path / ".lock", tmp_path / "out").acquire()
    assert not list(tmp_path.iterdir())
