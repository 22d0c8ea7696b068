"""The simulator is a layer below the app: nothing in ``rovapp/sim`` imports the app's modules.

``rovapp.config`` imports ``rovapp.sim.config`` (the ``[sim]`` models), so a simulator module
that imports ``rovapp.config`` (or anything that runs the whole app: ``rovapp.demo``,
``rovapp.app``, ``rovapp.compose``) makes the two packages import each other. Whole-app runs
belong in ``rovapp/demo`` (e.g. ``rovapp/demo/fault_scenarios.py``).
"""

from __future__ import annotations

import ast
from pathlib import Path

SIM = Path(__file__).resolve().parents[2] / "rovapp" / "sim"
#: Modules above the simulator (they import it, directly or through the config).
ABOVE = ("rovapp.config", "rovapp.demo", "rovapp.app", "rovapp.compose", "rovapp.commands")


def _imports(path: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
            # `from rovapp import config` names the module in the alias
            names += [f"{node.module}.{a.name}" for a in node.names]
    return names


def _above(name: str) -> bool:
    return any(name == m or name.startswith(m + ".") for m in ABOVE)


def test_no_simulator_module_imports_the_app_layer() -> None:
    found = {
        str(path.relative_to(SIM.parent.parent)): bad
        for path in sorted(SIM.rglob("*.py"))
        if (bad := sorted({n for n in _imports(path) if _above(n)}))
    }
    assert found == {}


def test_the_check_sees_an_import_of_the_app_layer_in_each_spelling(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text(
        "from rovapp.config import parse_config\nfrom rovapp import demo\nimport rovapp.app\n"
        "from rovapp.sim import config\nfrom . import engine\n",
        encoding="utf-8",
    )
    assert {n for n in _imports(probe) if _above(n)} == {
        "rovapp.config",
        "rovapp.config.parse_config",
        "rovapp.demo",
        "rovapp.app",
    }
