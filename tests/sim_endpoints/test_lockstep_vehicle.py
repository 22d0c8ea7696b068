"""The emulated autopilot driving the real physics, in lockstep on a virtual clock."""

from __future__ import annotations

import asyncio
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.clock import VirtualClock
from rovapp.sim.autopilot import Mode
from rovapp.sim.config import SimConfig
from rovapp.sim.runner import SimRunner
from tests.sim_endpoints.conftest import Lockstep
from tests.sim_endpoints.gcs import Gcs

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


async def _armed(ls: Lockstep) -> None:
    await ls.hold(0.5)
    ls.gcs.arm()
    await ls.hold(0.2)
    assert ls.gcs.ack(ARM) == mavlink.MAV_RESULT_FAILED  # still booting: "Arm: Battery 1 unhealthy"
    assert "Arm: Battery 1 unhealthy" in ls.gcs.texts()
    await ls.hold(1.5)
    ls.gcs.arm()
    await ls.hold(0.1, ls.gcs.rc)
    assert ls.gcs.ack(ARM) == mavlink.MAV_RESULT_ACCEPTED
    assert ls.runner.autopilot.armed


async def test_forward_stick_drives_the_vehicle_forward(lockstep: Lockstep) -> None:
    ls = lockstep
    await _armed(ls)
    x0, y0, _ = ls.runner.sim.truth().position
    yaw = ls.runner.sim.state.attitude[2]
    await ls.hold(3.0, lambda: ls.gcs.rc(1500, 1500, 1500, 1500, 1700))
    x1, y1, _ = ls.runner.sim.truth().position
    along = (x1 - x0) * math.cos(yaw) + (y1 - y0) * math.sin(yaw)
    across = -(x1 - x0) * math.sin(yaw) + (y1 - y0) * math.cos(yaw)
    assert along > 0.2
    assert abs(across) < 0.25 * along
    servo = ls.gcs.last("SERVO_OUTPUT_RAW")
    assert (servo.servo1_raw, servo.servo2_raw, servo.servo3_raw, servo.servo4_raw) == (
        1300,
        1300,
        1700,
        1700,
    )


async def test_yaw_stick_turns_and_alt_hold_keeps_depth_and_heading(lockstep: Lockstep) -> None:
    ls = lockstep
    await _armed(ls)
    await ls.hold(1.5, lambda: ls.gcs.rc(1500, 1500, 1300))  # dive in MANUAL
    ls.gcs.set_mode(Mode.ALT_HOLD)
    await ls.hold(0.1, ls.gcs.rc)
    assert ls.gcs.ack(mavlink.MAV_CMD_DO_SET_MODE) == mavlink.MAV_RESULT_ACCEPTED
    await ls.hold(3.0, ls.gcs.rc)  # settle
    depths, headings = [], []
    for _ in range(8):
        await ls.hold(1.0, ls.gcs.rc)
        hud = ls.gcs.last("VFR_HUD")
        depths.append(-hud.alt)
        headings.append(ls.runner.sim.state.attitude[2])
    assert max(depths) - min(depths) < 0.05  # held while the vehicle is positively buoyant
    assert max(headings) - min(headings) < math.radians(2.0)
    assert ls.gcs.last("HEARTBEAT").custom_mode == Mode.ALT_HOLD
    # the buoyancy is fought with a steady push down on the vertical thrusters
    servo = ls.gcs.last("SERVO_OUTPUT_RAW")
    assert servo.servo5_raw > 1510 and servo.servo6_raw > 1510
    # a yaw stick turns at a steady rate, then the heading is held again
    yaw0 = ls.runner.sim.state.attitude[2]
    await ls.hold(2.0, lambda: ls.gcs.rc(1500, 1500, 1500, 1600))
    rate = math.degrees(ls.gcs.last("ATTITUDE").yawspeed)
    assert 15.0 < rate < 60.0
    turned = math.degrees(math.remainder(ls.runner.sim.state.attitude[2] - yaw0, 2 * math.pi))
    assert turned > 20.0
    await ls.hold(4.0, ls.gcs.rc)
    assert abs(math.degrees(ls.gcs.last("ATTITUDE").yawspeed)) < 2.0
    assert max(depths) - (-ls.gcs.last("VFR_HUD").alt) < 0.1


async def test_pilot_input_failsafe_disarms_and_goes_neutral(lockstep: Lockstep) -> None:
    ls = lockstep
    await _armed(ls)
    await ls.hold(1.0, lambda: ls.gcs.rc(1500, 1500, 1500, 1500, 1700))
    assert ls.runner.sim.motor_pwm[0] == 1300
    await ls.hold(2.8)  # heartbeats only: no pilot input
    assert ls.runner.autopilot.armed
    await ls.hold(0.4)
    assert not ls.runner.autopilot.armed
    assert ls.gcs.texts()[-2:] == ["Lost manual control", "Disarming motors"]
    assert ls.runner.sim.motor_pwm == (1500.0,) * 6
    await ls.hold(1.1)
    hb = ls.gcs.last("HEARTBEAT")
    assert (hb.base_mode, hb.system_status) == (81, mavlink.MAV_STATE_CRITICAL)
    await ls.hold(1.1, ls.gcs.rc)  # input resumes: the failsafe clears
    assert ls.gcs.last("HEARTBEAT").system_status == mavlink.MAV_STATE_STANDBY


async def test_override_semantics_and_sysid_gate(lockstep: Lockstep) -> None:
    ls = lockstep
    other = Gcs(ls.runner.memory_link("mavlink"), sysid=200)
    await _armed(ls)
    ap = ls.runner.autopilot
    ls.gcs.rc(1500, 1500, 1500, 1500, 1700)
    await ls.clock.advance(0.05)
    assert ap.channels(ls.clock.now())[4] == 1700
    ls.gcs.rc(65535, 65535, 65535, 65535, 65535, 1600)  # 65535: leave the channel as it is
    await ls.clock.advance(0.05)
    assert ap.channels(ls.clock.now())[4:6] == [1700, 1600]
    ls.gcs.rc(
        65535, 65535, 65535, 65535, 0, 65535, 65535, 65535
    )  # 0: release to the receiver; there is none, so (real firmware, SIM_RC_FAIL=1) the
    # last override stays until RC_OVERRIDE_TIME
    await ls.clock.advance(0.05)
    assert ap.channels(ls.clock.now())[4:6] == [1700, 1600]
    ls.gcs.rc(65535, 65535, 65535, 65535, 1500, 65535, 65535, 65535)
    await ls.clock.advance(0.05)
    assert ap.channels(ls.clock.now())[4:6] == [1500, 1600]
    other.rc(1500, 1500, 1500, 1500, 1900)
    other.manual(x=1000)
    ls.gcs.manual(x=1000, target=2)
    await ls.clock.advance(0.05)
    assert ap.channels(ls.clock.now())[4] == 1500
    assert ap.ignored_inputs == 3
    ls.gcs.manual(x=500, y=-500, z=1000, r=250)
    await ls.clock.advance(0.05)
    assert ap.channels(ls.clock.now()) == [1500, 1500, 1700, 1550, 1600, 1400, 1500, 1500]
    await ls.hold(2.9)  # the 3 s override timeout, measured from the last MANUAL_CONTROL
    assert ap.channels(ls.clock.now())[2] == 1700
    await ls.clock.advance(0.1)
    assert ap.channels(ls.clock.now()) == [1500] * 8


async def test_message_interval_requests(lockstep: Lockstep) -> None:
    ls = lockstep
    g = ls.gcs
    await ls.hold(1.0)
    g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 20_000)
    g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_VFR_HUD, -1)
    g.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 20_000)
    await ls.hold(0.1)
    results = [m.result for m in g.by_type["COMMAND_ACK"]]
    assert results == [
        mavlink.MAV_RESULT_ACCEPTED,
        mavlink.MAV_RESULT_ACCEPTED,
        mavlink.MAV_RESULT_FAILED,
    ]
    n_att, n_hud = len(g.by_type["ATTITUDE"]), len(g.by_type["VFR_HUD"])
    await ls.hold(2.0)
    assert abs(len(g.by_type["ATTITUDE"]) - n_att - 100) <= 1
    assert len(g.by_type["VFR_HUD"]) == n_hud
    g.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE)
    await ls.hold(0.1)
    assert g.last("MESSAGE_INTERVAL").interval_us == 20_000


async def test_ground_truth_goes_on_sim_only_messages(lockstep: Lockstep) -> None:
    ls = lockstep
    await ls.hold(1.0)
    truth = ls.runner.sim.truth()
    gt = [m for m in ls.gcs.by_type["DEBUG_VECT"] if m.name == "GT_NED"][-1]
    assert (gt.x, gt.y, gt.z) == tuple(pytest_approx(v) for v in truth.position)
    label = [m for m in ls.gcs.by_type["DEBUG_VECT"] if m.name == "GT_WALL"][-1]
    assert (label.x, label.y) == (truth.followed_wall, truth.label)
    assert ls.gcs.last("SIMSTATE").yaw == pytest_approx(truth.attitude[2])


def pytest_approx(v: float) -> object:
    import pytest

    return pytest.approx(v, abs=0.02)


async def _session(seed: int) -> list[bytes]:
    clock = VirtualClock()
    runner = SimRunner(SimConfig(seed=seed), clock, serve=False)
    ready = asyncio.Event()
    async with asyncio.TaskGroup() as tg:
        tg.create_task(runner.run(ready), name="test.sim")
        await ready.wait()
        gcs = Gcs(runner.memory_link("mavlink"))
        ls = Lockstep(clock, runner, gcs)
        await ls.hold(2.2)
        gcs.arm()
        await ls.hold(2.0, lambda: gcs.rc(1500, 1500, 1400, 1550, 1650, 1450))
        runner.stop()
    return gcs.raw


async def test_lockstep_is_deterministic_for_a_seed() -> None:
    a, b = await _session(7), await _session(7)
    assert len(a) > 100
    assert a == b


async def test_pressure_to_depth_follows_ardusub(lockstep: Lockstep) -> None:
    """Contract §6: 97.9 hPa per metre of VFR_HUD depth (1000 kg/m³ × g, BARO_SPEC_GRAV = 1)."""
    import numpy as np

    ls = lockstep
    await _armed(ls)
    g = ls.gcs
    g.command(
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE2, 100_000
    )
    pairs: list[tuple[float, float, float]] = []
    for i in range(30):
        await ls.hold(0.1, lambda: g.rc(1500, 1500, 1300))
        if i >= 10:  # at the steady descent speed the 50 ms Bar30 sampling is a fixed offset
            gt = [m for m in g.by_type["DEBUG_VECT"] if m.name == "GT_NED"][-1]
            pairs.append((g.last("SCALED_PRESSURE2").press_abs, -g.last("VFR_HUD").alt, gt.z))
    press, depth, true_z = (np.array(c) for c in zip(*pairs, strict=True))
    assert depth.max() - depth.min() > 1.0  # it dived
    slope, _ = np.polyfit(depth, press, 1)
    assert slope == pytest_approx_rel(98.0665, 0.01)
    # the salty tank (1028 kg/m³) reads 2.8 % deep with BARO_SPEC_GRAV = 1, as the vehicle would
    ratio = np.polyfit(true_z, depth, 1)[0]
    assert ratio == pytest_approx_rel(1.028, 0.01)
    assert g.last("SCALED_PRESSURE2").temperature == pytest_approx_rel(
        100 * ls.runner.config.tank.water_temperature_c, 0.02
    )


def pytest_approx_rel(v: float, rel: float) -> object:
    import pytest

    return pytest.approx(v, rel=rel)


def test_garbage_on_the_mavlink_link_is_skipped_and_counted() -> None:
    from rovapp.sim.autopilot import ArduSubEmulator
    from rovapp.sim.engine import Simulation

    ap = ArduSubEmulator(Simulation(SimConfig()), boot_time=0.0)
    enc = mavlink.MAVLink(None, 255, 190)
    arm = enc.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc)
    ap.tick(3.0)
    ap.drain()
    ap.feed(b"Init ArduSub V4.7.0-dev\n" + bytes(arm), 3.0, link="a")
    parser = mavlink.MAVLink(None, 255, 190)
    acks = [
        m for d in ap.drain() for m in parser.parse_buffer(d) or [] if m.get_type() == "COMMAND_ACK"
    ]
    assert [(a.command, a.result) for a in acks] == [(ARM, mavlink.MAV_RESULT_ACCEPTED)]
    assert ap.armed and ap.bad_frames > 0


def test_the_emulator_numbers_its_frames_as_ardusub_does() -> None:
    from rovapp.sim.autopilot import ArduSubEmulator
    from rovapp.sim.engine import Simulation

    ap = ArduSubEmulator(Simulation(SimConfig()), boot_time=0.0)
    frames: list[bytes] = []
    t = 0.0
    while len(frames) < 300:
        t += 0.01
        ap.tick(t)
        frames += ap.drain()
    parser = mavlink.MAVLink(None, 255, 190)
    seqs = [m.get_seq() for f in frames for m in parser.parse_buffer(f) or []]
    assert len(seqs) == len(frames)
    assert seqs == [i % 256 for i in range(len(seqs))]
