"""Seeded, scheduled fault injection on the simulator side of every wire.

A :class:`FaultInjector` wraps the protocol cores of a :class:`~rovapp.sim.runner.SimRunner`
(``runner.endpoints[name].core``): what a core emits and what it is fed pass through the
injector, which — while a scheduled :class:`Fault` is active — drops, rewrites or corrupts the
bytes. The app under test sees only bytes on its links, exactly as with a failing device; nothing
inside the app is touched. Faults:

============  ===========================  ==============================================
kind          targets                      effect while active
============  ===========================  ==============================================
mute          ping1d, sonar, heading,      the device's replies (Ping) / the message
              depth                        (ATTITUDE, SCALED_PRESSURE2) are dropped
stick         ping1d, heading, depth       the value is frozen at its first faulty value
nan           heading, depth               the value becomes NaN
out_of_range  ping1d, heading, depth       the value becomes absurd (1000 m, 1e6 hPa...)
noise         ping1d, heading, depth       the value gets seeded Gaussian noise
offset        depth                        the depth reads 3.5 m more (350 hPa)
corrupt       ping1d, sonar, mavlink       seeded random bytes flipped in every datagram
link_down     mavlink                      nothing passes either way
reboot        autopilot                    link down for the duration, then a freshly
                                           booted autopilot (MANUAL, disarmed, no streams)
leak          autopilot                    SYS_STATUS reports the leak sensor unhealthy
dead_thruster thruster1..6                 that thruster's PWM forced to neutral
push          port, starboard              the vehicle pushed sideways (a current, a tether
                                           tug): :data:`PUSH_EFFORT` of lateral thrust
                                           added to what the autopilot commands
============  ===========================  ==============================================

Use it as (or inside) ``run_lockstep``'s ``on_step``: ``injector.install(runner)`` once, then
``injector.step(now, runner, app)`` every step (it installs itself on the first call).
"""

from __future__ import annotations

import math
import random
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.ping_protocol import (
    PING1D_DEFINITIONS,
    PingFrameParser,
    decode_payload,
    encode_message,
)
from rovapp.sim.autopilot import ArduSubEmulator

__all__ = ["PUSH_EFFORT", "Fault", "FaultInjector", "FaultKind"]

FaultKind = Literal[
    "mute",
    "stick",
    "nan",
    "out_of_range",
    "noise",
    "offset",
    "corrupt",
    "link_down",
    "reboot",
    "leak",
    "dead_thruster",
    "push",
]

#: The MAVLink message (and the field) that carries each MAVLink-fed sensor.
_MAV_SENSORS: dict[str, tuple[str, str]] = {
    "heading": ("ATTITUDE", "yaw"),
    "depth": ("SCALED_PRESSURE2", "press_abs"),
}
_ABSURD: dict[str, float] = {"ping1d": 1_000_000.0, "heading": 1000.0, "depth": 1e6}
_NOISE: dict[str, float] = {"ping1d": 300.0, "heading": 0.5, "depth": 20.0}  # mm, rad, hPa
_OFFSET: dict[str, float] = {"ping1d": 1000.0, "heading": 1.0, "depth": 350.0}  # mm, rad, hPa
_PING1D_DISTANCE_IDS = frozenset({1211, 1212})
_VALUE_FAULTS = frozenset({"stick", "nan", "out_of_range", "noise", "offset"})
_LEAK = mavlink.MAV_SYS_STATUS_SENSOR_LEAK
#: Lateral effort (of full stick) of the ``push`` fault: well past the T200 dead band, and more
#: than the wall-distance controller's lateral authority near the wall, so it wins.
PUSH_EFFORT = 0.3
#: Vectored-frame lateral factors of motors 1-4 (``AP_Motors6DOF``): +1 pushes to starboard.
_LATERAL = (1.0, -1.0, 1.0, -1.0, 0.0, 0.0)


@dataclass(frozen=True)
class Fault:
    """One scheduled fault: ``kind`` on ``target`` from ``start_s`` for ``duration_s``."""

    kind: FaultKind
    target: str
    start_s: float
    duration_s: float = math.inf

    def active(self, now: float) -> bool:
        """Whether the fault is in force at ``now``."""
        return self.start_s <= now < self.start_s + self.duration_s

    @property
    def end_s(self) -> float:
        """When the fault stops."""
        return self.start_s + self.duration_s


@dataclass
class _Stuck:
    values: dict[str, float] = field(default_factory=dict)


class _FaultyCore:
    """A protocol core seen through the injector (same interface as the core it wraps)."""

    def __init__(self, name: str, core: Any, injector: FaultInjector) -> None:
        self.name = name
        self.core = core
        self.injector = injector

    def feed(self, data: bytes, now: float, link: Hashable = None) -> None:
        if self.injector.blocked(self.name, now):
            return
        self.core.feed(data, now, link)

    def tick(self, now: float) -> None:
        self.core.tick(now)

    def drain(self) -> list[bytes]:
        out = self.core.drain()
        return self.injector.filter_out(self.name, out)

    def forget(self, link: Hashable) -> None:
        self.core.forget(link)


class _Plant:
    """The simulation as the autopilot drives it, with dead thrusters held at neutral."""

    def __init__(self, sim: Any, injector: FaultInjector) -> None:
        self._sim = sim
        self._injector = injector

    def set_motor_pwm(self, pwm: Sequence[float]) -> None:
        dead = self._injector.dead_thrusters()
        push = self._injector.push()
        if push and any(p != 1500.0 for p in pwm):  # armed: a disarmed vehicle drifts, no thrust
            pwm = [
                min(1900.0, max(1100.0, p + 400.0 * push * f))
                for p, f in zip(pwm, _LATERAL, strict=True)
            ]
        self._sim.set_motor_pwm([1500.0 if i + 1 in dead else p for i, p in enumerate(pwm)])

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sim, name)


class FaultInjector:
    """Applies a schedule of faults to a simulator's wires.

    Args:
        faults: the schedule (times on the simulator's clock, seconds since its start).
        seed: seeds the corruption and noise streams.
    """

    def __init__(self, faults: Sequence[Fault], seed: int = 0) -> None:
        self.faults = tuple(faults)
        self._rng = random.Random(seed)
        self._runner: Any = None
        self._stuck: dict[Fault, _Stuck] = {}
        self._rebooted: set[Fault] = set()
        self._ping = PingFrameParser()
        self._mav_in: Any = None
        self._mav_out: Any = None
        self.now = 0.0
        #: Datagrams dropped / rewritten / corrupted so far, by endpoint.
        self.dropped: dict[str, int] = {}
        self.rewritten: dict[str, int] = {}
        self.reboots = 0

    # -- wiring ---------------------------------------------------------------------------
    def install(self, runner: Any) -> None:
        """Put the injector between ``runner``'s cores and their transports (idempotent)."""
        if self._runner is runner:
            return
        self._runner = runner
        for name, endpoint in runner.endpoints.items():
            endpoint.core = _FaultyCore(name, endpoint.core, self)
        self._plug_autopilot(runner.autopilot)

    def _plug_autopilot(self, autopilot: ArduSubEmulator) -> None:
        s = autopilot.settings
        self._mav_in = mavlink.MAVLink(None, s.sysid, s.compid)
        self._mav_in.robust_parsing = True
        self._mav_out = mavlink.MAVLink(None, s.sysid, s.compid)
        autopilot._plant = _Plant(self._runner.sim, self)

    def step(self, now: float, runner: Any, app: Any = None) -> None:
        """``on_step`` form: install on first use and keep the injector's time."""
        self.install(runner)
        self._clock_to(now)

    def _clock_to(self, now: float) -> None:
        self.now = max(self.now, now)
        for fault in self.faults:
            if fault.kind == "reboot" and now >= fault.end_s and fault not in self._rebooted:
                self._rebooted.add(fault)
                self._reboot(now)

    def _time(self) -> float:
        # Frames run between on_step calls: the physics' own time is the finest clock we have.
        t = float(self._runner.sim.state.t) if self._runner is not None else self.now
        self._clock_to(t)
        return self.now

    def _reboot(self, now: float) -> None:
        runner = self._runner
        old = runner.autopilot
        fresh = ArduSubEmulator(
            runner.sim,
            old.settings,
            ground_pressure_pa=runner.config.tank.atmospheric_pressure_pa,
            boot_time=now,
        )
        runner.autopilot = fresh
        core = runner.endpoints["mavlink"].core
        core.core = fresh
        self._plug_autopilot(fresh)
        self.reboots += 1

    # -- queries --------------------------------------------------------------------------
    def _active(self, kinds: frozenset[str] | set[str], target: str, now: float) -> Fault | None:
        for fault in self.faults:
            if fault.kind in kinds and fault.target == target and fault.active(now):
                return fault
        return None

    def blocked(self, endpoint: str, now: float) -> bool:
        """Whether bytes to ``endpoint`` are lost now (link down, autopilot rebooting)."""
        now = max(now, self._time())
        if endpoint != "mavlink":
            return False
        return self._active({"link_down"}, "mavlink", now) is not None or (
            self._active({"reboot"}, "autopilot", now) is not None
        )

    def dead_thrusters(self) -> set[int]:
        """Numbers (1-6) of the thrusters that are dead now."""
        now = self.now
        return {
            int(f.target.removeprefix("thruster"))
            for f in self.faults
            if f.kind == "dead_thruster" and f.active(now)
        }

    def push(self) -> float:
        """Lateral effort added now by ``push`` faults (+ starboard, - port)."""
        now = self.now
        sides = {"starboard": PUSH_EFFORT, "port": -PUSH_EFFORT}
        return sum(
            sides.get(f.target, 0.0) for f in self.faults if f.kind == "push" and f.active(now)
        )

    # -- the byte filter ------------------------------------------------------------------
    def filter_out(self, endpoint: str, out: list[bytes]) -> list[bytes]:
        """What of ``out`` (one datagram each) leaves ``endpoint`` now."""
        if not out:
            return out
        now = self._time()
        if endpoint == "mavlink":
            if self.blocked("mavlink", now):
                self._count(self.dropped, endpoint, len(out))
                return []
            out = [d for data in out if (d := self._mavlink(data, now)) is not None]
        else:
            target = "sonar" if endpoint == "ping360" else endpoint
            if self._active({"mute"}, target, now) is not None:
                self._count(self.dropped, endpoint, len(out))
                return []
            if endpoint == "ping1d":
                out = [self._ping1d(data, now) for data in out]
        if self._active({"corrupt"}, "sonar" if endpoint == "ping360" else endpoint, now):
            out = [self._corrupt(data) for data in out]
            self._count(self.rewritten, endpoint, len(out))
        return out

    def _count(self, table: dict[str, int], key: str, n: int) -> None:
        table[key] = table.get(key, 0) + n

    def _corrupt(self, data: bytes) -> bytes:
        buf = bytearray(data)
        for _ in range(max(1, len(buf) // 16)):
            buf[self._rng.randrange(len(buf))] = self._rng.randrange(256)
        return bytes(buf)

    def _value(self, fault: Fault, sensor: str, value: float) -> float:
        if fault.kind == "stick":
            return self._stuck.setdefault(fault, _Stuck()).values.setdefault(sensor, value)
        if fault.kind == "nan":
            return math.nan
        if fault.kind == "out_of_range":
            return _ABSURD[sensor]
        if fault.kind == "offset":
            return value + _OFFSET[sensor]
        return value + self._rng.gauss(0.0, _NOISE[sensor])  # noise

    def _ping1d(self, data: bytes, now: float) -> bytes:
        fault = self._active(_VALUE_FAULTS - {"nan"}, "ping1d", now)
        if fault is None:
            return data
        frames = self._ping.feed(data)
        if len(frames) != 1 or frames[0].message_id not in _PING1D_DISTANCE_IDS:
            return data
        frame = frames[0]
        fields = decode_payload(PING1D_DEFINITIONS, frame)
        value = self._value(fault, "ping1d", float(fields["distance"]))
        fields["distance"] = max(0, min(0xFFFFFFFF, round(value)))
        self._count(self.rewritten, "ping1d", 1)
        return encode_message(
            PING1D_DEFINITIONS,
            frame.message_id,
            fields,
            src=frame.src_device_id,
            dst=frame.dst_device_id,
        )

    def _mavlink(self, data: bytes, now: float) -> bytes | None:
        msgs = self._mav_in.parse_buffer(data) or []
        if len(msgs) != 1:
            return data
        msg = msgs[0]
        kind = msg.get_type()
        if kind == "SYS_STATUS" and self._active({"leak"}, "autopilot", now) is not None:
            msg.onboard_control_sensors_present |= mavlink.MAV_SYS_STATUS_EXTENSION_USED
            msg.onboard_control_sensors_present_extended |= _LEAK
            msg.onboard_control_sensors_enabled_extended |= _LEAK
            msg.onboard_control_sensors_health_extended &= ~_LEAK
            return self._repack(msg)
        for sensor, (name, attr) in _MAV_SENSORS.items():
            if kind != name:
                continue
            if self._active({"mute"}, sensor, now) is not None:
                self._count(self.dropped, sensor, 1)
                return None
            fault = self._active(_VALUE_FAULTS, sensor, now)
            if fault is not None:
                setattr(msg, attr, self._value(fault, sensor, float(getattr(msg, attr))))
                self._count(self.rewritten, sensor, 1)
                return self._repack(msg)
        return data

    def _repack(self, msg: Any) -> bytes:
        return bytes(msg.pack(self._mav_out, force_mavlink1=False))
