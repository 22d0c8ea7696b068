"""The emulator's modules import each other without a cycle (type-only imports included).

A cycle, even one hidden behind ``TYPE_CHECKING``, ties two modules into one unit: neither can
be read, typed or replaced alone. ``commands.py`` and ``emulator.py`` had one; the command
handler now types its autopilot as ``host.CommandHost``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import rovapp.sim.autopilot as package

PACKAGE = "rovapp.sim.autopilot"


def _imports(path: Path) -> set[str]:
    """The sibling modules ``path`` imports, anywhere in it (``TYPE_CHECKING`` blocks too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        found |= {n.split(".")[3] for n in names if n.startswith(PACKAGE + ".")}
    return found


def test_no_module_of_the_emulator_imports_itself_back() -> None:
    folder = Path(package.__file__).parent
    graph = {p.stem: _imports(p) - {p.stem} for p in folder.glob("*.py") if p.stem != "__init__"}
    assert "commands" in graph["emulator"]  # the graph is read (the emulator owns the handler)
    cycles = []

    def visit(module: str, path: list[str]) -> None:
        for dep in sorted(graph.get(module, ())):
            if dep in path:
                cycles.append([*path[path.index(dep) :], dep])
            else:
                visit(dep, [*path, dep])

    for module in sorted(graph):
        visit(module, [module])
    assert cycles == []
