"""The lifecycle service: owns the mission state, carries out operator commands, yields to a pilot.

:class:`LifecycleController` is the one :class:`~rovapp.lifecycle.states.CommandService`: the
status socket (``rovapp mission``), the HTTP console and Cockpit's actions all call
:meth:`~LifecycleController.submit`. It publishes :class:`~rovapp.messages.LifecycleStatus` on
``Topics.LIFECYCLE`` (on every change and once a second) and every command's
:class:`~rovapp.messages.CommandAnswer` on ``Topics.COMMANDS`` (recorded like any topic).

What it drives is what it owns: the output stage's :class:`~rovapp.vehicle.output.OutputMode`
(``off``: nothing sent; ``neutral``: paused; ``drive``), the autopilot's mode and arming, the
mission's ``operator`` hold, and the supervisor's ``engaged`` flag (faults are acted on only
while rovapp drives). With ``[app] start = "operator"`` it starts ``idle``: disarmed, the
output ``off``, no RC override sent at all; it arms only on a START, and never re-arms by
itself. With ``"immediate"`` (demo, tests) the app has armed before it starts, and it starts
``running``.

A pilot takes over by any of: RC_CHANNELS values rovapp did not send
(:class:`~rovapp.lifecycle.takeover.PilotWatch`), a flight-mode change rovapp did not ask for,
a disarm rovapp did not ask for (→ ``idle``), or an operator PILOT command. rovapp then sends
a neutral frame and one that releases its channels, and nothing more (``OutputStage.set_mode``);
it neither disarms nor changes the mode,
and stays out until a new START or RESUME. A disarm or mode change after a reboot sign
(HEARTBEAT gap, boot clock going back) is the supervisor's ``autopilot_reset`` fault instead.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any, Literal

from rovapp.bus import BoundedQueue, Bus
from rovapp.clock import Clock, next_tick
from rovapp.lifecycle.checks import start_problems
from rovapp.lifecycle.config import TakeoverConfig
from rovapp.lifecycle.states import ENGAGED_STATES, Command, State
from rovapp.lifecycle.takeover import PilotWatch
from rovapp.logs import get_logger
from rovapp.messages import CommandAnswer, LifecycleStatus, MavlinkTelemetry, Topics
from rovapp.mission import Mission
from rovapp.safety.config import Reaction
from rovapp.safety.supervisor import SafetySupervisor
from rovapp.safety.watch import RebootWatch
from rovapp.vehicle.errors import VehicleError
from rovapp.vehicle.output import OutputMode, OutputStage
from rovapp.wakeup import Wakeup

__all__ = ["ALLOWED", "LifecycleController"]

_TICK_S = 0.1
_STATUS_PERIOD_S = 1.0
#: A disarm is the pilot's only if no reboot sign follows within this: a rebooted autopilot's
#: first HEARTBEAT can come before its first ATTITUDE (whose boot clock tells the reboot).
#: Waiting costs nothing: a disarmed vehicle's thrusters are stopped by the autopilot.
_DISARM_GRACE_S = 0.5
#: What a refused or unanswered arm / mode change raises (VehicleError: e.g. the MAVSDK backend
#: cannot set ArduSub modes); each becomes a refusal reason, never a crash.
_COMMAND_ERRORS = (VehicleError, ConnectionError, ValueError)

#: Telemetry the lifecycle reads: the pilot's channels, and the boot clock (reboot signs).
_WATCHED = frozenset({"RC_CHANNELS", "ATTITUDE"})

#: The commands each state accepts (the console enables its buttons from this).
ALLOWED: dict[State, frozenset[Command]] = {
    State.IDLE: frozenset({Command.START, Command.STOP}),
    State.RUNNING: frozenset({Command.PAUSE, Command.ABORT, Command.STOP, Command.PILOT}),
    State.PAUSED: frozenset({Command.RESUME, Command.ABORT, Command.STOP, Command.PILOT}),
    State.FINISHED: frozenset({Command.START, Command.STOP}),
    State.ABORTED: frozenset({Command.START, Command.STOP, Command.PILOT}),
    State.PILOT: frozenset({Command.START, Command.RESUME, Command.STOP}),
    State.FAILSAFE: frozenset({Command.STOP, Command.PILOT}),
}


class LifecycleController:
    """Service ``lifecycle``: the state machine of the module docstring.

    Args:
        bus: RC_CHANNELS in (``Topics.TELEMETRY``); lifecycle status and answers out.
        clock: every stamp and tick.
        link: the vehicle link (``link_up``, ``autopilot``, ``set_mode``, ``arm``).
        output: the output stage (its mode, ``safe_stop``, ``hold_back``).
        control: the control loop (``mission``, ``restart``, ``reset_behaviours``).
        supervisor: the safety supervisor, or ``None`` without ``[safety]``.
        start: ``[app] start``.
        abort: ``[app] abort``: surface with the mission's behaviours, or disarm at once.
        flight_mode: the mode a START sets (``None``: the mode is left as it is).
        takeover: ``[app.takeover]``.
        channels: the RC channels rovapp drives, by DOF (the pilot watch's view).
        log: a structlog logger.
    """

    name = "lifecycle"

    def __init__(
        self,
        bus: Bus,
        clock: Clock,
        *,
        link: Any,
        output: OutputStage,
        control: Any,
        supervisor: SafetySupervisor | None,
        start: Literal["operator", "immediate"],
        abort: Literal["surface", "disarm"],
        flight_mode: str | None,
        takeover: TakeoverConfig,
        channels: dict[str, int],
        log: Any = None,
    ) -> None:
        self.bus = bus
        self.clock = clock
        self.link = link
        self.output = output
        self.control = control
        self.mission: Mission = control.mission
        self.supervisor = supervisor
        self.start_policy = start
        self.abort_reaction = abort
        self.flight_mode = flight_mode
        self.takeover = takeover
        self.log = log if log is not None else get_logger("lifecycle")
        self.watch = PilotWatch(takeover, channels)
        self._reboot = RebootWatch(takeover.reboot_gap_s)
        now = clock.now()
        self.state = State.RUNNING if start == "immediate" else State.IDLE
        self.since = now
        self.reason = (
            "start = immediate: running from the start"
            if start == "immediate"
            else "service started: waiting for an operator START"
        )
        self.last_command = ""
        self.pilot = ""
        self.expected_mode: str | None = flight_mode if start == "immediate" else None
        self.answers: list[CommandAnswer] = []  # every answer of this run (tests, status)
        #: (clock time, detail) of each takeover, for the measured takeover times.
        self.takeovers: list[tuple[float, str]] = []
        self._lock = asyncio.Lock()
        self._last_status = -math.inf
        self._disarm_seen: float | None = None
        self._takeover: str | None = None  # a confirmed takeover's detail, for the loop
        self.judge_errors = 0
        if supervisor is not None:
            supervisor.engaged = self._engaged
        if start == "operator":
            self.mission.hold(now, "operator")  # no mission clock runs before a START

    # -- the command service ------------------------------------------------------------------
    def snapshot(self) -> dict[str, object]:
        """The lifecycle part of ``rovapp status`` and the console."""
        return {
            "state": self.state.value,
            "since": self.since,
            "reason": self.reason,
            "engaged": self._engaged(),
            "output": self.output.mode.value,
            # frames the output stage sent (a release counts once): 0 while it never engaged
            "frames_sent": self.output.frames + self.output.releases,
            "start_policy": self.start_policy,
            "allowed": sorted(c.value for c in ALLOWED[self.state]),
            "last_command": self.last_command,
            "pilot": self.pilot,
            "takeover": {
                "samples": self.watch.samples,
                "pilot_samples": self.watch.pilot_samples,
                "neutral_interference": self.watch.neutral_interference,
                "lapsed": self.watch.lapsed,
                "held_back_frames": self.output.held_back,
            },
        }

    async def submit(self, command: str, who: str) -> CommandAnswer:
        """Carry out ``command`` for ``who``; always answers (refusals say why)."""
        try:
            cmd = Command(command.strip().lower())
        except ValueError:
            allowed = ", ".join(c.value for c in Command)
            return self._answer(command, who, False, [f"unknown command (allowed: {allowed})"])
        async with self._lock:
            if cmd not in ALLOWED[self.state]:
                allowed = ", ".join(sorted(c.value for c in ALLOWED[self.state])) or "none"
                reason = f"not allowed in state {self.state.value} (allowed: {allowed})"
                if self.state is State.FAILSAFE:
                    reason += f"; {self.reason}; STOP clears it"
                return self._answer(cmd.value, who, False, [reason])
            handler = {
                Command.START: self._start,
                Command.PAUSE: self._pause,
                Command.RESUME: self._resume,
                Command.ABORT: self._abort,
                Command.STOP: self._stop_command,
                Command.PILOT: self._pilot_command,
            }[cmd]
            problems = await handler(who)
            return self._answer(cmd.value, who, not problems, problems)

    def _answer(self, command: str, who: str, accepted: bool, reasons: list[str]) -> CommandAnswer:
        now = self.clock.now()
        answer = CommandAnswer(now, command, who, accepted, self.state.value, tuple(reasons))
        self.answers.append(answer)
        self.last_command = f"{command} {'accepted' if accepted else 'refused'} ({who})"
        log = self.log.info if accepted else self.log.warning
        log(
            "operator command",
            command=command,
            who=who,
            accepted=accepted,
            state=self.state.value,
            reasons=list(reasons),
        )
        self.bus.publish(Topics.COMMANDS, answer)
        self._publish(now)
        return answer

    # -- commands (each returns its problems; empty: done) ------------------------------------
    async def _start(self, who: str) -> list[str]:
        now = self.clock.now()
        problems = start_problems(now, self.link, self.supervisor, self.bus)
        if problems:
            return problems
        problems = await self._take_vehicle()
        if problems:
            return problems
        self.control.restart()
        self.mission.resume(self.clock.now(), "operator")
        await self.output.set_mode(OutputMode.DRIVE)
        self._enter(State.RUNNING, f"START by {who}")
        return []

    async def _take_vehicle(self) -> list[str]:
        """Neutral frames first, then the mode, then arm; on any refusal hand back at once."""
        self.watch.reset()
        self._reboot.clear()
        if self.supervisor is not None:
            self.supervisor.new_run()
        await self.output.set_mode(OutputMode.NEUTRAL)
        try:
            if self.flight_mode is not None:
                await self.link.set_mode(self.flight_mode)
            await self.link.arm()
        except _COMMAND_ERRORS as exc:
            await self.output.set_mode(OutputMode.OFF)
            return [str(exc)]
        state = self.link.autopilot
        self.expected_mode = state.mode if state is not None else self.flight_mode
        return []

    async def _pause(self, who: str) -> list[str]:
        await self.output.set_mode(OutputMode.NEUTRAL)  # the next frame is neutral: now
        self.mission.hold(self.clock.now(), "operator")
        self._enter(State.PAUSED, f"PAUSE by {who}")
        return []

    async def _resume(self, who: str) -> list[str]:
        if self.state is State.PILOT:
            # the pilot had it: the same checks as a START, and the vehicle taken back
            problems = start_problems(self.clock.now(), self.link, self.supervisor, self.bus)
            problems = problems or await self._take_vehicle()
            if problems:
                return problems
            self.control.reset_behaviours()
            self.pilot = ""
        self.mission.resume(self.clock.now(), "operator")
        await self.output.set_mode(OutputMode.DRIVE)
        self._enter(State.RUNNING, f"RESUME by {who}")
        return []

    async def _abort(self, who: str) -> list[str]:
        now = self.clock.now()
        self.mission.abort(now, f"operator ABORT ({who})")  # clears every hold
        if self.abort_reaction == "disarm":
            await self._end_run()
            self._enter(State.ABORTED, f"ABORT by {who}: neutral, disarmed")
        else:
            await self.output.set_mode(OutputMode.DRIVE)  # surface with the behaviours
            self._enter(State.ABORTED, f"ABORT by {who}: surfacing")
        return []

    async def _stop_command(self, who: str) -> list[str]:
        await self._end_run()
        self.mission.hold(self.clock.now(), "operator")
        if self.supervisor is not None:
            self.supervisor.clear_latch()
        self.pilot = ""
        self._enter(State.IDLE, f"STOP by {who}")
        return []

    async def _pilot_command(self, who: str) -> list[str]:
        await self._yield_to_pilot(f"operator ({who})")
        return []

    # -- transitions ----------------------------------------------------------------------------
    async def _end_run(self) -> None:
        """Neutral, then disarm, then release the channels: rovapp is done with the vehicle.

        Not commanding (idle, the pilot's vehicle): disarm only, no frame on their channels.
        """
        if self.output.mode is OutputMode.OFF and not self.output.latched:
            await self.output.disarm()
            return
        await self.output.safe_stop()
        await self.output.set_mode(OutputMode.OFF)

    async def _yield_to_pilot(self, detail: str) -> None:
        now = self.clock.now()
        await self.output.set_mode(OutputMode.OFF)  # neutral and release frames, then silence
        self.mission.hold(now, "operator")
        self.pilot = detail
        self.takeovers.append((now, detail))
        last = self.output.last_drive_at
        self.log.warning(
            "pilot takeover: rovapp yields",
            sign=detail,
            state=self.state.value,
            # how long before this log line rovapp's last driving frame left (takeover timing)
            last_drive_age_s=None if last is None else round(now - last, 4),
        )
        self._enter(State.PILOT, f"pilot took over: {detail}")

    def _enter(self, state: State, reason: str) -> None:
        now = self.clock.now()
        if state is not self.state:
            self.log.info("lifecycle", state=state.value, previous=self.state.value, why=reason)
        self.state, self.since, self.reason = state, now, reason
        self._publish(now)

    def _engaged(self) -> bool:
        return self.output.mode is not OutputMode.OFF

    def _publish(self, now: float) -> None:
        self._last_status = now
        status = LifecycleStatus(
            now,
            self.state.value,
            self.since,
            self._engaged(),
            self.reason,
            self.start_policy,
            self.last_command,
            self.pilot,
            self.watch.pilot_samples,
            self.watch.neutral_interference,
        )
        self.bus.publish(Topics.LIFECYCLE, status)

    # -- the service ----------------------------------------------------------------------------
    async def run(self, ready: asyncio.Event) -> None:
        """Watch for the pilot and the mission's end until cancelled.

        RC_CHANNELS samples are judged as they are published (a bus watch: no task switch per
        sample, 50 a second); a confirmed takeover wakes the loop at once, which yields in the
        same event-loop pass. The rest (HEARTBEAT signs, the mission's end, the status) is
        checked every ``_TICK_S`` on the shared tick grid.
        """
        rc: BoundedQueue[MavlinkTelemetry] = self.bus.queue(
            Topics.TELEMETRY, "lifecycle", 64, accept=lambda m: m.name in _WATCHED
        )
        wake = Wakeup(self.clock)
        watch = self.bus.watch((Topics.TELEMETRY.name,), lambda: self._judge(rc, wake))
        if self.start_policy == "immediate":
            self._answer("start", "config (start = immediate)", True, [])
        self._publish(self.clock.now())
        ready.set()
        try:
            while True:
                await wake.wait_until(next_tick(self.clock.now(), _TICK_S))
                if self._lock.locked():
                    continue  # a command is under way; it sees to the vehicle
                async with self._lock:
                    if self._takeover is not None and self._engaged():
                        await self._yield_to_pilot(f"rc_channels {self._takeover}")
                    self._takeover = None
                    await self._tick(self.clock.now())
        finally:
            watch.close()
            rc.close()

    def _judge(self, rc: BoundedQueue[MavlinkTelemetry], wake: Wakeup) -> None:
        """Every RC_CHANNELS sample at once (runs inside ``Bus.publish``: quick, no raise)."""
        try:
            self._judge_pending(rc, wake)
        except Exception:  # a bug here must not break the link's reader that published
            self.judge_errors += 1
            self.log.exception("takeover watch failed on a sample")

    def _judge_pending(self, rc: BoundedQueue[MavlinkTelemetry], wake: Wakeup) -> None:
        while (msg := rc.poll()) is not None:
            if msg.name == "ATTITUDE":
                boot_ms = msg.fields.get("time_boot_ms")
                if boot_ms is not None:
                    self._reboot.boot_time(boot_ms, msg.stamp)
                continue
            if not self.takeover.enabled or self._takeover is not None:
                continue
            if self._lock.locked() or not self._engaged() or self.output.latched:
                continue
            now = self.clock.now()
            detail = self.watch.offer(msg.fields, now)
            if detail is not None:
                self._takeover = detail
                wake.set()
            elif self.watch.suspect(now):
                self.output.hold_back(now + self.takeover.confirm_window_s)

    async def _tick(self, now: float) -> None:
        state = self.link.autopilot
        if state is not None:
            self._reboot.heartbeat(state.stamp)
        if self._engaged() and state is not None and self.link.link_up:
            await self._check_pilot_signs(state)
        if self._engaged():
            await self._check_end()
        if now - self._last_status >= _STATUS_PERIOD_S:
            self._publish(now)

    async def _check_pilot_signs(self, state: Any) -> None:
        now = self.clock.now()
        if state.armed and state.mode == self.expected_mode:
            self._reboot.clear(state.stamp)
        if state.armed:
            self._disarm_seen = None
        if self.output.latched:
            return  # our own disarm
        if self._reboot.rebooted and not state.armed:
            if self.supervisor is None:  # nobody else handles it
                await self.output.set_mode(OutputMode.OFF)
                self._enter(State.FAILSAFE, f"autopilot rebooted ({self._reboot.sign})")
            return  # the supervisor's autopilot_reset: neutral, disarm, failsafe
        if not state.armed:
            # Only a reboot sign within the grace makes it a fault; else the pilot disarmed.
            if self._disarm_seen is None:
                self._disarm_seen = now
            if now - self._disarm_seen < _DISARM_GRACE_S:
                return
            self._disarm_seen = None
            await self.output.set_mode(OutputMode.OFF)
            self.mission.hold(self.clock.now(), "operator")
            self.pilot = "disarm"
            self.takeovers.append((self.clock.now(), "disarm"))
            self.log.warning("disarmed by someone else: rovapp stays idle", mode=state.mode)
            self._enter(State.IDLE, f"disarmed by the pilot (mode {state.mode}); no re-arm")
        elif self.expected_mode is not None and state.mode != self.expected_mode:
            # still armed: a reboot always disarms, so this is the pilot (or their GCS)
            await self._yield_to_pilot(f"mode {state.mode} (rovapp set {self.expected_mode})")

    async def _check_end(self) -> None:
        sup = self.supervisor
        latched = sup.latched if sup is not None else Reaction.NONE
        if latched is not Reaction.NONE and self.state is not State.FAILSAFE:
            causes = ", ".join(sorted(f"{k}:{s}" for k, s in sup.active)) if sup else ""
            self._enter(State.FAILSAFE, f"failsafe {latched.value}: {causes or 'latched'}")
        if self.start_policy == "immediate":
            if self.mission.finished and self.state in ENGAGED_STATES:
                self._enter(self._end_state(), self.mission.status(self.clock.now()).reason)
            return  # the app ends with the mission and its shutdown disarms
        done = self.mission.finished or (
            latched is Reaction.DISARM and self.output.latched and not self._armed()
        )
        if not done:
            return
        reason = self.mission.status(self.clock.now()).reason or "mission complete"
        await self._end_run()
        self._enter(self._end_state(), reason)

    def _end_state(self) -> State:
        if self.state is State.FAILSAFE:
            return State.FAILSAFE
        return State.ABORTED if self.mission.aborted else State.FINISHED

    def _armed(self) -> bool:
        state = self.link.autopilot
        return state is not None and state.armed and self.link.link_up
