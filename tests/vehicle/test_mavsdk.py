"""The MAVSDK backend against the simulator's ArduSub emulator over real UDP (wall clock).

It records what an ArduSub-style endpoint accepts from MAVSDK: telemetry, arming and
MANUAL_CONTROL work; mode changes do not (MAVSDK cannot translate modes for MAV_TYPE 12).
"""

from __future__ import annotations

import asyncio

import pytest

from rovapp.bus import Bus
from rovapp.clock import WallClock
from rovapp.messages import FusedCommand, Topics
from rovapp.vehicle import VehicleConfig, VehicleError
from rovapp.vehicle.mavsdk_backend import ManualControlWriter, MavsdkLink, mavsdk_url
from rovapp.vehicle.service import make_output_stage, open_link

from .test_transports import served_sim


def test_url_translation() -> None:
    assert mavsdk_url("udpout:127.0.0.1:14550") == "udpout://127.0.0.1:14550"
    assert mavsdk_url("tcp:10.0.0.2:5760") == "tcpout://10.0.0.2:5760"
    assert mavsdk_url("serial:/dev/ttyACM0:115200") == "serial:///dev/ttyACM0:115200"


def test_manual_control_axes() -> None:
    assert ManualControlWriter.axes(FusedCommand(0.0)) == (0.0, 0.0, 0.5, 0.0)
    assert ManualControlWriter.axes(FusedCommand(0.0, surge=2.0, heave=1.0, yaw=float("nan"))) == (
        1.0,
        0.0,
        0.0,  # heave + = down -> z below ArduSub's 500 neutral
        0.0,
    )


async def test_mavsdk_telemetry_arm_manual_control_but_no_modes() -> None:
    async with served_sim() as runner:
        host, port = runner.addresses["mavlink"]
        clock = WallClock()
        bus = Bus(clock)
        config = VehicleConfig(backend="mavsdk", connection=f"udpout:{host}:{port}")
        attitude = bus.latest(Topics.ATTITUDE, "test")
        link = open_link(config, bus, clock)
        assert isinstance(link, MavsdkLink)
        async with link:
            await asyncio.wait_for(attitude.get(), 10)
            for _ in range(100):  # the emulator refuses arming during its boot time (~2 s)
                try:
                    await link.arm()
                    break
                except VehicleError:
                    await asyncio.wait_for(attitude.get(), 10)  # wait a telemetry beat, retry
            assert runner.autopilot.armed
            with pytest.raises(VehicleError, match="cannot set ArduSub modes"):
                await link.set_mode("ALT_HOLD")
            stage = make_output_stage(link, bus, clock, config)
            ready = asyncio.Event()
            bus.publish(Topics.FUSED, FusedCommand(clock.now(), surge=0.5))
            task = asyncio.create_task(stage.run(ready))
            # Drive until the emulator shows the stick (MANUAL_CONTROL x=500 -> ch5=1600).
            for _ in range(200):
                bus.publish(Topics.FUSED, FusedCommand(clock.now(), surge=0.5))
                await asyncio.wait_for(attitude.get(), 10)
                if runner.autopilot.channels(clock.now())[4] == 1600:
                    break
            assert runner.autopilot.channels(clock.now())[4] == 1600
            stage.request_stop()
            await asyncio.wait_for(task, 10)
            assert runner.autopilot.channels(clock.now())[4] == 1500
            assert not runner.autopilot.armed
