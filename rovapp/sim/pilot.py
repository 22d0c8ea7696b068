"""A scripted topside pilot: a GCS that sends MANUAL_CONTROL, mode changes and disarms.

What QGroundControl or Cockpit send when a pilot holds a joystick: HEARTBEAT as a GCS (1 Hz)
and MANUAL_CONTROL at 25 Hz from the GCS sysid (255, component 190), addressed to the vehicle;
plus, when asked, a DO_SET_MODE or a disarm. It talks to the emulated ArduSub over one of the
simulator's datagram links (:meth:`rovapp.sim.runner.SimRunner.memory_link` in lockstep) and
schedules itself on the injected clock (``call_at``), so a lockstep test drives a pilot without
a task or a sleep. Every frame is packed by pymavlink; :attr:`ScriptedPilot.first_input` is the
clock time of its first off-centre MANUAL_CONTROL (the takeover timing starts there).
"""

from __future__ import annotations

from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.clock import Clock, Timer
from rovapp.vehicle.session import ARDUSUB_MODES

__all__ = ["PilotLink", "ScriptedPilot"]


class PilotLink(Protocol):
    """Where the pilot's frames go (a :class:`~rovapp.sim.transports.MemoryDatagramEnd`)."""

    def send_nowait(self, data: bytes) -> None:
        """Send one datagram."""
        ...


class ScriptedPilot:
    """A GCS pilot on ``link``; :meth:`start` begins its heartbeat, the rest is scripted.

    Args:
        clock: the clock its timers run on.
        link: the datagram link to the autopilot.
        rate_hz: MANUAL_CONTROL rate while sticks are held (QGC and Cockpit: 25 Hz).
        target_system: the vehicle's sysid.
    """

    def __init__(
        self, clock: Clock, link: PilotLink, *, rate_hz: float = 25.0, target_system: int = 1
    ) -> None:
        self.clock = clock
        self.link = link
        self.period = 1.0 / rate_hz
        self.target = target_system
        self._mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._sticks: tuple[int, int, int, int] | None = None
        self._timers: dict[str, Timer] = {}
        #: Clock time of the first MANUAL_CONTROL with an off-centre stick (``None``: not yet).
        self.first_input: float | None = None
        self.sent = 0

    def _send(self, msg: Any) -> None:
        self.link.send_nowait(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        self.sent += 1

    def _every(self, name: str, period: float, action: Any) -> None:
        def fire() -> None:
            try:
                again = action()
            except ConnectionError:  # the link is gone (the run ended): a GCS stops too
                self.stop()
                return
            if again:
                self._timers[name] = self.clock.call_at(self.clock.now() + period, fire)

        self._timers[name] = self.clock.call_at(self.clock.now(), fire)

    def start(self) -> None:
        """Begin the 1 Hz GCS HEARTBEAT."""

        def beat() -> bool:
            gcs = mavlink.MAV_TYPE_GCS
            self._send(self._mav.heartbeat_encode(gcs, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4))
            return True

        self._every("heartbeat", 1.0, beat)

    def hold_sticks(self, x: int = 0, y: int = 0, z: int = 500, r: int = 0) -> None:
        """Send MANUAL_CONTROL (x/y/r −1000..1000, z 0..1000 with 500 neutral) at the rate."""
        first = self._sticks is None
        self._sticks = (x, y, z, r)

        def control() -> bool:
            if self._sticks is None:
                return False
            x_, y_, z_, r_ = self._sticks
            if self.first_input is None and (x_, y_, z_ - 500, r_) != (0, 0, 0, 0):
                self.first_input = self.clock.now()
            self._send(self._mav.manual_control_encode(self.target, x_, y_, z_, r_, 0))
            return True

        if first:
            self._every("sticks", self.period, control)

    def release_sticks(self) -> None:
        """Stop sending MANUAL_CONTROL (the joystick is put down)."""
        self._sticks = None

    def set_mode(self, name: str) -> None:
        """DO_SET_MODE to ``name`` (custom-mode flag set), as a GCS mode button does."""
        self._send(
            self._mav.command_long_encode(
                self.target,
                1,
                mavlink.MAV_CMD_DO_SET_MODE,
                0,
                1,
                ARDUSUB_MODES[name],
                0,
                0,
                0,
                0,
                0,
            )
        )

    def disarm(self) -> None:
        """Disarm, as a GCS disarm button does."""
        self._send(
            self._mav.command_long_encode(
                self.target, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )

    def stop(self) -> None:
        """Cancel every timer."""
        self._sticks = None
        for timer in self._timers.values():
            timer.cancel()
        self._timers.clear()
