"""The package's imports point down the layers of ``docs/architecture.md``.

Every module of ``rgp_zoo/`` is parsed with :mod:`ast` (imports at module level,
inside functions and under ``if TYPE_CHECKING:`` alike; relative imports
resolved; ``from package import module`` counted as an import of the module) and
mapped to its layer. The tests fail, naming the importing module, the imported
module and the line, on

- an import of a layer the importer may not use (:data:`ALLOWED`: a higher
  layer, or a peer: ``infer`` and ``metrics`` never import each other),
- an import circle between layers (implied by the first rule while
  :data:`ALLOWED` points down; checked on its own so that it stays checked),
- an import circle between the modules of one subpackage (``bench``, ``viz``,
  ``infer``, ``gp``, ``data``, ``metrics``; the model registry's lazy lookup by
  name is the one circle by design).

The checker itself is tested on a small package written to ``tmp_path`` that
holds one upward import and one circle.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "rgp_zoo"

#: the layer of each top-level module or subpackage of ``rgp_zoo``; the package
#: itself (``rgp_zoo/__init__.py``) and its top-level helpers are the core
LAYERS: dict[str, str] = {
    "": "core",
    "core": "core",
    "io": "core",
    "_fast": "core",
    "runtime": "core",
    "data": "data",
    "gp": "gp",
    "models": "models",
    "infer": "infer",
    "metrics": "metrics",
    "viz": "viz",
    "bench": "bench",
}

#: the layers each layer may import besides itself (bottom to top)
ALLOWED: dict[str, frozenset[str]] = {
    "core": frozenset(),
    "data": frozenset({"core"}),
    "gp": frozenset({"core"}),
    "models": frozenset({"core", "data", "gp"}),
    "infer": frozenset({"core", "data", "gp", "models"}),
    "metrics": frozenset({"core", "data", "gp", "models"}),
    "viz": frozenset({"core", "data", "metrics"}),
    "bench": frozenset({"core", "data", "gp", "models", "infer", "metrics", "viz"}),
}


@dataclass(frozen=True)
class Import:
    """One import of a package module by another, where it is written."""

    importer: str
    imported: str
    line: int

    def __str__(self) -> str:
        return f"{self.importer} (line {self.line}) imports {self.imported}"


def modules(root: Path, package: str = PACKAGE) -> dict[str, tuple[Path, bool]]:
    """``{dotted name: (file, is_package)}`` of every module of ``package``."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_package)
    return out


def imports(root: Path, package: str = PACKAGE) -> list[Import]:
    """Every import of one module of ``package`` by another (ast, all levels)."""
    mods = modules(root, package)
    found = []
    for name, (path, is_package) in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                # ``from pkg import mod`` imports the module pkg.mod
                targets = [
                    f"{module}.{a.name}" if f"{module}.{a.name}" in mods else module
                    for a in node.names
                ]
            else:
                continue
            for target in dict.fromkeys(targets):
                while target and target not in mods and "." in target:
                    target = target.rsplit(".", 1)[0]  # an attribute of a module
                if target in mods and target != name:
                    found.append(Import(name, target, node.lineno))
    return found


def layer_of(module: str, package: str = PACKAGE) -> str:
    """The layer of ``module`` (:data:`LAYERS`).

    Raises:
        KeyError: a top-level module or subpackage that has no layer yet.
    """
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else ""
    if top not in LAYERS:
        raise KeyError(
            f"{module} belongs to no layer: add {package}.{top} to LAYERS and "
            "ALLOWED in tests/test_layers.py and to docs/architecture.md"
        )
    return LAYERS[top]


def forbidden_imports(found: list[Import]) -> list[str]:
    """A message per import of a layer the importer may not use."""
    problems = []
    for imp in found:
        a, b = layer_of(imp.importer), layer_of(imp.imported)
        if a == b or b in ALLOWED[a]:
            continue
        if {a, b} == {"infer", "metrics"}:
            why = "infer and metrics never import each other (metrics score arrays)"
        else:
            why = f"layer {a} may import only {sorted(ALLOWED[a]) or 'nothing else'}"
        problems.append(f"{imp}: {a} -> {b}; {why}")
    return problems


def circles(edges: dict[str, dict[str, Import]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, {})):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    nodes = set(edges) | {w for ws in edges.values() for w in ws}
    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


def describe_circles(edges: dict[str, dict[str, Import]]) -> list[str]:
    """A message per circle, naming each import inside it and its line."""
    problems = []
    for component in circles(edges):
        inside = [
            str(imp)
            for a in component
            for b, imp in sorted(edges.get(a, {}).items())
            if b in component
        ]
        problems.append(f"circle {' <-> '.join(component)}: " + "; ".join(inside))
    return problems


def layer_edges(found: list[Import]) -> dict[str, dict[str, Import]]:
    """Layer -> layer -> the first import that links them."""
    edges: dict[str, dict[str, Import]] = defaultdict(dict)
    for imp in found:
        a, b = layer_of(imp.importer), layer_of(imp.imported)
        if a != b:
            edges[a].setdefault(b, imp)
    return edges


def module_edges(found: list[Import], within: str) -> dict[str, dict[str, Import]]:
    """Module -> module -> the first import, for the modules of ``within``."""

    def inside(module: str) -> bool:
        return module == within or module.startswith(within + ".")

    edges: dict[str, dict[str, Import]] = defaultdict(dict)
    for imp in found:
        if inside(imp.importer) and inside(imp.imported):
            edges[imp.importer].setdefault(imp.imported, imp)
    return edges


@pytest.fixture(scope="module")
def package_imports() -> list[Import]:
    return imports(ROOT)


def test_every_module_has_a_layer(package_imports):
    problems = []
    for name in modules(ROOT):
        try:
            layer_of(name)
        except KeyError as exc:
            problems.append(str(exc))
    assert not problems, "\n".join(problems)


def test_imports_point_down_the_layers(package_imports):
    assert package_imports, "no imports found: the checker reads nothing"
    problems = forbidden_imports(package_imports)
    assert not problems, "imports against the layers:\n" + "\n".join(problems)


def test_infer_and_metrics_do_not_import_each_other(package_imports):
    problems = [
        str(imp)
        for imp in package_imports
        if {layer_of(imp.importer), layer_of(imp.imported)} == {"infer", "metrics"}
    ]
    assert not problems, "\n".join(problems)


def test_no_circle_between_layers(package_imports):
    problems = describe_circles(layer_edges(package_imports))
    assert not problems, "\n".join(problems)


# not models/: a fitted model and the mixed wrapper look their architecture up by
# name in the registry (rgp_zoo.models), which imports every architecture; that
# lookup is lazy (inside functions) and is the one circle by design
@pytest.mark.parametrize(
    "subpackage", ["bench", "viz", "infer", "gp", "data", "metrics"]
)
def test_no_circle_between_the_modules_of_a_subpackage(package_imports, subpackage):
    problems = describe_circles(
        module_edges(package_imports, f"{PACKAGE}.{subpackage}")
    )
    assert not problems, "\n".join(problems)


# -- the checker on a package that breaks the rules ------------------------------


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_the_checker_finds_an_upward_import_and_a_circle(tmp_path):
    _write(
        tmp_path,
        {
            "rgp_zoo/__init__.py": "",
            "rgp_zoo/core/__init__.py": "",
            "rgp_zoo/core/types.py": "X = 1\n",
            "rgp_zoo/models/__init__.py": "from . import base\n",
            # upward, inside a function (lazy imports count)
            "rgp_zoo/models/base.py": (
                "from rgp_zoo.core.types import X\n\n"
                "def fit():\n"
                "    from ..infer.fit import fit_svi\n"
                "    return fit_svi\n"
            ),
            "rgp_zoo/infer/__init__.py": "",
            "rgp_zoo/infer/fit.py": (
                "from rgp_zoo.models import base\n\ndef fit_svi():\n    pass\n"
            ),
            "rgp_zoo/bench/__init__.py": "",
            "rgp_zoo/bench/runner.py": "from rgp_zoo.bench import executors\n",
            "rgp_zoo/bench/executors.py": (
                "def f():\n    from .runner import g\n    return g\n"
            ),
        },
    )
    found = imports(tmp_path)
    assert Import("rgp_zoo.models", "rgp_zoo.models.base", 1) in found
    upward = forbidden_imports(found)
    assert upward == [
        "rgp_zoo.models.base (line 4) imports rgp_zoo.infer.fit: models -> infer; "
        "layer models may import only ['core', 'data', 'gp']"
    ]
    layer_circle = describe_circles(layer_edges(found))
    assert len(layer_circle) == 1
    assert layer_circle[0].startswith("circle infer <-> models: ")
    assert "rgp_zoo.infer.fit (line 1) imports rgp_zoo.models.base" in layer_circle[0]
    bench_circle = describe_circles(module_edges(found, "rgp_zoo.bench"))
    assert bench_circle == [
        "circle rgp_zoo.bench.executors <-> rgp_zoo.bench.runner: "
        "rgp_zoo.bench.executors (line 2) imports rgp_zoo.bench.runner; "
        "rgp_zoo.bench.runner (line 1) imports rgp_zoo.bench.executors"
    ]
    with pytest.raises(AssertionError, match="models -> infer"):
        problems = forbidden_imports(found)
        assert not problems, "\n".join(problems)


def test_the_checker_reports_infer_and_metrics_and_unknown_layers(tmp_path):
    _write(
        tmp_path,
        {
            "rgp_zoo/__init__.py": "",
            "rgp_zoo/infer/__init__.py": "",
            "rgp_zoo/infer/prediction.py": (
                "def f():\n    import rgp_zoo.metrics.recalibration as r\n"
            ),
            "rgp_zoo/metrics/__init__.py": "",
            "rgp_zoo/metrics/recalibration.py": "",
            "rgp_zoo/extra/__init__.py": "",
        },
    )
    found = imports(tmp_path)
    (problem,) = forbidden_imports(found)
    assert "rgp_zoo.infer.prediction (line 2) imports rgp_zoo.metrics" in problem
    assert "never import each other" in problem
    with pytest.raises(KeyError, match="add rgp_zoo.extra to LAYERS"):
        layer_of("rgp_zoo.extra")
