"""The bad-config table: each bad file gives one message naming file, key path, value, rule."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rovapp.config import load_config
from rovapp.errors import ConfigError
from rovapp.plugins import PluginRegistry
from tests.helpers import PLUGIN_DIST, dist_entry_points

GOOD = """
version = 1
[app]
log_level = "info"
control_rate_hz = 20

[vehicle]
connection = "udpin:127.0.0.1:14550"

[sensors.depth]
plugin = "fixture_depth_sensor"
rate_hz = 5

[behaviours.depth]
plugin = "fixture_depth"
target_m = 2.0
[behaviours.depth.gains]
ge = 3.0
"""


@pytest.fixture
def registry(plugin_path: Path) -> PluginRegistry:
    return PluginRegistry.discover(dist_entry_points(PLUGIN_DIST))


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_good_config_loads_with_plugin_models(tmp_path: Path, registry: PluginRegistry) -> None:
    loaded = load_config(write(tmp_path, GOOD, "good.toml"), registry)
    assert [i.name for i in loaded.sensors] == ["depth"]
    behaviour = loaded.behaviours[0]
    assert behaviour.info.distribution == "rovapp-fixture-plugins"
    assert behaviour.config.gains.ge == 3.0  # type: ignore[attr-defined]
    effective = loaded.effective()
    assert effective["behaviours"]["depth"]["gains"] == {"ge": 3.0, "gde": 0.5}
    assert effective["app"]["shutdown"]["output_s"] == 0.5  # defaults filled in


def test_disabled_plugin_tables_are_not_built(tmp_path: Path, registry: PluginRegistry) -> None:
    text = GOOD + '\n[sensors.spare]\nplugin = "nonexistent"\nenabled = false\n'
    assert len(load_config(write(tmp_path, text), registry).sensors) == 1


BAD = [
    # (id, change to GOOD or whole text, expected fragments of the message)
    ("unknown-top-key", GOOD + "\nspeed = 3\n", ["speed = 3", "unknown key", "allowed keys"]),
    (
        "unknown-section-key",
        GOOD.replace('log_level = "info"', 'log_level = "info"\nlog_lvl = "x"'),
        ["app.log_lvl = 'x'", "unknown key", "log_level"],
    ),
    (
        "wrong-type",
        GOOD.replace("control_rate_hz = 20", 'control_rate_hz = "fast"'),
        ["app.control_rate_hz = 'fast'", "valid number"],
    ),
    (
        "out-of-range-low",
        GOOD.replace("control_rate_hz = 20", "control_rate_hz = 0"),
        ["app.control_rate_hz = 0", "allowed: greater than or equal to 1"],
    ),
    (
        "out-of-range-high",
        GOOD.replace("control_rate_hz = 20", "control_rate_hz = 5000"),
        ["app.control_rate_hz = 5000", "less than or equal to 200"],
    ),
    (
        "trigger-not-a-list",
        GOOD.replace("control_rate_hz = 20", 'control_rate_hz = 20\ncontrol_trigger = "sensors.*"'),
        ["app.control_trigger = 'sensors.*'", "valid list"],
    ),
    (
        "trigger-empty-name",
        GOOD.replace("control_rate_hz = 20", 'control_rate_hz = 20\ncontrol_trigger = [""]'),
        ["app.control_trigger.0 = ''", "at least 1 character"],
    ),
    (
        "telemetry-unknown-message",
        GOOD.replace(
            'connection = "udpin:127.0.0.1:14550"',
            'connection = "udpin:127.0.0.1:14550"\ntelemetry = ["ATTITUDE", "VFR_HUDD"]',
        ),
        ["vehicle.telemetry = ['ATTITUDE', 'VFR_HUDD']", "'VFR_HUDD' is not a MAVLink message"],
    ),
    (
        "stream-unknown-message",
        GOOD.replace(
            'connection = "udpin:127.0.0.1:14550"',
            'connection = "udpin:127.0.0.1:14550"\n[vehicle.streams]\nATTITUDEE = 10.0',
        ),
        ["vehicle.streams = {'ATTITUDEE': 10.0}", "'ATTITUDEE' is not a MAVLink message"],
    ),
    (
        "stream-rate-out-of-range",
        GOOD.replace(
            'connection = "udpin:127.0.0.1:14550"',
            'connection = "udpin:127.0.0.1:14550"\n[vehicle.streams]\nATTITUDE = 500.0',
        ),
        ["vehicle.streams = {'ATTITUDE': 500.0}", "ATTITUDE = 500.0: need 0 < Hz <= 200"],
    ),
    (
        "bad-literal",
        GOOD.replace('log_level = "info"', 'log_level = "loud"'),
        ["app.log_level = 'loud'", "'debug', 'info', 'warning' or 'error'"],
    ),
    (
        "bad-pattern",
        GOOD.replace("udpin:127.0.0.1:14550", "carrier-pigeon"),
        ["vehicle.connection = 'carrier-pigeon'", "must match"],
    ),
    (
        "plugin-nested-range",
        GOOD.replace("ge = 3.0", "ge = -1.0"),
        ["behaviours.depth.gains.ge = -1.0", "greater than 0"],
    ),
    (
        "plugin-unknown-key",
        GOOD.replace("target_m = 2.0", "target_m = 2.0\ntarget_depth = 1"),
        ["behaviours.depth.target_depth = 1", "unknown key", "allowed keys: target_m, gains, mode"],
    ),
    (
        "plugin-wrong-type",
        GOOD.replace("rate_hz = 5", "rate_hz = [5]"),
        ["sensors.depth.rate_hz = [5]", "valid number"],
    ),
    (
        "plugin-pattern",
        GOOD.replace("target_m = 2.0", 'target_m = 2.0\nmode = "bang-bang"'),
        ["behaviours.depth.mode = 'bang-bang'", "must match ^(pd|pid)$"],
    ),
    (
        "unknown-plugin",
        GOOD.replace('plugin = "fixture_depth_sensor"', 'plugin = "sonar9000"'),
        ["sensors.depth.plugin = 'sonar9000'", "no sensor plugin", "fixture_depth_sensor"],
    ),
    (
        "wrong-version",
        GOOD.replace("version = 1", "version = 7"),
        ["version = 7", "allowed: 1"],
    ),
    ("invalid-toml", "[app\nlog_level = 1", ["invalid TOML", "line 1"]),
    ("not-utf8", None, ["not UTF-8"]),
    (
        "plugin-table-not-a-table",
        GOOD + "\n[sensors]\nextra = 3\n",
        ["sensors.extra = 3", "must be a table"],
    ),
    (
        "section-wrong-type",
        'version = 1\napp = "fast"\n',
        ["app = 'fast'", "must be a table"],
    ),
]


@pytest.mark.parametrize(("case", "text", "fragments"), BAD, ids=[b[0] for b in BAD])
def test_bad_config_message(
    tmp_path: Path, registry: PluginRegistry, case: str, text: str | None, fragments: list[str]
) -> None:
    path = tmp_path / "bad.toml"
    if text is None:
        path.write_bytes(b"version = 1\n# \xff\xfe broken\n")
    else:
        path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path, registry)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    for fragment in fragments:
        assert fragment in message, f"{case}: {fragment!r} not in {message!r}"


def test_missing_file(tmp_path: Path, registry: PluginRegistry) -> None:
    with pytest.raises(ConfigError, match=r"nope\.toml: file not found"):
        load_config(tmp_path / "nope.toml", registry)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (GOOD.replace("ge = 3.0", "ge = 0"), "behaviours.depth.gains.ge = 0"),
        ("version = 1\n[app]\nshutdown = { output_s = -1 }\n", "app.shutdown.output_s = -1"),
    ],
)
def test_cli_config_check_exits_2_without_traceback(
    tmp_path: Path, text: str, fragment: str
) -> None:
    path = write(tmp_path, text)
    env_path = f"{PLUGIN_DIST}"
    proc = subprocess.run(
        [sys.executable, "-m", "rovapp", "config", "check", str(path)],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    assert fragment in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_cli_config_check_ok_and_show(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD, "good.toml")
    env = {"PYTHONPATH": str(PLUGIN_DIST), "PATH": "/usr/bin:/bin"}
    ok = subprocess.run(
        [sys.executable, "-m", "rovapp", "config", "check", str(path)],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert ok.returncode == 0, ok.stderr
    assert "ok (1 sensors, 1 behaviours)" in ok.stdout
    show = subprocess.run(
        [sys.executable, "-m", "rovapp", "config", "show", str(path)],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert show.returncode == 0, show.stderr
    import tomllib

    shown = tomllib.loads(show.stdout)  # the printed effective config is itself valid TOML
    assert shown["behaviours"]["depth"]["gains"]["gde"] == 0.5
    assert shown["app"]["control_rate_hz"] == 20.0
    again = write(tmp_path, show.stdout, "shown.toml")
    recheck = subprocess.run(
        [sys.executable, "-m", "rovapp", "config", "check", str(again)],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert recheck.returncode == 0, recheck.stderr
