from __future__ import annotations

import json
import subprocess
import sys
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

from rovapp.errors import PluginError
from rovapp.plugins import PluginKind, PluginRegistry
from tests.helpers import DUP_DIST, PLUGIN_DIST, dist_entry_points


def test_discovery_through_a_distribution(plugin_path: Path) -> None:
    registry = PluginRegistry.discover(dist_entry_points(PLUGIN_DIST))
    info = registry.get(PluginKind.BEHAVIOUR, "fixture_depth")
    assert (info.distribution, info.version) == ("rovapp-fixture-plugins", "1.2.3")
    assert info.config_model.__qualname__ == "FixtureDepth.Config"
    assert registry.names(PluginKind.SENSOR) == ["fixture_depth_sensor"]


def test_duplicate_name_names_both_distributions(
    plugin_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(DUP_DIST))
    with pytest.raises(PluginError) as info:
        PluginRegistry.discover(dist_entry_points(PLUGIN_DIST, DUP_DIST))
    message = str(info.value)
    assert "fixture_depth" in message
    assert "rovapp-fixture-plugins" in message and "rovapp-dup-plugin" in message


def _ep(name: str, target: str, group: str = "rovapp.sensors") -> EntryPoint:
    return EntryPoint(name=name, value=f"rovapp_fixture_plugins:{target}", group=group)


@pytest.mark.parametrize(
    ("target", "group", "fragment"),
    [
        ("NoConfig", "rovapp.sensors", "no `Config` attribute"),
        ("LooseConfig", "rovapp.sensors", 'extra="forbid"'),
        ("SyncRun", "rovapp.sensors", "`run()` must be `async def`"),
        ("NoStep", "rovapp.behaviours", "must define `step()`"),
        ("Gains", "rovapp.sensors", "no `Config` attribute"),
        ("DoesNotExist", "rovapp.sensors", "cannot load"),
        ("FixtureDepthSensor", "rovapp.behaviours", "must define `activate()`"),
    ],
)
def test_invalid_plugins_are_rejected_at_load(
    plugin_path: Path, target: str, group: str, fragment: str
) -> None:
    with pytest.raises(PluginError) as info:
        PluginRegistry.discover([_ep("bad", target, group)])
    assert fragment in str(info.value)
    assert "plugin 'bad'" in str(info.value)


def test_unknown_plugin_lists_installed(plugin_path: Path) -> None:
    registry = PluginRegistry.discover(dist_entry_points(PLUGIN_DIST))
    with pytest.raises(PluginError, match="installed: fixture_depth_sensor"):
        registry.get(PluginKind.SENSOR, "nope")


def test_rovapp_plugins_json_end_to_end() -> None:
    # A separate interpreter with the fixture distribution on its path: real discovery through
    # importlib.metadata, the same code path as an installed third-party plugin.
    proc = subprocess.run(
        [sys.executable, "-m", "rovapp", "plugins", "--json"],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(PLUGIN_DIST), "PATH": "/usr/bin:/bin"},
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    rows = {(r["kind"], r["name"]): r for r in json.loads(proc.stdout)}
    row = rows[("behaviour", "fixture_depth")]
    assert row["distribution"] == "rovapp-fixture-plugins" and row["version"] == "1.2.3"
    assert ("sensor", "fixture_depth_sensor") in rows
    text = subprocess.run(
        [sys.executable, "-m", "rovapp", "plugins"],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(PLUGIN_DIST), "PATH": "/usr/bin:/bin"},
        check=False,
    )
    assert "fixture_depth" in text.stdout and "1.2.3" in text.stdout


def test_duplicate_installed_exits_2() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "rovapp", "plugins"],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": f"{PLUGIN_DIST}:{DUP_DIST}", "PATH": "/usr/bin:/bin"},
        check=False,
    )
    assert proc.returncode == 2
    assert "provided twice" in proc.stderr and "Traceback" not in proc.stderr
