"""The package's imports point down the layers of the design, and no two modules import each other.

Every ``import`` of a ``contactbench`` module counts, at module level or inside
a function (a lazy import still ties the two modules together).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import contactbench

ROOT = Path(contactbench.__file__).resolve().parent

# Lower number = lower layer; a module may import its own layer or any below.
LAYERS: dict[str, int] = {
    "contactbench.paths": 0, "contactbench.stats": 0, "contactbench.scorecard": 0,
    "contactbench.typed": 0, "contactbench.console": 0,
    "contactbench.geometry": 1,
    "contactbench.planners": 2,
    "contactbench.envs": 3, "contactbench": 3,  # the package root registers the envs
    "contactbench.policies": 4,
    "contactbench.evaluation": 5,
    "contactbench.datasets": 6, "contactbench.leaderboard": 6, "contactbench.reproduce": 6,
    "contactbench.bench": 6,
    "contactbench.cli": 7, "contactbench.bench_cli": 7,
}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer(module: str) -> int:
    best = None
    for prefix, lvl in LAYERS.items():
        if (module == prefix or module.startswith(prefix + ".")) and (
                best is None or len(prefix) > len(best[0])):
            best = (prefix, lvl)
    if best is None:
        raise AssertionError(f"{module} is in no layer; add it to LAYERS")
    return best[1]


def imports_of(path: Path, modules: set[str], me: str | None = None) -> set[str]:
    """The contactbench modules ``path`` (module ``me``) imports, resolved to modules that exist."""
    me = me or module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = package.split(".")
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join([*pkg, base] if base else pkg)
            # ``from pkg import sub`` imports the submodule when there is one.
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                     for a in node.names]
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name.startswith("contactbench") and name != me:
                out.add(name)
    return out


def import_graph() -> dict[str, set[str]]:
    paths = {module_name(p): p for p in ROOT.rglob("*.py") if "migrations" not in p.parts}
    modules = set(paths)
    return {m: imports_of(p, modules) for m, p in paths.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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


def upward(graph: dict[str, set[str]]) -> list[str]:
    return sorted(f"{a} -> {b}" for a, deps in graph.items() for b in deps
                  if layer(b) > layer(a))


def _pkg_parent_edges(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    # A package __init__ that re-exports its children is not a cycle with them.
    return {a: {b for b in deps if not a.startswith(b + ".")} for a, deps in graph.items()}


def test_no_import_cycles():
    assert cycles(_pkg_parent_edges(import_graph())) == []


def test_no_import_points_up_the_layers():
    assert upward(import_graph()) == []


def test_the_checks_catch_a_cycle_and_an_upward_import(tmp_path):
    graph = {"contactbench.geometry.a": {"contactbench.planners.b"},
             "contactbench.planners.b": {"contactbench.geometry.a"},
             "contactbench.envs.c": {"contactbench.envs.d"}, "contactbench.envs.d": set()}
    assert cycles(graph) == [["contactbench.geometry.a", "contactbench.planners.b"]]
    assert upward(graph) == ["contactbench.geometry.a -> contactbench.planners.b"]
    lazy = tmp_path / "m.py"
    lazy.write_text("def f():\n    from contactbench.envs import registry\n")
    assert imports_of(lazy, {"contactbench.envs", "contactbench.envs.registry"},
                      "contactbench.geometry.m") == {
        "contactbench.envs.registry"}


@pytest.mark.parametrize("module", sorted(import_graph()))
def test_every_module_has_a_layer(module):
    layer(module)
