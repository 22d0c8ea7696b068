"""The MAVSDK backend (``backend = "mavsdk"``): telemetry and MANUAL_CONTROL only.

What an ArduSub-style endpoint accepts from MAVSDK 4.1 (checked against the simulator's
emulator, which follows ``ardusub-contract.md``; see ``docs/vehicle-link.md``):

* works: discovery, ATTITUDE, armed state, arm/disarm (``Action.arm``/``disarm``), and
  ``ManualControl.set_manual_control_input`` (MANUAL_CONTROL, which ArduSub turns into RC
  channels through its pilot gain: full stick is only ±200 µs at the default
  ``JS_GAIN_DEFAULT = 0.5``);
* does not work: any flight-mode change — MAVSDK logs "Cannot translate flight mode to ArduPilot
  mode, for MAV_TYPE: 12" and fails ``start_position_control``, ``hold`` and the like; its
  ``flight_mode`` telemetry reads UNKNOWN for ArduSub's modes. :meth:`MavsdkLink.set_mode`
  therefore raises. Start the vehicle in MANUAL (its boot mode) or set the mode elsewhere.

MAVSDK runs its own C++ threads; each subscription is one async generator kept in one named
task here, fanned out on the bus (subscribing twice to a stream cancels the first).
"""

from __future__ import annotations

import asyncio
import math
from types import TracebackType
from typing import Any

import structlog

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.messages import Attitude, FusedCommand, MavlinkTelemetry, Topics, VehicleStatus
from rovapp.tasks import TaskSet
from rovapp.vehicle.config import VehicleConfig
from rovapp.vehicle.errors import CommandRejectedError, CommandTimeoutError, VehicleError
from rovapp.vehicle.session import AutopilotState
from rovapp.vehicle.transports import parse_uri

__all__ = ["ManualControlWriter", "MavsdkLink", "mavsdk_url"]


def mavsdk_url(connection: str) -> str:
    """Translate our connection URI to MAVSDK's (``udpout:h:p`` -> ``udpout://h:p`` etc.)."""
    ep = parse_uri(connection)
    if ep.kind == "serial":
        return f"serial://{ep.host}:{ep.port}"
    if ep.kind == "tcp":
        return f"tcpout://{ep.host}:{ep.port}"
    if ep.kind in ("udpin", "udpout"):
        return f"{ep.kind}://{ep.host}:{ep.port}"
    raise VehicleError(f"{connection!r}: the MAVSDK backend cannot use in-memory transports")


class MavsdkLink:
    """Vehicle link through MAVSDK; same lifecycle and status surface as ``VehicleLink``.

    Args:
        config: the ``[vehicle]`` section (``source_system``/``source_component`` are used for
            MAVSDK's own HEARTBEAT, so ArduSub accepts its MANUAL_CONTROL as from the GCS).
        bus: where status and telemetry go.
        clock: stamps the messages.
        log: a structlog logger.
    """

    def __init__(self, config: VehicleConfig, bus: Bus, clock: Clock, *, log: Any = None) -> None:
        self.config = config
        self.bus = bus
        self.clock = clock
        self.log = log if log is not None else structlog.get_logger("rovapp.vehicle.mavsdk")
        self._mavsdk: Any = None
        self._system: Any = None
        self._telemetry: Any = None
        self._action: Any = None
        self._manual: Any = None
        self._tasks = TaskSet()
        self._armed: bool | None = None
        self._connected = False
        self._last_update: float | None = None

    name = "vehicle.link"

    async def run(self, ready: asyncio.Event | None = None) -> None:
        """Service form (``rovapp.app``): connect, set ``ready``, run until cancelled, close."""
        async with self:
            if ready is not None:
                ready.set()
            await asyncio.Event().wait()

    async def __aenter__(self) -> MavsdkLink:
        # Imported here: loading the MAVSDK C library costs time and is only needed when chosen.
        from mavsdk.asyncio import Configuration, Mavsdk  # noqa: PLC0415
        from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: PLC0415
        from mavsdk.asyncio.plugins.manual_control import ManualControlAsync  # noqa: PLC0415
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: PLC0415

        cfg = Configuration.create_manual(
            self.config.source_system, self.config.source_component, True
        )
        self._mavsdk = Mavsdk(cfg)
        await self._mavsdk.add_any_connection(mavsdk_url(self.config.connection))
        self._system = await self._mavsdk.first_autopilot(self.config.heartbeat_timeout_s * 3)
        if self._system is None:
            self._mavsdk.destroy()
            raise CommandTimeoutError(
                "MAVSDK autopilot discovery", self.config.heartbeat_timeout_s * 3, 1
            )
        self._connected = True
        self._last_update = self.clock.now()
        self._telemetry = TelemetryAsync(self._system)
        self._action = ActionAsync(self._system)
        self._manual = ManualControlAsync(self._system)
        self._tasks.spawn(self._attitude(), "vehicle.mavsdk.attitude")
        self._tasks.spawn(self._armed_state(), "vehicle.mavsdk.armed")
        self._tasks.spawn(self._connection(), "vehicle.mavsdk.connection")
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Stop the subscriptions and release MAVSDK. Idempotent."""
        await self._tasks.cancel()
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None

    # -- state ----------------------------------------------------------------------------------
    @property
    def link_up(self) -> bool:
        """MAVSDK's own connection state (it times out the autopilot HEARTBEAT itself)."""
        return self._connected

    @property
    def autopilot(self) -> AutopilotState | None:
        """Armed state as MAVSDK reports it; the mode is unknown (custom_mode -1)."""
        if self._armed is None or self._last_update is None:
            return None
        return AutopilotState(self._last_update, self._armed, -1, 0, 0)

    def status(self) -> VehicleStatus:
        """The current status; ``mode`` is ``"UNKNOWN"``: MAVSDK cannot read ArduSub modes."""
        armed = bool(self._armed)
        return VehicleStatus(self.clock.now(), armed, "UNKNOWN", -1, self.link_up)

    # -- commands -------------------------------------------------------------------------------
    async def arm(self, *, force: bool = False, confirm: bool = True) -> None:
        """Arm through MAVSDK's Action plugin (``force`` uses ``arm_force``)."""
        try:
            await (self._action.arm_force() if force else self._action.arm())
        except Exception as exc:  # MAVSDK raises its own ActionError types
            raise CommandRejectedError("arm", -1, type(exc).__name__, [str(exc)]) from exc

    async def disarm(
        self,
        *,
        force: bool = False,
        confirm: bool = True,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> None:
        """Disarm through MAVSDK (``force``, ``timeout_s``, ``retries`` are not supported)."""
        try:
            await self._action.disarm()
        except Exception as exc:
            raise CommandRejectedError("disarm", -1, type(exc).__name__, [str(exc)]) from exc

    async def set_mode(self, name: str, *, confirm: bool = True) -> None:
        """Always raises: MAVSDK cannot set ArduSub flight modes (module docstring)."""
        raise VehicleError(
            f"set mode {name}: the MAVSDK backend cannot set ArduSub modes; use the pymavlink "
            "backend or set the mode from the GCS"
        )

    async def manual_control(self, x: float, y: float, z: float, r: float) -> None:
        """Send MANUAL_CONTROL (x, y, r in [-1, 1]; z in [0, 1], 0.5 neutral for ArduSub)."""
        await self._manual.set_manual_control_input(x, y, z, r)

    # -- subscriptions --------------------------------------------------------------------------
    async def _attitude(self) -> None:
        async for att in self._telemetry.subscribe_attitude_euler():
            now = self.clock.now()
            roll, pitch, yaw = (math.radians(v) for v in (att.roll_deg, att.pitch_deg, att.yaw_deg))
            self.bus.publish(Topics.ATTITUDE, Attitude(now, roll, pitch, yaw))
            self.bus.publish(
                Topics.TELEMETRY,
                MavlinkTelemetry(now, "ATTITUDE", {"roll": roll, "pitch": pitch, "yaw": yaw}),
            )

    async def _armed_state(self) -> None:
        async for armed in self._telemetry.subscribe_armed():
            self._last_update = self.clock.now()
            if armed != self._armed:
                self._armed = bool(armed)
                self.bus.publish(Topics.VEHICLE, self.status())

    async def _connection(self) -> None:
        async for connected in self._system.is_connected_state():
            if bool(connected) != self._connected:
                self._connected = bool(connected)
                self.bus.publish(Topics.VEHICLE, self.status())
                if not connected:
                    self.log.error("MAVSDK lost the autopilot")


class ManualControlWriter:
    """Output writer for :class:`~rovapp.vehicle.output.OutputStage` on the MAVSDK backend.

    ArduSub maps MANUAL_CONTROL through its pilot gain (default 0.5: x = ±1 gives only
    ch5 = 1500 ± 200 µs), so the authority is half of the RC-override path unless
    ``JS_GAIN_DEFAULT`` is raised. ``heave`` (+ down) becomes z = 0.5 − heave/2.
    """

    def __init__(self, link: MavsdkLink) -> None:
        self._link = link
        self.last: tuple[float, float, float, float] = (0.0, 0.0, 0.5, 0.0)

    @staticmethod
    def axes(cmd: FusedCommand) -> tuple[float, float, float, float]:
        """(x, y, z, r) for ``cmd``, clamped; NaN becomes neutral."""

        def c(v: float) -> float:
            return 0.0 if math.isnan(v) else max(-1.0, min(1.0, v))

        return (c(cmd.surge), c(cmd.sway), 0.5 - c(cmd.heave) / 2.0, c(cmd.yaw))

    async def write(self, cmd: FusedCommand) -> None:
        """Send MANUAL_CONTROL for ``cmd``."""
        self.last = self.axes(cmd)
        await self._link.manual_control(*self.last)

    async def neutral(self) -> None:
        """Centred sticks (z = 0.5 is ArduSub's neutral throttle)."""
        self.last = (0.0, 0.0, 0.5, 0.0)
        await self._link.manual_control(*self.last)

    async def release(self) -> None:
        """MANUAL_CONTROL has no release: one centred frame, then silence (the pilot's wins)."""
        await self.neutral()
