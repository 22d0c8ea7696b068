from rovapp_low_battery import LowBatterySurface

from rovapp.sdk import Dof
from rovapp.testing import BehaviourHarness


async def test_surfaces_after_hold_s_of_low_voltage() -> None:
    h = BehaviourHarness(
        LowBatterySurface, {"low_v": 14.0, "hold_s": 2.0}, entry_point="low_battery_surface"
    )  # entry_point: the installed package registers this class under that name
    h.behaviour.activate()
    h.telemetry("SYS_STATUS", voltage_battery=15_200)  # mV, as the autopilot sends it
    assert (await h.expect(0.5)).command == {}  # fine: alive, moving nothing
    assert h.behaviour.error == 0.0
    for _ in range(4):  # low from t = 1.0 s, but not for 2 s yet
        h.telemetry("SYS_STATUS", voltage_battery=13_800)
        assert (await h.expect(0.5)).command == {}
    h.telemetry("SYS_STATUS", voltage_battery=13_800)
    command = await h.expect(0.5)  # t = 3.0 s: low for 2 s
    assert command.command == {
        Dof.HEAVE: -0.6,
        Dof.SURGE: 0.0,
        Dof.SWAY: 0.0,
    }  # heave is positive down
    assert h.behaviour.error == 1.0


async def test_a_sag_that_recovers_does_not_trigger() -> None:
    h = BehaviourHarness(LowBatterySurface, {"low_v": 14.0, "hold_s": 2.0})
    h.behaviour.activate()
    for volts in (13_500, 13_600, 15_000, 13_500, 13_500, 15_100):
        h.telemetry("SYS_STATUS", voltage_battery=volts)
        assert (await h.expect(0.5)).command == {}


async def test_an_old_reading_is_unknown_and_commands_nothing() -> None:
    h = BehaviourHarness(LowBatterySurface, {"max_age_s": 5.0})
    h.behaviour.activate()
    h.telemetry("SYS_STATUS", voltage_battery=15_000)
    assert await h.step(5.5) is None  # older than max_age_s
    assert h.behaviour.error is None
    h.telemetry("SYS_STATUS", voltage_battery=65_535)  # MAVLink's "not known"
    assert await h.step(0.1) is None


async def test_holds_just_below_the_surface() -> None:
    h = BehaviourHarness(LowBatterySurface, {"hold_s": 0.0, "surface_depth_m": 0.3})
    h.behaviour.activate()
    h.telemetry("SYS_STATUS", voltage_battery=13_000)
    h.depth(1.2)
    assert (await h.expect(0.05)).command[Dof.HEAVE] == -0.6  # up
    h.depth(0.29)
    assert (await h.expect(0.05)).command[Dof.HEAVE] == 0.0  # there: ALT_HOLD holds it
    assert (await h.expect(1.0)).command[Dof.HEAVE] == -0.6  # depth unknown: keep going up
