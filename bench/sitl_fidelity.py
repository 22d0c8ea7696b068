"""Emulator fidelity, measured: the same open-loop inputs through rovapp's ArduSub emulator and
through the real ArduSub firmware (SITL), both flying the same :class:`Simulation`.

Usage::

    ROVAPP_SITL=../shared/ardusub/run-sitl .venv/bin/python bench/sitl_fidelity.py [--json]
    .venv/bin/python bench/sitl_fidelity.py --autopilot emulator   # the emulator column only

Both runs are lockstep on a :class:`~rovapp.clock.VirtualClock` (deterministic for the
emulator, fast for both): the emulator behind ``SimRunner.memory_link("mavlink")``, the firmware
behind the JSON physics backend (:class:`~rovapp.sim.sitl.backend.LockstepDriver`, one physics
step per 400 Hz servo frame) with its SERIAL0 TCP port as the GCS link. The GCS is a pymavlink
codec (sysid 255, compid 190) sending a 1 Hz HEARTBEAT and RC_CHANNELS_OVERRIDE at 25 Hz, as
rovapp's output stage does. What the vehicle did is read from ``Simulation.state`` (ground
truth); what the autopilot said (ACKs, HEARTBEATs, stream rates) from the MAVLink it sent,
stamped with the virtual time it was read at.

The physics is the project's ``config.toml`` ``[sim]`` (the demo's vehicle) at 400 Hz in a
40 m × 40 m × 10 m tank, starting in its middle at the surface, level, heading north, at rest.
ArduSub zeroes its depth sensor at boot, so both autopilots boot there; the sequence then arms
in MANUAL, descends to the working depth (3 m, deep enough that MANUAL and STABILIZE runs, where
the positively buoyant vehicle rises, stay under water) and enters ALT_HOLD. Every test starts
from ALT_HOLD holding that depth at rest (restored between tests), and every number is measured
here. Without a firmware (``$ROVAPP_SITL`` unset or missing) the SITL column is skipped with a
message saying so.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Awaitable, Callable, Iterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.clock import VirtualClock
from rovapp.config import load_config
from rovapp.demo.lockstep import LockstepSelector
from rovapp.sim.config import SimConfig, StartPose
from rovapp.sim.engine import Simulation
from rovapp.sim.runner import SimRunner
from rovapp.sim.sitl.config import LAUNCHER_ENV, SitlConfig

M = mavlink
ROOT: Final = Path(__file__).resolve().parent.parent
#: The depth every test starts from (m).
WORK_DEPTH: Final = 3.0
#: RC override rate (rovapp's output stage sends at this order of rate).
OVERRIDE_HZ: Final = 25.0
#: Ground-truth sample period (s).
SAMPLE_S: Final = 0.02
MODE_MANUAL: Final = 19
MODE_STABILIZE: Final = 0
MODE_ALT_HOLD: Final = 2
#: Streams whose rates are compared, and the interval each is set to by SET_MESSAGE_INTERVAL.
STREAMS: Final[dict[str, int]] = {
    "ATTITUDE": 20_000,
    "VFR_HUD": 50_000,
    "SCALED_PRESSURE2": 100_000,
    "SERVO_OUTPUT_RAW": 100_000,
    "RC_CHANNELS": 100_000,
    "HEARTBEAT": 500_000,
}
_MSG_IDS: Final = {
    "ATTITUDE": M.MAVLINK_MSG_ID_ATTITUDE,
    "VFR_HUD": M.MAVLINK_MSG_ID_VFR_HUD,
    "SCALED_PRESSURE2": M.MAVLINK_MSG_ID_SCALED_PRESSURE2,
    "SERVO_OUTPUT_RAW": M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    "RC_CHANNELS": M.MAVLINK_MSG_ID_RC_CHANNELS,
    "HEARTBEAT": M.MAVLINK_MSG_ID_HEARTBEAT,
}

Advance = Callable[[float], Awaitable[None]]


def sim_config() -> SimConfig:
    """The demo's ``[sim]`` in a tank large enough that no test reaches a wall."""
    base = load_config(ROOT / "config.toml").root.sim
    tank = base.tank.model_copy(update={"length_x_m": 40.0, "width_y_m": 40.0, "depth_m": 10.0})
    start = StartPose(x_m=20.0, y_m=20.0, depth_m=0.0, yaw_deg=0.0)
    return base.model_copy(update={"tank": tank, "start": start, "physics_rate_hz": 400.0})


# -- the GCS ---------------------------------------------------------------------------------


class _Writer:
    """The file pymavlink's ``MAVLink.send`` writes to: hands each frame to the transport."""

    def __init__(self, write: Callable[[bytes], None]) -> None:
        self._write = write

    def write(self, data: bytes) -> None:
        self._write(bytes(data))


class Gcs:
    """A pymavlink-codec GCS (sysid 255, compid 190) that stamps what it reads with virtual time.

    Args:
        clock: the run's clock.
        write: sends one MAVLink frame to the autopilot.
    """

    def __init__(self, clock: VirtualClock, write: Callable[[bytes], None]) -> None:
        self.clock = clock
        self.mav = M.MAVLink(_Writer(write), 255, 190)
        self.mav.robust_parsing = True
        #: (virtual time, message) of everything the vehicle (sysid 1) sent.
        self.log: list[tuple[float, Any]] = []
        #: RC channels 1..8 the override task sends; None: send no override.
        self.rc: list[int] | None = [1500] * 8
        #: Virtual time of the last RC_CHANNELS_OVERRIDE sent.
        self.last_override = 0.0

    def feed(self, data: bytes) -> None:
        """Decode bytes from the autopilot."""
        now = self.clock.now()
        for msg in self.mav.parse_buffer(data) or ():
            if msg.get_type() != "BAD_DATA" and msg.get_srcSystem() == 1:
                self.log.append((now, msg))

    def send(self, msg: Any) -> None:
        """Send one message (pymavlink numbers it)."""
        self.mav.send(msg)

    def command(self, command: int, *params: float) -> float:
        """Send a COMMAND_LONG to 1/1; returns the time it was sent."""
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        return self.clock.now()

    def since(self, t0: float, mtype: str) -> Iterator[tuple[float, Any]]:
        """Messages of ``mtype`` received at or after ``t0``."""
        return ((t, m) for t, m in self.log if t >= t0 and m.get_type() == mtype)

    def ack(self, t0: float, command: int) -> tuple[float, int] | None:
        """(time, result) of the first COMMAND_ACK for ``command`` since ``t0``."""
        for t, m in self.since(t0, "COMMAND_ACK"):
            if m.command == command:
                return t, int(m.result)
        return None

    async def heartbeats(self) -> None:
        """The GCS HEARTBEAT at 1 Hz (keeps the firmware's GCS failsafe quiet)."""
        while True:
            self.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            await self.clock.sleep(1.0)

    async def overrides(self) -> None:
        """RC_CHANNELS_OVERRIDE at :data:`OVERRIDE_HZ` with :attr:`rc` (none while it is None)."""
        while True:
            if self.rc is not None:
                self.send(M.MAVLink_rc_channels_override_message(1, 1, *self.rc))
                self.last_override = self.clock.now()
            await self.clock.sleep(1.0 / OVERRIDE_HZ)


# -- the two rigs ----------------------------------------------------------------------------


@dataclass
class Rig:
    """One autopilot on one simulated vehicle: its clock, physics, GCS and time driver."""

    name: str
    clock: VirtualClock
    sim: Simulation
    gcs: Gcs
    advance: Advance
    #: Ground-truth samples: (t, depth, yaw unwrapped deg, r deg/s, u, v, climb m/s, motors).
    samples: list[tuple[float, float, float, float, float, float, float, tuple[float, ...]]] = (
        field(default_factory=list)
    )

    async def sampler(self) -> None:
        """Record the ground truth every :data:`SAMPLE_S`."""
        unwrapped: float | None = None
        while True:
            st = self.sim.state
            yaw = math.degrees(st.attitude[2])
            if unwrapped is None:
                unwrapped = yaw
            else:
                unwrapped += math.remainder(yaw - unwrapped, 360.0)
            m = self.sim.rotation
            u, v, w = st.velocity
            down = m[6] * u + m[7] * v + m[8] * w
            self.samples.append(
                (
                    self.clock.now(),
                    st.position[2],
                    unwrapped,
                    math.degrees(st.rates[2]),
                    u,
                    v,
                    -down,
                    tuple(self.sim.motor_pwm),
                )
            )
            await self.clock.sleep(SAMPLE_S)

    def window(
        self, t0: float, t1: float
    ) -> list[tuple[float, float, float, float, float, float, float, tuple[float, ...]]]:
        """Samples with ``t0 <= t < t1``."""
        return [s for s in self.samples if t0 <= s[0] < t1]

    def depth(self) -> float:
        """True depth now (m)."""
        return self.sim.state.position[2]


def _advancer(selector: LockstepSelector, clock: VirtualClock) -> Advance:
    async def advance_to(target: float) -> None:
        await selector.advance_to(clock, target)

    return advance_to


@asynccontextmanager
async def emulator_rig(selector: LockstepSelector, config: SimConfig) -> Any:
    """rovapp's emulator behind an in-memory MAVLink link, in lockstep."""
    clock = VirtualClock()
    # SITL's default SIM_RC_FAIL=0 is a simulated RC receiver: the emulator gets one too, so
    # neither fires the pilot-input failsafe when the overrides stop
    runner = SimRunner(config, clock, serve=False, rc_receiver=True)
    end = runner.memory_link("mavlink")
    gcs = Gcs(clock, end.send_nowait)
    advance_to = _advancer(selector, clock)

    async def advance(delta: float) -> None:
        await advance_to(clock.now() + delta)

    async def reader() -> None:
        while True:
            gcs.feed(await end.recv())

    rig = Rig("emulator", clock, runner.sim, gcs, advance)
    tasks = [
        asyncio.create_task(runner.run(asyncio.Event())),
        asyncio.create_task(reader()),
        asyncio.create_task(rig.sampler()),
    ]
    try:
        yield rig
    finally:
        runner.stop()
        for task in tasks[1:]:
            task.cancel()
        await advance(runner.frame_dt)
        await asyncio.gather(*tasks, return_exceptions=True)


@asynccontextmanager
async def sitl_rig(selector: LockstepSelector, config: SimConfig) -> Any:
    """The real firmware on the JSON physics backend, its SERIAL0 TCP port as the GCS link."""
    from rovapp.sim.sitl.backend import LockstepDriver, watch_firmware  # noqa: PLC0415
    from rovapp.sim.sitl.physics import JsonPhysics  # noqa: PLC0415
    from rovapp.sim.sitl.session import SitlSession  # noqa: PLC0415

    sitl_config = SitlConfig()
    clock = VirtualClock()
    sim = Simulation(config)
    async with SitlSession(sitl_config) as sitl:
        driver = LockstepDriver(
            sitl.link,
            JsonPhysics(sim),
            clock,
            _advancer(selector, clock),
            boot_timeout_s=sitl_config.boot_timeout_s,
            stall_timeout_s=sitl_config.stall_timeout_s,
        )
        watcher = asyncio.create_task(watch_firmware(sitl.firmware, sitl.link))
        await driver.advance(1.0)  # the firmware boots and opens its ports (as lockstep.py)
        writer: asyncio.StreamWriter | None = None
        for _ in range(50):
            try:
                reader, writer = await asyncio.open_connection("127.0.0.1", sitl.ports.serial0)
                break
            except OSError:
                await driver.advance(0.2)
        if writer is None:
            raise RuntimeError("the firmware's SERIAL0 TCP port never accepted a connection")
        gcs = Gcs(clock, writer.write)

        async def read() -> None:
            while data := await reader.read(65536):
                gcs.feed(data)

        rig = Rig("firmware", clock, sim, gcs, driver.advance)
        tasks = [asyncio.create_task(read()), asyncio.create_task(rig.sampler())]
        try:
            yield rig
        finally:
            for task in tasks:
                task.cancel()
            writer.close()
            watcher.cancel()
            await asyncio.gather(*tasks, watcher, return_exceptions=True)


# -- the measurements ------------------------------------------------------------------------


async def wait_until(rig: Rig, pred: Callable[[], bool], within: float, step: float = 0.01) -> bool:
    """Advance in ``step`` s until ``pred()`` holds (True) or ``within`` s passed (False)."""
    end = rig.clock.now() + within
    while rig.clock.now() < end:
        if pred():
            return True
        await rig.advance(step)
    return pred()


def _heartbeat_after(rig: Rig, t0: float, test: Callable[[Any], bool]) -> float | None:
    for t, m in rig.gcs.since(t0, "HEARTBEAT"):
        if test(m):
            return t
    return None


async def change(
    rig: Rig, command: int, params: tuple[float, ...], test: Callable[[Any], bool]
) -> tuple[int, float | None, float | None]:
    """Send a command, wait for its ACK and a HEARTBEAT passing ``test``.

    Returns:
        (result, ACK latency s, HEARTBEAT latency after the command s).
    """
    t0 = rig.gcs.command(command, *params)
    await wait_until(rig, lambda: rig.gcs.ack(t0, command) is not None, 3.0, 0.0025)
    ack = rig.gcs.ack(t0, command)
    if ack is None:
        return -1, None, None
    if ack[1] != M.MAV_RESULT_ACCEPTED:
        return ack[1], ack[0] - t0, None
    await wait_until(rig, lambda: _heartbeat_after(rig, t0, test) is not None, 3.0, 0.0025)
    hb = _heartbeat_after(rig, t0, test)
    return ack[1], ack[0] - t0, None if hb is None else hb - t0


async def set_mode(rig: Rig, mode: int, out: dict[str, list[float]]) -> None:
    """DO_SET_MODE (retried while refused: the firmware needs its depth sensor for ALT_HOLD)."""
    for _ in range(30):
        result, ack, hb = await change(
            rig, M.MAV_CMD_DO_SET_MODE, (1.0, float(mode)), lambda m: m.custom_mode == mode
        )
        if result == M.MAV_RESULT_ACCEPTED:
            if ack is not None:
                out.setdefault("mode_ack", []).append(ack)
            if hb is not None:
                out.setdefault("mode_hb", []).append(hb)
            return
        await rig.advance(1.0)
    raise RuntimeError(f"{rig.name}: mode {mode} refused for 30 s")


def _rc(**channels: int) -> list[int]:
    values = [1500] * 8
    names = {"throttle": 2, "yaw": 3, "forward": 4, "lateral": 5}
    for name, value in channels.items():
        values[names[name]] = value
    return values


async def goto_depth(rig: Rig, target: float = WORK_DEPTH, settle: float = 4.0) -> None:
    """In ALT_HOLD, throttle to ``target`` ± 3 cm, then neutral sticks for ``settle`` s."""
    for _ in range(3):
        end = rig.clock.now() + 40.0
        while rig.clock.now() < end:
            error = rig.depth() - target
            if abs(error) < 0.03:
                break
            rig.gcs.rc = _rc(throttle=1350 if error < 0 else 1650)
            await rig.advance(0.02)
        rig.gcs.rc = _rc()
        await rig.advance(settle)
        if abs(rig.depth() - target) < 0.1:
            return


def _mean(values: list[float]) -> float | None:
    return statistics.fmean(values) if values else None


def _first(samples: list[Any], index: int, threshold: float, t0: float) -> float | None:
    for s in samples:
        if abs(s[index]) >= abs(threshold):
            return float(s[0] - t0)
    return None


async def yaw_step(rig: Rig, pwm: int, out: dict[str, Any], key: str) -> None:
    """ch4 = ``pwm`` for 4 s, then neutral for 4 s; yaw rate and heading from ground truth."""
    t0 = rig.clock.now()
    rig.gcs.rc = _rc(yaw=pwm)
    await rig.advance(4.0)
    t1 = rig.clock.now()
    rig.gcs.rc = _rc()
    await rig.advance(4.0)
    t2 = rig.clock.now()
    step = rig.window(t0, t1)
    steady = _mean([s[3] for s in rig.window(t1 - 2.0, t1)])
    out[f"{key}_rate"] = steady
    if steady:
        a, b = _first(step, 3, 0.1 * steady, t0), _first(step, 3, 0.9 * steady, t0)
        out[f"{key}_rise"] = None if a is None or b is None else b - a
    after = rig.window(t1, t2)
    if after and steady:
        h0 = after[0][2]
        sign = math.copysign(1.0, steady)
        out[f"{key}_overshoot"] = max(sign * (s[2] - h0) for s in after)
        out[f"{key}_final"] = sign * (after[-1][2] - h0)
        out[f"{key}_hold_drift"] = sign * (after[-1][2] - rig.window(t2 - 2.0, t2)[0][2])
        still = next((s[0] - t1 for s in after if abs(s[3]) < 1.0), None)
        out[f"{key}_stop"] = still


async def climb_step(rig: Rig, pwm: int, out: dict[str, Any], key: str) -> None:
    """ALT_HOLD, ch3 = ``pwm`` for 5 s: the steady climb rate (m/s, up +)."""
    t0 = rig.clock.now()
    rig.gcs.rc = _rc(throttle=pwm)
    await rig.advance(5.0)
    t1 = rig.clock.now()
    rig.gcs.rc = _rc()
    out[f"{key}_rate"] = _mean([s[6] for s in rig.window(t1 - 2.0, t1)])
    out[f"{key}_rise"] = None
    steady = out[f"{key}_rate"]
    if steady:
        out[f"{key}_rise"] = _first(rig.window(t0, t1), 6, 0.9 * steady, t0)
    await rig.advance(1.0)


async def translate_step(rig: Rig, channel: str, out: dict[str, Any], key: str) -> None:
    """MANUAL, ch5/ch6 = 1600 for 8 s: steady speed and the 63 % time constant."""
    index = 4 if channel == "forward" else 5
    t0 = rig.clock.now()
    rig.gcs.rc = _rc(**{channel: 1600})
    await rig.advance(8.0)
    t1 = rig.clock.now()
    rig.gcs.rc = _rc()
    steady = _mean([float(s[index]) for s in rig.window(t1 - 2.0, t1)])  # type: ignore[arg-type]
    out[f"{key}_speed"] = steady
    out[f"{key}_tau"] = _first(rig.window(t0, t1), index, 0.632 * steady, t0) if steady else None
    await rig.advance(4.0)


def _acked(gcs: Gcs, sent: float, command: int) -> bool:
    return gcs.ack(sent, command) is not None


def _rates(rig: Rig, t0: float, t1: float) -> dict[str, float]:
    counts = dict.fromkeys(STREAMS, 0)
    for t, m in rig.gcs.log:
        if t0 <= t < t1 and m.get_type() in counts:
            counts[m.get_type()] += 1
    return {name: n / (t1 - t0) for name, n in counts.items()}


async def scenario(rig: Rig) -> dict[str, Any]:
    """The whole sequence on one rig; returns every measured number (see the module docstring)."""
    out: dict[str, Any] = {}
    modes: dict[str, list[float]] = {}
    gcs = rig.gcs
    tasks = [asyncio.create_task(gcs.heartbeats()), asyncio.create_task(gcs.overrides())]
    try:
        await wait_until(rig, lambda: any(True for _ in gcs.since(0.0, "HEARTBEAT")), 10.0)
        first_hb = next(t for t, _ in gcs.since(0.0, "HEARTBEAT"))
        # arming, tried every 0.25 s from the first HEARTBEAT until the autopilot accepts it
        for _ in range(240):
            result, ack, hb = await change(
                rig, M.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), lambda m: bool(m.base_mode & 128)
            )
            if result == M.MAV_RESULT_ACCEPTED:
                out["arm_ack"], out["arm_hb"] = ack, hb
                break
            await rig.advance(0.25)
        out["armed_at"] = rig.clock.now()  # both clocks start at power-on (0)
        # default streams: 10 s, nothing requested (from 5 s after the first HEARTBEAT)
        await rig.advance(max(0.0, first_hb + 5.0 - rig.clock.now()))
        t0 = rig.clock.now()
        await rig.advance(10.0)
        for name, hz in _rates(rig, t0, rig.clock.now()).items():
            out[f"default_{name}"] = hz
        # descend in MANUAL, then ALT_HOLD at the working depth
        gcs.rc = _rc(throttle=1300)
        await wait_until(rig, lambda: rig.depth() >= WORK_DEPTH - 0.4, 30.0)
        gcs.rc = _rc()
        await set_mode(rig, MODE_ALT_HOLD, modes)
        await goto_depth(rig, settle=6.0)
        # depth hold: neutral sticks, 20 s
        t0 = rig.clock.now()
        await rig.advance(20.0)
        hold = rig.window(t0, rig.clock.now())
        depths = [s[1] for s in hold]
        out["hold_drift_mm"] = (depths[-1] - depths[0]) * 1000.0
        out["hold_p2p_mm"] = (max(depths) - min(depths)) * 1000.0
        out["hold_pwm"] = _mean([(s[7][4] + s[7][5]) / 2.0 for s in hold])
        # yaw steps in ALT_HOLD; the small ones show where the stick's dead zone ends (the
        # arbiter's yaw stick_deadband must match it, docs/navigation.md)
        for pwm in (1530, 1545, 1560, 1600, 1700):
            await yaw_step(rig, pwm, out, f"ah_yaw{pwm}")
            await goto_depth(rig, settle=2.0)
        # climb and descent in ALT_HOLD
        await climb_step(rig, 1600, out, "climb1600")
        await goto_depth(rig)
        await climb_step(rig, 1400, out, "climb1400")
        await goto_depth(rig)
        # yaw steps in STABILIZE (throttle manual: the vehicle rises while it turns)
        for pwm in (1600, 1700):
            await set_mode(rig, MODE_STABILIZE, modes)
            await yaw_step(rig, pwm, out, f"st_yaw{pwm}")
            await set_mode(rig, MODE_ALT_HOLD, modes)
            await goto_depth(rig, settle=2.0)
        # surge and sway in MANUAL
        for channel, key in (("forward", "surge"), ("lateral", "sway")):
            await set_mode(rig, MODE_MANUAL, modes)
            await translate_step(rig, channel, out, key)
            await set_mode(rig, MODE_ALT_HOLD, modes)
            await goto_depth(rig, settle=2.0)
        # override timeout: MANUAL, ch4 = 1600, then no override at all
        await set_mode(rig, MODE_MANUAL, modes)
        gcs.rc = _rc(yaw=1600)
        await rig.advance(1.0)
        gcs.rc = None
        await rig.advance(0.001)
        last = gcs.last_override
        neutral = await wait_until(
            rig, lambda: all(abs(p - 1500.0) < 1.0 for p in rig.sim.motor_pwm), 10.0, 0.0025
        )
        out["override_persist"] = rig.clock.now() - last if neutral else None
        gcs.rc = _rc()
        await set_mode(rig, MODE_ALT_HOLD, modes)
        await goto_depth(rig, settle=1.0)
        # SET_MESSAGE_INTERVAL
        for name, interval in STREAMS.items():
            sent = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float(_MSG_IDS[name]), interval)
            smi = M.MAV_CMD_SET_MESSAGE_INTERVAL
            await wait_until(rig, partial(_acked, gcs, sent, smi), 1.0)
            reply = gcs.ack(sent, smi)
            out[f"smi_result_{name}"] = None if reply is None else reply[1]
        await rig.advance(2.0)
        t0 = rig.clock.now()
        await rig.advance(10.0)
        for name, hz in _rates(rig, t0, rig.clock.now()).items():
            out[f"set_{name}"] = hz
        out["mode_ack"] = _mean(modes.get("mode_ack", []))
        out["mode_hb"] = _mean(modes.get("mode_hb", []))
        out["mode_hb_max"] = max(modes.get("mode_hb", [0.0]))
        out["collisions"] = rig.sim.state.collisions
        out["sim_s"] = rig.clock.now()
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return out


# -- the table -------------------------------------------------------------------------------

#: (key, label, unit, scale) of every row, in table order.
ROWS: Final[list[tuple[str, str, str, float]]] = [
    ("st_yaw1600_rate", "STABILIZE yaw rate, ch4 1600", "°/s", 1.0),
    ("st_yaw1600_rise", "STABILIZE yaw rise time 10–90 %, ch4 1600", "s", 1.0),
    ("st_yaw1600_overshoot", "STABILIZE heading overshoot after release, 1600", "°", 1.0),
    ("st_yaw1600_final", "STABILIZE heading 4 s after release − at release, 1600", "°", 1.0),
    ("st_yaw1600_stop", "STABILIZE time to |r| < 1 °/s after release, 1600", "s", 1.0),
    ("st_yaw1700_rate", "STABILIZE yaw rate, ch4 1700", "°/s", 1.0),
    ("st_yaw1700_rise", "STABILIZE yaw rise time 10–90 %, ch4 1700", "s", 1.0),
    ("st_yaw1700_overshoot", "STABILIZE heading overshoot after release, 1700", "°", 1.0),
    ("st_yaw1700_final", "STABILIZE heading 4 s after release − at release, 1700", "°", 1.0),
    ("ah_yaw1530_rate", "ALT_HOLD yaw rate, ch4 1530", "°/s", 1.0),
    ("ah_yaw1545_rate", "ALT_HOLD yaw rate, ch4 1545", "°/s", 1.0),
    ("ah_yaw1560_rate", "ALT_HOLD yaw rate, ch4 1560", "°/s", 1.0),
    ("ah_yaw1600_rate", "ALT_HOLD yaw rate, ch4 1600", "°/s", 1.0),
    ("ah_yaw1600_rise", "ALT_HOLD yaw rise time 10–90 %, ch4 1600", "s", 1.0),
    ("ah_yaw1600_overshoot", "ALT_HOLD heading overshoot after release, 1600", "°", 1.0),
    ("ah_yaw1600_final", "ALT_HOLD heading 4 s after release − at release, 1600", "°", 1.0),
    ("ah_yaw1600_hold_drift", "ALT_HOLD heading drift, last 2 s of hold, 1600", "°", 1.0),
    ("ah_yaw1600_stop", "ALT_HOLD time to |r| < 1 °/s after release, 1600", "s", 1.0),
    ("ah_yaw1700_rate", "ALT_HOLD yaw rate, ch4 1700", "°/s", 1.0),
    ("ah_yaw1700_rise", "ALT_HOLD yaw rise time 10–90 %, ch4 1700", "s", 1.0),
    ("ah_yaw1700_overshoot", "ALT_HOLD heading overshoot after release, 1700", "°", 1.0),
    ("ah_yaw1700_final", "ALT_HOLD heading 4 s after release − at release, 1700", "°", 1.0),
    ("hold_drift_mm", "ALT_HOLD depth drift over 20 s, neutral", "mm", 1.0),
    ("hold_p2p_mm", "ALT_HOLD depth peak-to-peak over 20 s", "mm", 1.0),
    ("hold_pwm", "ALT_HOLD vertical thrusters (servo5/6) at hold", "µs", 1.0),
    ("climb1600_rate", "ALT_HOLD climb rate, ch3 1600", "m/s", 1.0),
    ("climb1600_rise", "ALT_HOLD time to 90 % climb rate, ch3 1600", "s", 1.0),
    ("climb1400_rate", "ALT_HOLD climb rate, ch3 1400", "m/s", 1.0),
    ("climb1400_rise", "ALT_HOLD time to 90 % descent rate, ch3 1400", "s", 1.0),
    ("surge_speed", "MANUAL surge speed, ch5 1600", "m/s", 1.0),
    ("surge_tau", "MANUAL surge time constant (63 %)", "s", 1.0),
    ("sway_speed", "MANUAL sway speed, ch6 1600", "m/s", 1.0),
    ("sway_tau", "MANUAL sway time constant (63 %)", "s", 1.0),
    ("override_persist", "RC override persists after the last one", "s", 1.0),
    ("armed_at", "arm accepted, after power-on (tried every 0.25 s)", "s", 1.0),
    ("arm_ack", "arm: COMMAND_ACK latency", "ms", 1000.0),
    ("arm_hb", "arm: HEARTBEAT shows armed, after the command", "s", 1.0),
    ("mode_ack", "DO_SET_MODE: COMMAND_ACK latency (mean)", "ms", 1000.0),
    ("mode_hb", "DO_SET_MODE: HEARTBEAT shows the mode, after the command (mean)", "s", 1.0),
    ("mode_hb_max", "DO_SET_MODE: HEARTBEAT shows the mode (max)", "s", 1.0),
    *[(f"default_{n}", f"{n} default rate", "Hz", 1.0) for n in STREAMS],
    *[
        (f"set_{n}", f"{n} after SET_MESSAGE_INTERVAL {i} µs", "Hz", 1.0)
        for n, i in STREAMS.items()
    ],
    ("collisions", "collisions", "", 1.0),
]


def _fmt(value: Any, scale: float) -> str:
    if value is None:
        return "–"
    if isinstance(value, int) and scale == 1.0:
        return str(value)
    v = float(value) * scale
    return f"{v:.3f}" if abs(v) < 1.0 and v != 0.0 else f"{v:.2f}"


def table(emulator: dict[str, Any], firmware: dict[str, Any] | None) -> str:
    """The markdown table: one row per measurement, emulator, firmware, emulator − firmware."""
    lines = [
        "| measurement | unit | emulator | firmware | emulator − firmware |",
        "|---|---|---|---|---|",
    ]
    for key, label, unit, scale in ROWS:
        e = emulator.get(key)
        f = firmware.get(key) if firmware is not None else None
        diff = "–"
        if isinstance(e, int | float) and isinstance(f, int | float):
            diff = _fmt(float(e) - float(f), scale)
        lines.append(f"| {label} | {unit} | {_fmt(e, scale)} | {_fmt(f, scale)} | {diff} |")
    return "\n".join(lines)


def firmware_configured() -> bool:
    """Whether ``$ROVAPP_SITL`` names an existing launcher."""
    launcher = os.environ.get(LAUNCHER_ENV, "").strip()
    return bool(launcher) and Path(launcher).is_file()


async def _main(selector: LockstepSelector, which: str, firmware: bool) -> dict[str, Any]:
    config = sim_config()
    results: dict[str, Any] = {"emulator": None, "firmware": None, "wall_s": {}}
    if which in ("both", "emulator"):
        began = time.perf_counter()
        async with emulator_rig(selector, config) as rig:
            results["emulator"] = await scenario(rig)
        results["wall_s"]["emulator"] = round(time.perf_counter() - began, 1)
    if which in ("both", "sitl"):
        if not firmware:
            results["skipped"] = (
                f"firmware column skipped: ${LAUNCHER_ENV} is not set to the ArduSub SITL "
                f"launcher (e.g. {LAUNCHER_ENV}=../shared/ardusub/run-sitl)"
            )
        else:
            began = time.perf_counter()
            async with sitl_rig(selector, config) as rig:
                results["firmware"] = await scenario(rig)
            results["wall_s"]["firmware"] = round(time.perf_counter() - began, 1)
    return results


def main() -> int:
    """Run the comparison and print the table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the raw numbers as JSON")
    parser.add_argument(
        "--autopilot", choices=("both", "emulator", "sitl"), default="both", help="which column"
    )
    args = parser.parse_args()
    selector = LockstepSelector()
    with asyncio.Runner(loop_factory=lambda: asyncio.SelectorEventLoop(selector)) as runner:
        results = runner.run(_main(selector, args.autopilot, firmware_configured()))
    if args.json:
        print(json.dumps(results, indent=2, default=str))
        return 0
    if "skipped" in results:
        print(results["skipped"], file=sys.stderr)
    print(table(results["emulator"] or {}, results["firmware"]))
    print(f"\nwall time (s): {results['wall_s']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
