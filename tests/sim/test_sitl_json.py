"""ArduPilot's JSON physics protocol: servo frames, state lines, the physics core, the socket.

No firmware here: frames are built as the firmware builds them (``<HHI16H``) and sent over real
loopback UDP sockets where the socket is under test; tests/sitl runs the real firmware.
"""

from __future__ import annotations

import asyncio
import json
import math
import socket
import struct

import pytest

from rovapp.clock import VirtualClock
from rovapp.config import SimSection
from rovapp.errors import ConfigError
from rovapp.sim.engine import Simulation
from rovapp.sim.sitl.backend import (
    LockstepDriver,
    SitlProtocolError,
    SitlStalledError,
    open_servo_link,
)
from rovapp.sim.sitl.config import SitlConfig, resolve_launcher
from rovapp.sim.sitl.physics import JsonPhysics
from rovapp.sim.sitl.protocol import (
    MAGIC_16,
    MAGIC_32,
    FrameKind,
    FrameTracker,
    ServoFrame,
    ServoFrameError,
    encode_state,
    parse_servo_frame,
)


def frame_bytes(count: int, pwm: tuple[int, ...] = (1500,) * 16, rate: int = 400) -> bytes:
    """A 16-channel servo frame exactly as SIM_JSON.cpp packs it."""
    return struct.pack("<HHI16H", MAGIC_16, rate, count, *pwm)


def sim_at_rest(**start: float) -> Simulation:
    section = SimSection()
    pose = section.start.model_copy(update={"x_m": 1.5, "y_m": 1.5, "depth_m": 1.0, **start})
    return Simulation(section.model_copy(update={"physics_rate_hz": 400.0, "start": pose}))


# -- frames ------------------------------------------------------------------------------------


def test_parse_16_and_32_channel_frames() -> None:
    frame = parse_servo_frame(frame_bytes(7, tuple(range(1000, 1016)), rate=1200))
    assert frame == ServoFrame(1200, 7, tuple(range(1000, 1016)))
    wide = parse_servo_frame(struct.pack("<HHI32H", MAGIC_32, 400, 3, *([1600] * 32)))
    assert len(wide.pwm) == 32 and wide.frame_count == 3


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"\x1a\x48", "shorter than its header"),
        (struct.pack("<HHI16H", 12345, 400, 0, *([1500] * 16)), "magic 12345"),
        (frame_bytes(0)[:-2], "means 40 bytes"),
        (frame_bytes(0) + b"\x00", "means 40 bytes"),
        (struct.pack("<HHI16H", MAGIC_16, 0, 0, *([1500] * 16)), "frame_rate 0"),
    ],
)
def test_malformed_frames_are_refused(data: bytes, message: str) -> None:
    with pytest.raises(ServoFrameError, match=message):
        parse_servo_frame(data)


def test_tracker_tells_next_repeat_gap_and_restart() -> None:
    tracker = FrameTracker()
    kinds = [tracker.classify(c) for c in (0, 1, 1, 4, 5, 0, 1)]
    assert kinds == [
        FrameKind.NEXT,
        FrameKind.NEXT,
        FrameKind.REPEAT,
        FrameKind.GAP,
        FrameKind.NEXT,
        FrameKind.RESTART,
        FrameKind.NEXT,
    ]
    assert (tracker.frames, tracker.repeats, tracker.gaps, tracker.restarts) == (7, 1, 2, 1)


def test_state_line_is_framed_and_has_no_spaces() -> None:
    line = encode_state(1.5, (0.1, 0.0, -0.2), (0.0, 0.0, -9.81), (1, 2, 3), (0, 0, 0), (0, 0, 1))
    assert line.startswith(b"\n") and line.endswith(b"\n") and b" " not in line
    state = json.loads(line)
    assert state["timestamp"] == 1.5
    assert state["imu"] == {"gyro": [0.1, 0.0, -0.2], "accel_body": [0.0, 0.0, -9.81]}
    assert state["position"] == [1, 2, 3] and state["attitude"] == [0, 0, 1]
    # the firmware's parser reads vectors with sscanf("[%f, %f, %f]"): no spaces still parse
    assert b'"gyro":[0.1,0.0,-0.2]' in line


# -- the physics core ----------------------------------------------------------------------------


def test_steps_follow_the_frame_rate_in_native_steps() -> None:
    physics = JsonPhysics(sim_at_rest())
    assert physics.steps_for(400) == 1
    assert physics.steps_for(100) == 4
    assert physics.steps_for(1200) == 1  # never less than one native step
    assert physics.handle(parse_servo_frame(frame_bytes(0, rate=100))) == pytest.approx(0.01)
    assert json.loads(physics.reply())["timestamp"] == pytest.approx(0.01)


def test_at_rest_the_imu_reads_gravity_and_the_pose_is_ned() -> None:
    sim = sim_at_rest(yaw_deg=30.0)
    physics = JsonPhysics(sim)
    for count in range(40):
        physics.handle(parse_servo_frame(frame_bytes(count)))
    state = json.loads(physics.reply())
    ax, ay, az = state["imu"]["accel_body"]
    # trimmed buoyant: it rises slowly, so the accelerometer reads a little more than g
    assert abs(ax) < 0.05 and abs(ay) < 0.05 and -10.3 < az < -9.7
    assert state["position"][:2] == pytest.approx([1.5, 1.5], abs=1e-3)
    assert state["position"][2] == pytest.approx(sim.state.position[2])
    assert state["attitude"][2] == pytest.approx(math.radians(30.0), abs=1e-3)


def test_forward_thrust_shows_as_forward_specific_force_and_motion() -> None:
    # vectored frame, forward stick 1600 → motors [1400, 1400, 1600, 1600, 1500, 1500] (SITL)
    pwm = (1400, 1400, 1600, 1600, 1500, 1500, *([0] * 10))
    physics = JsonPhysics(sim_at_rest())
    for count in range(200):
        physics.handle(parse_servo_frame(frame_bytes(count, pwm)))
    state = json.loads(physics.reply())
    assert state["velocity"][0] > 0.05  # heading 0: forward is north
    physics.handle(parse_servo_frame(frame_bytes(200, pwm)))
    assert json.loads(physics.reply())["imu"]["accel_body"][0] > 0.0


def test_pwm_zero_is_no_signal_and_leaves_the_thrusters_neutral() -> None:
    sim = sim_at_rest()
    physics = JsonPhysics(sim)
    physics.handle(parse_servo_frame(frame_bytes(0, (0,) * 16)))
    assert sim.motor_pwm == (1500.0,) * 6


def test_repeated_frame_is_answered_again_without_stepping() -> None:
    sim = sim_at_rest()
    physics = JsonPhysics(sim)
    physics.handle(parse_servo_frame(frame_bytes(0)))
    first, t = physics.reply(), sim.state.t
    assert physics.handle(parse_servo_frame(frame_bytes(0))) == 0.0
    assert physics.reply() == first and sim.state.t == t


def test_firmware_restart_puts_the_vehicle_back_at_its_start() -> None:
    pwm = (1400, 1400, 1600, 1600, 1500, 1500, *([0] * 10))
    sim = sim_at_rest()
    physics = JsonPhysics(sim)
    for count in range(400):
        physics.handle(parse_servo_frame(frame_bytes(count, pwm)))
    assert sim.state.position[0] > 1.6
    physics.handle(parse_servo_frame(frame_bytes(0)))  # the count went back: a new firmware
    state = json.loads(physics.reply())
    assert state["position"][0] == pytest.approx(1.5, abs=1e-3)
    assert state["timestamp"] == pytest.approx(0.0025)
    assert physics.tracker.restarts == 1


# -- the socket and the lockstep driver ---------------------------------------------------------


class FakeFirmware:
    """The firmware's side of the JSON socket: sends frames, reads answers (real UDP)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.target = ("127.0.0.1", port)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def answers(self) -> list[bytes]:
        out = []
        while True:
            try:
                out.append(self.sock.recv(4096))
            except BlockingIOError:
                return out

    def close(self) -> None:
        self.sock.close()


async def _driver(clock: VirtualClock, *, stall_s: float = 5.0) -> tuple[LockstepDriver, int]:
    link = await open_servo_link(0)
    assert link._transport is not None
    port = link._transport.get_extra_info("sockname")[1]
    driver = LockstepDriver(
        link,
        JsonPhysics(sim_at_rest()),
        clock,
        clock.advance_to,
        boot_timeout_s=5.0,
        stall_timeout_s=stall_s,
    )
    return driver, port


def test_lockstep_driver_moves_the_clock_frame_by_frame() -> None:
    async def main() -> tuple[float, list[bytes]]:
        clock = VirtualClock()
        driver, port = await _driver(clock)
        fw = FakeFirmware(port)
        try:
            for count in range(4):
                fw.send(frame_bytes(count))
            await driver.advance(0.01)  # four 400 Hz frames
            return clock.now(), fw.answers()
        finally:
            fw.close()
            driver.link.close()

    now, answers = asyncio.run(main())
    assert now == pytest.approx(0.01)
    stamps = [json.loads(a)["timestamp"] for a in answers]
    assert stamps == pytest.approx([0.0025, 0.005, 0.0075, 0.01])


def test_a_malformed_frame_ends_the_run_with_one_clear_error() -> None:
    async def main() -> None:
        clock = VirtualClock()
        driver, port = await _driver(clock)
        fw = FakeFirmware(port)
        try:
            fw.send(frame_bytes(0))
            fw.send(b"\x00" * 40)  # wrong magic
            await driver.advance(1.0)
        finally:
            fw.close()
            driver.link.close()

    with pytest.raises(SitlProtocolError, match="malformed servo frame: servo frame magic 0"):
        asyncio.run(main())


def test_no_frame_within_the_bound_is_a_stall() -> None:
    async def main() -> None:
        clock = VirtualClock()
        driver, port = await _driver(clock, stall_s=0.2)
        fw = FakeFirmware(port)
        try:
            fw.send(frame_bytes(0))
            await driver.advance(1.0)  # one frame, then silence: a wall-clock bound of 0.2 s
        finally:
            fw.close()
            driver.link.close()

    with pytest.raises(SitlStalledError, match=r"for 0.2 s \(stalled\)"):
        asyncio.run(main())


def test_answers_that_never_arrive_end_as_stalled() -> None:
    # the firmware re-sends a frame it got no answer to; after five repeats it is no transient
    async def main() -> None:
        clock = VirtualClock()
        driver, port = await _driver(clock)
        fw = FakeFirmware(port)
        try:
            for _ in range(7):
                fw.send(frame_bytes(3))
            await driver.advance(1.0)
        finally:
            fw.close()
            driver.link.close()

    with pytest.raises(SitlStalledError, match="re-sent frame 3 6 times"):
        asyncio.run(main())


# -- the launcher ---------------------------------------------------------------------------------


def test_a_missing_launcher_names_the_key_and_how_to_build_sitl(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("ROVAPP_SITL", raising=False)
    with pytest.raises(ConfigError, match=r"sim\.sitl\.launcher is empty.*\./waf sub"):
        resolve_launcher(SitlConfig(), "config.toml")
    with pytest.raises(ConfigError, match=r"sim\.sitl\.launcher = '/no/such/ardusub': no such"):
        resolve_launcher(SitlConfig(launcher="/no/such/ardusub"), "config.toml")


def test_demo_without_firmware_is_one_clear_error_and_no_traceback() -> None:
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    env = {k: v for k, v in os.environ.items() if k != "ROVAPP_SITL"}
    proc = subprocess.run(
        [sys.executable, "-m", "rovapp", "demo", "--autopilot", "sitl", "--max-sim-s", "5"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "sim.sitl.launcher" in line]
    assert len(errors) == 1 and "./waf configure --board sitl && ./waf sub" in errors[0]
