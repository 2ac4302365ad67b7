"""The package's layers point one way (docs/architecture.md), and no module imports itself
back through another."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "uuv_drake"

LAYER = {
    "errors": -1, "schema": 0, "geometry": 0, "resources": 0,
    "plant": 1,
    "control": 2, "perception": 2,
    "planning": 3,
    "scenarios": 3.5,
    "preflight": 4, "diagram": 4, "metrics": 4, "outputs": 4, "station": 4,
    "plots": 4.5, "paper": 4.5,
    "analysis": 5, "run": 5,
    "sweeps": 5.5,
    "cli": 6, "__init__": 6,
}
"""Layer of each top-level module or subpackage: a module may import from its own layer's
package or from lower layers. control and perception, both on layer 2, stay apart."""


def _modules() -> dict[str, Path]:
    return {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts): p
            for p in PACKAGE.rglob("*.py")}


def _imports(path: Path) -> set[str]:
    """uuv_drake modules imported anywhere in the file (function bodies included)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module == "uuv_drake":
            names.update(f"uuv_drake.{a.name}" for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith(
                "uuv_drake"):
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.startswith("uuv_drake"))
    return names


def _top(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_module_has_a_layer():
    assert {_top(m) for m in _modules()} <= set(LAYER)


def test_imports_point_down():
    upward = []
    for module, path in _modules().items():
        here = _top(module)
        for imported in _imports(path):
            there = _top(imported)
            if there == here:
                continue
            if LAYER[there] >= LAYER[here]:
                upward.append(f"{module} imports {imported}")
    assert upward == []


def test_no_import_cycles():
    graph = {m: {i for i in _imports(p) if i in _modules()} for m, p in _modules().items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in graph[node]:
            if state.get(nxt) == 1:
                cycles.append(" -> ".join([*trail[trail.index(nxt):], nxt]))
            elif nxt not in state:
                visit(nxt, [*trail, nxt])
        state[node] = 2

    for module in graph:
        if module not in state:
            visit(module, [module])
    assert cycles == []


def test_modules_have_one_job_each():
    """A module over 600 lines has grown a second job (STYLE.md)."""
    long = {m: n for m, p in _modules().items() if (n := len(p.read_text().splitlines())) > 600}
    assert long == {}
