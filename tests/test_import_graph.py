"""The module-level import graph of the four packages has no cycle (issue 15, "No cycles").

Only statements at module level count (``import`` and ``from ... import`` anywhere outside a
function or class body, ``if TYPE_CHECKING:`` blocks included): a function-local import is how
a cycle gets hidden, so it is the thing this test must not be fooled by, and import-linter's
graph (grimp) cannot tell the two apart. ``from pkg import name`` is an edge to ``pkg.name``
when that is a module, else to ``pkg``; importing a submodule is not counted as importing its
parent package's ``__init__`` (else every package that re-exports would be a cycle).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("selscan", "drivers", "controller", "sim_device")
Graph = dict[str, set[str]]


def module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the four packages."""
    found: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def module_level_imports(tree: ast.Module) -> Iterator[ast.Import | ast.ImportFrom]:
    """Import statements outside any function or class body."""
    stack: list[ast.AST] = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            stack.extend(ast.iter_child_nodes(node))


def _base_of(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    parts = module.split(".")
    keep = len(parts) - node.level + (1 if is_package else 0)
    base = ".".join(parts[:keep])
    return f"{base}.{node.module}" if node.module else base


def _nearest_module(name: str, modules: set[str]) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def targets(module: str, path: Path, modules: set[str]) -> set[str]:
    """The project modules one module imports at module level."""
    found: set[str] = set()
    for node in module_level_imports(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            base = _base_of(module, path.name == "__init__.py", node)
            full = [f"{base}.{alias.name}" for alias in node.names]
            names = [name if name in modules else base for name in full]
        found.update(t for t in (_nearest_module(n, modules) for n in names) if t is not None)
    found.discard(module)
    return found


def import_graph() -> Graph:
    """Module -> the project modules it imports at module level."""
    files = module_files()
    names = set(files)
    return {m: targets(m, p, names) for m, p in files.items()}


def strongly_connected(graph: Graph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    component.append(top)
                    if top == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def one_cycle(graph: Graph, component: list[str]) -> list[str]:
    """A shortest cycle through the first module of a component, as a path that closes."""
    start = component[0]
    inside = set(component)
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & inside):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(came_from[path[-1]])
                    return [*reversed(path), start]
                if child not in came_from:
                    came_from[child] = node
                    following.append(child)
        frontier = following
    raise AssertionError(f"{component} is not strongly connected")


def cycles_touching(package: str) -> list[str]:
    """Each cycle through a module of ``package``, as 'a -> b -> a'."""
    graph = import_graph()
    return [
        " -> ".join(one_cycle(graph, component))
        for component in strongly_connected(graph)
        if any(m == package or m.startswith(f"{package}.") for m in component)
    ]


def test_finder_names_a_cycle() -> None:
    graph: Graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    components = strongly_connected(graph)
    assert components == [["a", "b", "c"]]
    assert one_cycle(graph, components[0]) == ["a", "b", "c", "a"]


def test_only_module_level_imports_count() -> None:
    tree = ast.parse(
        "import x\nif T:\n    from y import z\ndef f():\n    import hidden\n"
        "class C:\n    import hidden_too\n"
    )
    got = {n.names[0].name for n in module_level_imports(tree)}
    assert got == {"x", "z"}


def test_graph_sees_the_packages() -> None:
    graph = import_graph()
    assert "selscan.gng_params" in graph["selscan._gng_state"]
    assert "selscan.strategies.base" in graph["selscan.strategies.paper"]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycle(package: str) -> None:
    cycles = cycles_touching(package)
    assert not cycles, f"import cycles through {package}:\n" + "\n".join(cycles)
