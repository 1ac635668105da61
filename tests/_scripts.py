"""Benchmark scripts loaded by path for their smoke tests (they live outside the installed packages)."""

import importlib.util
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

BENCHMARKS = Path(__file__).parent / "benchmarks"


@contextmanager
def benchmark_script(file: str) -> Iterator[ModuleType]:
    """The module of ``tests/benchmarks/<file>``, registered in sys.modules while in use
    (dataclasses resolve their module through it) and removed afterwards."""
    spec = importlib.util.spec_from_file_location(f"wc_{Path(file).stem}_script", BENCHMARKS / file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)
