"""Real MAVLink clients against the real-time endpoint: pymavlink's mavutil (UDP, TCP), MAVSDK."""

from __future__ import annotations

import asyncio
import math
from typing import Any

from pymavlink import mavutil

from tests.sim_endpoints.realtime import realtime_sim


def _mavutil_session(url: str) -> dict[str, Any]:
    # blocking pymavlink, run in a worker thread; every wait is bounded
    m = mavutil.mavlink_connection(
        url, source_system=255, source_component=190, dialect="ardupilotmega"
    )
    out: dict[str, Any] = {}
    try:
        if url.startswith("udpout"):
            m.mav.heartbeat_send(6, 8, 0, 0, 4)  # udpout must speak first to be heard
        hb = m.wait_heartbeat(timeout=10)
        out["heartbeat"] = hb
        out["mode_mapping"] = m.mode_mapping()
        out["flightmode"] = m.flightmode
        m.set_mode(m.mode_mapping()["STABILIZE"])
        out["mode_ack"] = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        m.arducopter_arm()
        out["arm_ack"] = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        m.motors_armed_wait()  # returns on the first HEARTBEAT with the armed flag
        out["armed"] = bool(m.motors_armed())
        out["attitude"] = m.recv_match(type="ATTITUDE", blocking=True, timeout=5)
        yaw, turned = out["attitude"].yaw, 0.0
        for _ in range(15):  # 1.5 s of yaw stick, paced by the vehicle's 10 Hz ATTITUDE
            m.mav.rc_channels_override_send(1, 1, 1500, 1500, 1500, 1650, 1500, 1500, 1500, 1500)
            att = m.recv_match(type="ATTITUDE", blocking=True, timeout=2)
            turned += math.remainder(att.yaw - yaw, 2 * math.pi)
            yaw = att.yaw
        out["turned"] = math.degrees(turned)
        out["servo"] = m.recv_match(type="SERVO_OUTPUT_RAW", blocking=True, timeout=5)
        m.arducopter_disarm()
        m.motors_disarmed_wait()
        out["disarmed"] = not m.motors_armed()
        out["mode_after"] = m.flightmode
    finally:
        m.close()
    return out


async def _check_mavutil(url_for: str) -> None:
    async with realtime_sim() as runner:
        host, port = runner.addresses[url_for]
        url = f"udpout:{host}:{port}" if url_for == "mavlink" else f"tcp:{host}:{port}"
        async with asyncio.timeout(40):
            out = await asyncio.to_thread(_mavutil_session, url)
    hb = out["heartbeat"]
    assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.type, hb.autopilot) == (1, 1, 12, 3)
    assert out["mode_mapping"]["MANUAL"] == 19 and out["flightmode"] == "MANUAL"
    assert out["mode_ack"].result == 0 and out["arm_ack"].result == 0
    assert out["armed"] is True
    assert out["turned"] > 15.0  # the vehicle turned clockwise under ch4 = 1650
    assert out["disarmed"] is True and out["mode_after"] == "STABILIZE"


async def test_pymavlink_over_udp() -> None:
    await _check_mavutil("mavlink")


async def test_pymavlink_over_tcp() -> None:
    await _check_mavutil("mavlink_tcp")


async def test_mavsdk_connects_and_streams_attitude() -> None:
    # mavsdk >= 4 is the native binding (no mavsdk_server, no gRPC): the asyncio API
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.info import InfoAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async with realtime_sim() as runner:
        host, port = runner.addresses["mavlink"]
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as mavsdk, asyncio.timeout(40):
            await mavsdk.add_any_connection(f"udpout://{host}:{port}")
            system = await mavsdk.first_autopilot(timeout_s=20.0)
            assert system is not None
            assert await system.has_autopilot()
            sysid = await system.get_system_id()
            version = await InfoAsync(system).get_version()
            angles = []
            async for euler in TelemetryAsync(system).subscribe_attitude_euler():
                angles.append(euler.yaw_deg)
                if len(angles) == 3:
                    break
            heading = runner.sim.compass()
    assert sysid == 1
    assert (version.flight_sw_major, version.flight_sw_minor) == (4, 7)
    assert all(abs(math.remainder(a - heading, 360.0)) < 5.0 for a in angles)
