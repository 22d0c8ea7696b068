"""First-class fakes for the ops tests: a control loop that beats (and can hang), a notify socket.

:class:`FakeControlLoop` is what the navigation stack's control loop will be to the watchdog: it
calls ``heartbeat()`` once per cycle; :meth:`FakeControlLoop.stall` makes it hang on an await the
way a deadlocked loop would. :class:`NotifySocket` is a bound ``AF_UNIX`` datagram socket standing
in for systemd's, read without blocking. :class:`RecordingCommandService` is the lifecycle's
command interface without a vehicle: it records each command and follows the state diagram.
"""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.lifecycle.states import ENGAGED_STATES, Command, State
from rovapp.messages import CommandAnswer, LifecycleStatus, Topics
from rovapp.ops.watchdog import Heartbeat

__all__ = ["FakeControlLoop", "NotifySocket", "RecordingCommandService"]


class FakeControlLoop:
    """A control-stage service that beats every ``period`` until stalled.

    Args:
        clock: the clock of the period.
        heartbeat: what to call each cycle.
        period: seconds per cycle.
    """

    name = "control"

    def __init__(self, clock: Clock, heartbeat: Heartbeat, period: float = 0.05) -> None:
        self._clock = clock
        self._heartbeat = heartbeat
        self.period = period
        self.cycles = 0
        self._stalled = False
        self._unstall: asyncio.Event | None = None

    def stall(self) -> None:
        """Hang at the next cycle (an await that never completes) until :meth:`resume`."""
        self._stalled = True

    def resume(self) -> None:
        """Continue after a stall."""
        self._stalled = False
        if self._unstall is not None:
            self._unstall.set()

    async def run(self, ready: asyncio.Event) -> None:
        """Beat until cancelled."""
        ready.set()
        deadline = self._clock.now()
        while True:
            if self._stalled:
                self._unstall = asyncio.Event()
                await self._unstall.wait()
                deadline = self._clock.now()
            self.cycles += 1
            self._heartbeat.heartbeat()
            deadline += self.period
            await self._clock.sleep_until(deadline)


class NotifySocket:
    """A bound datagram socket to point ``NOTIFY_SOCKET`` at; collects what arrives.

    Args:
        path: a filesystem path, or ``None`` for an abstract-namespace name.
    """

    def __init__(self, path: Path | None = None) -> None:
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        if path is None:
            self._sock.bind(b"\0rovapp-test-" + str(id(self)).encode())
            name = self._sock.getsockname()
            assert isinstance(name, bytes)
            self.address = "@" + name[1:].decode()
        else:
            self._sock.bind(str(path))
            self.address = str(path)
        self._sock.setblocking(False)
        self.messages: list[dict[str, str]] = []

    def receive(self) -> list[dict[str, str]]:
        """Read every queued datagram (without waiting); return the new ones, parsed."""
        new = []
        while True:
            try:
                data = self._sock.recv(65536)
            except BlockingIOError:
                break
            fields = dict(line.split("=", 1) for line in data.decode().splitlines() if line)
            new.append(fields)
        self.messages += new
        return new

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()


#: The lifecycle's transitions as the operator sees them (docs/operator.md, "States").
_TRANSITIONS: dict[State, dict[Command, State]] = {
    State.IDLE: {Command.START: State.RUNNING, Command.STOP: State.IDLE},
    State.RUNNING: {
        Command.PAUSE: State.PAUSED,
        Command.ABORT: State.ABORTED,
        Command.STOP: State.IDLE,
        Command.PILOT: State.PILOT,
    },
    State.PAUSED: {
        Command.RESUME: State.RUNNING,
        Command.ABORT: State.ABORTED,
        Command.STOP: State.IDLE,
        Command.PILOT: State.PILOT,
    },
    State.FINISHED: {Command.START: State.RUNNING, Command.STOP: State.IDLE},
    State.ABORTED: {
        Command.START: State.RUNNING,
        Command.STOP: State.IDLE,
        Command.PILOT: State.PILOT,
    },
    State.PILOT: {
        Command.START: State.RUNNING,
        Command.RESUME: State.RUNNING,
        Command.STOP: State.IDLE,
    },
    State.FAILSAFE: {Command.STOP: State.IDLE, Command.PILOT: State.PILOT},
}


class RecordingCommandService:
    """A :class:`~rovapp.lifecycle.states.CommandService` that records every call.

    It follows the lifecycle's transition diagram (no vehicle behind it) and, like the real one,
    publishes each answer on ``mission.commands`` and each state on ``mission.lifecycle``.

    Args:
        bus: where answers and states are published.
        clock: stamps.
        state: the state to start in.

    Attributes:
        calls: every ``(command, who)`` submitted, in order.
        submitted: set at the first submission (tests wait on it).
    """

    def __init__(self, bus: Bus, clock: Clock, state: State = State.IDLE) -> None:
        self._bus = bus
        self._clock = clock
        self.state = state
        self.since = clock.now()
        self.reason = "start-up"
        self.last_command = ""
        self.calls: list[tuple[str, str]] = []
        self.submitted = asyncio.Event()

    def allowed(self) -> list[str]:
        """Commands allowed in the current state, sorted (as the controller lists them)."""
        return sorted(c.value for c in _TRANSITIONS[self.state])

    def set_state(self, state: State, reason: str = "test") -> None:
        """Move to ``state`` as the lifecycle would by itself (a finished mission, a failsafe)."""
        self.state = state
        self.since = self._clock.now()
        self.reason = reason
        self._publish_state()

    def _publish_state(self) -> None:
        self._bus.publish(
            Topics.LIFECYCLE,
            LifecycleStatus(
                stamp=self._clock.now(),
                state=self.state.value,
                since=self.since,
                engaged=self.state in ENGAGED_STATES,
                reason=self.reason,
                start_policy="operator",
                last_command=self.last_command,
            ),
        )

    async def submit(self, command: str, who: str) -> CommandAnswer:
        """Record the call; move as the diagram says, or refuse with the reason."""
        self.calls.append((command, who))
        self.submitted.set()
        now = self._clock.now()
        try:
            target = _TRANSITIONS[self.state].get(Command(command))
        except ValueError:
            target = None
            reasons: tuple[str, ...] = (f"unknown command {command!r}",)
        else:
            reasons = () if target is not None else (f"{command} is not allowed in {self.state}",)
        accepted = target is not None
        if target is not None:
            self.state = target
            self.since = now
            self.reason = f"{command} ({who})"
        self.last_command = f"{command} {'accepted' if accepted else 'refused'} ({who})"
        answer = CommandAnswer(now, command, who, accepted, self.state.value, reasons)
        self._bus.publish(Topics.COMMANDS, answer)
        if accepted:
            self._publish_state()
        return answer

    def snapshot(self) -> dict[str, object]:
        """The lifecycle part of the status answer."""
        return {
            "state": self.state.value,
            "since": self.since,
            "reason": self.reason,
            "engaged": self.state in ENGAGED_STATES,
            "allowed": self.allowed(),
            "last_command": self.last_command,
        }
