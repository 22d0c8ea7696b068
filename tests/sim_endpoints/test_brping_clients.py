"""brping's own Ping1D and Ping360 clients (connect_udp) against the simulated devices."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
from brping import Ping1D, Ping360
from brping import definitions as d

from tests.sim_endpoints.realtime import realtime_sim


def _ping1d_session(port: int) -> dict[str, Any]:
    # brping 0.2.5's default tables decode 1211 as the S500's altitude; give Ping1D its own
    p = Ping1D(payload_dict=d.payload_dict_ping1d)
    p.connect_udp("127.0.0.1", port)
    try:
        return {
            "init": p.initialize(),
            "info": p.get_device_information(),
            "fw": p.get_firmware_version(),
            "distance": p.get_distance(),
            "simple": p.get_distance_simple(),
            "profile": p.get_profile(),
            "set_range": p.set_range(0, 5000),
            "range": p.get_range(),
        }
    finally:
        p.iodev.close()


def _ping360_session(port: int, angle: int) -> dict[str, Any]:
    p = Ping360()
    p.connect_udp("127.0.0.1", port)
    try:
        init = p.initialize()
        p.set_sample_period(80)
        p.set_number_of_samples(600)
        p.set_gain_setting(0)
        reply = p.transmitAngle(angle)
        return {"init": init, "reply": reply, "info": p.get_device_information()}
    finally:
        p.iodev.close()


async def test_brping_ping1d_client_reads_the_simulated_echosounder() -> None:
    async with realtime_sim() as runner:
        port = runner.addresses["ping1d"][1]
        async with asyncio.timeout(20):
            out = await asyncio.to_thread(_ping1d_session, port)
        truth_m = runner.sim.ping1d().distance_m
    assert out["init"] is True
    assert out["info"]["device_type"] == 1
    assert (out["fw"]["firmware_version_major"], out["fw"]["firmware_version_minor"]) == (3, 29)
    assert abs(out["distance"]["distance"] / 1000 - truth_m) < 0.1
    assert abs(out["simple"]["distance"] / 1000 - truth_m) < 0.1
    assert len(out["profile"]["profile_data"]) == 200
    assert out["set_range"] is True
    assert (out["range"]["scan_start"], out["range"]["scan_length"]) == (0, 5000)


async def test_brping_ping360_client_gets_an_echo_profile() -> None:
    async with realtime_sim() as runner:
        port = runner.addresses["ping360"][1]
        angle = runner.sim.ping360_head_angle(180.0)
        async with asyncio.timeout(30):
            out = await asyncio.to_thread(_ping360_session, port, angle)
        wall_m = runner.sim.truth().wall_distance_m
    assert out["init"] is True
    assert out["info"]["device_type"] == 2
    reply = out["reply"]
    assert reply is not None and reply.message_id == d.PING360_DEVICE_DATA
    data = np.frombuffer(bytes(reply.data), dtype=np.uint8)
    assert reply.angle == angle and len(data) == 600
    metres_per_sample = 80 * 25e-9 * 1500 / 2
    skip = int(0.3 / metres_per_sample)
    echo_m = (skip + int(np.argmax(data[skip:]))) * metres_per_sample
    assert abs(echo_m - wall_m) < 0.2
