"""``benchmarks/perf/`` and its entry scripts import each other without a circle,
and nothing in ``benchmarks/`` edits ``sys.path`` (a script run as
``python benchmarks/<script>.py`` already has ``benchmarks/`` on it)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
SCRIPTS = ("perf_svi", "perf_doc", "perf_peer")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(BENCHMARKS).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    """The package's modules and the entry scripts, by import name."""
    out = {_module_name(p): p for p in sorted((BENCHMARKS / "perf").rglob("*.py"))}
    out.update({name: BENCHMARKS / f"{name}.py" for name in SCRIPTS})
    return out


def _imports(path: Path, known: set[str]) -> set[str]:
    """The modules of ``known`` that ``path`` imports (any level, any place)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
        else:
            continue
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]  # an attribute of a module
            if name:
                found.add(name)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods) - {"perf"}  # importing perf.x imports perf: not an edge
    return {name: _imports(path, known) - {name} for name, path in mods.items()}


def _circle(graph: dict[str, set[str]]) -> list[str]:
    """One import circle of ``graph`` (empty when there is none)."""
    state: dict[str, str] = {}
    path: list[str] = []

    def visit(v: str) -> list[str]:
        state[v] = "open"
        path.append(v)
        for w in sorted(graph.get(v, ())):
            if state.get(w) == "open":
                return path[path.index(w):] + [w]
            if w not in state and (found := visit(w)):
                return found
        state[v] = "done"
        path.pop()
        return []

    for v in sorted(graph):
        if v not in state and (found := visit(v)):
            return found
    return []


def test_the_checker_reads_imports_and_finds_a_circle():
    graph = _graph()
    assert "perf.page.render" in graph["perf_doc"]
    assert _circle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_no_import_circle_in_the_package_and_its_scripts():
    assert _circle(_graph()) == []


def test_the_package_never_imports_its_entry_scripts():
    wrong = {m: sorted(i & set(SCRIPTS)) for m, i in _graph().items()
             if m.startswith("perf.") and i & set(SCRIPTS)}
    assert wrong == {}


@pytest.mark.parametrize("path", sorted(BENCHMARKS.rglob("*.py")),
                         ids=lambda p: str(p.relative_to(BENCHMARKS)))
def test_no_sys_path_edits_in_benchmarks(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    uses = [node.lineno for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and node.attr == "path"
            and isinstance(node.value, ast.Name) and node.value.id == "sys"]
    assert uses == [], f"{path.name} uses sys.path on lines {uses}"
