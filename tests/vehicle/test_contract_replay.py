"""Replay what the real ArduSub sent (contract transcripts) into the link; check what it does.

Times are the recorded ones, on a VirtualClock. The autopilot side is bytes re-encoded from the
recorded fields with the recorded source ids; COMMAND_ACKs (and the STATUSTEXT lines that came
with them) are released only when the link sends the command they answered, with the target
set to the link's ids - the contract records that ArduSub echoes the sender in the ACK.
"""

from __future__ import annotations

import asyncio
from collections import deque
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.messages import Topics
from rovapp.vehicle import VehicleConfig, VehicleLink
from rovapp.vehicle.errors import CommandRejectedError
from rovapp.vehicle.fakes import ARDUSUB_CONSOLE_BANNER, encode_recorded
from rovapp.vehicle.transports import MemoryTransport, memory_pair

from .conftest import run_until


def decode_all(frames: list[bytes]) -> list[Any]:
    parser = mavlink.MAVLink(None, 1, 1)
    out: list[Any] = []
    for frame in frames:
        out += parser.parse_buffer(frame) or []
    return out


class RecordedVehicle:
    """Plays one recorded run back: timed messages by clock, ACKs in answer to commands."""

    def __init__(self, records: list[dict[str, Any]], clock: VirtualClock) -> None:
        self.clock = clock
        acks = [r for r in records if r["type"] == "COMMAND_ACK"]
        bundled: set[int] = set()
        self.answers: deque[tuple[int, list[dict[str, Any]]]] = deque()
        for ack in acks:
            near = [
                r for r in records if r["type"] == "STATUSTEXT" and abs(r["t"] - ack["t"]) < 0.002
            ]
            bundled.update(id(r) for r in near)
            before = [r for r in near if r["t"] < ack["t"]]
            after = [r for r in near if r["t"] >= ack["t"]]
            self.answers.append((ack["fields"]["command"], [*before, ack, *after]))
        self.timed = [
            r
            for r in records
            if r["type"] != "COMMAND_ACK" and id(r) not in bundled and r["type"] != "BAD_DATA"
        ]
        self.unanswered: list[int] = []

    async def play(self, app_end: MemoryTransport) -> None:
        app_end.feed(ARDUSUB_CONSOLE_BANNER)  # what the TCP console starts with
        for rec in self.timed:
            await self.clock.sleep_until(rec["t"])
            app_end.feed(encode_recorded(rec["type"], rec["fields"], tuple(rec["src"])))

    async def answer(self, vehicle_end: MemoryTransport, app_end: MemoryTransport) -> None:
        parser = mavlink.MAVLink(None, 1, 1)
        while True:
            for msg in parser.parse_buffer(await vehicle_end.recv()) or []:
                if msg.get_type() != "COMMAND_LONG":
                    continue
                if not self.answers or self.answers[0][0] != msg.command:
                    self.unanswered.append(int(msg.command))
                    continue
                _, recs = self.answers.popleft()
                for rec in recs:
                    fields = dict(rec["fields"])
                    if rec["type"] == "COMMAND_ACK":
                        fields["target_system"] = msg.get_srcSystem()
                        fields["target_component"] = msg.get_srcComponent()
                    app_end.feed(encode_recorded(rec["type"], fields, tuple(rec["src"])))


def run_records(received: list[dict[str, Any]], run: int, until: float) -> list[dict[str, Any]]:
    return [r for r in received if r["run"] == run and r["t"] <= until]


async def test_run2_boot_arm_retries_then_disarm_then_mode_refusal(
    received: list[dict[str, Any]],
) -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    app_end, vehicle_end = memory_pair(keep_sent=True)
    vehicle = RecordedVehicle(run_records(received, 2, 15.0), clock)
    status = bus.queue(Topics.VEHICLE, "test", maxsize=100)
    link = VehicleLink(VehicleConfig(streams={}), bus, clock, transport=app_end)
    async with link, asyncio.TaskGroup() as tg:
        player = tg.create_task(vehicle.play(app_end))
        answerer = tg.create_task(vehicle.answer(vehicle_end, app_end))
        await run_until(clock, lambda: link.link_up, step=0.01)
        arm = asyncio.create_task(link.arm())
        await run_until(clock, arm.done)
        arm.result()
        arm_commands = [
            m
            for m in decode_all(app_end.sent)
            if m.get_type() == "COMMAND_LONG" and m.command == 400
        ]
        # Refused three times ("Arm: Battery 1 unhealthy"), accepted on the fourth, as recorded.
        assert len(arm_commands) == 4
        assert all(m.param1 == 1.0 and m.param2 == 0.0 for m in arm_commands)
        assert link.status().armed
        disarm = asyncio.create_task(link.disarm())
        await run_until(clock, disarm.done)
        disarm.result()
        assert not link.status().armed
        mode = asyncio.create_task(link.set_mode("POSHOLD"))
        await run_until(clock, mode.done)
        with pytest.raises(CommandRejectedError, match="requires position") as info:
            mode.result()
        assert info.value.result == 4
        assert vehicle.unanswered == []
        player.cancel()
        answerer.cancel()
    armed_states = []
    while (s := status.poll()) is not None:
        armed_states.append(s.armed)
    assert True in armed_states and armed_states[-1] is False


async def test_arm_gives_up_with_the_autopilots_reason(received: list[dict[str, Any]]) -> None:
    clock = VirtualClock()
    app_end, vehicle_end = memory_pair(keep_sent=True)
    vehicle = RecordedVehicle(run_records(received, 2, 3.0), clock)
    config = VehicleConfig(streams={}, arm_attempts=2)
    link = VehicleLink(config, Bus(clock), clock, transport=app_end)
    async with link, asyncio.TaskGroup() as tg:
        player = tg.create_task(vehicle.play(app_end))
        answerer = tg.create_task(vehicle.answer(vehicle_end, app_end))
        await run_until(clock, lambda: link.link_up, step=0.01)
        arm = asyncio.create_task(link.arm())
        await run_until(clock, arm.done)
        with pytest.raises(CommandRejectedError, match="Battery 1 unhealthy"):
            arm.result()
        player.cancel()
        answerer.cancel()


async def test_run1_first_minute_heartbeat_identity_and_fanout(
    received: list[dict[str, Any]],
) -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    app_end, _vehicle_end = memory_pair(keep_sent=True)
    records = run_records(received, 1, 60.0)
    vehicle = RecordedVehicle([r for r in records if r["type"] != "COMMAND_ACK"], clock)
    telemetry = bus.queue(Topics.TELEMETRY, "test", maxsize=100_000)
    attitude = bus.queue(Topics.ATTITUDE, "test", maxsize=100_000)
    config = VehicleConfig(streams={})
    async with VehicleLink(config, bus, clock, transport=app_end) as link:
        player = asyncio.create_task(vehicle.play(app_end))
        await clock.advance(60.0)
        await player
        assert link.link_losses == 0 and link.link_up
    ours = decode_all(app_end.sent)
    beats = [m for m in ours if m.get_type() == "HEARTBEAT"]
    # 1 Hz from t=0 to t=60 inclusive, all as the GCS sysid from the onboard-computer compid.
    assert len(beats) == 61
    assert {(m.get_srcSystem(), m.get_srcComponent(), m.type, m.autopilot) for m in beats} == {
        (255, 191, mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID)
    }
    expected = {
        name: [r for r in records if r["type"] == name]
        for name in ("ATTITUDE", "VFR_HUD", "SCALED_PRESSURE2", "SERVO_OUTPUT_RAW")
    }
    got: dict[str, list[dict[str, float]]] = {}
    while (t := telemetry.poll()) is not None:
        got.setdefault(t.name, []).append(t.fields)
    for name, recs in expected.items():
        assert len(got[name]) == len(recs), name  # exactly one bus message per received one
    assert got["SCALED_PRESSURE2"][0]["press_abs"] == pytest.approx(
        expected["SCALED_PRESSURE2"][0]["fields"]["press_abs"], rel=1e-6
    )
    yaws = []
    while (a := attitude.poll()) is not None:
        yaws.append(a.yaw)
    assert yaws == pytest.approx([r["fields"]["yaw"] for r in expected["ATTITUDE"]], rel=1e-6)


async def test_heartbeat_gap_is_detected_as_link_loss(received: list[dict[str, Any]]) -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    app_end, _ = memory_pair()
    beats = [r for r in run_records(received, 1, 30.0) if r["type"] == "HEARTBEAT"]
    # Cut the recorded heartbeats between 10 s and 20 s: a dead link for ten seconds.
    vehicle = RecordedVehicle([r for r in beats if not 10.0 < r["t"] < 20.0], clock)
    status = bus.queue(Topics.VEHICLE, "test", maxsize=1000)
    async with VehicleLink(VehicleConfig(streams={}), bus, clock, transport=app_end) as link:
        player = asyncio.create_task(vehicle.play(app_end))
        await clock.advance(30.0)
        await player
        assert link.link_losses == 1 and link.link_up
    changes = []
    last = None
    while (s := status.poll()) is not None:
        if s.link_up != last:
            changes.append((round(s.stamp, 1), s.link_up))
            last = s.link_up
    last_beat_before = max(r["t"] for r in beats if r["t"] <= 10.0)
    assert [up for _, up in changes] == [True, False, True]
    lost_at = changes[1][0]
    assert last_beat_before + 3.0 <= lost_at <= last_beat_before + 3.0 + 0.2
