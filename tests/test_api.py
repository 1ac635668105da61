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
# The one module below every package: the registry helper (it imports nothing of the project),
# which reports' section table uses too although reports computes nothing.
GROUND = {"plants.registry"}
# campaigns in wings: the run (campaigns/*.py) -> kinds -> spec and store, never back.
WINGS = {"run": {"spec", "kinds", "store"}, "kinds": {"spec", "store"}, "spec": set(), "store": set()}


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
            bad |= {m.split(".")[0] for m in mods if m.split(".")[0] in PACKAGES and m not in GROUND} - ALLOWED[name] - {name}
    assert not bad, f"{name} imports {sorted(bad)}"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_package(module: str) -> bool:
    return (ROOT.joinpath(*module.split(".")) / "__init__.py").is_file()


def _is_module(module: str) -> bool:
    return _is_package(module) or ROOT.joinpath(*module.split(".")).with_suffix(".py").is_file()


def _imports(path: Path):
    """(line, imported module, imported name or None) of every import in ``path``, function-level ones too."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, None
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for a in node.names:
                if _is_module(f"{source}.{a.name}"):
                    yield node.lineno, f"{source}.{a.name}", None
                else:
                    yield node.lineno, source, a.name


def _project_files():
    for pkg in PACKAGES:
        yield from sorted((ROOT / pkg).rglob("*.py"))


def _import_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in _project_files():
        edges = graph.setdefault(_module_name(path), set())
        for _, target, _ in _imports(path):
            if target.split(".")[0] in PACKAGES and _is_module(target):
                edges.add(target)
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles_among_modules():
    # Every import counts, also one inside a function: a circle there is a seam nobody declared.
    assert _circles(_import_graph()) == []


def test_the_circle_finder_finds_a_circle():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def test_no_private_name_crosses_modules():
    bad = []
    for path in _project_files():
        importer = _module_name(path)
        package = importer if path.name == "__init__.py" else importer.rpartition(".")[0]
        for line, target, name in _imports(path):
            if target.split(".")[0] not in PACKAGES:
                continue
            where = f"{path.relative_to(ROOT)}:{line}"
            if name is not None and _private(name):
                bad.append(f"{where}: {name} from {target}")
            # A private module is imported only from inside its own (sub)package.
            for i, part in enumerate(target.split(".")):
                owner = ".".join(target.split(".")[:i])
                if _private(part) and not (package == owner or package.startswith(owner + ".")):
                    bad.append(f"{where}: private module {target}")
    assert not bad, bad


def _wing(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "campaigns":
        return None
    return parts[1] if len(parts) >= 2 and parts[1] in WINGS and parts[1] != "run" else "run"


def test_campaign_wings_point_one_way():
    bad = []
    for path in (ROOT / "campaigns").rglob("*.py"):
        wing = _wing(_module_name(path))
        for line, target, _ in _imports(path):
            other = _wing(target) if _is_module(target) else None
            if other is not None and other != wing and other not in WINGS[wing]:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {wing} -> {other} ({target})")
    assert not bad, bad


@pytest.mark.parametrize("package", ["campaigns.spec", "campaigns.kinds", "campaigns.store"])
def test_each_wing_says_what_it_owns(package):
    mod = importlib.import_module(package)
    assert mod.__doc__ and mod.__doc__.strip().splitlines()[0].endswith(".")
    assert mod.__all__ and all(hasattr(mod, n) for n in mod.__all__)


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
