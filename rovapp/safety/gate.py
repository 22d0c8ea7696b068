"""The enforcement point in the output stage: a writer wrapper the supervisor switches.

The output stage (``rovapp.vehicle.output``) calls ``writer.write(cmd)`` for every fresh command
and ``writer.neutral()`` otherwise; wrapping its writer means a failsafe reaches the autopilot on
the stage's very next cycle (≤ 1/rate) without the output stage knowing about faults, and the
stage's own guarantees (watchdog, neutral-then-disarm on every exit) stay untouched.
"""

from __future__ import annotations

from enum import StrEnum

from rovapp.messages import FusedCommand
from rovapp.vehicle.output import OutputWriter

__all__ = ["GateMode", "SafetyGate"]


class GateMode(StrEnum):
    """What the gate does with the commands passing through it."""

    PASS = "pass"
    NEUTRAL = "neutral"
    SURFACE = "surface"


class SafetyGate:
    """An :class:`~rovapp.vehicle.output.OutputWriter` that passes, neutralises or surfaces.

    Args:
        inner: the real writer (RC override, MAVSDK manual control, motor test).
        surface_heave: climb command of :attr:`GateMode.SURFACE`, 0..1 of full stick.
    """

    def __init__(self, inner: OutputWriter, surface_heave: float = 0.5) -> None:
        self.inner = inner
        self.surface_heave = surface_heave
        self.mode = GateMode.PASS
        self.overridden = 0  # commands replaced by neutral or surface

    async def write(self, cmd: FusedCommand) -> None:
        """Send ``cmd``, or the failsafe's replacement for it."""
        if self.mode is GateMode.PASS:
            await self.inner.write(cmd)
            return
        self.overridden += 1
        if self.mode is GateMode.NEUTRAL:
            await self.inner.neutral()
        else:  # heave is positive down (body FRD): a climb is negative
            await self.inner.write(FusedCommand(cmd.stamp, heave=-self.surface_heave))

    async def neutral(self) -> None:
        """Neutral always passes: it is the safe state."""
        await self.inner.neutral()

    async def release(self) -> None:
        """A release always passes: rovapp hands the channels back (the pilot takes over)."""
        await self.inner.release()
