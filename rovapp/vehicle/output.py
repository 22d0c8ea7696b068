"""The output stage: the one task that commands the thrusters, with a watchdog.

It sends a frame as soon as a new :class:`~rovapp.messages.FusedCommand` is published (so a
decision leaves for the autopilot within the same event-loop pass), and otherwise at least every
``1 / rate_hz`` s, which keeps ArduSub's RC_OVERRIDE_TIME from expiring while the control loop is
quiet. Each frame carries the newest command if it is younger than ``watchdog_s``, otherwise
neutral (a dead arbiter can never leave the vehicle running on its last command).

However the task ends — normal stop, an exception anywhere in the loop, cancellation, or loss of
the autopilot's HEARTBEAT — it sends ``stop_neutral_frames`` neutral frames and then disarms,
*if it was commanding the vehicle*. Its :class:`OutputMode` says whether it is: ``off`` sends
nothing at all (the service is idle, or the pilot has the vehicle: rovapp must not hold the
channels, nor disarm a vehicle someone else drives), ``neutral`` sends centred sticks every
period (a paused mission), ``drive`` the newest command. Leaving ``neutral``/``drive`` for
``off`` sends a neutral frame and then one that *releases* the driven channels (MAVLink: 0 on
channels 1-8, 65534 above): the channels are neutral at once, and hand back to an RC receiver
where there is one, instead of keeping rovapp's last values until RC_OVERRIDE_TIME (which is
what a bare release does on a vehicle without a receiver, measured on the real firmware).

The neutral frames are written before the stop sequence's first suspension point, so even a
second cancellation arriving during the stop cannot prevent them from leaving (UDP and in-memory
sends never suspend); only the disarm, which waits for its ACK, can be cut short.

One stop is one sequence: a failsafe, the lifecycle, the loop's own exit and the app's shutdown
may all ask for it (on a link loss all four do, within a second), and the first one runs it while
the others wait for it to finish and add nothing; only a disarm that failed on a live link is
tried again. A stop that fails because the autopilot is already known lost (its HEARTBEAT
stopped) is expected and logged as a warning with that reason; on a live link it is an error.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Sequence
from enum import StrEnum
from typing import Any, Protocol

import structlog

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.messages import FusedCommand, Topics
from rovapp.vehicle.config import DofOutputConfig, OutputConfig
from rovapp.vehicle.errors import CommandRejectedError, CommandTimeoutError, VehicleLinkLostError
from rovapp.vehicle.link import VehicleLink
from rovapp.vehicle.session import AutopilotState
from rovapp.wakeup import Wakeup

__all__ = [
    "ARDUSUB_SIGN",
    "NEUTRAL_PWM",
    "RELEASE_HIGH",
    "RELEASE_LOW",
    "UNTOUCHED",
    "OutputLink",
    "OutputMode",
    "OutputStage",
    "OutputWriter",
    "RcOverrideWriter",
    "command_to_channels",
    "dof_pwm",
    "driven_channels",
    "neutral_channels",
    "release_channels",
]

#: PWM of a centred stick / stopped thruster, µs.
NEUTRAL_PWM = 1500
#: RC_CHANNELS_OVERRIDE value meaning "leave this channel alone".
UNTOUCHED = 65535
#: RC_CHANNELS_OVERRIDE values that release a channel back to the RC input: 0 on channels 1-8,
#: 65534 on 9-18 (where 0 means "ignore": the asymmetry is MAVLink's, common.xml).
RELEASE_LOW = 0
RELEASE_HIGH = 65534


class OutputMode(StrEnum):
    """What the output stage sends (see the module docstring)."""

    OFF = "off"
    NEUTRAL = "neutral"
    DRIVE = "drive"


#: Sign from the body-frame command (FRD: +surge forward, +sway right, +heave *down*, +yaw
#: clockwise seen from above) to the ArduSub stick. Only heave flips: ArduSub's throttle ch3
#: above 1500 means *up* (contract: ch3=1800 ascends, ch3=1300 descends).
ARDUSUB_SIGN: dict[str, int] = {"surge": 1, "sway": 1, "heave": -1, "yaw": 1}


def dof_pwm(value: float, dof: DofOutputConfig, cfg: OutputConfig, sign: int = 1) -> int:
    """PWM for one degree of freedom: ``1500 ± span·clamp(gain·value)``, then the PWM clamps."""
    if math.isnan(value):  # NaN from a broken controller must not reach a thruster
        value = 0.0
    u = sign * max(-1.0, min(1.0, dof.gain * value))
    if dof.reversed:
        u = -u
    pwm = round(NEUTRAL_PWM + u * dof.span_us)
    return max(cfg.pwm_min, min(cfg.pwm_max, pwm))


def _dofs(cfg: OutputConfig) -> tuple[tuple[str, DofOutputConfig], ...]:
    return (("surge", cfg.surge), ("sway", cfg.sway), ("heave", cfg.heave), ("yaw", cfg.yaw))


def driven_channels(cfg: OutputConfig) -> dict[str, int]:
    """The RC channel (1-based) of each driven DOF: surge, sway, heave, yaw."""
    return {name: dof.channel for name, dof in _dofs(cfg)}


def release_channels(cfg: OutputConfig) -> list[int]:
    """18 override values that release the driven channels and leave the rest alone."""
    channels = [UNTOUCHED] * 18
    for _, dof in _dofs(cfg):
        channels[dof.channel - 1] = RELEASE_LOW if dof.channel <= 8 else RELEASE_HIGH
    return channels


def neutral_channels(cfg: OutputConfig) -> list[int]:
    """18 override values: 1500 on the four driven channels, 65535 everywhere else."""
    channels = [UNTOUCHED] * 18
    for _, dof in _dofs(cfg):
        channels[dof.channel - 1] = NEUTRAL_PWM
    return channels


def command_to_channels(cmd: FusedCommand, cfg: OutputConfig) -> list[int]:
    """18 override values for ``cmd`` (ArduSub: ch5 forward, ch6 lateral, ch3 throttle, ch4 yaw).

    ``cmd.heave`` is positive *down* (body FRD, the depth behaviour's convention), so heave +1
    becomes ch3 = 1100 (full down thrust); see :data:`ARDUSUB_SIGN`.
    """
    channels = [UNTOUCHED] * 18
    for name, dof in _dofs(cfg):
        channels[dof.channel - 1] = dof_pwm(float(getattr(cmd, name)), dof, cfg, ARDUSUB_SIGN[name])
    return channels


class OutputLink(Protocol):
    """What the output stage needs from a link (``VehicleLink`` or ``MavsdkLink``)."""

    @property
    def link_up(self) -> bool:
        """True while the autopilot's HEARTBEAT is fresh."""
        ...

    @property
    def autopilot(self) -> AutopilotState | None:
        """The last known autopilot state."""
        ...

    async def disarm(
        self,
        *,
        force: bool = False,
        confirm: bool = True,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> None:
        """Disarm the vehicle."""
        ...


class OutputWriter(Protocol):
    """Turns a command (or neutral) into frames on the link."""

    async def write(self, cmd: FusedCommand) -> None:
        """Send the frames for ``cmd``."""
        ...

    async def neutral(self) -> None:
        """Send the frames that stop every thruster."""
        ...

    async def release(self) -> None:
        """Send the frame that hands the channels back (rovapp stops commanding)."""
        ...


class RcOverrideWriter:
    """The standard writer: RC_CHANNELS_OVERRIDE from the GCS sysid; ArduSub does the mixing.

    Args:
        link: the pymavlink link.
        cfg: the channel map and clamps.
        listener: called with the 18 values of every frame sent (the pilot-takeover watch
            compares them with what the autopilot reports in RC_CHANNELS).
    """

    def __init__(
        self,
        link: VehicleLink,
        cfg: OutputConfig,
        listener: Callable[[Sequence[int]], None] | None = None,
    ) -> None:
        self._link = link
        self._cfg = cfg
        self._neutral = neutral_channels(cfg)
        self._release = release_channels(cfg)
        self.last: list[int] = list(self._neutral)
        self.listener = listener

    async def _send(self, channels: list[int]) -> None:
        self.last = channels
        await self._link.send_rc_override(channels)
        if self.listener is not None:
            self.listener(channels)

    async def write(self, cmd: FusedCommand) -> None:
        """Send the override for ``cmd``."""
        await self._send(command_to_channels(cmd, self._cfg))

    async def neutral(self) -> None:
        """Send 1500 on the driven channels."""
        await self._send(list(self._neutral))

    async def release(self) -> None:
        """Neutral on the driven channels, then release them (0 / 65534); others untouched.

        The release alone is not enough on a BlueROV2: without an RC receiver ArduSub keeps a
        released channel's last override until RC_OVERRIDE_TIME (measured on the real firmware
        with ``SIM_RC_FAIL=1``: rovapp's last command stayed on the thrusters for 3.0 s). With
        the neutral frame first, the channels read 1500 at once without a receiver and the
        receiver's value at once with one; a pilot's MANUAL_CONTROL overrides either at once.
        """
        await self._send(list(self._neutral))
        await self._send(list(self._release))


class OutputStage:
    """Sends each new command (at least ``rate_hz``), with watchdog and neutral-then-disarm.

    Args:
        link: the open vehicle link (pymavlink or MAVSDK backend).
        bus: where :data:`Topics.FUSED` commands come from.
        clock: the rate and the command ages are measured on it.
        config: rates, clamps, channel map.
        writer: how commands become frames (default :class:`RcOverrideWriter`).
        log: a structlog logger.
        mode: what to send from the start (``off`` for a service that waits for an operator).
    """

    def __init__(
        self,
        link: OutputLink,
        bus: Bus,
        clock: Clock,
        config: OutputConfig,
        *,
        writer: OutputWriter | None = None,
        log: Any = None,
        mode: OutputMode = OutputMode.DRIVE,
    ) -> None:
        self.link = link
        self.bus = bus
        self.clock = clock
        self.config = config
        if writer is None:
            if not isinstance(link, VehicleLink):
                raise TypeError("only VehicleLink has a default writer; pass writer=")
            writer = RcOverrideWriter(link, config)
        self.writer: OutputWriter = writer
        self.log = log if log is not None else structlog.get_logger("rovapp.vehicle.output")
        self.frames = 0
        #: Frames sent because a new command arrived (the rest were keep-alives).
        self.command_frames = 0
        self.neutral_frames = 0
        self.watchdog_trips = 0
        #: Release frames sent (each hand-over of the channels).
        self.releases = 0
        #: Clock time of the last frame that carried a command (``None``: none yet).
        self.last_drive_at: float | None = None
        self.stopped_because: str | None = None
        self._mode = mode
        self._quiet_until = -math.inf
        #: Frames held back at the pilot-takeover watch's request.
        self.held_back = 0
        self._stop = asyncio.Event()
        self._wake: Wakeup | None = None
        self._latched = False
        self._disarmed = False
        #: The stop sequence ran since the last engagement (later requests add nothing).
        self._stopped = False
        #: The exit said "not engaged, nothing sent" (shutdown, then the loop's end: once).
        self._idle_reported = False
        # Serialises concurrent stops: a second one waits until the first one's disarm is done.
        self._stop_lock = asyncio.Lock()

    name = "vehicle.output"

    def request_stop(self) -> None:
        """Ask :meth:`run` to finish after its current cycle (neutral, then disarm)."""
        self._stop.set()
        if self._wake is not None:
            self._wake.set()

    @property
    def mode(self) -> OutputMode:
        """What the stage sends now."""
        return self._mode

    async def set_mode(self, mode: OutputMode) -> None:
        """Switch what the stage sends; the next frame (or the release) leaves at once.

        ``off`` after ``neutral``/``drive`` sends one release frame before returning.
        ``drive`` or ``neutral`` also clears the neutral latch of an earlier :meth:`safe_stop`:
        only the lifecycle's START/RESUME asks for them, after its own checks.
        """
        previous, self._mode = self._mode, mode
        if mode is OutputMode.OFF:
            if previous is not OutputMode.OFF:
                self.releases += 1
                self.log.info("output released", previous=previous.value)
                await self.writer.release()
        else:
            if previous is OutputMode.OFF:
                self.log.info("output engaged", mode=mode.value)
            self._latched = False
            self._disarmed = False
            self._stopped = False
        if self._wake is not None:
            self._wake.set()

    def hold_back(self, until: float) -> None:
        """Send no frame before ``until`` (clock time): the autopilot keeps our last values.

        The pilot-takeover watch asks for it while it waits for a suspected pilot's input to
        show alone in RC_CHANNELS; it is kept well under RC_OVERRIDE_TIME.
        """
        self._quiet_until = until

    @property
    def latched(self) -> bool:
        """True once :meth:`safe_stop` ran: every later cycle sends neutral, whatever comes."""
        return self._latched

    async def safe_stop(self) -> None:
        """Latch neutral, send it, then disarm; safe to call at any time, from any task.

        The run loop keeps going (sending neutral each cycle) until it is cancelled or stopped.
        A stop that already ran since the last engagement is not repeated: this waits for it to
        finish, and only retries its disarm if that failed on a live link.
        """
        self._latched = True
        await self._stop_sequence("safe_stop() called")

    async def shutdown(self) -> None:
        """The app's exit: :meth:`safe_stop` while commanding; idle or the pilot's: nothing.

        Neutral frames would hold the channels for RC_OVERRIDE_TIME and a disarm would stop a
        pilot who drives the vehicle: rovapp leaves alone what it does not command.
        """
        if self._mode is OutputMode.OFF:
            self._report_idle("app shutdown")
            return
        await self.safe_stop()

    def _report_idle(self, reason: str) -> None:
        # shutdown() and then the loop's own end both get here: the journal says it once
        if not self._idle_reported:
            self._idle_reported = True
            self.log.info("output stopping: not engaged, nothing sent", reason=reason)

    def _fresh(self, cmd: FusedCommand | None, now: float) -> bool:
        return cmd is not None and 0.0 <= now - cmd.stamp <= self.config.watchdog_s

    async def run(self, ready: asyncio.Event | None = None) -> None:
        """Send on each new command, at least at ``rate_hz``, until stopped or the link is lost.

        Cancellation also ends it; every exit sends neutral and then disarms.

        Raises:
            VehicleLinkLostError: the autopilot HEARTBEAT stopped after having been seen (after the
                neutral frames and the disarm attempt).
        """
        sub = self.bus.latest(Topics.FUSED, "vehicle.output")
        wake = self._wake = Wakeup(self.clock)
        watch = self.bus.watch((Topics.FUSED.name,), wake.set)
        period = 1.0 / self.config.rate_hz
        reason = "stop requested"
        fresh_before = False
        seen_link = False
        try:
            if ready is not None:
                ready.set()
            while not self._stop.is_set():
                if self.link.link_up:
                    seen_link = True
                elif seen_link:
                    reason = "autopilot heartbeat lost"
                    raise VehicleLinkLostError("autopilot HEARTBEAT lost; sent neutral and disarm")
                now = self.clock.now()
                cmd = sub.peek()
                mode = self._mode
                fresh = mode is OutputMode.DRIVE and self._fresh(cmd, now) and not self._latched
                if mode is OutputMode.OFF:
                    fresh = False  # nothing sent: someone else has the channels, or nobody
                elif now < self._quiet_until:
                    self.held_back += 1  # a suspected pilot: let their input show alone
                elif fresh and cmd is not None:
                    await self.writer.write(cmd)
                    self.frames += 1
                    self.last_drive_at = now
                else:
                    # a trip is a stale command, not the stop latch making the frame neutral
                    if fresh_before and mode is OutputMode.DRIVE and not self._latched:
                        self.watchdog_trips += 1
                        self.log.warning(
                            "no fresh command: neutral", deadline_s=self.config.watchdog_s
                        )
                    await self.writer.neutral()
                    self.neutral_frames += 1
                    self.frames += 1
                fresh_before = fresh
                # The next command, or one period without one (keep-alive / watchdog check).
                if await wake.wait_until(self.clock.now() + period):
                    self.command_frames += 1
        except asyncio.CancelledError:
            reason = "cancelled"
            raise
        except VehicleLinkLostError:
            raise
        except Exception as exc:
            reason = f"crash: {exc!r}"
            raise
        finally:
            watch.close()
            sub.close()
            self._wake = None
            self.stopped_because = reason
            await self._safe_stop(reason)

    async def _safe_stop(self, reason: str) -> None:
        if self._mode is OutputMode.OFF and not self._latched:
            # Not commanding: the vehicle is idle, or the pilot drives it. Holding the channels
            # at neutral (for RC_OVERRIDE_TIME) or disarming would take it from them.
            self._report_idle(reason)
            return
        await self._stop_sequence(reason)

    async def _stop_sequence(self, reason: str) -> None:
        # Taking a free lock does not suspend, so the first stop's frames still leave at once.
        async with self._stop_lock:
            if self._stopped:
                # Its neutral frames left (the loop sends neutral since, or released the
                # channels): only a failed disarm is worth a try, while the autopilot answers.
                if self._disarm_wanted() and self.link.link_up:
                    self.log.warning("output stop: disarm tried again", reason=reason)
                    await self.disarm()
                return
            self._stopped = True
            self.log.warning("output stopping: neutral, then disarm", reason=reason)
            try:
                # Back to back: every frame is out before the first suspension point (UDP and
                # memory sends never suspend), and repeats only guard against a lost datagram.
                for _ in range(self.config.stop_neutral_frames):
                    await self.writer.neutral()
                    self.neutral_frames += 1
            except ConnectionError:
                self._failed("transport closed before neutral could be sent")
                return
            if self._disarm_wanted():
                await self.disarm()

    def _disarm_wanted(self) -> bool:
        return self.config.disarm_on_stop and not self._disarmed

    def _failed(self, event: str, **fields: Any) -> None:
        """Log a stop that did not get through: an error, unless the link is known lost."""
        if self.link.link_up:
            self.log.error(event, **fields)
        else:
            # Expected: the HEARTBEAT stopped, so nothing arrives and no ACK comes. The link's
            # own "autopilot heartbeat lost" is the error; ArduSub's failsafes act there.
            self.log.warning(event, reason="autopilot link lost", **fields)

    @property
    def disarmed(self) -> bool:
        """True once the autopilot acknowledged this stage's disarm (the stop, or a STOP)."""
        return self._disarmed

    async def disarm(self) -> None:
        """Disarm (forced if refused), without any frame: an operator STOP while not engaged.

        Neutral frames would hold channels rovapp is not commanding for RC_OVERRIDE_TIME.
        """
        if self.link.autopilot is None:
            return
        # Disarm even when the last HEARTBEAT said disarmed: it may be up to 1 s old (an arm
        # can be in flight), and ArduSub ACKs a disarm while disarmed with 0 and no side effect.
        try:
            try:
                await self.link.disarm(confirm=False, timeout_s=0.2, retries=1)
            except CommandRejectedError:
                await self.link.disarm(force=True, confirm=False, timeout_s=0.2, retries=1)
            self._disarmed = True
        except (CommandRejectedError, CommandTimeoutError, ConnectionError) as exc:
            self._failed("disarm on stop failed", error=str(exc))
