"""The service entrypoint under a fake NOTIFY_SOCKET: READY, periodic WATCHDOG, stall, STOPPING."""

from __future__ import annotations

import argparse
import asyncio
from pathlib import Path

import pytest
import structlog

from rovapp.app import App, AppParts
from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.commands import status as status_cmd
from rovapp.commands.status import query_status
from rovapp.config import parse_config
from rovapp.messages import (
    ArbiterDebug,
    FusedCommand,
    RangeReading,
    SensorHealth,
    SensorState,
    Topics,
    VehicleStatus,
)
from rovapp.ops.fakes import FakeControlLoop, NotifySocket
from rovapp.ops.notify import Notifier
from rovapp.ops.runtime import build_ops, run_with_ops
from rovapp.plugins import PluginRegistry
from rovapp.testing import FakeOutput, FakeSensor


def _kinds(messages: list[dict[str, str]]) -> list[str]:
    return [
        next(k for k in ("READY", "WATCHDOG", "STOPPING", "STATUS") if k in m) for m in messages
    ]


async def test_ready_then_periodic_watchdog_and_a_stall_stops_it(tmp_path: Path) -> None:
    sock = NotifySocket(tmp_path / "notify.sock")
    clock = VirtualClock()
    bus = Bus(clock)
    env = {
        "NOTIFY_SOCKET": sock.address,
        "WATCHDOG_USEC": "1000000",  # WatchdogSec=1s: pings every 0.5 s of clock time
        "RUNTIME_DIRECTORY": str(tmp_path / "run"),
    }
    # the console (a real TCP server, aiohttp) is tested in test_console.py
    config = parse_config(
        {"ops": {"console": {"enabled": False}}}, "test.toml", registry=PluginRegistry()
    )
    ops = build_ops(config.root.ops, bus, clock, environ=env)
    assert ops.watchdog.interval_s == 0.5
    control = FakeControlLoop(clock, ops.watchdog, period=0.05)
    sensor = FakeSensor(
        "ping", bus, clock, Topics.PING1D, lambda t: RangeReading(t, 1.0, 1.0), period=0.1
    )
    parts = AppParts(sensors=[sensor], output=FakeOutput(bus, clock), control=[control])
    app = App(config, parts, bus, clock)
    stop = asyncio.Event()
    task = asyncio.create_task(run_with_ops(app, stop, ops), name="test.service")

    await clock.advance(0.0)
    assert app.ready.is_set()
    start = sock.receive()
    assert _kinds(start) == ["STATUS", "READY"]
    assert start[0]["STATUS"] == "starting" and start[1]["STATUS"].startswith("running: ")

    await clock.advance(2.0)
    assert _kinds(sock.receive()) == ["WATCHDOG"] * 4  # every 0.5 s while the loop beats

    # rovapp status answers from the bus while running.
    bus.publish(Topics.VEHICLE, VehicleStatus(clock.now(), True, "GUIDED", 4, True))
    bus.publish(
        Topics.HEALTH, SensorHealth(clock.now(), "ping", SensorState.OK, 10.0, 0.02, timeouts=2)
    )
    fused = FusedCommand(clock.now(), surge=0.2)
    debug = ArbiterDebug(clock.now(), {"r1": 0.7}, {"depth": 0.7, "edge": 0.0}, fused)
    bus.publish(Topics.ARBITER_DEBUG, debug)
    await clock.advance(0.0)
    answer = await asyncio.to_thread(query_status, tmp_path / "run" / "status.sock")
    assert answer["mode"] == "GUIDED" and answer["armed"] is True
    assert answer["behaviours"]["active"] == ["depth"]
    assert answer["sensors"]["ping"]["timeouts"] == 2
    assert answer["topics"]["sensors.ping1d"]["count"] >= 20

    control.stall()
    await clock.advance(2.0)
    after_stall = _kinds(sock.receive())
    assert after_stall.count("WATCHDOG") <= 1  # at most the interval the stall began in
    assert ops.watchdog.missed >= 3

    control.resume()
    await clock.advance(1.0)
    assert "WATCHDOG" in _kinds(sock.receive())

    stop.set()
    await clock.advance(0.0)
    code = await task
    assert code == 0
    final = sock.receive()
    assert _kinds(final)[0] == "STOPPING"
    assert not (tmp_path / "run" / "status.sock").exists()  # removed on the way out
    sock.close()


async def test_no_ready_when_stopped_before_start_up_finished(tmp_path: Path) -> None:
    sock = NotifySocket(tmp_path / "n.sock")
    clock = VirtualClock()
    bus = Bus(clock)
    config = parse_config(
        {"ops": {"status": {"enabled": False}, "console": {"enabled": False}}},
        "t.toml",
        registry=PluginRegistry(),
    )
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": sock.address})
    ops = build_ops(config.root.ops, bus, clock, notifier=notifier)
    never_ready = asyncio.Event()

    class SlowSensor(FakeSensor):
        async def run(self, ready: asyncio.Event) -> None:
            await never_ready.wait()

    sensor = SlowSensor("slow", bus, clock, Topics.PING1D, lambda t: RangeReading(t, 1, 1))
    app = App(config, AppParts(sensors=[sensor]), bus, clock)
    stop = asyncio.Event()
    task = asyncio.create_task(run_with_ops(app, stop, ops), name="test.service")
    await clock.advance(1.0)
    stop.set()
    assert await task == 0
    assert "READY" not in _kinds(sock.receive())
    sock.close()


def test_status_command_reports_no_service(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = argparse.Namespace(socket=tmp_path / "none.sock", json=False, timeout=0.5)
    assert status_cmd.run(args) == 1
    assert "no running service answered" in capsys.readouterr().err


async def test_a_start_up_timeout_names_each_component_not_ready_and_why() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    app_cfg = {"ready_timeout_s": 0.2, "not_ready": "exit"}
    config = parse_config({"app": app_cfg}, "t.toml", registry=PluginRegistry())
    hang = asyncio.Event()

    class SilentPing(FakeSensor):
        async def run(self, ready: asyncio.Event) -> None:
            # what a Ping1D that gets no valid reply reports about itself, then it waits
            self._bus.publish(
                Topics.HEALTH,
                SensorHealth(0.0, "ping1d", SensorState.LOST, 0.0, None, 40, 20, 0, 0, "no echo"),
            )
            await hang.wait()

    ok = FakeSensor("ping", bus, clock, Topics.PING1D, lambda t: RangeReading(t, 1.0, 1.0))
    ping = SilentPing("ping1d", bus, clock, Topics.PING1D, lambda t: RangeReading(t, 1.0, 1.0))
    app = App(config, AppParts(sensors=[ok, ping]), bus, clock)
    assert await app.run(asyncio.Event()) == 1
    assert app.exit_reason == (
        "start-up timed out after 0.2 s; not ready: "
        "ping1d: lost, 0.0 Hz, 20 timeouts, 40 bad checksums (no echo)"
    )


async def test_a_late_component_is_waited_for_ready_1_says_so_and_start_waits(
    tmp_path: Path,
) -> None:
    # [app] not_ready = "wait" (the default): an autopilot that boots late, a tether outage at
    # start. READY=1 once ready_timeout_s passed, STATUS= naming what is missing, operator
    # commands refused until it arrives; then the usual start, and no exit on the way.
    sock = NotifySocket(tmp_path / "n.sock")
    clock = VirtualClock()
    bus = Bus(clock)
    data = {
        "app": {"ready_timeout_s": 0.2},
        "ops": {"status": {"socket": str(tmp_path / "s.sock")}, "console": {"enabled": False}},
    }
    config = parse_config(data, "t.toml", registry=PluginRegistry())
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": sock.address, "WATCHDOG_USEC": "2000000"})
    ops = build_ops(config.root.ops, bus, clock, notifier=notifier)
    arrives = asyncio.Event()

    class LateLink(FakeSensor):
        async def run(self, ready: asyncio.Event) -> None:
            await arrives.wait()
            await super().run(ready)

    link = LateLink("ping", bus, clock, Topics.PING1D, lambda t: RangeReading(t, 1.0, 1.0))
    control = FakeControlLoop(clock, ops.watchdog, period=0.05)
    parts = AppParts(sensors=[link], output=FakeOutput(bus, clock), control=[control])
    parts.heartbeat = ops.watchdog
    app = App(config, parts, bus, clock)
    assert ops.commands is not None
    ops.commands.starting = app.starting
    stop = asyncio.Event()
    with structlog.testing.capture_logs() as logs:
        task = asyncio.create_task(run_with_ops(app, stop, ops), name="test.service")
        await asyncio.wait_for(app.waiting.wait(), 10)  # the wall clock bounds readiness
        await clock.advance(0.0)
        waiting = sock.receive()
        assert _kinds(waiting) == ["STATUS", "READY"]
        assert waiting[1]["STATUS"] == "starting, waiting for ping: not ready, no health report"
        answer = await ops.commands.submit("start", "test")
        assert not answer.accepted
        assert answer.reasons == (
            "the service is starting: waiting for ping: not ready, no health report",
        )
        assert ops.watchdog.beats > 0  # start-up beats the watchdog while it waits
        arrives.set()
        await asyncio.wait_for(app.ready.wait(), 10)
        await clock.advance(0.0)
        assert app.starting() == [] and app.waiting_for == []
        assert any(m.get("STATUS", "").startswith("running") for m in sock.receive())
        stop.set()
        await clock.advance(0.0)
        assert await task == 0
    still = [e for e in logs if e["event"] == "still_waiting"]
    assert still and still[0]["not_ready"] == ["ping: not ready, no health report"]
    assert not [e for e in logs if e["event"] in ("failed", "control_loop_stalled")]
    sock.close()


async def test_no_control_loop_stalled_while_the_service_starts(tmp_path: Path) -> None:
    """Issue 20: ~2.5 s after every start the journal said ``control_loop_stalled`` (error):
    the watchdog ticked while the model loaded, before anything could beat. Nothing is missed
    before the first beat; systemd watches only after READY=1 anyway."""
    sock = NotifySocket(tmp_path / "n.sock")
    clock = VirtualClock()
    bus = Bus(clock)
    data = {"ops": {"status": {"enabled": False}, "console": {"enabled": False}}}
    config = parse_config(data, "t.toml", registry=PluginRegistry())
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": sock.address, "WATCHDOG_USEC": "1000000"})
    ops = build_ops(config.root.ops, bus, clock, notifier=notifier)

    class SlowToLoad(FakeControlLoop):
        async def prepare(self) -> None:
            await clock.sleep(3.0)  # the model files load before anything beats

    control = SlowToLoad(clock, ops.watchdog, period=0.05)
    sensor = FakeSensor("ping", bus, clock, Topics.PING1D, lambda t: RangeReading(t, 1.0, 1.0))
    parts = AppParts(sensors=[sensor], output=FakeOutput(bus, clock), control=[control])
    parts.heartbeat = ops.watchdog
    app = App(config, parts, bus, clock)
    stop = asyncio.Event()
    with structlog.testing.capture_logs() as logs:
        task = asyncio.create_task(run_with_ops(app, stop, ops), name="test.service")
        await clock.advance(2.9)  # five watchdog intervals (0.5 s) without a beat
        assert ops.watchdog.beats == 0 and not app.ready.is_set()
        assert ops.watchdog.missed == 0
        await clock.advance(1.1)
        assert app.ready.is_set() and ops.watchdog.pings >= 1
        stop.set()
        await clock.advance(0.0)
        assert await task == 0
    kinds = _kinds(sock.receive())
    assert kinds.index("READY") < kinds.index("WATCHDOG")  # no ping before READY=1 either
    assert [e for e in logs if e["event"] == "control_loop_stalled"] == []
    assert [e for e in logs if e["log_level"] == "error"] == []
    sock.close()
