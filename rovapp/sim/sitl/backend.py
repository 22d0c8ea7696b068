"""The JSON backend's socket and the two ways to run it: in lockstep, or in real time.

:class:`ServoLink` is the UDP socket (``127.0.0.1:9002 + 10·N``) the firmware sends its servo
frames to. The firmware blocks on every frame until its answer comes, so the physics sets the
pace of the firmware's clock:

* :class:`LockstepDriver` (``rovapp demo --autopilot sitl``) also moves the app's
  :class:`~rovapp.clock.VirtualClock` by each frame's step before it answers, so the app, the
  Ping devices and the firmware share one simulated time, as fast as both processes allow;
* :class:`RealtimeDriver` (``rovapp sim --autopilot sitl``) answers each frame at once; the
  firmware paces itself to real time (``--speedup 1``) and the devices tick on the wall clock.

A malformed frame, the firmware's exit or a stall (no frame for ``stall_timeout_s``) ends the
run with one :class:`~rovapp.sim.sitl.instances.SitlError` that says which.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Awaitable, Callable
from typing import Any, Final, cast

import structlog

from rovapp.clock import VirtualClock
from rovapp.sim.sitl.firmware import Firmware, FirmwareExitedError
from rovapp.sim.sitl.instances import SitlError
from rovapp.sim.sitl.physics import JsonPhysics
from rovapp.sim.sitl.protocol import ServoFrame, ServoFrameError, parse_servo_frame

__all__ = [
    "LockstepDriver",
    "RealtimeDriver",
    "ServoLink",
    "SitlProtocolError",
    "SitlStalledError",
    "open_servo_link",
    "watch_firmware",
]

_log = structlog.get_logger("rovapp.sim.sitl")
#: Repeated frames in a row (the firmware re-sends after ~1 s without an answer) that mean our
#: answers do not reach it.
_MAX_REPEATS: Final = 5
Address = tuple[str, int]


class SitlProtocolError(SitlError):
    """The firmware sent something that is not a servo frame."""


class SitlStalledError(SitlError):
    """No servo frame arrived within the bound."""


class ServoLink(asyncio.DatagramProtocol):
    """The UDP endpoint of the JSON backend: servo frames in, state lines out.

    Frames queue in arrival order; :meth:`next_frame` takes them. The first datagram that is
    not a servo frame, or :meth:`fail`, makes every later :meth:`next_frame` raise.
    """

    def __init__(self) -> None:
        self._transport: asyncio.DatagramTransport | None = None
        self._frames: deque[tuple[ServoFrame, Address]] = deque()
        self._waiter: asyncio.Future[None] | None = None
        self._error: SitlError | None = None
        #: Replies sent.
        self.sent = 0

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        """Keep the socket (asyncio calls this once bound)."""
        # a DatagramTransport in behaviour (3.11's selector transport does not subclass it)
        self._transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Any) -> None:
        """Decode one datagram; a malformed one ends the run (see :class:`SitlProtocolError`)."""
        try:
            frame = parse_servo_frame(data)
        except ServoFrameError as exc:
            self.fail(SitlProtocolError(f"the firmware sent a malformed servo frame: {exc}"))
            return
        self._frames.append((frame, (addr[0], addr[1])))
        self._wake()

    def error_received(self, exc: Exception) -> None:
        """An ICMP error for a reply (the firmware's socket went away): its exit is reported."""
        _log.debug("sitl_reply_error", error=str(exc))

    def fail(self, error: SitlError) -> None:
        """End the link with ``error`` (the first one wins)."""
        if self._error is None:
            self._error = error
        self._wake()

    def _wake(self) -> None:
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    async def next_frame(self, timeout_s: float, what: str) -> tuple[ServoFrame, Address]:
        """The next frame, waiting up to ``timeout_s`` s of wall-clock time.

        Raises:
            SitlError: the link failed, or :class:`SitlStalledError` (``what`` says which wait).
        """
        while not self._frames:
            if self._error is not None:
                raise self._error
            loop = asyncio.get_running_loop()
            self._waiter = loop.create_future()
            try:
                async with asyncio.timeout(timeout_s):
                    await self._waiter
            except TimeoutError:
                raise SitlStalledError(
                    f"no servo frame from the firmware for {timeout_s:g} s ({what})"
                ) from None
            finally:
                self._waiter = None
        if self._error is not None:
            raise self._error
        return self._frames.popleft()

    def send(self, data: bytes, addr: Address) -> None:
        """Send one state line to the firmware at ``addr``."""
        if self._transport is not None:
            self._transport.sendto(data, addr)
            self.sent += 1

    def close(self) -> None:
        """Close the socket."""
        if self._transport is not None:
            self._transport.close()


async def open_servo_link(port: int) -> ServoLink:
    """Bind the backend's UDP socket on ``127.0.0.1:port``.

    Raises:
        SitlError: the port is taken (another backend or firmware instance).
    """
    loop = asyncio.get_running_loop()
    link = ServoLink()
    try:
        await loop.create_datagram_endpoint(lambda: link, local_addr=("127.0.0.1", port))
    except OSError as exc:
        raise SitlError(f"cannot bind the JSON physics port 127.0.0.1:{port}: {exc}") from exc
    return link


async def watch_firmware(firmware: Firmware, link: ServoLink) -> None:
    """Fail ``link`` when the firmware exits unless it is being stopped."""
    code = await firmware.wait()
    if not firmware.stopping:
        tail = firmware.log_tail()
        link.fail(
            FirmwareExitedError(
                f"the ArduSub firmware exited (status {code})" + (f":\n{tail}" if tail else "")
            )
        )


class _Driver:
    """What both drivers share: the socket, the physics core, and the two wall-clock bounds."""

    def __init__(
        self, link: ServoLink, physics: JsonPhysics, boot_timeout_s: float, stall_timeout_s: float
    ) -> None:
        self.link = link
        self.physics = physics
        self._boot_timeout_s = boot_timeout_s
        self._stall_timeout_s = stall_timeout_s
        self._started = False

    async def _next_frame(self) -> tuple[ServoFrame, Address]:
        """The next frame: the boot bound for the first, the stall bound after it."""
        if self._started:
            return await self.link.next_frame(self._stall_timeout_s, "stalled")
        frame = await self.link.next_frame(self._boot_timeout_s, "at boot")
        self._started = True
        return frame


class LockstepDriver(_Driver):
    """Moves a :class:`VirtualClock` frame by frame with the firmware (see module docstring).

    Args:
        link: the backend's socket.
        physics: the protocol core that steps the vehicle.
        clock: the run's virtual clock.
        advance_to: moves ``clock`` to a time, running every callback due on the way (the
            lockstep loop's :meth:`~rovapp.demo.lockstep.LockstepSelector.advance_to`).
        boot_timeout_s: wall-clock bound on the first frame.
        stall_timeout_s: wall-clock bound on every later frame.
    """

    def __init__(
        self,
        link: ServoLink,
        physics: JsonPhysics,
        clock: VirtualClock,
        advance_to: Callable[[float], Awaitable[None]],
        *,
        boot_timeout_s: float,
        stall_timeout_s: float,
    ) -> None:
        super().__init__(link, physics, boot_timeout_s, stall_timeout_s)
        self.clock = clock
        self._advance_to = advance_to
        self._repeats = 0

    async def advance(self, delta: float) -> None:
        """Serve frames until the clock has moved ``delta`` s (at least one frame)."""
        target = self.clock.now() + delta
        while True:
            frame, addr = await self._next_frame()
            dt = self.physics.handle(frame)
            if dt > 0.0:
                self._repeats = 0
                await self._advance_to(self.clock.now() + dt)
            else:
                self._repeats += 1
                if self._repeats > _MAX_REPEATS:
                    raise SitlStalledError(
                        f"the firmware re-sent frame {frame.frame_count} {self._repeats} times: "
                        "the physics' answers do not reach it"
                    )
            self.link.send(self.physics.reply(), addr)
            if self.clock.now() >= target - 1e-9:
                return


class RealtimeDriver(_Driver):
    """Answers every frame at once; the firmware keeps real time itself (see module docstring).

    Args:
        link: the backend's socket.
        physics: the protocol core that steps the vehicle.
        boot_timeout_s: wall-clock bound on the first frame.
        stall_timeout_s: wall-clock bound on every later frame.
    """

    def __init__(
        self,
        link: ServoLink,
        physics: JsonPhysics,
        *,
        boot_timeout_s: float,
        stall_timeout_s: float,
    ) -> None:
        super().__init__(link, physics, boot_timeout_s, stall_timeout_s)

    async def run(self) -> None:
        """Serve frames until cancelled or the link fails (raises its error)."""
        while True:
            frame, addr = await self._next_frame()
            self.physics.handle(frame)
            self.link.send(self.physics.reply(), addr)
