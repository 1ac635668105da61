"""Package structure: explicit exports, one-way dependencies, frozen slotted parameter classes."""

import ast
import dataclasses
import importlib
import inspect
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ["plants", "controllers", "worstcase", "campaigns", "reports"]
# plants ← controllers ← worstcase ← campaigns → reports (the user's layout)
ALLOWED = {"plants": set(), "controllers": {"plants"}, "worstcase": {"plants", "controllers"},
           "campaigns": {"plants", "controllers", "worstcase", "reports"}, "reports": set()}


@pytest.mark.parametrize("name", PACKAGES)
def test_all_names_resolve(name):
    mod = importlib.import_module(name)
    assert mod.__all__ and len(set(mod.__all__)) == len(mod.__all__)
    missing = [n for n in mod.__all__ if not hasattr(mod, n)]
    assert not missing


@pytest.mark.parametrize("name", PACKAGES)
def test_dependencies_run_one_way(name):
    bad = set()
    for path in (ROOT / name).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else [])
            bad |= {m.split(".")[0] for m in mods if m.split(".")[0] in PACKAGES} - ALLOWED[name] - {name}
    assert not bad, f"{name} imports {sorted(bad)}"


def _parameter_classes():
    for pkg in ("plants", "controllers", "worstcase"):
        mod = importlib.import_module(pkg)
        for n in mod.__all__:
            obj = getattr(mod, n)
            if inspect.isclass(obj) and dataclasses.is_dataclass(obj):
                yield pytest.param(obj, id=f"{pkg}.{n}")


@pytest.mark.parametrize("cls", list(_parameter_classes()))
def test_dataclasses_frozen_and_slotted(cls):
    assert cls.__dataclass_params__.frozen and hasattr(cls, "__slots__")
