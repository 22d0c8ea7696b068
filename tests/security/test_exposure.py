"""Every listening socket binds to loopback by default; no shell is ever built from input."""

from __future__ import annotations

import re
from pathlib import Path

from rovapp.config import RovConfig
from rovapp.ops.status import default_socket_path
from rovapp.vehicle.transports import parse_uri

ROOT = Path(__file__).resolve().parents[2]
LOOPBACK = {"127.0.0.1", "::1", "localhost"}


def test_default_listeners_are_loopback() -> None:
    root = RovConfig()
    assert root.sim.endpoints.bind_address in LOOPBACK
    assert root.ops.live.host in LOOPBACK
    assert parse_uri(root.vehicle.connection).host in LOOPBACK


def test_shipped_config_listeners_are_loopback() -> None:
    import tomllib

    root = RovConfig.model_validate(tomllib.loads((ROOT / "config.toml").read_text("utf-8")))
    assert root.sim.endpoints.bind_address in LOOPBACK
    assert root.ops.live.host in LOOPBACK
    assert parse_uri(root.vehicle.connection).host in LOOPBACK


def test_status_socket_lives_in_a_private_directory() -> None:
    path = default_socket_path("", {"RUNTIME_DIRECTORY": "/run/rovapp"})
    assert path == Path("/run/rovapp/status.sock")
    source = (ROOT / "rovapp" / "ops" / "status.py").read_text("utf-8")
    assert "os.chmod(self.path, 0o600)" in source


def test_no_shell_commands_anywhere() -> None:
    shell = re.compile(
        r"shell\s*=\s*True|os\.system\(|os\.popen\(|create_subprocess_shell|commands\.getoutput"
    )
    offenders = [
        str(p.relative_to(ROOT))
        for p in sorted((ROOT / "rovapp").rglob("*.py"))
        if shell.search(p.read_text("utf-8"))
    ]
    assert offenders == []
