"""The harness's import graph: no circles inside ``rgp_zoo.bench``, viz below it.

Read from the source with :mod:`ast` (function-level imports included, since a
lazy import is still a dependency), so the test needs none of the modules to
import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import rgp_zoo

PACKAGE = Path(rgp_zoo.__file__).parent


def _imports(path: Path, package: str) -> set[str]:
    """Top-level module names of ``package`` that ``path`` imports anywhere."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            if node.module == package:
                out |= {a.name for a in node.names}
            elif node.module.startswith(package + "."):
                out.add(node.module[len(package) + 1 :].split(".")[0])
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith(package + "."):
                    out.add(a.name[len(package) + 1 :].split(".")[0])
    return out


def import_graph(sub: str) -> dict[str, set[str]]:
    """``rgp_zoo.<sub>``'s modules -> the modules of it each imports."""
    folder = PACKAGE / sub
    names = {p.stem for p in folder.glob("*.py")}
    return {
        p.stem: (_imports(p, f"rgp_zoo.{sub}") & names) - {p.stem}
        for p in sorted(folder.glob("*.py"))
    }


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def test_circles_finds_a_planted_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert circles(graph) == [["a", "b", "c"]]


def test_no_import_circles_inside_bench() -> None:
    assert circles(import_graph("bench")) == []


def test_no_import_circles_inside_viz() -> None:
    assert circles(import_graph("viz")) == []


def _imports_bench(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = (
            [node.module or ""]
            if isinstance(node, ast.ImportFrom)
            else [a.name for a in node.names]
            if isinstance(node, ast.Import)
            else []
        )
        if any(n == "rgp_zoo.bench" or n.startswith("rgp_zoo.bench.") for n in names):
            return True
    return False


def test_viz_never_imports_bench() -> None:
    up = [p.name for p in sorted((PACKAGE / "viz").glob("*.py")) if _imports_bench(p)]
    assert up == []
