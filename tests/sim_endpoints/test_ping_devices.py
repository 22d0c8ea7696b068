"""The Ping device cores against a real simulation, bytes in and bytes out, on virtual time."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from brping import definitions as d

from rovapp.sim.config import SimConfig
from rovapp.sim.engine import Simulation
from rovapp.sim.ping_devices import (
    PING1D_DEFINITIONS,
    PING360_DEFINITIONS,
    Ping1DDevice,
    Ping360Device,
    PingDeviceCore,
    PingFrameParser,
    decode_payload,
    encode_message,
)

Table = Mapping[int, Mapping[str, Any]]


def _replies(device: PingDeviceCore, table: Table, now: float) -> list[dict[str, Any]]:
    device.tick(now)
    parser = PingFrameParser()
    out = []
    for data in device.drain():
        for frame in parser.feed(data):
            out.append(
                {"id": frame.message_id, "src": frame.src_device_id, **decode_payload(table, frame)}
            )
    return out


def _request(table: Table, msg_id: int) -> bytes:
    return encode_message(table, d.COMMON_GENERAL_REQUEST, {"requested_id": msg_id})


def test_ping1d_answers_requests_with_the_simulated_range() -> None:
    sim = Simulation(SimConfig())
    dev = Ping1DDevice(sim)
    t = PING1D_DEFINITIONS
    dev.feed(
        _request(t, d.COMMON_PROTOCOL_VERSION) + b"noise" + _request(t, d.PING1D_DISTANCE), 0.0
    )
    replies = _replies(dev, t, 0.0)
    assert [r["id"] for r in replies] == [d.COMMON_PROTOCOL_VERSION, d.PING1D_DISTANCE]
    assert dev.skipped_bytes == 5
    truth = sim.ping1d()  # same geometry; the noise stream differs by one draw
    assert abs(replies[1]["distance"] / 1000 - truth.distance_m) < 0.05
    assert replies[1]["confidence"] > 50
    assert replies[1]["ping_number"] == 1
    # a legacy request (empty frame with the wanted id), as brping's Ping1D sends them
    dev.feed(bytes.fromhex("42520000bb0400005301"), 0.05)
    (simple,) = _replies(dev, t, 0.05)
    assert simple["id"] == d.PING1D_DISTANCE_SIMPLE
    assert simple["distance"] == replies[1]["distance"]  # no new ping within 100 ms


def test_ping1d_profile_peaks_at_the_distance_and_streams() -> None:
    sim = Simulation(SimConfig())
    dev = Ping1DDevice(sim)
    t = PING1D_DEFINITIONS
    dev.feed(_request(t, d.PING1D_PROFILE), 0.0)
    (prof,) = _replies(dev, t, 0.0)
    data = np.frombuffer(prof["profile_data"], dtype=np.uint8)
    assert len(data) == 200
    peak_mm = prof["scan_start"] + (np.argmax(data) + 0.5) * prof["scan_length"] / 200
    assert abs(peak_mm - prof["distance"]) < prof["scan_length"] / 200 * 3
    dev.feed(encode_message(t, d.PING1D_CONTINUOUS_START, {"id": d.PING1D_PROFILE}), 0.0)
    assert [r["id"] for r in _replies(dev, t, 0.0)] == [d.COMMON_ACK]
    streamed = [r for step in range(1, 11) for r in _replies(dev, t, step * 0.1)]
    assert [r["id"] for r in streamed] == [d.PING1D_PROFILE] * 10
    assert [r["ping_number"] for r in streamed] == list(range(2, 12))


def test_ping1d_set_range_and_unknown_ids() -> None:
    dev = Ping1DDevice(Simulation(SimConfig()))
    t = PING1D_DEFINITIONS
    dev.feed(encode_message(t, d.PING1D_SET_RANGE, {"scan_start": 0, "scan_length": 500}), 0.0)
    dev.feed(encode_message(t, d.PING1D_SET_RANGE, {"scan_start": 100, "scan_length": 4000}), 0.0)
    dev.feed(_request(t, d.PING1D_RANGE) + _request(t, 4242), 0.0)
    nack, ack, rng, nack2 = _replies(dev, t, 0.0)
    assert (nack["id"], nack["nacked_id"]) == (d.COMMON_NACK, d.PING1D_SET_RANGE)
    assert ack == {"id": d.COMMON_ACK, "src": 1, "acked_id": d.PING1D_SET_RANGE}
    assert (rng["scan_start"], rng["scan_length"]) == (100, 4000)
    assert (nack2["id"], nack2["nacked_id"]) == (d.COMMON_NACK, 4242)


def _transducer(angle: int, transmit: int = 1, samples: int = 600, period: int = 80) -> bytes:
    return encode_message(
        PING360_DEFINITIONS,
        d.PING360_TRANSDUCER,
        {
            "mode": 1,
            "gain_setting": 0,
            "angle": angle,
            "transmit_duration": 32,
            "sample_period": period,
            "transmit_frequency": 740,
            "number_of_samples": samples,
            "transmit": transmit,
            "reserved": 0,
        },
    )


def test_ping360_answers_after_the_head_has_moved_and_listened() -> None:
    sim = Simulation(SimConfig())
    dev = Ping360Device(sim)
    t = PING360_DEFINITIONS
    head = sim.ping360_head_angle(180.0)  # perpendicular to the followed wall
    dev.feed(_transducer(head), 0.0)
    assert _replies(dev, t, 0.0) == []  # the head is still turning and listening
    due = dev.next_release()
    assert due is not None and due > 0.0
    (reply,) = _replies(dev, t, due)
    assert reply["id"] == d.PING360_DEVICE_DATA
    assert reply["angle"] == head and reply["number_of_samples"] == 600
    data = np.frombuffer(reply["data"], dtype=np.uint8)
    assert len(data) == 600
    # the strongest return past the ring-down lies at the wall's range
    metres_per_sample = 80 * 25e-9 * 1500 / 2
    skip = int(0.3 / metres_per_sample)
    echo_m = (skip + int(np.argmax(data[skip:]))) * metres_per_sample
    wall_m = sim.truth().wall_distance_m
    assert abs(echo_m - wall_m) < 0.15
    # transmit=0 only stores settings and answers at once without samples
    dev.feed(_transducer(head + 10, transmit=0), due)
    (settings,) = _replies(dev, t, due)
    assert settings["data"] == b"" and settings["angle"] == head + 10
    assert dev.pings == 1


async def test_ping360_through_the_lockstep_runner() -> None:
    import asyncio

    from rovapp.clock import VirtualClock
    from rovapp.sim.runner import SimRunner

    clock = VirtualClock()
    runner = SimRunner(SimConfig(), clock, serve=False)
    ready = asyncio.Event()
    async with asyncio.TaskGroup() as tg:
        tg.create_task(runner.run(ready), name="test.sim")
        await ready.wait()
        link = runner.memory_link("ping360")
        head = runner.sim.ping360_head_angle(180.0)
        await link.send(_transducer(head, samples=1200))
        parser = PingFrameParser()
        assert link.recv_nowait() is None  # the head is moving
        t0 = clock.now()
        async with asyncio.timeout(5):
            reply = await asyncio.gather(link.recv(), clock.advance(1.0))
        (frame,) = parser.feed(reply[0])
        runner.stop()
    data = decode_payload(PING360_DEFINITIONS, frame)["data"]
    assert frame.message_id == d.PING360_DEVICE_DATA and len(data) == 1200
    # 1200 samples × 2 µs listening + the head's travel from 0: answered after that, not before
    assert runner.ping360.pings == 1
    assert clock.now() - t0 >= 1200 * 80 * 25e-9


def test_ping360_auto_transmit_scans_the_sector_until_motor_off() -> None:
    dev = Ping360Device(Simulation(SimConfig()))
    t = PING360_DEFINITIONS
    fields = {
        "mode": 1,
        "gain_setting": 1,
        "transmit_duration": 32,
        "sample_period": 80,
        "transmit_frequency": 740,
        "number_of_samples": 200,
        "start_angle": 180,
        "stop_angle": 200,
        "num_steps": 10,
        "delay": 0,
    }
    dev.feed(encode_message(t, d.PING360_AUTO_TRANSMIT, fields), 0.0)
    replies = [r for step in range(1, 200) for r in _replies(dev, t, step * 0.01)]
    angles = [r["angle"] for r in replies]
    assert {r["id"] for r in replies} == {d.PING360_AUTO_DEVICE_DATA}
    assert angles[:7] == [180, 190, 200, 180, 190, 200, 180]
    assert all(len(r["data"]) == 200 and r["start_angle"] == 180 for r in replies)
    dev.feed(encode_message(t, d.PING360_MOTOR_OFF, {}), 2.0)
    pings = dev.pings
    after = [r["id"] for step in range(201, 300) for r in _replies(dev, t, step * 0.01)]
    assert d.COMMON_ACK in after
    assert after.count(d.PING360_AUTO_DEVICE_DATA) <= 1  # at most the ping already in flight
    assert dev.pings == pings
