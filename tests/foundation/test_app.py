from __future__ import annotations

import asyncio
import json
import os
import selectors
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rovapp.app import App, AppParts
from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.messages import DepthReading, FusedCommand, Topics
from rovapp.plugins import PluginRegistry
from rovapp.testing import FakeOutput, FakeSensor, Journal
from tests.helpers import PLUGIN_DIST


def _config():  # type: ignore[no-untyped-def]
    return parse_config({"version": 1}, "<test>", PluginRegistry())


def _depth(now: float) -> DepthReading:
    return DepthReading(now, 1.0, 0.0, 20.0, "fake")


class Controller:
    """A control service that publishes a fused command per cycle and journals cancellation."""

    name = "loop"

    def __init__(self, bus: Bus, clock: VirtualClock, journal: Journal) -> None:
        self.bus, self.clock, self.journal = bus, clock, journal

    async def run(self, ready: asyncio.Event) -> None:
        ready.set()
        try:
            while True:
                self.bus.publish(Topics.FUSED, FusedCommand(self.clock.now(), surge=0.5))
                await self.clock.sleep(0.05)
        except asyncio.CancelledError:
            self.journal.note("loop.cancelled")
            raise


async def test_staged_start_and_shutdown_order() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    journal = Journal()
    sensor = FakeSensor("depth", bus, clock, Topics.DEPTH, _depth, 0.1, journal)  # type: ignore[arg-type]
    output = FakeOutput(bus, clock, journal=journal)
    parts = AppParts(sensors=[sensor], output=output, control=[Controller(bus, clock, journal)])
    app = App(_config(), parts, bus, clock)
    stop = asyncio.Event()
    task = asyncio.create_task(app.run(stop), name="test.app")
    await clock.settle()
    assert app.ready.is_set()
    await clock.advance(1.0)
    assert sensor.published == 11
    assert output.sent[-1][1].surge == 0.5  # fresh commands go through
    stop.set()
    assert await task == 0
    # Neutral and disarm come first, before anything else stops.
    order = [e for e in journal.events if not e.endswith("started")]
    assert order == [
        "output.neutral",
        "output.disarmed",
        "loop.cancelled",
        "depth.cancelled",
        "output.cancelled",
    ]
    assert app.exit_reason == "stop requested"


async def test_output_watchdog_goes_neutral_when_commands_stop() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    output = FakeOutput(bus, clock, period=0.05, deadline=0.3)
    task = asyncio.create_task(output.run(asyncio.Event()), name="test.output")
    bus.publish(Topics.FUSED, FusedCommand(clock.now(), yaw=0.4))
    await clock.advance(0.25)
    assert output.sent[-1][1].yaw == 0.4
    await clock.advance(0.1)  # command now 0.35 s old > deadline
    assert output.sent[-1][1] == FusedCommand(output.sent[-1][0])
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task


async def test_crashing_component_still_ends_neutral() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    journal = Journal()
    output = FakeOutput(bus, clock, journal=journal)

    class Crasher:
        name = "crasher"

        async def run(self, ready: asyncio.Event) -> None:
            ready.set()
            await clock.sleep(0.5)
            raise RuntimeError("boom")

    app = App(_config(), AppParts(output=output, control=[Crasher()]), bus, clock)
    task = asyncio.create_task(app.run(asyncio.Event()), name="test.app")
    await clock.advance(1.0)
    assert await task == 1
    assert "output.neutral" in journal.events and output.disarmed


async def test_startup_timeout_when_a_driver_never_gets_ready() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    output = FakeOutput(bus, clock)

    class Silent:
        name = "silent"

        async def run(self, ready: asyncio.Event) -> None:
            await asyncio.Event().wait()

        def health(self):  # type: ignore[no-untyped-def]
            raise NotImplementedError

    app_cfg = {"ready_timeout_s": 0.05, "not_ready": "exit"}
    cfg = parse_config({"version": 1, "app": app_cfg}, "<t>", PluginRegistry())
    app = App(cfg, AppParts(sensors=[Silent()], output=output), bus, clock)  # type: ignore[list-item]
    assert await app.run(asyncio.Event()) == 1
    assert output.disarmed and "timed out" in app.exit_reason


def _read_events(proc: subprocess.Popen[bytes], until: str, limit_s: float) -> list[dict]:  # type: ignore[type-arg]
    """Read JSON log lines from stderr until an event named ``until`` (bounded wait)."""
    assert proc.stderr is not None
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    events: list[dict] = []  # type: ignore[type-arg]
    deadline = time.monotonic() + limit_s
    buf = b""
    while time.monotonic() < deadline:
        if not sel.select(timeout=deadline - time.monotonic()):
            break
        chunk = os.read(proc.stderr.fileno(), 65536)
        if not chunk:
            break
        buf += chunk
        *lines, buf = buf.split(b"\n")
        for line in lines:
            events.append(json.loads(line))
            if events[-1].get("event") == until:
                return events
    raise AssertionError(f"no {until!r} event within {limit_s}s: {events}")


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for sock in socks:
            sock.bind(("127.0.0.1", 0))
        return [sock.getsockname()[1] for sock in socks]
    finally:
        for sock in socks:
            sock.close()


def test_sigterm_gives_clean_staged_shutdown(tmp_path: Path) -> None:
    # The real thing: `rovapp sim` in its own process, `rovapp run` against it over UDP.
    app_port, sim_port, p1, p2 = _free_ports(4)
    (tcp_port,) = _free_ports(1)
    config = tmp_path / "config.toml"
    config.write_text(
        f"""version = 1
[app]
log_level = "debug"
start = "immediate"  # a driving service: armed at start, so the stop must disarm
[vehicle]
connection = "udpin:127.0.0.1:{app_port}"
[sim.endpoints]
mavlink_udp_port = {sim_port}
mavlink_udp_out = ["127.0.0.1:{app_port}"]
mavlink_tcp_port = {tcp_port}
ping1d_port = {p1}
ping360_port = {p2}
[ops.status]
enabled = false
[sensors.depth]
plugin = "fixture_depth_sensor"
rate_hz = 50
""",
        encoding="utf-8",
    )
    env = {**os.environ, "PYTHONPATH": str(PLUGIN_DIST)}
    env.pop("ROVAPP_LOG_LEVEL", None)
    env.pop("NOTIFY_SOCKET", None)
    sim = subprocess.Popen(
        [sys.executable, "-m", "rovapp", "sim", "--config", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "rovapp", "run", "--config", str(config)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=env,
    )
    try:
        started = _read_events(proc, "running", 60.0)
        names = [e["event"] for e in started]
        assert "armed" in names
        assert any(e["event"] == "ready" and e.get("stage") == "drivers" for e in started)
        proc.send_signal(signal.SIGTERM)
        rest = _read_events(proc, "stopped", 30.0)
        assert proc.wait(timeout=30) == 0
        assert proc.stderr is not None
        after = proc.stderr.read()  # the exit line is the last one
    finally:
        for p in (proc, sim):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        for stream in (proc.stderr, sim.stdout):
            assert stream is not None
            stream.close()
    names = [e["event"] for e in rest]
    # Staged: shutdown begins, neutral then disarm happen, and only then the app stops.
    assert names.index("shutdown") < names.index("disarmed") < names.index("stopped")
    assert rest[-1]["reason"] == "stop requested" and rest[-1]["exit_code"] == 0
    assert after == b""
