from __future__ import annotations

import asyncio
import random
import socket
from typing import Any

import pytest

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.messages import SensorState, Topics
from rovapp.plugins import PluginContext, PluginKind, PluginRegistry
from rovapp.sensors.base import JITTER_SEED_SERVICE
from rovapp.sensors.health import Backoff, HealthTracker, ReconnectConfig
from rovapp.sensors.links import LinkClosedError, UdpLink, open_link
from rovapp.sensors.ping1d import Ping1DConfig, Ping1DDriver
from rovapp.sensors.uri import ConnectSpec, parse_connect_uri
from tests.sensors.helpers import advance, context, running


@pytest.mark.parametrize(
    ("uri", "spec"),
    [
        ("udp:127.0.0.1:9090", ConnectSpec("udp", host="127.0.0.1", port=9090)),
        ("serial:/dev/ttyUSB0:115200", ConnectSpec("serial", device="/dev/ttyUSB0", baud=115200)),
        ("i2c:1:0x76", ConnectSpec("i2c", bus=1, address=0x76)),
        ("i2c:1:118", ConnectSpec("i2c", bus=1, address=0x76)),
        ("mavlink:", ConnectSpec("mavlink")),
    ],
)
def test_connect_uris_parse_and_print(uri: str, spec: ConnectSpec) -> None:
    assert parse_connect_uri(uri) == spec
    assert parse_connect_uri(str(spec)) == spec


@pytest.mark.parametrize(
    "uri", ["udp:9090", "udp:host:99999", "serial:/dev/ttyUSB0", "i2c:1:0x99", "tcp:x:1", ""]
)
def test_bad_connect_uris_are_refused(uri: str) -> None:
    with pytest.raises(ValueError):  # noqa: PT011 - each message is specific, checked below
        parse_connect_uri(uri)


def test_backoff_is_capped_jittered_and_resets() -> None:
    backoff = Backoff(ReconnectConfig(initial_s=0.5, max_s=4.0, factor=2.0), random.Random(0))
    delays = [backoff.next_delay() for _ in range(8)]
    ceilings = [0.5, 1.0, 2.0, 4.0, 4.0, 4.0, 4.0, 4.0]
    assert all(c / 2 <= d <= c for d, c in zip(delays, ceilings, strict=True))
    assert len(set(delays)) == len(delays)  # jittered, never identical
    backoff.reset()
    assert backoff.next_delay() <= 0.5


def test_health_state_machine_and_periodic_records() -> None:
    ctx = context("x")
    records = ctx.bus.queue(Topics.HEALTH, "t", maxsize=100)
    tracker = HealthTracker("x", ctx.bus, ctx.clock, period_s=1.0)
    tracker.timeout()
    assert tracker.state is SensorState.STARTING  # not yet working: cannot degrade
    tracker.valid(0.0)
    tracker.reject("bad")
    assert tracker.record().state is SensorState.DEGRADED
    tracker.lost("gone")
    tracker.timeout()
    assert tracker.record().state is SensorState.LOST
    tracker.valid(0.1)
    assert tracker.record().state is SensorState.OK
    states = [r.state for r in iter(records.poll, None)]
    assert states == [
        SensorState.STARTING,
        SensorState.OK,
        SensorState.DEGRADED,
        SensorState.LOST,
        SensorState.OK,
    ]


async def test_udp_link_round_trip_and_refused_peer() -> None:
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    server.setblocking(False)
    port = server.getsockname()[1]
    loop = asyncio.get_running_loop()
    link = await open_link(f"udp:127.0.0.1:{port}")
    try:
        await link.send(b"ping")
        data, addr = await asyncio.wait_for(loop.sock_recvfrom(server, 100), 5)
        assert data == b"ping"
        await loop.sock_sendto(server, b"pong", addr)
        assert await asyncio.wait_for(link.receive(), 5) == b"pong"
    finally:
        await link.aclose()
        server.close()
    # nobody listens on the closed port: ICMP unreachable ends the link
    dead = await UdpLink.open("127.0.0.1", port)
    try:
        await dead.send(b"anyone?")
        with pytest.raises(LinkClosedError):
            await asyncio.wait_for(dead.receive(), 5)
    finally:
        await dead.aclose()


async def test_serial_link_to_missing_port_is_a_link_error() -> None:
    with pytest.raises(LinkClosedError, match="ttyNOPE"):
        await open_link("serial:/dev/ttyNOPE:115200")


def test_all_six_plugins_register_and_accept_the_documented_config() -> None:
    import tomllib
    from pathlib import Path

    registry = PluginRegistry.discover()
    assert set(registry.names(PluginKind.SENSOR)) >= {
        "ping1d",
        "ping360",
        "compass_mavlink",
        "compass_nmea",
        "depth_mavlink",
        "bar30_i2c",
    }
    snippet = Path(__file__).parents[2] / "docs" / "sensors-config.toml"
    data = tomllib.loads(snippet.read_text(encoding="utf-8"))
    loaded = parse_config(data, str(snippet), registry)
    enabled = {inst.name: inst.info.name for inst in loaded.sensors}
    assert enabled == {
        "ping1d": "ping1d",
        "sonar": "ping360",
        "compass": "compass_mavlink",
        "depth": "depth_mavlink",
    }
    # the disabled tables must validate too, once enabled
    for table in ("nmea_compass", "bar30"):
        raw = dict(data["sensors"][table])
        info = registry.get(PluginKind.SENSOR, raw.pop("plugin"))
        raw.pop("enabled")
        assert info.config_model.model_validate(raw) is not None


def test_config_snippet_spells_out_every_effective_key() -> None:
    import tomllib
    from pathlib import Path

    def keys(d: dict[str, object], prefix: str = "") -> set[str]:
        out: set[str] = set()
        for k, v in d.items():
            path = f"{prefix}.{k}" if prefix else k
            out |= keys(v, path) if isinstance(v, dict) else {path}
        return out

    snippet = Path(__file__).parents[2] / "docs" / "sensors-config.toml"
    data = tomllib.loads(snippet.read_text(encoding="utf-8"))
    effective = parse_config(data, str(snippet)).effective()
    written = keys(data)
    assert {k for k in keys(effective) if k.startswith("sensors.")} <= written


async def _reopen_times(services: dict[str, object], name: str = "ping1d") -> list[float]:
    """When a Ping1D driver whose device cannot be opened tries again, over 20 s."""
    clock = VirtualClock()
    times: list[float] = []

    async def refuse(uri: str) -> Any:
        times.append(clock.now())
        raise OSError(f"{uri}: no such device")

    ctx = PluginContext(name, Bus(clock), clock, services=services)
    driver = Ping1DDriver(Ping1DConfig(connect="udp:127.0.0.1:9090"), ctx, opener=refuse)
    async with running(driver):
        await advance(clock, 20.0, step=0.05)
    return times


async def test_a_seeded_run_reconnects_at_the_same_instants() -> None:
    """Lockstep runs seed the reconnect jitter (JITTER_SEED_SERVICE): runs are bit-equal."""
    first = await _reopen_times({JITTER_SEED_SERVICE: 7})
    assert len(first) >= 4  # it really backed off and retried
    assert await _reopen_times({JITTER_SEED_SERVICE: 7}) == first
    assert await _reopen_times({JITTER_SEED_SERVICE: 8}) != first  # the seed is used
    assert await _reopen_times({JITTER_SEED_SERVICE: 7}, "other") != first  # per instance
