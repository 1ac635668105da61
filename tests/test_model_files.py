"""Which files a user model loads, and their fingerprints: the rule of campaigns.spec.model_files."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from campaigns.spec.model_files import (file_sha256, import_root, model_file_hashes, module_sources,
                                        reference_file_hashes)


def test_sha256_of_the_fips_example():
    # FIPS 180-2, appendix B.1: SHA-256("abc").
    assert file_sha256(b"abc") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)


def test_a_module_brings_the_modules_of_its_folder_it_imports(tmp_path):
    _write(tmp_path, {"mine.py": "import numpy\nfrom helper import H\n\ndef f():\n    import deep.x\n",
                      "helper.py": "import os\n", "deep/__init__.py": "", "deep/x.py": "from . import y\n",
                      "deep/y.py": "", "unused.py": "", "deep/__pycache__/x.cpython-311.py": ""})
    got = module_sources("mine", tmp_path)
    # numpy and os are an installed distribution and the standard library; unused.py is never imported;
    # a package counts as a whole (its relative imports included), never its bytecode cache.
    assert list(got) == ["deep/__init__.py", "deep/x.py", "deep/y.py", "helper.py", "mine.py"]
    assert got["mine.py"] == (tmp_path / "mine.py").read_bytes()


def test_a_dotted_reference_brings_its_whole_package_and_stops_at_installed_ones(tmp_path):
    # A folder named like an installed distribution is that distribution's business (its version decides).
    _write(tmp_path, {"pkg/__init__.py": "", "pkg/model.py": "from pkg.sub import k\nimport numpy\n",
                      "pkg/sub.py": "k = 1\n", "numpy/__init__.py": ""})
    assert list(module_sources("pkg.model", tmp_path)) == ["pkg/__init__.py", "pkg/model.py", "pkg/sub.py"]


def test_a_file_python_cannot_parse_is_hashed_and_not_followed(tmp_path):
    _write(tmp_path, {"mine.py": "def broken(:\nimport helper\n", "helper.py": ""})
    assert list(module_sources("mine", tmp_path)) == ["mine.py"]


def test_fingerprints_are_the_sha256_of_the_bytes_sorted_by_path():
    files = {"b.py": b"x = 2\n", "a.mat": b"\x00\x01"}
    assert model_file_hashes(files) == tuple(sorted((p, hashlib.sha256(d).hexdigest()) for p, d in files.items()))


@pytest.mark.parametrize(("module", "folder", "root"), [
    ("examples.m", "/repo/examples", "/repo"),  # a spec inside the package folder imports from its parent
    ("mine", "/work/specs", "/work/specs"),
    ("pkg.m", "/work/specs", "/work/specs"),
])
def test_import_root(module, folder, root):
    assert import_root(module, folder) == Path(root)


def test_the_shipped_example_names_its_package_files():
    from campaigns.spec import resolve_spec

    files = dict(resolve_spec("pv_diesel_battery").plant.files)
    root = Path(__file__).resolve().parents[1]
    # The model lives in the package examples/, which counts as a whole (every .py file in it: what the model
    # could import relatively); plants is this project, covered by the code version.
    package = sorted(p.relative_to(root).as_posix() for p in (root / "examples").rglob("*.py"))
    assert "examples/pv_diesel_battery.py" in package
    assert files == {rel: hashlib.sha256((root / rel).read_bytes()).hexdigest() for rel in package}


def test_a_reference_is_fingerprinted_from_its_import_root(tmp_path):
    # A spec inside a package folder names pkg.replays:f; the package's files, named from its parent.
    _write(tmp_path, {"pkg/__init__.py": "", "pkg/replays.py": "from helper import g\n", "helper.py": "g = 1\n"})
    got = reference_file_hashes("pkg.replays:f", tmp_path / "pkg")
    expected = {rel: hashlib.sha256((tmp_path / rel).read_bytes()).hexdigest()
                for rel in ("helper.py", "pkg/__init__.py", "pkg/replays.py")}
    assert got == tuple(sorted(expected.items()))
