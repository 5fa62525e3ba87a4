"""The package's layout is the pipeline: each folder one layer, imports only downward, no
circle (docs/architecture.md). Read from the sources' own import statements, function-level
imports included; only ``if TYPE_CHECKING:`` blocks are left out (they never run)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "trustuav"

LAYERS = [
    {"errors", "options", "_version", "_spelling", "_numerics", "_checks", "_io"},
    {"engine"},
    {"model"},
    {"controllers"},
    {"analysis"},
    {"certify"},
    {"synthesis"},
    {"sweep"},
    {"supervisor"},
    {"paper"},
    {"cli"},
]
"""From the ground up; a module may import its own layer's modules and any layer below."""


def _module(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imports(path: Path) -> set[str]:
    """The trustuav modules that ``path`` imports (a ``from X import y`` of a submodule y
    counts as y)."""
    me = _module(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: set[str] = set()

    def visit(node):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.orelse:
                    visit(sub)
                continue
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    mod = ".".join(base + ([child.module] if child.module else []))
                else:
                    mod = child.module or ""
                if mod.split(".")[0] != "trustuav":
                    continue
                for alias in child.names:
                    sub = f"{mod}.{alias.name}"
                    is_module = (SRC / sub.replace(".", "/")).with_suffix(".py").exists() or (
                        SRC / sub.replace(".", "/")
                    ).is_dir()
                    out.add(sub if is_module else mod)
            elif isinstance(child, ast.Import):
                out.update(a.name for a in child.names if a.name.split(".")[0] == "trustuav")
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    out.discard(me)
    return out


GRAPH = {_module(p): _imports(p) for p in sorted(PACKAGE.rglob("*.py"))}


def _layer(module: str) -> int | None:
    parts = module.split(".")
    if len(parts) == 1:  # the package's face, trustuav/__init__.py
        return None
    for i, names in enumerate(LAYERS):
        if parts[1] in names:
            return i
    return -1


def test_every_module_has_a_layer():
    assert [m for m in GRAPH if _layer(m) == -1] == []


def test_nothing_imports_the_package_face():
    """``trustuav/__init__.py`` re-exports; a module inside imports the module it needs."""
    assert sorted(m for m, deps in GRAPH.items() if "trustuav" in deps) == []


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if _layer(m) is not None))
def test_imports_run_only_downward(module):
    mine = _layer(module)
    up = sorted(d for d in GRAPH[module] if d != "trustuav" and (_layer(d) or 0) > mine)
    assert up == [], f"{module} (layer {mine}) imports a higher layer: {up}"


def test_no_import_circle():
    """Tarjan's strongly connected components over the import graph: each must be one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    circles = []

    def connect(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH.get(v, ()):
            if w not in GRAPH:
                continue
            if w not in index:
                connect(w)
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
                circles.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            connect(v)
    assert circles == []


def test_the_check_finds_a_circle_and_an_upward_import(tmp_path, monkeypatch):
    """The graph reader itself: a planted upward import and circle are seen."""
    pkg = tmp_path / "trustuav"
    (pkg / "model").mkdir(parents=True)
    (pkg / "analysis").mkdir()
    (pkg / "model" / "a.py").write_text("def f():\n    from ..analysis import b\n")
    (pkg / "analysis" / "b.py").write_text("from ..model.a import f\n")
    monkeypatch.setattr(__import__(__name__), "SRC", tmp_path)
    assert _imports(pkg / "model" / "a.py") == {"trustuav.analysis.b"}
    assert _imports(pkg / "analysis" / "b.py") == {"trustuav.model.a"}
