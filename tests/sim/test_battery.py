"""The simulator's battery: the T200 current chart, the discharge, the profile, the telemetry."""

from __future__ import annotations

import asyncio

import pytest
from pydantic import ValidationError

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.messages import MavlinkTelemetry, Topics
from rovapp.sim.battery import Battery, cell_open_circuit_v, t200_current_a
from rovapp.sim.config import BatteryConfig, SimConfig
from rovapp.sim.engine import Simulation
from rovapp.sim.runner import SimRunner
from rovapp.testing import advance_until as run_until
from rovapp.vehicle import VehicleConfig, VehicleLink


def test_the_t200_current_chart_and_its_interpolation() -> None:
    # Points of Blue Robotics' chart (t200_current_plot.js) and a blend between two curves.
    assert t200_current_a(1900.0, 16.0) == pytest.approx(23.83)
    assert t200_current_a(1100.0, 16.0) == pytest.approx(24.30)
    assert t200_current_a(1500.0, 16.0) == 0.0
    # the chart at 1700 µs: 4.58 A at 16 V, 4.72 A at 18 V; 4.70 A at 1704 µs, 16 V
    assert t200_current_a(1700.0, 17.0) == pytest.approx((4.58 + 4.72) / 2)  # between curves
    assert t200_current_a(1702.0, 16.0) == pytest.approx((4.58 + 4.70) / 2)  # between points
    assert t200_current_a(2000.0, 25.0) == pytest.approx(31.21)  # held past both ends


def test_the_cell_curve() -> None:
    assert cell_open_circuit_v(1.0) == 4.2 and cell_open_circuit_v(0.0) == 3.0
    assert cell_open_circuit_v(0.5) == pytest.approx(3.74)
    assert cell_open_circuit_v(1.5) == 4.2 and cell_open_circuit_v(-1.0) == 3.0


def test_constant_is_the_nominal_voltage_and_unmeasured() -> None:
    battery = Battery(BatteryConfig(), 16.0)
    assert battery.step(0.01, [1900.0] * 6) == 16.0
    status = battery.status()
    assert status.voltage_v == 16.0 and not status.measured


def test_discharge_draws_the_charted_current_and_sags_under_load() -> None:
    config = BatteryConfig(model="discharge", capacity_ah=1.0, internal_resistance_ohm=0.1)
    battery = Battery(config, 16.0)
    rest = battery.voltage_v
    assert rest == pytest.approx(4 * 4.2 - 0.8 * 0.1)  # full 4S, hotel current only
    pwm = [1700.0, 1300.0, 1500.0, 1500.0, 1700.0, 1500.0]
    volts = battery.step(0.01, pwm)
    current = battery.status().current_a
    expected = 0.8 + sum(t200_current_a(p, rest) for p in pwm)
    assert current == pytest.approx(expected)
    assert volts == pytest.approx(4 * cell_open_circuit_v(battery.charge) - current * 0.1)
    assert volts < rest  # the sag under thrust
    for _ in range(36000 - 1):  # six simulated minutes at 100 Hz
        battery.step(0.01, pwm)
    status = battery.status()
    # 10-15 A for six minutes from a 1 Ah pack: empty (clamped at zero), the voltage below the
    # empty cells' 12 V under load, and the charge drawn still counted past empty
    assert battery.charge == 0.0 and status.remaining_pct == 0.0
    assert status.consumed_mah > 1000.0 and status.voltage_v < 4 * 3.0


def test_the_thrust_follows_the_discharging_voltage() -> None:
    config = SimConfig(battery=BatteryConfig(model="discharge", initial_charge=0.2))
    sim = Simulation(config)
    start = sim.thrusters.voltage_v
    assert start == pytest.approx(4 * cell_open_circuit_v(0.2) - 0.8 * 0.05)
    sim.set_motor_pwm([1900.0] * 6)
    sim.step(100)
    loaded = sim.thrusters.voltage_v
    assert loaded < start - 0.5  # ~140 A through 50 mOhm
    assert sim.battery_status().voltage_v == pytest.approx(sim.battery.voltage_v)


def test_a_profile_scripts_the_voltage() -> None:
    config = BatteryConfig(model="profile", profile=((0.0, 16.0), (10.0, 14.0)))
    battery = Battery(config, 16.0)
    for _ in range(500):
        battery.step(0.01, [1500.0] * 6)
    assert battery.voltage_v == pytest.approx(15.0)  # halfway at 5 s
    for _ in range(1000):
        battery.step(0.01, [1500.0] * 6)
    assert battery.voltage_v == 14.0  # held after the last point
    assert battery.status().consumed_mah == pytest.approx(0.8 * 15.0 / 3.6)


@pytest.mark.parametrize(
    ("profile", "error"),
    [((), "needs profile"), (((5.0, 16.0), (1.0, 15.0)), "rise strictly")],
)
def test_bad_profiles_are_refused(profile: tuple[tuple[float, float], ...], error: str) -> None:
    with pytest.raises(ValidationError, match=error):
        BatteryConfig(model="profile", profile=profile)


async def test_the_autopilot_reports_what_the_battery_does() -> None:
    # A vehicle at rest draws the hotel current: SYS_STATUS and BATTERY_STATUS say so, in
    # MAVLink's units (mV, cA, mAh, %), as ArduSub with a power sense module does.
    clock = VirtualClock()
    bus = Bus(clock)
    config = SimConfig(battery=BatteryConfig(model="discharge", initial_charge=0.5))
    runner = SimRunner(config, clock, serve=False)
    subs = {
        name: bus.latest(Topics.TELEMETRY, name, accept=lambda m, name=name: m.name == name)
        for name in ("SYS_STATUS", "BATTERY_STATUS")
    }
    sim = asyncio.ensure_future(runner.run())
    link = VehicleLink(VehicleConfig(), bus, clock, transport=runner.memory_link("mavlink"))
    async with link:

        def both() -> bool:
            return all(s.peek() is not None for s in subs.values()) and clock.now() > 60.0

        await run_until(clock, both, step=0.1, limit=90.0)
    runner.stop()
    await clock.advance(0.1)
    await sim
    status = runner.sim.battery_status()
    seen: dict[str, MavlinkTelemetry] = {}
    for name, sub in subs.items():
        message = sub.peek()
        assert message is not None
        seen[name] = message
    sys_status = seen["SYS_STATUS"].fields
    assert sys_status["voltage_battery"] == pytest.approx(status.voltage_v * 1000, abs=20)
    assert sys_status["current_battery"] == 80  # 0.8 A
    assert sys_status["battery_remaining"] == 50
    battery = seen["BATTERY_STATUS"].fields
    assert battery["current_battery"] == 80
    assert battery["current_consumed"] == pytest.approx(0.8 * 60 / 3.6, abs=1.0)  # mAh
    assert battery["voltages[0]"] == pytest.approx(status.voltage_v * 1000, abs=20)
