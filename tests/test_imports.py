"""The package's import structure: imports run one way, with no circle between its parts.

Every ``import`` of every module is read (top-level and function-local alike, not those under
``if TYPE_CHECKING:``) and mapped to the part of the package it names (a subpackage, or a
module at the package's base). The graph of parts must have no cycle, and the scenario layer
must not import anything above it.
"""

from __future__ import annotations

import ast
from graphlib import CycleError, TopologicalSorter
from pathlib import Path

import resilient_dsc

ROOT = Path(resilient_dsc.__file__).parent
#: what the scenario layer may import: itself and the base modules below it
SCENARIO_MAY_IMPORT = {
    "scenarios",
    "control",
    "model",
    "fmuplant",
    "errors",
    "expr",
    "integrators",
    "_gcpause",
}


def _part(path: Path) -> str:
    rel = path.relative_to(ROOT)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _imported_parts(path: Path) -> set[str]:
    """Parts of the package that the module at ``path`` imports."""
    tree = ast.parse(path.read_text())
    skip = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING"
        for n in ast.walk(node)
    }
    package = path.relative_to(ROOT.parent).with_suffix("").parts
    if path.name != "__init__.py":
        package = package[:-1]
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(package[: len(package) - node.level + 1])
                dotted = base + (node.module.split(".") if node.module else [])
            else:
                dotted = (node.module or "").split(".")
            names = [dotted + [a.name] for a in node.names] if not node.module else [dotted]
        elif isinstance(node, ast.Import):
            names = [a.name.split(".") for a in node.names]
        else:
            continue
        for d in names:
            if d and d[0] == "resilient_dsc" and len(d) > 1:
                found.add(d[1])
    return found


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        if path.name.endswith("_src.py"):
            continue  # engine source text, joined into one generated module (its preludes)
        part = _part(path)
        if part == "__init__":
            continue  # the package root re-exports everything
        graph.setdefault(part, set()).update(_imported_parts(path) - {part})
    return graph


def test_the_parts_of_the_package_import_each_other_without_a_circle():
    graph = _graph()
    assert "scenarios" in graph and "sim" in graph
    try:
        order = list(TopologicalSorter(graph).static_order())
    except CycleError as exc:  # pragma: no cover - the message names the circle
        raise AssertionError(f"import circle: {' -> '.join(exc.args[1])}") from None
    assert order.index("scenarios") < order.index("sim") < order.index("realloop")


def test_the_scenario_layer_imports_nothing_above_it():
    graph = _graph()
    assert graph["scenarios"] <= SCENARIO_MAY_IMPORT, graph["scenarios"] - SCENARIO_MAY_IMPORT


def test_the_graph_reader_sees_function_local_imports(tmp_path):
    """The reader is not blind to an import inside a function (the kind that hides a circle)."""
    assert "realloop" in _imported_parts(ROOT / "interop" / "python_control.py")


def test_importing_the_package_leaves_the_heavy_optional_modules_unloaded():
    """``import resilient_dsc`` (every CLI call, test worker and Dask worker pays it) loads
    neither Numba (the compiled path loads it when it runs) nor ``scipy.stats`` (only the
    design check samples with it): together they would add about half a second."""
    import subprocess
    import sys

    heavy = "('numba', 'scipy.stats')"
    code = f"import sys, resilient_dsc; print(sorted(m for m in {heavy} if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "[]"
