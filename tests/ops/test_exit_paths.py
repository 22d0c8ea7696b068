"""Every expected way ``rovapp run`` ends: one last line naming the cause and the exit status.

Before the app runs (config, start policy, plugins) and when a component cannot even open
(``rovapp.cli.main`` in-process, nothing to talk to): the line is on standard error, as JSON
here (not a terminal), one object. Once the app runs against the simulator (lockstep, the parts
``rovapp run`` builds): the last ``app`` event. Expected failures are ``failed`` with ``error``,
``kind`` and ``exit_code`` and never a traceback; ``crashed``, with one, is for bugs only.
"""

from __future__ import annotations

import asyncio
import json
import socket
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import structlog

from rovapp import cli
from rovapp.app import App, AppParts, StartupTimeoutError
from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.fault_scenarios import run_scenario, scenario
from rovapp.demo.lockstep import run_lockstep
from rovapp.ops.runtime import build_ops, run_with_ops
from rovapp.plugins import PluginRegistry
from rovapp.testing import FakeOutput

ROOT = Path(__file__).resolve().parents[2]

#: Nothing answers on this port; start-up times out quickly (wall clock, by design).
MINIMAL = """version = 1
[app]
ready_timeout_s = 0.2
not_ready = "exit"
[vehicle]
connection = "{connection}"
[ops.status]
enabled = false
[ops.console]
enabled = false
"""


@pytest.fixture
def free_udp() -> Iterator[socket.socket]:
    """A UDP socket bound to a free loopback port (held, so the port is in use)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock
    sock.close()


def _config(tmp_path: Path, connection: str, extra: str = "") -> Path:
    path = tmp_path / "config.toml"
    path.write_text(MINIMAL.format(connection=connection) + extra, encoding="utf-8")
    return path


def _run(
    path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> tuple[int, list[dict[str, Any]], str]:
    monkeypatch.delenv("INVOCATION_ID", raising=False)
    monkeypatch.delenv("ROVAPP_LOG_LEVEL", raising=False)
    code = cli.main(["run", "--config", str(path)])
    err = capsys.readouterr().err
    return code, [json.loads(line) for line in err.splitlines()], err


def _one_failed_line(events: list[dict[str, Any]], err: str, kind: str, code: int) -> str:
    """The last line is the run's one ``failed`` line; no traceback anywhere."""
    last = events[-1]
    assert last["event"] == "failed" and last["level"] == "error"
    assert last["kind"] == kind and last["exit_code"] == code
    assert [e["event"] for e in events].count("failed") == 1
    assert "Traceback" not in err and "exception" not in last
    return str(last["error"])


def test_a_missing_config_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    code, events, err = _run(tmp_path / "nope.toml", capsys, monkeypatch)
    assert code == 2 and len(events) == 1
    error = _one_failed_line(events, err, "ConfigError", 2)
    assert error == f"{tmp_path / 'nope.toml'}: file not found"


def test_a_bad_config_value(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _config(tmp_path, "udpin:127.0.0.1:1", "[mission]\ncircuits_per_depth = -1\n")
    code, events, err = _run(path, capsys, monkeypatch)
    assert code == 2 and len(events) == 1
    assert "mission.circuits_per_depth" in _one_failed_line(events, err, "ConfigError", 2)


def test_immediate_start_under_systemd_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _config(tmp_path, "udpin:127.0.0.1:1")
    path.write_text(path.read_text().replace("[app]\n", '[app]\nstart = "immediate"\n'))
    monkeypatch.setenv("INVOCATION_ID", "0123")
    code = cli.main(["run", "--config", str(path)])
    err = capsys.readouterr().err
    events = [json.loads(line) for line in err.splitlines()]
    assert code == 2 and len(events) == 1
    assert "refused under systemd" in _one_failed_line(events, err, "ConfigError", 2)


def test_a_port_in_use(
    tmp_path: Path,
    free_udp: socket.socket,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    port = free_udp.getsockname()[1]
    code, events, err = _run(_config(tmp_path, f"udpin:127.0.0.1:{port}"), capsys, monkeypatch)
    assert code == 1
    error = _one_failed_line(events, err, "LinkOpenError", 1)
    assert error == f"[vehicle] connection 'udpin:127.0.0.1:{port}': cannot open: " + (
        "Address already in use"
    )


def test_a_serial_device_that_is_not_there(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    device = tmp_path / "ttyACM9"
    path = _config(tmp_path, f"serial:{device}:115200")
    code, events, err = _run(path, capsys, monkeypatch)
    assert code == 1
    error = _one_failed_line(events, err, "LinkOpenError", 1)
    assert "cannot open" in error and str(device) in error and "No such file" in error


def test_a_missing_model_file_fails_before_anything_opens(
    tmp_path: Path,
    free_udp: socket.socket,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The port is in use: had the link been opened first, this would be a LinkOpenError.
    port = free_udp.getsockname()[1]
    model = tmp_path / "contour.json"
    extra = f'[behaviours.contour]\nplugin = "contour"\nmodel = "{model}"\n'
    code, events, err = _run(
        _config(tmp_path, f"udpin:127.0.0.1:{port}", extra), capsys, monkeypatch
    )
    assert code == 2
    error = _one_failed_line(events, err, "PluginError", 2)
    assert f"cannot load model {model}" in error and "No such file" in error


def test_a_bad_signing_key_file(
    tmp_path: Path,
    free_udp: socket.socket,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    key = tmp_path / "vehicle.key"
    key.write_text("", encoding="utf-8")  # empty (anything else is hashed as a passphrase)
    key.chmod(0o600)
    port = free_udp.getsockname()[1]
    extra = f'signing_key_file = "{key}"\n'
    path = _config(tmp_path, f"udpin:127.0.0.1:{port}")
    path.write_text(path.read_text().replace("[vehicle]\n", "[vehicle]\n" + extra))
    code, events, err = _run(path, capsys, monkeypatch)
    assert code == 1
    error = _one_failed_line(events, err, "SigningKeyError", 1)
    assert str(key) in error and "empty" in error


def test_a_start_up_timeout_names_what_was_not_ready(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # free once closed: nobody sends to it
    code, events, err = _run(_config(tmp_path, f"udpin:127.0.0.1:{port}"), capsys, monkeypatch)
    assert code == 1
    error = _one_failed_line(events, err, "StartupTimeoutError", 1)
    waiting = "vehicle.link: not ready, no health report"
    assert error == f"start-up timed out after 0.2 s; not ready: {waiting}"
    assert events[-1]["not_ready"] == [waiting]


# -- once the app runs: against the simulator, in lockstep ---------------------------------------


@pytest.fixture(scope="module")
def shipped() -> dict[str, Any]:
    return tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))


def _exit_line(logs: list[dict[str, Any]]) -> dict[str, Any]:
    """The app's last event; nothing of the app's is logged after it."""
    app = [e for e in logs if e.get("component") == "app"]
    assert [e["event"] for e in app].count(app[-1]["event"]) == 1
    assert not [e for e in logs if e["event"] == "crashed"]
    return app[-1]


async def test_a_stop_request_sigterm(shipped: dict[str, Any]) -> None:
    loaded = parse_config(shipped, "config.toml")
    stop = asyncio.Event()

    def on_step(now: float, runner: Any, app: App) -> None:
        if app.ready.is_set() and now > 3.0:
            stop.set()  # what the SIGTERM handler does

    with structlog.testing.capture_logs() as logs:
        result = await run_lockstep(loaded, max_sim_s=30.0, step_s=0.1, on_step=on_step, stop=stop)
    assert result.exit_status == 0
    last = _exit_line(logs)
    assert last == {
        "component": "app",
        "event": "stopped",
        "log_level": "info",
        "reason": "stop requested",
        "exit_code": 0,
    }


async def test_link_lost(shipped: dict[str, Any]) -> None:
    with structlog.testing.capture_logs() as logs:
        await run_scenario(scenario("mavlink_link_down_10s"), shipped)
    last = _exit_line(logs)
    assert last["event"] == "failed" and last["kind"] == "VehicleLinkLostError"
    assert last["exit_code"] == 1 and "heartbeat" in last["error"].lower()


async def test_a_failsafe_that_ends_the_mission(shipped: dict[str, Any]) -> None:
    with structlog.testing.capture_logs() as logs:
        await run_scenario(scenario("leak"), shipped)
    last = _exit_line(logs)
    assert last["event"] == "stopped" and last["exit_code"] == 0
    assert last["reason"].startswith("control.loop finished: failsafe leak")


async def test_rc_override_time_refused(shipped: dict[str, Any]) -> None:
    overrides = {
        "sim.endpoints.autopilot.rc_override_time": 3.0,
        "vehicle.rc_override_time_check": "refuse",
    }
    loaded = parse_config(variants.apply(shipped, overrides), "config.toml")
    with structlog.testing.capture_logs() as logs:
        result = await run_lockstep(loaded, max_sim_s=8.0, step_s=0.05)
    assert result.exit_status == 1
    last = _exit_line(logs)
    assert last["event"] == "failed" and last["kind"] == "ParamCheckError"
    assert last["exit_code"] == 1 and "RC_OVERRIDE_TIME" in last["error"]


async def test_a_bug_is_the_one_crashed_line_with_its_traceback() -> None:
    clock = VirtualClock()
    bus = Bus(clock)

    class Buggy:
        name = "buggy"

        async def run(self, ready: asyncio.Event) -> None:
            ready.set()
            await clock.sleep(0.5)
            raise ZeroDivisionError("division by zero")

    config = parse_config({"version": 1}, "t.toml", registry=PluginRegistry())
    app = App(config, AppParts(output=FakeOutput(bus, clock), control=[Buggy()]), bus, clock)
    with structlog.testing.capture_logs() as logs:
        task = asyncio.ensure_future(app.run(asyncio.Event()))
        while not task.done():
            await clock.advance(0.1)
    assert task.result() == 1
    last = logs[-1]
    assert last["event"] == "crashed" and last["exit_code"] == 1
    assert isinstance(last["exc_info"], ZeroDivisionError)


async def test_an_ops_service_never_ready_is_one_failed_line_and_the_app_never_starts() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    started: list[str] = []

    class Hung:
        """An ops service that never gets ready (a console stuck binding, say)."""

        name = "ops.hung"

        async def run(self, ready: asyncio.Event) -> None:
            await asyncio.Event().wait()

    class Control:
        name = "control"

        async def run(self, ready: asyncio.Event) -> None:
            started.append(self.name)
            ready.set()

    data = {"version": 1, "app": {"ready_timeout_s": 0.2}, "ops": {"console": {"enabled": False}}}
    config = parse_config(data, "t.toml", registry=PluginRegistry())
    ops = build_ops(config.root.ops, bus, clock, environ={})
    ops.services.append(Hung())
    app = App(config, AppParts(output=FakeOutput(bus, clock), control=[Control()]), bus, clock)
    with pytest.raises(StartupTimeoutError) as info:
        await run_with_ops(app, asyncio.Event(), ops)
    assert str(info.value) == "ops start-up timed out after 0.2 s; not ready: ops.hung"
    assert info.value.not_ready == ["ops.hung"] and info.value.exit_code == 1
    assert started == []  # nothing of the vehicle ran
