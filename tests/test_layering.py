"""Modules import only downward: the import graph of ``midas``, lazy imports inside functions
included, has no cycle, and each package imports only the layers below it (``midas``'s
docstring)."""

from __future__ import annotations

import ast
from pathlib import Path

import midas

SOURCE = Path(midas.__file__).resolve().parent.parent


def _modules() -> dict[str, Path]:
    modules = {}
    for path in (SOURCE / "midas").rglob("*.py"):
        parts = path.relative_to(SOURCE).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    return modules


def import_graph() -> dict[str, set[str]]:
    """Module → the ``midas`` modules it imports anywhere in its source. ``from package import
    submodule`` counts as importing the submodule only (the package's ``__init__`` runs first
    for any of its modules, which is no edge of the graph)."""
    modules = _modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                submodules = [f"{node.module}.{a.name}" for a in node.names]
                if all(s in modules for s in submodules):
                    targets = submodules
                else:
                    targets = [node.module, *(s for s in submodules if s in modules)]
            graph[name].update(t for t in targets if t in modules and t != name)
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The cycles a depth-first search meets (each as its modules, the first repeated last)."""
    state: dict[str, int] = {}
    path: list[str] = []
    cycles: list[list[str]] = []

    def visit(node: str) -> None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append([*path[path.index(nxt) :], nxt])
            elif nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)
    return cycles


def test_the_import_graph_has_no_cycle() -> None:
    graph = import_graph()
    assert "midas.learn.trainer" in graph and "midas.sim.kernels" in graph["midas.sim.world"]
    assert find_cycles(graph) == []


#: The layers, lowest first, as ``midas/__init__.py`` states them.
LAYERS = (
    "errors",
    "io",
    "names",
    "validate",
    "provenance",
    "roads",
    "sim",
    "planners",
    "scenarios",
    "viz",
    "envs",
    "evaluate",
    "learn",
    "bench",
    "reproduce",
    "cli",
)


def test_each_layer_imports_only_the_layers_below_it() -> None:
    upward = []
    for module, targets in import_graph().items():
        if module in ("midas", "midas.__main__"):  # the package and `python -m midas`: above all
            continue
        layer = LAYERS.index(module.split(".")[1])
        upward += [(module, t) for t in targets if LAYERS.index(t.split(".")[1]) > layer]
    assert upward == []
    assert " ← ".join(f"``{name}``" for name in LAYERS[5:]) in " ".join(
        (midas.__doc__ or "").split()
    )


def test_a_cycle_is_found() -> None:
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []
