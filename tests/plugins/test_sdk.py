"""The plugin SDK: telemetry by message, the Behaviour base's lifecycle, the test harness."""

from __future__ import annotations

from typing import ClassVar

import pytest
from pydantic import Field, ValidationError
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from rovapp_low_battery import LowBatterySurface

from rovapp.compose import behaviour_telemetry, with_telemetry_read
from rovapp.errors import ConfigError
from rovapp.packaged import resolve_path
from rovapp.sdk import (
    Behaviour,
    BehaviourCommand,
    Dof,
    MavlinkTelemetry,
    PluginContext,
    StrictModel,
    Topics,
    UnknownFieldError,
)
from rovapp.testing import BehaviourHarness, mission_config
from rovapp.vehicle import VehicleConfig
from rovapp.vehicle.session import numeric_fields


class EchoConfig(StrictModel):
    max_age_s: float = Field(1.0, gt=0)


class Echo(Behaviour[EchoConfig]):
    """Heaves by the last depth it saw; counts its resets."""

    Config = EchoConfig
    dofs = frozenset({Dof.HEAVE})
    telemetry_read: ClassVar[tuple[str, ...]] = ("BATTERY_STATUS",)

    def __init__(self, config: EchoConfig, ctx: PluginContext) -> None:
        super().__init__(config, ctx)
        self.depth = self.latest(Topics.DEPTH)
        self.resets = 0

    def reset(self) -> None:
        super().reset()
        self.resets += 1

    def compute(self, now: float) -> BehaviourCommand | None:
        reading = self.fresh(Topics.DEPTH, self.depth, now, self.config.max_age_s)
        if reading is None:
            return None
        self.error = reading.depth_m
        return self.command(reading.stamp, {Dof.HEAVE: min(1.0, reading.depth_m)})


async def test_telemetry_is_one_message_fresh_by_its_own_stamp_in_si() -> None:
    h = BehaviourHarness(Echo)
    battery = h.behaviour.telemetry("SYS_STATUS")
    h.telemetry("SYS_STATUS", voltage_battery=15_600, current_battery=-1)
    for _ in range(30):  # ATTITUDE keeps Topics.TELEMETRY fresh; SYS_STATUS ages anyway
        await h.advance(0.1)
        h.telemetry("ATTITUDE", roll=0.0, pitch=0.0, yaw=1.0)
    assert battery.latest() is not None and battery.latest().name == "SYS_STATUS"  # type: ignore[union-attr]
    assert battery.value("voltage_battery", h.now, 5.0) == pytest.approx(15.6)  # mV -> V
    assert battery.value("current_battery", h.now, 5.0) is None  # -1: no current sensor
    assert battery.value("voltage_battery", h.now, 2.0) is None  # 3 s old
    assert battery.raw("voltage_battery", h.now, 5.0) == 15_600
    assert battery.raw("no_such_field", h.now, 5.0) is None
    with pytest.raises(UnknownFieldError, match="voltage_battery"):
        battery.value("load", h.now, 5.0)


def test_array_fields_reach_the_bus_as_name_index() -> None:
    msg = mavlink.MAVLink_battery_status_message(
        0, 0, 0, 32767, [15800] + [65535] * 9, 120, 350, -1, 80, 0, 1
    )
    fields = numeric_fields(msg)
    assert fields["voltages[0]"] == 15800 and fields["voltages[9]"] == 65535
    assert fields["current_battery"] == 120 and "voltages" not in fields


async def test_the_base_lifecycle_resets_on_starvation_and_deactivation() -> None:
    h = BehaviourHarness(Echo)
    assert await h.step() is None  # configured, not active
    h.behaviour.activate()
    h.depth(0.4)
    command = await h.expect(0.05)
    assert command.command == {Dof.HEAVE: 0.4} and command.behaviour == "echo"
    assert h.behaviour.error == 0.4 and h.behaviour.resets == 0
    assert await h.step(1.5) is None  # starved: reset, error unknown again
    assert h.behaviour.error is None and h.behaviour.resets == 1
    h.behaviour.deactivate()
    h.behaviour.deactivate()  # idempotent
    assert h.behaviour.resets == 2
    with pytest.raises(AssertionError, match="returned None"):
        await h.expect(0.05)
    assert h.commands == [command]


def test_the_harness_checks_the_entry_point_and_the_config() -> None:
    with pytest.raises(AssertionError, match="loads"):
        BehaviourHarness(Echo, entry_point="low_battery_surface")
    h = BehaviourHarness(LowBatterySurface, entry_point="low_battery_surface")
    assert h.name == "low_battery_surface"
    with pytest.raises(ValidationError):
        BehaviourHarness(Echo, {"max_age_s": 0.0})


def test_a_behaviours_telemetry_is_decoded_by_the_link() -> None:
    assert behaviour_telemetry(Echo) == ("BATTERY_STATUS",)
    assert behaviour_telemetry(object) == ()
    trimmed = VehicleConfig(telemetry=("ATTITUDE",))
    vehicle = with_telemetry_read(trimmed, [], supervised=False, behaviours=["BATTERY_STATUS"])
    assert vehicle.telemetry == ("ATTITUDE", "BATTERY_STATUS")


def test_the_shipped_mission_is_package_config_toml() -> None:
    path = resolve_path("package:config.toml")
    assert path.is_file() and path.name == "config.toml"
    loaded = mission_config(sets=["mission.circuits_per_depth=1"], seed=3)
    assert loaded.root.mission.circuits_per_depth == 1 and loaded.root.sim.seed == 3
    assert {b.name for b in loaded.behaviours} >= {"heading", "depth", "edge", "cruise"}
    with pytest.raises(ConfigError, match=r"--set mission\.circuits_per_depth=-1"):
        mission_config(sets=["mission.circuits_per_depth=-1"])


def test_mission_config_registers_a_plugin_that_is_not_installed() -> None:
    loaded = mission_config(sets=["behaviours.echo.plugin=echo"], plugins={"echo": Echo})
    assert [b.info.factory for b in loaded.behaviours if b.name == "echo"] == [Echo]
    assert MavlinkTelemetry  # re-exported for plugins
