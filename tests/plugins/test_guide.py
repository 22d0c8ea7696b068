"""The plugin guide's worked example, typed in from the guide alone, installs and works.

docs/writing-plugins.md gives every file of the low-battery plugin in full, as fenced blocks
whose info string names the file (```python file=rovapp_low_battery/behaviour.py). This test
writes those blocks into a fresh folder, checks they are the shipped plugins/rovapp-low-battery
(so neither can drift from the other), installs the folder into a private target directory
(pip, offline: no build isolation), and runs what the guide runs there: `rovapp plugins`,
`rovapp config check` on the overlay, and the guide's unit tests, against the typed-in copy.
The closed-loop test of the same files runs with the shipped plugin's tests.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "writing-plugins.md"
SHIPPED = ROOT / "plugins" / "rovapp-low-battery"
_BLOCK = re.compile(r"^```\w+ file=(\S+)\n(.*?)^```$", re.MULTILINE | re.DOTALL)


def guide_files() -> dict[str, str]:
    """The guide's file blocks: path -> text."""
    files = dict(_BLOCK.findall(GUIDE.read_text(encoding="utf-8")))
    assert files, "no ```LANG file=PATH blocks in the guide"
    return files


def shipped_files() -> dict[str, str]:
    """The shipped plugin's source files (not build output, not the empty py.typed)."""
    out = {}
    for path in sorted(SHIPPED.rglob("*")):
        rel = path.relative_to(SHIPPED).as_posix()
        if path.is_file() and not re.search(r"egg-info|__pycache__|\.pytest_cache|py\.typed", rel):
            out[rel] = path.read_text(encoding="utf-8")
    return out


def test_the_guide_has_every_file_of_the_shipped_plugin_as_it_is() -> None:
    guide, shipped = guide_files(), shipped_files()
    assert sorted(guide) == sorted(shipped)
    for rel, text in guide.items():
        assert text == shipped[rel], f"{rel}: the guide and plugins/rovapp-low-battery differ"


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        args, cwd=cwd, env=env, capture_output=True, text=True, timeout=240, check=False
    )


def test_typed_in_from_the_guide_it_installs_registers_checks_and_passes(tmp_path: Path) -> None:
    folder = tmp_path / "rovapp-low-battery"
    for rel, text in guide_files().items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text, encoding="utf-8")
    (folder / "rovapp_low_battery" / "py.typed").touch()  # "create the empty py.typed too"
    site = tmp_path / "site"
    env = {**os.environ, "PYTHONPATH": str(site)}
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index"]
    installed = _run(
        [*pip, "--no-build-isolation", "--target", str(site), str(folder)], tmp_path, env
    )
    assert installed.returncode == 0, installed.stderr

    where = _run(
        [sys.executable, "-c", "import rovapp_low_battery as m; print(m.__file__)"], tmp_path, env
    )
    assert where.stdout.strip().startswith(str(site)), where  # the typed-in copy, not the shipped
    plugins = _run([sys.executable, "-m", "rovapp", "plugins", "--json"], tmp_path, env)
    assert plugins.returncode == 0, plugins.stderr
    found = [p for p in json.loads(plugins.stdout) if p["name"] == "low_battery_surface"]
    assert found and found[0]["distribution"] == "rovapp-low-battery", plugins.stdout
    check = _run(
        [
            sys.executable,
            "-m",
            "rovapp",
            "config",
            "check",
            "--config",
            "package:config.toml",
            "--config",
            "low-battery.toml",
        ],
        folder,
        env,
    )
    assert check.returncode == 0, check.stdout + check.stderr
    tests = _run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "tests/test_low_battery.py",
        ],
        folder,
        env,
    )
    assert tests.returncode == 0, tests.stdout + tests.stderr
    assert " passed" in tests.stdout
