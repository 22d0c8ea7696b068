"""Direct-thruster mode: allocation, T200 inversion, and the DO_MOTOR_TEST frames it sends."""

from __future__ import annotations

import asyncio

import pytest
from pydantic import ValidationError

from rovapp.messages import FusedCommand, Topics
from rovapp.sim.t200_chart import PWM_START_US, PWM_STEP_US, THRUST_KGF_BY_VOLTAGE
from rovapp.vehicle import OutputStage, VehicleConfig
from rovapp.vehicle.config import DirectThrusterConfig
from rovapp.vehicle.fakes import FakeArduSub
from rovapp.vehicle.thrusters import MotorTestWriter, T200Inverse, allocate

from .conftest import fake_rig, run_until


def chart_kgf(pwm: float, voltage: float = 16.0) -> float:
    kgf = THRUST_KGF_BY_VOLTAGE[voltage]
    x = (pwm - PWM_START_US) / PWM_STEP_US
    i = min(int(x), len(kgf) - 2)
    return kgf[i] + (kgf[i + 1] - kgf[i]) * (x - i)


def sign(x: float) -> int:
    return (x > 1e-12) - (x < -1e-12)


@pytest.mark.parametrize(
    ("cmd", "contract_gain"),
    [
        # signs of the contract's measured d(servo)/d(channel) rows (servo1..6)
        (FusedCommand(0.0, surge=0.4), (-1, -1, 1, 1, 0, 0)),
        (FusedCommand(0.0, sway=0.4), (1, -1, 1, -1, 0, 0)),
        (FusedCommand(0.0, yaw=0.4), (1, -1, -1, 1, 0, 0)),
        (FusedCommand(0.0, heave=-0.4), (0, 0, 0, 0, -1, -1)),  # up = ch3 above 1500
    ],
)
def test_allocation_agrees_with_the_measured_mixer(
    cmd: FusedCommand, contract_gain: tuple[int, ...]
) -> None:
    assert tuple(sign(u) for u in allocate(cmd)) == contract_gain


def test_allocation_keeps_direction_when_saturated() -> None:
    u = allocate(FusedCommand(0.0, surge=1.0, yaw=0.5))
    assert max(abs(x) for x in u) == pytest.approx(1.0)
    # motor 4 gets surge+yaw = 1.5 unscaled, motor 1 gets -1+0.5: ratio kept
    assert u[3] / u[0] == pytest.approx(1.5 / -0.5)
    assert allocate(FusedCommand(0.0, surge=float("nan"))) == [0.0] * 6


def test_t200_inverse_round_trips_and_is_symmetric() -> None:
    curve = T200Inverse(16.0, 0.8)
    assert curve.pwm(0.0) == 1500
    for u in (0.1, 0.3, 0.6, 1.0):
        fwd, rev = curve.pwm(u), curve.pwm(-u)
        assert fwd > 1500 > rev
        assert chart_kgf(fwd) == pytest.approx(u * curve.limit_kgf, abs=0.03)
        assert chart_kgf(rev) == pytest.approx(-u * curve.limit_kgf, abs=0.03)
    pwms = [curve.pwm(i / 20) for i in range(-20, 21)]
    assert pwms == sorted(pwms)
    with pytest.raises(ValueError, match="no T200 chart"):
        T200Inverse(15.0, 1.0)


def test_config_rules() -> None:
    with pytest.raises(ValidationError, match="2 V steps"):
        DirectThrusterConfig(battery_voltage=15.0)


async def test_motor_tests_per_cycle_then_neutral_on_stop() -> None:
    config = VehicleConfig(direct_thrusters=True, streams={})
    async with fake_rig(config, FakeArduSub()) as rig:
        await run_until(rig.clock, lambda: rig.link.link_up)
        arm = asyncio.create_task(rig.link.arm())
        await run_until(rig.clock, arm.done)
        writer = MotorTestWriter(rig.link, config.output, config.thrusters)
        stage = OutputStage(rig.link, rig.bus, rig.clock, config.output, writer=writer)
        task = asyncio.create_task(stage.run())
        rig.tasks.append(task)
        for _ in range(10):
            rig.bus.publish(Topics.FUSED, FusedCommand(rig.clock.now(), surge=0.5))
            await rig.clock.advance(0.05)
        expected = writer.pwms(FusedCommand(0.0, surge=0.5))
        assert expected[0] < 1500 < expected[2]
        latest = {motor: pwm for _, motor, pwm in rig.fake.motor_tests}
        assert [latest[m] for m in range(1, 7)] == expected
        assert rig.fake.rc == [1500] * 8  # sticks stay neutral, feeding FS_PILOT_INPUT
        stage.request_stop()
        await run_until(rig.clock, task.done)
        stop = rig.fake.motor_tests[-6:]
        assert sorted(m for _, m, _ in stop) == [1, 2, 3, 4, 5, 6]
        assert {pwm for _, _, pwm in stop} == {1500}
        assert not rig.fake.armed
