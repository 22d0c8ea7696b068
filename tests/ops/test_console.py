"""The operator HTTP console: auth, commands, status, live events, BlueOS/Cockpit metadata, config.

A real server bound on 127.0.0.1 port 0 and an aiohttp client; the lifecycle behind it is the
shipped :class:`~rovapp.ops.fakes.RecordingCommandService`. Every wait is on an event or a
stream, bounded by a generous guard timeout, never a sleep.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import subprocess
import sys
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import aiohttp
import pytest
import structlog

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.errors import ConfigError
from rovapp.messages import SonarScan, Topics
from rovapp.ops.config import ConsoleConfig, is_loopback_host
from rovapp.ops.console import ConsoleServer, ConsoleTokenError
from rovapp.ops.console.auth import check_command
from rovapp.ops.console.integrations import TOKEN_PLACEHOLDER
from rovapp.ops.fakes import RecordingCommandService
from rovapp.ops.status import status_snapshot

TOKEN = "0123456789abcdef0123456789abcdef"
GUARD_S = 20.0  # a wall-clock guard on real sockets, not a timing assertion


@dataclass
class Console:
    server: ConsoleServer
    commands: RecordingCommandService
    bus: Bus
    clock: VirtualClock
    url: str
    http: aiohttp.ClientSession
    task: asyncio.Task[None]


def write_token(tmp_path: Path, text: str = TOKEN, mode: int = 0o600) -> Path:
    path = tmp_path / "console.token"
    path.write_text(text + "\n", encoding="ascii")
    path.chmod(mode)
    return path


@asynccontextmanager
async def running(config: ConsoleConfig, max_streams: int = 8) -> AsyncIterator[Console]:
    clock = VirtualClock(100.0)
    bus = Bus(clock)
    commands = RecordingCommandService(bus, clock)
    server = ConsoleServer(
        config, commands, lambda: status_snapshot(bus, clock, {}), bus, clock, log=None
    )
    server.max_streams = max_streams
    ready = asyncio.Event()
    task = asyncio.create_task(server.run(ready), name="test.console")
    try:
        async with asyncio.timeout(GUARD_S):
            await ready.wait()
        assert server.port
        async with aiohttp.ClientSession() as http:
            url = f"http://127.0.0.1:{server.port}"
            yield Console(server, commands, bus, clock, url, http, task)
    finally:
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            async with asyncio.timeout(GUARD_S):
                await task


def loopback() -> ConsoleConfig:
    return ConsoleConfig(port=0)


def with_token(tmp_path: Path) -> ConsoleConfig:
    return ConsoleConfig(port=0, token_file=str(write_token(tmp_path)))


async def post(c: Console, command: str, **headers: str) -> tuple[int, dict[str, Any]]:
    async with c.http.post(f"{c.url}/api/mission/{command}", headers=headers) as response:
        return response.status, await response.json()


# -- authorisation ------------------------------------------------------------------------------
async def test_missing_or_wrong_token_is_401_logged_and_never_submitted(tmp_path: Path) -> None:
    with structlog.testing.capture_logs() as logs:
        async with running(with_token(tmp_path)) as c:
            missing = await post(c, "start")
            wrong = await post(c, "start", Authorization="Bearer " + "f" * 32)
            not_bearer = await post(c, "start", Authorization="Basic " + TOKEN)
            unknown_unauthorised = await post(c, "warp")
    for status, body in (missing, wrong, not_bearer, unknown_unauthorised):
        assert status == 401
        assert body["auth"] == "token" and body["error"]
    assert missing[1]["error"] == "missing bearer token"
    assert wrong[1]["error"] == "wrong bearer token"
    assert c.commands.calls == []  # no effect at all
    refused = [e for e in logs if e["event"] == "console_command_refused"]
    assert len(refused) == 4
    assert all(e["log_level"] == "warning" and e["remote"] == "127.0.0.1" for e in refused)
    assert TOKEN not in json.dumps(logs)  # neither the right nor a given token is logged


async def test_right_token_accepted_200_then_refused_409_and_unknown_404(tmp_path: Path) -> None:
    auth = {"Authorization": f"Bearer {TOKEN}"}
    async with running(with_token(tmp_path)) as c:
        started = await post(c, "start", **auth)
        again = await post(c, "start", **auth)
        unknown = await post(c, "warp", **auth)
        paused = await post(c, "pause", **auth)
    assert started[0] == 200
    assert started[1]["accepted"] is True and started[1]["state"] == "running"
    assert started[1]["command"] == "start" and started[1]["who"] == "http 127.0.0.1"
    assert again[0] == 409
    assert again[1]["accepted"] is False and again[1]["reasons"]
    assert unknown[0] == 404 and "warp" in unknown[1]["error"]
    assert paused == (200, {**paused[1], "accepted": True, "state": "paused"})
    # The unknown name never reached the service; the others did, with who asked.
    assert c.commands.calls == [
        ("start", "http 127.0.0.1"),
        ("start", "http 127.0.0.1"),
        ("pause", "http 127.0.0.1"),
    ]


async def test_loopback_mode_takes_local_commands_but_not_cross_origin_or_rebound() -> None:
    async with running(loopback()) as c:
        own_page = await post(c, "start", Origin=c.url)
        other_site = await post(c, "stop", Origin="http://evil.example")
        sandboxed = await post(c, "stop", Origin="null")
        rebound = await post(c, "stop", Host=f"evil.example:{c.server.port}")
        plain = await post(c, "pause")  # curl on the vehicle: no Origin at all
    assert own_page[0] == 200 and own_page[1]["state"] == "running"
    for status, body in (other_site, sandboxed, rebound):
        assert status == 403 and body["auth"] == "loopback"
    assert plain[0] == 200 and plain[1]["state"] == "paused"
    assert [call for call, _ in c.commands.calls] == ["start", "pause"]


def test_check_command_rules() -> None:
    assert check_command(None, None, "127.0.0.1", "127.0.0.1:8089", None).allowed
    assert check_command(None, None, "::1", "[::1]:8089", "http://[::1]:8089").allowed
    assert check_command(None, None, "127.0.0.1", "localhost:8089", "http://LOCALHOST:8089").allowed
    assert check_command(None, None, "192.168.2.1", "127.0.0.1:8089", None).status == 403
    assert check_command(None, None, "127.0.0.1", "rov.local:8089", None).status == 403
    assert check_command(TOKEN, f"bearer {TOKEN}", "192.168.2.1", "rov:8089", "http://x").allowed
    assert check_command(TOKEN, None, "127.0.0.1", "127.0.0.1:8089", None).status == 401
    assert check_command(TOKEN, "Bearer ", "127.0.0.1", "127.0.0.1:8089", None).status == 401


async def test_preflight_only_with_a_token(tmp_path: Path) -> None:
    headers = {
        "Origin": "http://blueos.local",
        "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "authorization",
    }
    async with (
        running(with_token(tmp_path)) as c,
        c.http.options(f"{c.url}/api/mission/start", headers=headers) as response,
    ):
        assert response.status == 204
        assert "Authorization" in response.headers["Access-Control-Allow-Headers"]
        assert response.headers["Access-Control-Allow-Methods"] == "POST"
    async with (
        running(loopback()) as c,
        c.http.options(f"{c.url}/api/mission/start", headers=headers) as response,
    ):
        assert response.status == 403
        assert "Access-Control-Allow-Origin" not in response.headers
    assert c.commands.calls == []


# -- token file ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "mode", "fragment"),
    [
        (TOKEN, 0o640, "has mode 0640: group or others may read it"),
        (TOKEN, 0o604, "chmod 600"),
        ("short", 0o600, "at least 16 characters"),
        ("two words but long enough", 0o600, "one word"),
    ],
)
async def test_unusable_token_file_fails_run_before_binding(
    tmp_path: Path, text: str, mode: int, fragment: str
) -> None:
    path = write_token(tmp_path, text, mode)
    clock = VirtualClock()
    bus = Bus(clock)
    server = ConsoleServer(
        ConsoleConfig(port=0, token_file=str(path)),
        RecordingCommandService(bus, clock),
        dict,
        bus,
        clock,
    )
    ready = asyncio.Event()
    with pytest.raises(ConsoleTokenError, match="token_file") as info:
        await server.run(ready)
    assert fragment in str(info.value) and str(path) in str(info.value)
    assert not ready.is_set() and server.port is None


async def test_missing_token_file(tmp_path: Path) -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    config = ConsoleConfig(port=0, token_file=str(tmp_path / "absent.token"))
    server = ConsoleServer(config, RecordingCommandService(bus, clock), dict, bus, clock)
    with pytest.raises(ConsoleTokenError, match="not found"):
        await server.run(asyncio.Event())


# -- status, page ------------------------------------------------------------------------------
async def test_status_has_snapshot_lifecycle_and_sonar() -> None:
    async with running(loopback()) as c:
        async with c.http.get(f"{c.url}/api/status") as response:
            assert response.status == 200
            assert response.headers["Cache-Control"] == "no-store"
            first = await response.json()
        scan = SonarScan(c.clock.now(), (180.0, 172.0, 164.0), (1.5, math.nan, 2.25), (1, 0, 1))
        c.bus.publish(Topics.SONAR, scan)
        async with c.http.get(f"{c.url}/api/status") as response:
            second = await response.json()
    assert first["version"] == 1 and "sensors" in first and "behaviours" in first
    assert first["lifecycle"] == {
        "state": "idle",
        "since": 100.0,
        "reason": "start-up",
        "engaged": False,
        "allowed": ["start", "stop"],
        "last_command": "",
    }
    assert first["sonar"] is None and first["console"] == {"auth": "loopback"}
    assert second["sonar"] == {
        "angles_deg": [180.0, 172.0, 164.0],
        "ranges_m": [1.5, None, 2.25],  # no return: null, JSON has no NaN
        "age_s": 0.0,
    }


async def test_page_and_static_files() -> None:
    async with running(loopback()) as c:
        async with c.http.get(f"{c.url}/") as response:
            page = await response.text()
            assert response.content_type == "text/html"
            assert "default-src 'self'" in response.headers["Content-Security-Policy"]
        for name, kind in (("app.js", "text/javascript"), ("style.css", "text/css")):
            async with c.http.get(f"{c.url}/static/{name}") as response:
                assert response.status == 200 and response.content_type == kind
        for bad in ("nope.js", "..%2Fserver.py", "%2E%2E%2F__init__.py"):
            async with c.http.get(f"{c.url}/static/{bad}") as response:
                assert response.status == 404
    for element in ("state", "btn-start", "btn-pause", "btn-resume", "btn-abort", "btn-stop"):
        assert f'id="{element}"' in page
    for element in ("confirm-yes", "confirm-no", "armed", "phase", "sonar", "token-input"):
        assert f'id="{element}"' in page
    assert "http" not in page.replace("http-equiv", "")  # nothing from another host (offline)


# -- live events -------------------------------------------------------------------------------
async def read_event(response: aiohttp.ClientResponse) -> tuple[str, Any]:
    event, data = "", ""
    async for raw in response.content:
        line = raw.decode().rstrip("\n")
        if not line:
            return event, json.loads(data)
        field, _, value = line.partition(": ")
        if field == "event":
            event = value
        elif field == "data":
            data += value
    raise AssertionError("the event stream ended")


async def test_events_deliver_a_snapshot_and_each_command_answer() -> None:
    async with running(loopback()) as c, c.http.get(f"{c.url}/api/events") as stream:
        async with asyncio.timeout(GUARD_S):
            assert stream.headers["Content-Type"] == "text/event-stream"
            kind, first = await read_event(stream)
            assert kind == "status" and first["lifecycle"]["state"] == "idle"
            assert (await post(c, "start"))[0] == 200
            seen: dict[str, Any] = {}
            while (
                "command" not in seen or seen.get("status", first)["lifecycle"]["state"] == "idle"
            ):
                kind, data = await read_event(stream)
                seen[kind] = data
    assert seen["command"] == {
        "stamp": 100.0,
        "command": "start",
        "who": "http 127.0.0.1",
        "accepted": True,
        "state": "running",
        "reasons": [],
    }
    assert seen["status"]["lifecycle"]["allowed"] == ["abort", "pause", "pilot", "stop"]


def test_the_fake_allows_what_the_controller_allows() -> None:
    from rovapp.lifecycle.controller import ALLOWED

    clock = VirtualClock()
    fake = RecordingCommandService(Bus(clock), clock)
    for state, commands in ALLOWED.items():
        fake.set_state(state)
        assert fake.allowed() == sorted(c.value for c in commands), state


async def test_event_streams_are_capped_and_end_on_shutdown() -> None:
    async with running(loopback(), max_streams=1) as c, c.http.get(f"{c.url}/api/events") as stream:
        async with asyncio.timeout(GUARD_S):
            await read_event(stream)
            async with c.http.get(f"{c.url}/api/events") as second:
                assert second.status == 503
            subscribers = c.bus.stats(Topics.COMMANDS).subscribers
            assert [s.name for s in subscribers] == ["ops.console.events.127.0.0.1"]
            # Shut the server down under the open stream: it must not hold the shutdown.
            c.task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await c.task
            with pytest.raises((AssertionError, aiohttp.ClientError)):
                await read_event(stream)  # the stream ended
    assert c.bus.stats(Topics.COMMANDS).subscribers == ()  # its subscriptions are gone
    assert c.bus.stats(Topics.LIFECYCLE).subscribers == ()


# -- BlueOS and Cockpit ----------------------------------------------------------------------
# bluerobotics/BlueOS : core/services/helper/main.py (8e16119e), class ServiceMetadata.
BLUEOS_REQUIRED = {"name", "description", "icon", "company", "version", "webpage", "api"}
BLUEOS_OPTIONAL = {
    "route": str,
    "new_page": bool,
    "extra_query": str,
    "avoid_iframes": bool,
    "sanitized_name": str,
    "works_in_relative_paths": bool,
    "extras": dict,
}
# bluerobotics/cockpit : src/libs/blueos/schemas.ts (aa40c07c), ExtrasJsonSchema and its parts;
# zod drops unknown keys silently, so a misspelt key would be lost without an error there.
COCKPIT_TOP_REQUIRED = {"targetCockpitApiVersion", "targetSystem"}
COCKPIT_TOP = COCKPIT_TOP_REQUIRED | {"widgets", "actions", "joystickSuggestions"}
COCKPIT_WIDGET_REQUIRED = {"name", "iframeUrl"}  # and iconUrl or iframeIcon
COCKPIT_WIDGET = COCKPIT_WIDGET_REQUIRED | {
    "iconUrl",
    "iframeIcon",
    "collapsibleContainerName",
    "version",
    "startCollapsed",
    "useExtensionPathAsBaseUrl",
    "contentZoom",
    "scaleContentWithWidget",
}
COCKPIT_ACTION_REQUIRED = {"id", "name", "type", "config"}
COCKPIT_ACTION = COCKPIT_ACTION_REQUIRED | {"version"}
COCKPIT_ACTION_TYPES = {"http-request", "mavlink-message", "javascript"}  # customActionTypes
COCKPIT_HTTP_CONFIG_REQUIRED = {"name", "url", "method", "headers", "body"}
COCKPIT_HTTP_CONFIG = COCKPIT_HTTP_CONFIG_REQUIRED | {"urlParams"}
COCKPIT_HTTP_METHODS = {"GET", "POST", "PUT", "DELETE", "PATCH"}  # HttpRequestMethod
COCKPIT_GROUP_REQUIRED = {"id", "name", "buttonMappingSuggestions"}
COCKPIT_GROUP = COCKPIT_GROUP_REQUIRED | {"description", "targetVehicleTypes", "version"}
COCKPIT_SUGGESTION_REQUIRED = {
    "id",
    "actionProtocol",
    "actionName",
    "actionId",
    "button",
    "modifierKey",
}
COCKPIT_SUGGESTION = COCKPIT_SUGGESTION_REQUIRED | {"description"}
COCKPIT_MODIFIERS = {"regular", "shift"}  # src/types/joystick.ts CockpitModifierKeyOption
COCKPIT_PROTOCOLS = {  # src/types/joystick.ts JoystickProtocol (kebab-case on the wire)
    "cockpit-modifier-key",
    "mavlink-manual-control",
    "cockpit-action",
    "data-lake-variable",
    "other",
}


def keys_ok(obj: dict[str, Any], required: set[str], known: set[str]) -> None:
    assert required <= obj.keys(), f"missing {required - obj.keys()}"
    assert obj.keys() <= known, f"unknown to the consumer: {obj.keys() - known}"


async def test_register_service_is_blueos_service_metadata(tmp_path: Path) -> None:
    async with (
        running(with_token(tmp_path)) as c,
        c.http.get(f"{c.url}/register_service") as response,
    ):
        assert response.status == 200
        assert response.headers["Access-Control-Allow-Origin"] == "*"
        meta = await response.json()
    keys_ok(meta, BLUEOS_REQUIRED, BLUEOS_REQUIRED | BLUEOS_OPTIONAL.keys())
    assert all(isinstance(meta[k], str) for k in BLUEOS_REQUIRED)
    for key, kind in BLUEOS_OPTIONAL.items():
        assert key not in meta or isinstance(meta[key], kind)
    assert meta["icon"].startswith("mdi-") and meta["api"] == "/api/status"
    assert meta["extras"] == {"cockpit": "/cockpit_extras.json"}
    assert all(isinstance(v, str) for v in meta["extras"].values())  # Dict[str, str]


async def test_cockpit_extras_match_cockpit_schema_and_drive_the_api(tmp_path: Path) -> None:
    async with running(with_token(tmp_path)) as c:
        async with c.http.get(f"{c.url}/cockpit_extras.json") as response:
            assert response.headers["Access-Control-Allow-Origin"] == "*"
            extras = await response.json()
        keys_ok(extras, COCKPIT_TOP_REQUIRED, COCKPIT_TOP)
        assert extras["targetSystem"] == "Cockpit"
        assert extras["targetCockpitApiVersion"] == "1.0.0"
        (widget,) = extras["widgets"]
        keys_ok(widget, COCKPIT_WIDGET_REQUIRED, COCKPIT_WIDGET)
        assert widget["iframeUrl"] == f"{c.url}/" and widget["iconUrl"].startswith(c.url)
        ids = set()
        for action in extras["actions"]:
            keys_ok(action, COCKPIT_ACTION_REQUIRED, COCKPIT_ACTION)
            assert action["type"] in COCKPIT_ACTION_TYPES
            config = action["config"]
            keys_ok(config, COCKPIT_HTTP_CONFIG_REQUIRED, COCKPIT_HTTP_CONFIG)
            assert config["method"] in COCKPIT_HTTP_METHODS and isinstance(config["body"], str)
            assert config["headers"] == {"Authorization": TOKEN_PLACEHOLDER}
            ids.add(action["id"])
        commands = [a["config"]["url"].rsplit("/", 1)[1] for a in extras["actions"]]
        assert commands == ["start", "pause", "resume", "abort"]
        (group,) = extras["joystickSuggestions"]
        keys_ok(group, COCKPIT_GROUP_REQUIRED, COCKPIT_GROUP)
        buttons = set()
        for suggestion in group["buttonMappingSuggestions"]:
            keys_ok(suggestion, COCKPIT_SUGGESTION_REQUIRED, COCKPIT_SUGGESTION)
            assert suggestion["actionProtocol"] in COCKPIT_PROTOCOLS
            assert suggestion["modifierKey"] in COCKPIT_MODIFIERS
            assert suggestion["actionId"] in ids and 0 <= suggestion["button"] <= 17
            buttons.add((suggestion["modifierKey"], suggestion["button"]))
        assert len(buttons) == 4  # one button each
        # What Cockpit does with the START action once the operator put the token in the header.
        start = extras["actions"][0]["config"]
        headers = {
            "Authorization": start["headers"]["Authorization"].replace(
                TOKEN_PLACEHOLDER, f"Bearer {TOKEN}"
            ),
            "Origin": "http://blueos.local",
        }
        async with c.http.request(
            start["method"], start["url"], headers=headers, data=start["body"]
        ) as response:
            assert response.status == 200
            assert response.headers["Access-Control-Allow-Origin"] == "*"
    assert c.commands.calls == [("start", "http 127.0.0.1")]


async def test_cockpit_extras_use_the_host_cockpit_reached_and_no_header_without_token() -> None:
    async with running(loopback()) as c:
        host = f"localhost:{c.server.port}"
        async with c.http.get(f"{c.url}/cockpit_extras.json", headers={"Host": host}) as response:
            extras = await response.json()
        async with c.http.get(
            f"{c.url}/cockpit_extras.json", headers={"Host": "a b<script>"}
        ) as response:
            odd = await response.json()
    assert extras["widgets"][0]["iframeUrl"] == f"http://{host}/"
    assert all(a["config"]["headers"] == {} for a in extras["actions"])
    assert odd["widgets"][0]["iframeUrl"] == f"http://127.0.0.1:{c.server.port}/"


# -- config -------------------------------------------------------------------------------------
def test_console_defaults() -> None:
    config = ConsoleConfig()
    assert (config.enabled, config.host, config.port, config.token_file) == (
        True,
        "127.0.0.1",
        8089,
        "",
    )


@pytest.mark.parametrize("host", ["127.0.0.1", "127.1.2.3", "::1", "localhost", "LOCALHOST"])
def test_loopback_hosts_need_no_token(host: str) -> None:
    assert is_loopback_host(host)
    assert ConsoleConfig(host=host).host == host


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.168.2.2", "rov.local"])
def test_non_loopback_host_without_token_is_a_config_error(host: str) -> None:
    assert not is_loopback_host(host)
    data = {"ops": {"console": {"host": host}}}
    with pytest.raises(ConfigError) as info:
        parse_config(data, "run.toml")
    message = str(info.value)
    assert message.startswith("run.toml: ops.console")  # file, key
    assert f"host = {host!r}" in message and "token_file" in message  # value, rule
    assert "loopback" in message
    ok = parse_config({"ops": {"console": {"host": host, "token_file": "/etc/t"}}}, "run.toml")
    assert ok.root.ops.console.host == host


def test_cli_config_check_exits_2_for_a_world_console_without_token(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('version = 1\n[ops.console]\nhost = "0.0.0.0"\n', encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "rovapp", "config", "check", str(path)],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])},
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    assert f"{path}: ops.console" in proc.stderr
    assert "host = '0.0.0.0'" in proc.stderr and "token_file" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
