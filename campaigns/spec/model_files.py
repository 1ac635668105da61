"""The files a user model loads, and their content fingerprints (sha256).

A spec's identity (its hash, hence the names of its chunks) must change when the content of
a model changes, not only when its text does. :func:`model_file_hashes` names every file a
``[plant] model`` or ``nominal`` reference loads, with the SHA-256 of its bytes; the resolved
spec records them as ``[plant.files]`` (path → sha256), so they enter the spec hash, the
chunk tags and ``manifest.json``. A channels source's ``replay = "module:function"`` is
fingerprinted the same way (:func:`reference_file_hashes`), recorded as the source's
``replay_files``, whether or not its module is the model's. A model file is named as the spec names it (relative to
the spec's folder), a module's source relative to its import root
(``examples/pv_diesel_battery.py``), so the names do not depend on where the spec is read from.

Which files count
-----------------
* ``"file.npz"`` / ``"file.mat"``: the file itself.
* ``"package.module:function"``: the source of every module the reference can reach under
  its import root (:func:`import_root`, the spec's folder or, for a spec inside a package
  folder, that folder's parent). Starting from the top-level name of the reference, a name
  under the root stands for

  - a package folder ``ROOT/name/``: every ``.py`` file in it, sub-packages included (a
    model split over the modules of its package is covered whatever it imports relatively);
  - a module file ``ROOT/name.py``: that file;

  and every ``import x`` / ``from x import y`` statement found anywhere in those files
  (functions included) adds ``x`` in turn, so a helper module beside the model counts too.

Not counted, by design: modules of installed distributions and of the standard library
(their versions decide, and ``wc-dobc``'s own code enters every chunk's tag through
:func:`campaigns.store.outputs.code_version`), extension modules, modules imported by a computed
name (``importlib.import_module(name)``) and data files a model function opens itself. A
model that reads such a file should take it as a ``.npz``/``.mat`` model instead, or keep it
in a Python module of its package.
"""

from __future__ import annotations

import ast
import hashlib
import sys
from functools import lru_cache
from importlib.metadata import packages_distributions
from pathlib import Path

__all__ = ["file_sha256", "file_signature", "import_root", "model_file_hashes", "module_sources",
           "reference_file_hashes"]


def file_sha256(data: bytes) -> str:
    """Hex SHA-256 of a file's bytes (the fingerprint recorded in ``[plant.files]``)."""
    return hashlib.sha256(data).hexdigest()


def file_signature(paths: tuple[Path, ...]) -> tuple:
    """What ``os.stat`` says of each file (size, modification time, inode; None if gone).

    Cheap enough to ask on every use of a loaded model: a different signature means a file
    was edited, replaced or removed since it was read, and the model must be loaded again.
    """
    out = []
    for path in paths:
        try:
            st = path.stat()
        except OSError:
            out.append((str(path), None))
            continue
        out.append((str(path), st.st_size, st.st_mtime_ns, st.st_ino))
    return tuple(out)


def import_root(module: str, base_dir: str | Path) -> Path:
    """The folder put on the import path for ``module`` named by a spec in ``base_dir``.

    A spec inside a package folder (``examples/x.toml`` naming ``examples.m:f``) imports from
    the folder holding that package; any other from its own folder.
    """
    folder = Path(base_dir)
    return folder.parent if folder.name == module.split(".")[0] else folder


@lru_cache(maxsize=1)
def _distributed_names() -> frozenset[str]:
    # Read only when a name resolves under the root (~0.5 s: it scans every installed distribution).
    return frozenset(packages_distributions())


def _sources_of(name: str, root: Path) -> list[Path]:
    """The ``.py`` files that top-level ``name`` stands for under ``root`` (Python's lookup order)."""
    package, module = root / name, root / f"{name}.py"
    if (package / "__init__.py").is_file():
        files = package.rglob("*.py")
    elif module.is_file():
        return [module]
    elif package.is_dir():  # a namespace package
        files = package.rglob("*.py")
    else:
        return []
    return sorted(p for p in files if "__pycache__" not in p.relative_to(root).parts)


def _imported_names(source: bytes) -> set[str]:
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        return set()  # a file Python cannot parse is never imported; its bytes are still hashed
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def module_sources(module: str, root: Path) -> dict[str, bytes]:
    """Every Python source file ``module`` can reach under ``root`` (see the module docstring).

    Returns
    -------
    dict of str to bytes
        Path relative to ``root`` (``examples/pv_diesel_battery.py``) → the file's bytes, sorted.
    """
    out: dict[str, bytes] = {}
    top = module.split(".")[0]
    pending, seen = [top], set()
    while pending:
        name = pending.pop()
        if name in seen or name in sys.stdlib_module_names:
            continue
        seen.add(name)
        files = _sources_of(name, root)
        if not files or (name != top and name in _distributed_names()):
            continue
        for path in files:
            data = path.read_bytes()
            out[path.relative_to(root).as_posix()] = data
            pending.extend(_imported_names(data))
    return dict(sorted(out.items()))


def model_file_hashes(files: dict[str, bytes]) -> tuple[tuple[str, str], ...]:
    """``(path, sha256)`` of the files a spec's model loaded, sorted by path.

    ``files`` maps each file as the spec names it (a ``.npz``/``.mat`` reference, relative to
    the spec's folder; a module's source, relative to its import root) to the bytes read.
    """
    return tuple(sorted((path, file_sha256(data)) for path, data in files.items()))


def reference_file_hashes(ref: str, base_dir: str | Path) -> tuple[tuple[str, str], ...]:
    """``(path, sha256)`` of every source file a ``"package.module:function"`` reference can reach.

    The files of :func:`module_sources` under the reference's :func:`import_root` (the same
    files, named the same way, as the model's in ``[plant.files]``), sorted by path.

    Raises
    ------
    OSError
        A source file that cannot be read.
    """
    module = ref.split(":")[0]
    return model_file_hashes(module_sources(module, import_root(module, base_dir)))
