"""Builds :class:`~rovapp.app.AppParts` from a validated config (constructors only, no I/O).

The same function builds the service (``rovapp run``) and the lockstep demo: the demo only
passes different ``services`` — in-memory transports instead of sockets, and a virtual clock.

Service keys understood here (everything else is handed to the plugins unchanged):

* ``vehicle.transport`` — an object with ``async send(bytes)`` / ``async recv()`` to use for the
  autopilot link instead of opening ``[vehicle] connection``;
* ``heartbeat`` — called after every control cycle (``rovapp.ops.watchdog.Heartbeat``).
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping, Sequence
from typing import Any

from rovapp.app import AppParts, Service, build_plugins
from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.config import LoadedConfig
from rovapp.control import ControlLoop, NavigationConfig
from rovapp.lifecycle.controller import LifecycleController
from rovapp.logs import get_logger
from rovapp.ops.watchdog import NULL_HEARTBEAT, Heartbeat
from rovapp.safety.gate import SafetyGate
from rovapp.safety.supervisor import SUPERVISOR_TELEMETRY, SafetySupervisor
from rovapp.sensors.telemetry_driver import TelemetryDriver
from rovapp.vehicle.config import VehicleConfig
from rovapp.vehicle.output import OutputMode, RcOverrideWriter, driven_channels

__all__ = ["LIFECYCLE_TELEMETRY", "AutopilotSetup", "build_parts", "with_telemetry_read"]

#: Telemetry the lifecycle reads (the pilot-takeover watch, reboot signs).
LIFECYCLE_TELEMETRY = frozenset({"RC_CHANNELS", "ATTITUDE"})


class AutopilotSetup:
    """Checks the vehicle, sets the flight mode and arms once the autopilot is heard.

    Before anything is commanded it reads ``RC_OVERRIDE_TIME`` (``[vehicle]
    rc_override_time_check``: warn, or refuse to arm, when the vehicle would keep driving after
    a link loss for longer than rovapp promises). It is ready after that, and then stays alive
    (idle) until cancelled, because a service that returns ends the run. A command that gets no
    answer while the autopilot signs and we do not becomes a
    :class:`~rovapp.safety.signing.SigningMismatchError` saying so.

    Args:
        link: the vehicle link (``wait_heartbeat``, ``set_mode``, ``arm``).
        mode: ArduSub mode name, or ``None`` to leave the mode alone.
        arm: whether to arm.
        timeout_s: how long to wait for the first autopilot heartbeat.
    """

    name = "setup"

    def __init__(self, link: Any, mode: str | None, *, arm: bool, timeout_s: float) -> None:
        self.link, self.mode, self.arm, self.timeout_s = link, mode, arm, timeout_s
        self.log = get_logger("vehicle.setup")
        #: RC_OVERRIDE_TIME as read from the vehicle (``None``: not read).
        self.rc_override_time: float | None = None

    async def run(self, ready: asyncio.Event) -> None:
        """Wait for the autopilot, check it, set mode, arm, signal ready, then idle."""
        from rovapp.safety.signing import (  # noqa: PLC0415 - pymavlink only with a vehicle
            SigningMismatchError,
            unsigned_hint,
        )
        from rovapp.vehicle.errors import CommandTimeoutError  # noqa: PLC0415
        from rovapp.vehicle.params import check_rc_override_time  # noqa: PLC0415

        await self.link.wait_heartbeat(self.timeout_s)
        try:
            if hasattr(self.link, "listeners"):  # the pymavlink link: parameters readable
                self.rc_override_time = await check_rc_override_time(self.link, self.log)
            else:
                self.log.warning("rc_override_time_unchecked", reason="backend reads no params")
            wait_booted = getattr(self.link, "wait_booted", None)
            wanted = self.mode is not None or self.arm
            if wanted and wait_booted is not None and not await wait_booted(self.timeout_s):
                self.log.warning("autopilot_not_ready", waited_s=self.timeout_s)
            if self.mode is not None:
                await self.link.set_mode(self.mode)
            if self.arm:
                await self.link.arm()
        except CommandTimeoutError as exc:
            session = getattr(self.link, "session", None)
            hint = unsigned_hint(session) if session is not None else ""
            if hint:
                self.log.error("signing_mismatch", error=str(exc), hint=hint)
                raise SigningMismatchError(f"{exc}: {hint}") from exc
            raise
        self.log.info("vehicle ready", mode=self.mode, armed=self.arm)
        ready.set()
        await asyncio.Event().wait()  # idle until the app cancels the vehicle stage


def behaviour_telemetry(factory: type[Any]) -> tuple[str, ...]:
    """The autopilot messages a behaviour class reads (``telemetry_read``, the SDK's)."""
    names = getattr(factory, "telemetry_read", ())
    return tuple(str(n) for n in names) if isinstance(names, tuple | list) else ()


def with_telemetry_read(
    vehicle: VehicleConfig,
    sensors: list[Any],
    *,
    supervised: bool,
    rc_channels_hz: float | None = None,
    behaviours: Sequence[str] = (),
) -> VehicleConfig:
    """``vehicle`` with every telemetry name the app itself reads added to ``telemetry``.

    The link decodes only the names listed (and its own); a MAVLink-fed driver's message
    (``[sensors.*] message``), the supervisor's (SYS_STATUS for the leak check,
    SERVO_OUTPUT_RAW and ATTITUDE for the dead-thruster detector) and the lifecycle's
    (RC_CHANNELS for the pilot-takeover watch, ATTITUDE's boot clock) must never be left out
    by a trimmed list, so they are appended to the user's, in that order, as are the
    ``behaviours``' (their classes' ``telemetry_read``, :class:`rovapp.sdk.Behaviour`). With
    ``rc_channels_hz``, RC_CHANNELS is also requested at least that fast (ArduSub's default,
    2 Hz, would make a takeover take seconds).
    """
    read = [n for s in sensors if isinstance(s, TelemetryDriver) for n in sorted(s.names)]
    read += behaviours
    if supervised:
        read += sorted(SUPERVISOR_TELEMETRY)
    update: dict[str, Any] = {}
    if rc_channels_hz is not None:
        read += sorted(LIFECYCLE_TELEMETRY)
        if vehicle.streams.get("RC_CHANNELS", 0.0) < rc_channels_hz:
            update["streams"] = {**vehicle.streams, "RC_CHANNELS": rc_channels_hz}
    missing = [n for n in dict.fromkeys(read) if n not in vehicle.telemetry]
    if missing:
        update["telemetry"] = (*vehicle.telemetry, *missing)
    return vehicle.model_copy(update=update) if update else vehicle


def build_parts(
    config: LoadedConfig,
    bus: Bus,
    clock: Clock,
    services: Mapping[str, object] | None = None,
) -> AppParts:
    """Construct every component the config asks for.

    Args:
        config: the validated configuration.
        bus: the shared bus.
        clock: the shared clock.
        services: shared objects (see the module docstring); handed to every plugin.
    """
    from rovapp.vehicle.service import (  # noqa: PLC0415 - pymavlink only when a vehicle is built
        make_output_stage,
        open_link,
    )

    shared: dict[str, object] = dict(services or {})
    root = config.root
    sensors = build_plugins(config.sensors, bus, clock, shared, "sensor")
    takeover = root.app.takeover
    link = open_link(
        with_telemetry_read(
            root.vehicle,
            sensors,
            supervised=root.safety.enabled,
            rc_channels_hz=takeover.rc_channels_hz if takeover.enabled else None,
            behaviours=[n for b in config.behaviours for n in behaviour_telemetry(b.info.factory)],
        ),
        bus,
        clock,
        transport=shared.get("vehicle.transport"),  # type: ignore[arg-type]
        log=get_logger("vehicle.link"),
    )
    immediate = root.app.start == "immediate"
    # Operator start: the output stage sends nothing until a START (the pilot has the vehicle).
    output = make_output_stage(
        link,
        bus,
        clock,
        root.vehicle,
        log=get_logger("vehicle.output"),
        mode=OutputMode.DRIVE if immediate else OutputMode.OFF,
    )
    frames = output.writer  # the pilot watch listens to what actually leaves
    heartbeat = shared.get("heartbeat", NULL_HEARTBEAT)
    assert isinstance(heartbeat, Heartbeat)
    control = ControlLoop.from_config(
        NavigationConfig(arbiter=root.arbiter, mission=root.mission),
        config.behaviours,
        bus=bus,
        clock=clock,
        rate_hz=root.app.control_rate_hz,
        trigger=root.app.control_trigger,
        services=shared,
        log=get_logger("control"),
        heartbeat=heartbeat,
        exit_on_finish=immediate,
    )
    control_services: list[Service] = [control]
    supervisor: SafetySupervisor | None = None
    if root.safety.enabled:
        # The gate wraps the output stage's writer: failsafes reach the autopilot on its next frame.
        gate = SafetyGate(output.writer, root.safety.surface_heave)
        output.writer = gate
        supervisor = SafetySupervisor(
            root.safety,
            bus,
            clock,
            gate=gate,
            output=output,
            link=link,
            mission=control.mission,
            flight_mode=root.app.flight_mode,
            log=get_logger("safety"),
            reboot_gap_s=takeover.reboot_gap_s,
        )
        control_services.append(supervisor)
    lifecycle = LifecycleController(
        bus,
        clock,
        link=link,
        output=output,
        control=control,
        supervisor=supervisor,
        start=root.app.start,
        abort=root.app.abort,
        flight_mode=root.app.flight_mode,
        takeover=takeover,
        channels=driven_channels(root.vehicle.output),
        log=get_logger("lifecycle"),
    )
    if isinstance(frames, RcOverrideWriter):
        frames.listener = lambda values: lifecycle.watch.sent(values, clock.now())
    control_services.append(lifecycle)
    vehicle: list[Service] = [
        link,
        # immediate: mode and arming before the control stage, as the demo always did; operator:
        # only the checks (RC_OVERRIDE_TIME), the lifecycle arms on START
        AutopilotSetup(
            link,
            root.app.flight_mode if immediate else None,
            arm=immediate,
            timeout_s=root.app.ready_timeout_s,
        ),
    ]
    return AppParts(
        sensors=sensors,
        behaviours=list(control.behaviours),
        vehicle=vehicle,
        output=output,
        control=control_services,
        commands=lifecycle,
        heartbeat=heartbeat,
    )
