"""The mission lifecycle's states and operator commands, and the one command interface.

::

    idle ──START──► running ⇄ paused (PAUSE / RESUME)
                      │  └──► finished      (the mission completed: neutral, disarm)
                      ├─────► aborted       (ABORT: the configured abort reaction)
                      ├─────► failsafe      (a latching failsafe: its reaction, then disarm)
                      └─────► pilot         (the pilot acted: rovapp stops sending at once)
    any ──STOP──► idle (neutral, disarm)      pilot disarms ──► idle

Every interface (the status socket's ``rovapp mission``, the HTTP console, Cockpit actions)
calls :class:`CommandService.submit`; nothing else changes the lifecycle.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum
from typing import Protocol

from rovapp.clock import Clock
from rovapp.messages import CommandAnswer

__all__ = ["ENGAGED_STATES", "Command", "CommandRelay", "CommandService", "State"]


class State(StrEnum):
    """Lifecycle states (:data:`rovapp.messages.Topics.LIFECYCLE`)."""

    IDLE = "idle"
    RUNNING = "running"
    PAUSED = "paused"
    FINISHED = "finished"
    ABORTED = "aborted"
    PILOT = "pilot"
    FAILSAFE = "failsafe"


class Command(StrEnum):
    """Operator commands."""

    START = "start"
    PAUSE = "pause"
    RESUME = "resume"
    ABORT = "abort"
    STOP = "stop"
    PILOT = "pilot"  # the operator hands the vehicle to the pilot (rovapp yields)


#: States in which rovapp may command the thrusters.
ENGAGED_STATES = frozenset({State.RUNNING, State.PAUSED})


class CommandService(Protocol):
    """What every operator interface calls."""

    async def submit(self, command: str, who: str) -> CommandAnswer:
        """Carry out ``command`` (a :class:`Command` value) for ``who``; always answers.

        An unknown command is refused (``accepted`` False, with the reason), never raised.
        """
        ...

    def snapshot(self) -> dict[str, object]:
        """The lifecycle part of ``rovapp status``: state, since, reason, allowed commands."""
        ...


class CommandRelay:
    """A :class:`CommandService` whose target is set later (the ops layer is built first).

    The status socket and the console are built before the app's parts; they get the relay,
    and ``rovapp run`` points it at the lifecycle controller once that exists. Until then every
    command is refused with the reason, and the snapshot says so.
    """

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.target: CommandService | None = None
        #: What start-up still waits for (``App.starting``); commands wait until it is empty.
        self.starting: Callable[[], list[str]] = list

    async def submit(self, command: str, who: str) -> CommandAnswer:
        """Pass ``command`` on, or refuse it while there is nothing to pass it to."""
        waiting = self.starting()
        if self.target is None or waiting:
            now = self.clock.now()
            why = "the service is starting" + (
                f": waiting for {'; '.join(waiting)}" if waiting else ""
            )
            return CommandAnswer(now, command, who, False, "starting", (why,))
        return await self.target.submit(command, who)

    def snapshot(self) -> dict[str, object]:
        """The target's snapshot (state ``starting`` while start-up waits), or empty."""
        life = self.target.snapshot() if self.target is not None else {}
        waiting = self.starting()
        if waiting:
            return {**life, "state": "starting", "reason": "; ".join(waiting), "allowed": []}
        return life
