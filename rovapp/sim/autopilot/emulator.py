"""ArduSub-like autopilot as a pure, clock-driven state machine: MAVLink bytes in and out.

``feed(data, now, link)`` parses what a client sent, ``tick(now)`` runs the flight modes,
failsafes, motor mix and telemetry, ``drain()`` hands the transport the datagrams to send. No
sockets and no clock of its own, so the same core runs in real time behind UDP/TCP servers and
in lockstep behind in-memory pipes. Behaviour follows ``ardusub-contract.md``; the deliberate
differences are listed in ``docs/simulator-endpoints.md``.
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.sim.autopilot.commands import CommandHandler
from rovapp.sim.autopilot.constants import GUIDED_FLAG_MODES, Mode
from rovapp.sim.autopilot.control import Axes, Estimate, ModeController
from rovapp.sim.autopilot.framing import FAST_FRAMING, pack_unsigned
from rovapp.sim.autopilot.mixer import mix, servo_outputs
from rovapp.sim.autopilot.params import ParamTable
from rovapp.sim.autopilot.plant import Plant
from rovapp.sim.autopilot.rc import NEUTRAL, RcInput, manual_control_to_channels
from rovapp.sim.autopilot.signing import AutopilotSigning
from rovapp.sim.autopilot.streams import StreamScheduler
from rovapp.sim.autopilot.telemetry import TelemetryContext, build, truth_label
from rovapp.sim.endpoints_config import AutopilotSettings

__all__ = ["ArduSubEmulator"]

M = mavlink
_BASE_FLAGS: Final = (
    M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
)  # 81, as ArduSub sends it
_BAR30_PERIOD: Final = 0.05  # s; the MS5837 at OSR 8192 converts D1+D2 in ~40 ms
_COMPASS_PERIOD: Final = 0.02
_GRAVITY: Final = 9.80665
_TILT_RATE: Final = 265.0  # µs/s of camera tilt at full ch8 (contract §4)
_NEUTRAL_MOTORS: Final = (float(NEUTRAL),) * 6
_TRUTH_IDS: Final = frozenset({M.MAVLINK_MSG_ID_SIMSTATE, M.MAVLINK_MSG_ID_DEBUG_VECT})


class ArduSubEmulator:
    """The emulated flight controller of one vehicle.

    Args:
        plant: the simulation it reads sensors from and drives thrusters of.
        settings: ArduSub parameters (sysid, GCS sysid, failsafes, gains).
        ground_pressure_pa: surface pressure depth is measured from (``BARO2_GND_PRESS``, as if
            calibrated on deck before the dive).
        boot_time: clock time of power-on; ``time_boot_ms`` counts from here.
        rc_receiver: a simulated RC receiver feeds neutral sticks, so the pilot-input failsafe
            never fires (SITL's default ``SIM_RC_FAIL=0``). A BlueROV2 has none: default False.
        signing: MAVLink 2 signing (:mod:`rovapp.sim.autopilot.signing`): sign what we send,
            drop unsigned, wrongly signed and replayed input. ``None``: unsigned, accept all.
    """

    def __init__(
        self,
        plant: Plant,
        settings: AutopilotSettings | None = None,
        *,
        ground_pressure_pa: float = 101325.0,
        boot_time: float = 0.0,
        rc_receiver: bool = False,
        signing: AutopilotSigning | None = None,
    ) -> None:
        self.settings = s = settings or AutopilotSettings()
        self._plant = plant
        self._ground_pa = ground_pressure_pa
        self._boot = boot_time
        self.params = ParamTable(s, rc_receiver=rc_receiver)
        self._mav = M.MAVLink(None, s.sysid, s.compid)
        self.signing = signing
        if signing is not None:
            signing.sign_with(self._mav)
        self._parsers: dict[Hashable, Any] = {}
        self._out: list[bytes] = []
        self.rc = RcInput(s.rc_override_time, receiver=rc_receiver)
        self.streams = StreamScheduler()
        self.controller = ModeController()
        self._commands = CommandHandler(self)
        self.mode = Mode.MANUAL
        self.armed = False
        self._last_tick: float | None = None
        self._last_pilot = boot_time
        self._last_gcs: float | None = None
        self.pilot_failsafe = False
        self.gcs_failsafe = False
        self._pressure_pa = ground_pressure_pa
        self._temperature_c = 15.0
        self._next_bar30 = boot_time
        self._next_compass = boot_time
        self._yaw = 0.0
        self._tilt = float(NEUTRAL)
        self.motors: list[float] = [float(NEUTRAL)] * 6
        self._applied: list[float] = []
        #: A mode change waits to be announced by an extra HEARTBEAT (:meth:`set_mode`).
        self._announce = False
        #: Messages dropped for coming from a sysid that may not drive the vehicle.
        self.ignored_inputs = 0
        #: RC_CHANNELS_OVERRIDE frames obeyed, and the time of the last one that set a value.
        self.rc_override_frames = 0
        self.last_override_at: float | None = None
        #: Undecodable bytes/frames seen (pymavlink BAD_DATA).
        self.bad_frames = 0

    # -- transport side -------------------------------------------------------------------

    def feed(self, data: bytes, now: float, link: Hashable = None) -> None:
        """Handle the raw MAVLink bytes a client on ``link`` sent at ``now``."""
        parser = self._parsers.get(link)
        if parser is None:
            if self.signing is not None:
                parser = self.signing.parser(link, self.settings.sysid, self.settings.compid)
            else:
                parser = M.MAVLink(None, self.settings.sysid, self.settings.compid)
                parser.robust_parsing = True
            self._parsers[link] = parser
        for msg in parser.parse_buffer(data) or ():
            self._handle(msg, now)

    def forget(self, link: Hashable) -> None:
        """Drop the parser of a client link that is gone."""
        self._parsers.pop(link, None)

    def drain(self) -> list[bytes]:
        """Return and forget the datagrams produced so far (one MAVLink frame each)."""
        out, self._out = self._out, []
        return out

    def send(self, msg: Any) -> None:
        """Queue one message from the autopilot (sysid/compid of the settings)."""
        mav = self._mav
        if FAST_FRAMING and not mav.signing.sign_outgoing:
            self._out.append(pack_unsigned(mav, msg))  # the same bytes, less per-frame work
        else:
            self._out.append(bytes(msg.pack(mav)))  # signed: pymavlink signs (signing.py)
        # One more per frame, as ArduSub's (pymavlink only counts in MAVLink.send(), unused here).
        mav.seq = (mav.seq + 1) % 256

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (``MAV_SEVERITY_*``)."""
        self.send(M.MAVLink_statustext_message(severity, text.encode("ascii")[:50]))

    # -- state ---------------------------------------------------------------------------

    def booted(self, now: float) -> bool:
        """Whether start-up (barometer calibration, battery check) is over."""
        return now - self._boot >= self.settings.boot_time

    @property
    def gcs_sysid(self) -> int:
        """System id allowed to drive (``MAV_GCS_SYSID``)."""
        return int(self.params.values["MAV_GCS_SYSID"])

    def channels(self, now: float) -> list[int]:
        """RC input channels 1..8 as ArduSub sees them now."""
        self.rc.override_time = self.params.values["RC_OVERRIDE_TIME"]
        return self.rc.channels(now)

    @property
    def alt(self) -> float:
        """Altitude in m from the Bar30 (negative below the surface), ArduSub's formula."""
        per_m = 1000.0 * _GRAVITY * self.params.values["BARO_SPEC_GRAV"]
        return -(self._pressure_pa - self._ground_pa) / per_m

    def base_mode(self) -> int:
        """HEARTBEAT base_mode: 81 disarmed / 209 armed, +8 in the GUIDED-flag modes."""
        flags = int(_BASE_FLAGS)
        if self.mode in GUIDED_FLAG_MODES:
            flags |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            flags |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def system_status(self, now: float) -> int:
        """HEARTBEAT system_status: CRITICAL while booting or in failsafe, else ACTIVE/STANDBY."""
        if not self.booted(now) or self.pilot_failsafe or self.gcs_failsafe:
            return int(M.MAV_STATE_CRITICAL)
        return int(M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY)

    def arm(self, now: float) -> None:
        """Arm (no checks here; :class:`CommandHandler` does them)."""
        if not self.armed:
            self.armed = True
            self._last_pilot = now  # the pilot gets a full timeout to start sending
            self.controller.reset()
            self.statustext(M.MAV_SEVERITY_INFO, "Arming motors")

    def disarm(self) -> None:
        """Disarm; thrusters go to neutral at the next tick."""
        if self.armed:
            self.armed = False
            self.statustext(M.MAV_SEVERITY_INFO, "Disarming motors")

    def set_mode(self, mode: int, *, announce: bool = False) -> None:
        """Switch mode (validated by the caller) and restart the controllers' targets.

        With ``announce``, a mode that changed is announced by a HEARTBEAT at the next tick
        (after the COMMAND_ACK), beside the 1 Hz schedule: the real firmware does so (measured
        by bench/sitl_fidelity.py: the HEARTBEAT with the new mode follows the COMMAND_ACK
        within the same 5 ms), so a GCS waiting for it is not held up to a second.
        """
        if mode != self.mode:
            self.mode = mode
            self.controller.reset()
            self._announce = self._announce or announce

    # -- inputs --------------------------------------------------------------------------

    def _handle(self, msg: Any, now: float) -> None:
        mtype = msg.get_type()
        src = msg.get_srcSystem()
        if mtype == "BAD_DATA":
            self.bad_frames += 1
        elif mtype == "HEARTBEAT":
            if src == self.gcs_sysid:
                self._gcs_contact(now)
        elif mtype == "RC_CHANNELS_OVERRIDE":
            if src != self.gcs_sysid:
                self.ignored_inputs += 1
                return
            values = [
                msg.chan1_raw,
                msg.chan2_raw,
                msg.chan3_raw,
                msg.chan4_raw,
                msg.chan5_raw,
                msg.chan6_raw,
                msg.chan7_raw,
                msg.chan8_raw,
            ]  # written out: getattr of eight f-strings on every override was 0.5 % of the demo
            self.rc_override_frames += 1
            if any(v not in (0, 65535) for v in values):
                self.last_override_at = now  # a frame that sets a value (not a pure release)
            self.rc.override(values, now)
            self._pilot_input(now)
        elif mtype == "MANUAL_CONTROL":
            if src != self.gcs_sysid or msg.target != self.settings.sysid:
                self.ignored_inputs += 1
                return
            ext = getattr(msg, "enabled_extensions", 0)
            channels = manual_control_to_channels(
                msg.x,
                msg.y,
                msg.z,
                msg.r,
                gain=self.params["JS_GAIN_DEFAULT"],
                thr_gain=self.params["JS_THR_GAIN"],
                s=msg.s if ext & 1 else None,
                t=msg.t if ext & 2 else None,
            )
            self.rc.set_channels(channels, now)
            self._pilot_input(now)
        else:
            self._commands.handle(mtype, msg, now)

    def _gcs_contact(self, now: float) -> None:
        self._last_gcs = now
        if self.gcs_failsafe:
            self.gcs_failsafe = False
            self.statustext(M.MAV_SEVERITY_WARNING, "GCS Failsafe Cleared")

    def _pilot_input(self, now: float) -> None:
        self._last_pilot = now
        self.pilot_failsafe = False
        self._gcs_contact(now)

    # -- the loop ------------------------------------------------------------------------

    def tick(self, now: float) -> None:
        """Advance the autopilot to ``now``: sensors, failsafes, modes, mix, telemetry."""
        dt = 0.0 if self._last_tick is None else max(0.0, now - self._last_tick)
        self._last_tick = now
        if self.signing is not None:
            self.signing.tick(now)
        self._sample(now)
        self._failsafes(now)
        chans = self.channels(now)
        self._tilt = min(
            1900.0, max(1100.0, self._tilt + (chans[7] - NEUTRAL) / 400 * _TILT_RATE * dt)
        )
        if self.armed:
            sticks = Axes(
                (chans[1] - NEUTRAL) / 400.0,
                (chans[0] - NEUTRAL) / 400.0,
                (chans[3] - NEUTRAL) / 400.0,
                (chans[2] - NEUTRAL) / 400.0,
                (chans[4] - NEUTRAL) / 400.0,
                (chans[5] - NEUTRAL) / 400.0,
            )
            demand = self.controller.update(self.mode, sticks, self.estimate(), dt)
            self.motors = mix(
                demand.roll,
                demand.pitch,
                demand.yaw,
                demand.throttle,
                demand.forward,
                demand.lateral,
            )
        else:
            self.motors = list(_NEUTRAL_MOTORS)
        if self.motors != self._applied:  # the ESCs hold their last command
            self._plant.set_motor_pwm(self.motors)
            self._applied = list(self.motors)
        due = self.streams.due(now)
        if self._announce:
            self._announce = False
            if M.MAVLINK_MSG_ID_HEARTBEAT not in due:  # the scheduled one says it anyway
                self.send(build(M.MAVLINK_MSG_ID_HEARTBEAT, self.context(now, chans, truth=False)))
        if due:
            ctx = self.context(now, chans, truth=not _TRUTH_IDS.isdisjoint(due))
            for msg_id in due:
                self._stream(msg_id, ctx)

    def _stream(self, msg_id: int, ctx: TelemetryContext) -> None:
        msg = build(msg_id, ctx)
        if msg is not None:
            self.send(msg)
        if msg_id == M.MAVLINK_MSG_ID_DEBUG_VECT and (label := truth_label(ctx)) is not None:
            self.send(label)

    def _sample(self, now: float) -> None:
        if now + 1e-9 >= self._next_bar30:
            reading = self._plant.bar30()
            self._pressure_pa, self._temperature_c = reading.pressure_pa, reading.temperature_c
            self._next_bar30 = now + _BAR30_PERIOD
        if now + 1e-9 >= self._next_compass:
            self._yaw = math.remainder(math.radians(self._plant.compass()), 2 * math.pi)
            self._next_compass = now + _COMPASS_PERIOD

    def _failsafes(self, now: float) -> None:
        p = self.params.values
        if not p["SIM_RC_FAIL"]:
            self._last_pilot = now  # a receiver's frames count as pilot input, neutral or not
        pilot_timed_out = now - self._last_pilot > p["FS_PILOT_TIMEOUT"]
        active = self.armed and p["FS_PILOT_INPUT"]
        if active and pilot_timed_out and not self.pilot_failsafe:
            self.pilot_failsafe = True
            self.statustext(M.MAV_SEVERITY_CRITICAL, "Lost manual control")
            self.rc.clear()
            if p["FS_PILOT_INPUT"] == 2:
                self.disarm()
        gcs = self._last_gcs
        watch = self.armed and p["FS_GCS_ENABLE"] and gcs is not None and not self.gcs_failsafe
        if watch and gcs is not None and now - gcs > p["FS_GCS_TIMEOUT"]:
            self.gcs_failsafe = True
            self.statustext(M.MAV_SEVERITY_WARNING, f"MYGCS: {self.gcs_sysid}, heartbeat lost")
            if p["FS_GCS_ENABLE"] == 2:
                self.disarm()

    def estimate(self) -> Estimate:
        """The autopilot's state estimate: ideal AHRS attitude, compass yaw, Bar30 altitude."""
        st = self._plant.state
        roll, pitch, _ = st.attitude
        u, v, w = st.velocity
        # body velocity to NED down-speed (third row of the ZYX rotation matrix)
        cos_pitch = math.cos(pitch)
        w_down = (
            -math.sin(pitch) * u + math.sin(roll) * cos_pitch * v + math.cos(roll) * cos_pitch * w
        )
        return Estimate(roll, pitch, self._yaw, *st.rates, alt=self.alt, climb=-w_down)

    def context(
        self, now: float, chans: list[int] | None = None, *, truth: bool = True
    ) -> TelemetryContext:
        """Snapshot of everything the telemetry reports at ``now`` (``truth``: ground truth too)."""
        chans = self.channels(now) if chans is None else chans
        est = self.estimate()
        st = self._plant.state
        gt = self._plant.truth() if truth and self.settings.ground_truth else None
        throttle = int((chans[2] - 1100) / 8) if self.armed else 0
        return TelemetryContext(
            time_boot_ms=int((now - self._boot) * 1000),
            armed=self.armed,
            mode=self.mode,
            base_mode=self.base_mode(),
            system_status=self.system_status(now),
            attitude=(est.roll, est.pitch, est.yaw),
            rates=st.rates,
            yaw=est.yaw,
            alt=est.alt,
            climb=est.climb,
            groundspeed=math.hypot(st.velocity[0], st.velocity[1]),
            throttle_pct=max(0, min(100, throttle)),
            channels=tuple(chans),
            servos=tuple(servo_outputs(self.motors, self._tilt)),
            pressure_hpa=self._pressure_pa / 100.0,
            temperature_cdeg=round(self._temperature_c * 100),
            internal_pressure_hpa=self._ground_pa / 100.0,
            battery=self._plant.battery_status(),
            truth=gt,
        )
