"""The simulator's loop: physics at its native rate, autopilot and Ping devices, endpoints.

One :class:`SimRunner` serves one simulated vehicle. On a :class:`rovapp.clock.WallClock` it
keeps real time (``rovapp sim``); on a :class:`rovapp.clock.VirtualClock` it runs in lockstep
with the app, as fast as the CPU allows and deterministic for a seed. Every frame steps the
physics up to the clock, ticks the autopilot and the devices, and flushes their output to all
attached transports (UDP/TCP servers and :class:`MemoryDatagramPair` pipes).
"""

from __future__ import annotations

import asyncio
import math
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final, Literal

from rovapp.clock import Clock, Timer, VirtualClock
from rovapp.safety.signing import load_signing_key, signing_timestamp
from rovapp.sim.autopilot import ArduSubEmulator
from rovapp.sim.autopilot.signing import AutopilotSigning
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import EndpointsConfig
from rovapp.sim.engine import Simulation
from rovapp.sim.ping_devices import Ping1DDevice, Ping360Device
from rovapp.sim.state import Ping1DReading
from rovapp.sim.transports import (
    CoreEndpoint,
    MemoryDatagramEnd,
    MemoryDatagramPair,
    TcpCoreServer,
    UdpCoreServer,
    _TcpConnection,
)

__all__ = ["EndpointName", "FrameStats", "SimRunner"]

EndpointName = Literal["mavlink", "ping1d", "ping360", "ping1d_forward"]
#: Most physics steps one frame may take to catch up after a stall (real time only).
_MAX_CATCH_UP: Final = 50
_LATENESS_SAMPLES: Final = 200_000
_WAKE_EARLY: Final = 0.001


@dataclass(frozen=True, slots=True)
class FrameStats:
    """Loop health of a :class:`SimRunner`.

    Attributes:
        frames: frames run so far.
        physics_steps: physics steps taken so far.
        overruns: frames that gave up catching up on lost time (real time only).
        lateness: recent wake-up lateness of each frame against its schedule, s (negative:
            woke early; the frame then runs at its scheduled time).
        busy: recent wall-clock time each frame's work took, s.
    """

    frames: int
    physics_steps: int
    overruns: int
    lateness: tuple[float, ...]
    busy: tuple[float, ...]


class _StopRequestedError(Exception):
    """Raised inside the runner's task group to end it cleanly."""


class SimRunner:
    """Runs the simulated vehicle and serves its endpoints.

    Constructing it builds the simulation and the protocol cores but opens nothing; the
    autopilot's boot time is the clock's time at construction.

    Args:
        config: the physics and sensor configuration.
        clock: the clock to run on (wall clock for real time, virtual for lockstep).
        endpoints: ports and autopilot settings; defaults if omitted.
        serve: open the UDP/TCP servers in :meth:`run`; False for in-process use with
            :meth:`memory_link` only.
        rc_receiver: simulate an RC receiver feeding neutral sticks (no pilot-input failsafe).
        autopilot: ``"emulator"`` (rovapp's ArduSub emulator steps the physics and serves
            MAVLink) or ``"sitl"``: the real firmware is the autopilot, the JSON backend
            (:mod:`rovapp.sim.sitl`) steps the physics frame by frame and this runner only
            serves the Ping devices on the same world.
    """

    def __init__(
        self,
        config: SimConfig,
        clock: Clock,
        *,
        endpoints: EndpointsConfig | None = None,
        serve: bool = True,
        rc_receiver: bool = False,
        autopilot: Literal["emulator", "sitl"] = "emulator",
    ) -> None:
        self.config = config
        self.autopilot_kind = autopilot
        self.endpoints_config = ep = endpoints or EndpointsConfig()
        self._clock = clock
        self._serve = serve
        self.sim = Simulation(config)
        self._autopilot: ArduSubEmulator | None = None
        self.ping1d = Ping1DDevice(self.sim, seed=config.seed)
        self.ping360 = Ping360Device(self.sim, speed_of_sound=1500.0)
        self.endpoints: dict[str, CoreEndpoint] = {}
        if autopilot == "emulator":
            self._autopilot = ArduSubEmulator(
                self.sim,
                ep.autopilot,
                ground_pressure_pa=config.tank.atmospheric_pressure_pa,
                boot_time=clock.now(),
                rc_receiver=rc_receiver,
                signing=_signing(ep, clock.now()),
            )
            self.endpoints["mavlink"] = CoreEndpoint("mavlink", self._autopilot, clock)
        self.endpoints["ping1d"] = CoreEndpoint("ping1d", self.ping1d, clock)
        self.endpoints["ping360"] = CoreEndpoint("ping360", self.ping360, clock)
        #: The optional forward-looking Ping1D (``sim.sensors.ping1d_forward.enabled``).
        self.ping1d_forward: Ping1DDevice | None = None
        if self.sim.has_ping1d_forward:
            self.ping1d_forward = Ping1DDevice(_ForwardSource(self.sim), seed=config.seed + 1)
            self.endpoints["ping1d_forward"] = CoreEndpoint(
                "ping1d_forward", self.ping1d_forward, clock
            )
        steps = max(1, round(1.0 / ep.loop_rate_hz / self.sim.physics_dt))
        self.frame_dt = steps * self.sim.physics_dt
        self._udp: dict[str, UdpCoreServer] = {}
        self._tcp: TcpCoreServer | None = None
        self._pairs: list[MemoryDatagramPair] = []
        self._stop = asyncio.Event()
        self._frames = 0
        self._steps = 0
        self._overruns = 0
        self._lateness = _Ring(_LATENESS_SAMPLES)
        self._busy = _Ring(_LATENESS_SAMPLES)

    @property
    def autopilot(self) -> ArduSubEmulator:
        """The emulated autopilot.

        Raises:
            RuntimeError: the real firmware is the autopilot (``autopilot="sitl"``).
        """
        if self._autopilot is None:
            raise RuntimeError("no emulated autopilot: the real firmware is ([sim] autopilot)")
        return self._autopilot

    @autopilot.setter
    def autopilot(self, value: ArduSubEmulator) -> None:
        self._autopilot = value

    # -- wiring --------------------------------------------------------------------------

    def memory_link(self, name: EndpointName) -> MemoryDatagramEnd:
        """A new in-memory datagram link to endpoint ``name``; returns the app's end.

        The app end's ``send`` feeds the core synchronously and replies queue on its ``recv``,
        so in-process lockstep needs no sockets and no extra tasks.
        """
        pair = MemoryDatagramPair()
        endpoint = self.endpoints[name]
        pair.sim.set_handler(lambda data: endpoint.receive(data, pair))
        endpoint.attach(_SendTo(pair.sim))
        self._pairs.append(pair)
        return pair.app

    @property
    def addresses(self) -> dict[str, tuple[str, int]]:
        """Bound addresses of the open servers: ``mavlink``, ``mavlink_tcp``, ``ping1d``..."""
        out = {name: addr for name, srv in self._udp.items() if (addr := srv.address)}
        if self._tcp is not None and (addr := self._tcp.address):
            out["mavlink_tcp"] = addr
        return out

    def stats(self) -> FrameStats:
        """Frame counters and the recent wake-up lateness samples."""
        return FrameStats(
            self._frames, self._steps, self._overruns, self._lateness.values(), self._busy.values()
        )

    def stop(self) -> None:
        """Ask :meth:`run` to finish (safe to call from a signal handler)."""
        self._stop.set()

    # -- running -------------------------------------------------------------------------

    async def _open(self) -> None:
        ep = self.endpoints_config
        loop = asyncio.get_running_loop()
        ports = {
            "mavlink": ep.mavlink_udp_port,
            "ping1d": ep.ping1d_port,
            "ping360": ep.ping360_port,
            "ping1d_forward": ep.ping1d_forward_port,
        }
        targets = tuple(_host_port(t) for t in ep.mavlink_udp_out)
        for name, port in ports.items():
            if port is None or name not in self.endpoints:
                continue
            server = UdpCoreServer(
                self.endpoints[name],
                self._clock,
                peer_timeout=ep.peer_timeout,
                targets=targets if name == "mavlink" else (),
            )
            await loop.create_datagram_endpoint(
                _factory(server), local_addr=(ep.bind_address, port)
            )
            self._udp[name] = server
        if ep.mavlink_tcp_port is not None and "mavlink" in self.endpoints:
            self._tcp = TcpCoreServer(self.endpoints["mavlink"])
            await self._tcp.start(ep.bind_address, ep.mavlink_tcp_port)

    async def _close(self) -> None:
        for server in self._udp.values():
            server.close()
        self._udp.clear()
        if self._tcp is not None:
            await self._tcp.close()
            self._tcp = None

    def _frame(self, now: float, t0: float) -> None:
        if self._autopilot is None:  # the JSON backend steps the physics with the firmware
            self._tick_devices(now)
            return
        physics_dt = self.sim.physics_dt
        target = math.floor((now - t0) / physics_dt + 1e-6)
        n = target - self._steps
        if n > _MAX_CATCH_UP:
            self._overruns += 1
            self._steps += n - _MAX_CATCH_UP  # give up on lost time rather than spiral
            n = _MAX_CATCH_UP
        # Catching up after a stall (real time on a busy host), the autopilot still ticks
        # once per frame's worth of physics, as ArduSub's own loop does on its own board: one
        # tick over the whole gap would run its rate loop once on a stale state and turn the
        # vehicle slower than it can (a false "dead thruster" under load). In lockstep n is
        # one frame, and this is the single tick it always was.
        per_frame = max(1, round(self.frame_dt / physics_dt))
        while n > per_frame:
            self.sim.step(per_frame)
            self._steps += per_frame
            n -= per_frame
            self._autopilot.tick(t0 + self._steps * physics_dt)
        if n > 0:
            self.sim.step(n)
            self._steps += n
        self._autopilot.tick(now)
        self._tick_devices(now)

    def _tick_devices(self, now: float) -> None:
        self.ping1d.tick(now)
        self.ping360.tick(now)
        if self.ping1d_forward is not None:
            self.ping1d_forward.tick(now)
        for endpoint in self.endpoints.values():
            endpoint.flush()
        self._frames += 1

    async def _loop(self, ready: asyncio.Event | None) -> None:
        clock = self._clock
        t0 = clock.now()
        self._frame(t0, t0)
        if ready is not None:
            ready.set()
        if isinstance(clock, VirtualClock):
            await self._virtual_loop(clock, t0)
            return
        frame = 0
        # epoll rounds timeouts up to whole milliseconds, so wall-clock sleeps wake ~1 ms late;
        # asking ~1 ms early centres the wake-ups on the schedule (virtual time is exact)
        early = 0.0 if isinstance(clock, VirtualClock) else _WAKE_EARLY
        while True:
            frame += 1
            deadline = t0 + frame * self.frame_dt
            await clock.sleep_until(deadline - early)
            now = clock.now()
            self._lateness.append(now - deadline)
            began = time.perf_counter()
            self._frame(max(now, deadline), t0)
            self._busy.append(time.perf_counter() - began)

    async def _virtual_loop(self, clock: VirtualClock, t0: float) -> None:
        """The frames of :meth:`_loop` on a virtual clock, as a chain of clock callbacks.

        The same frames at the same instants and in the same place among the loop's callbacks
        (a timer fires where the sleeping task's wake-up would run; the next one is armed where
        the task would go back to sleep), without a task wake-up per frame: in lockstep this
        runs 100 times a simulated second. Returns only by cancellation; a frame's exception
        is raised here, as the task would raise it.
        """
        failed: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        frame_dt = self.frame_dt
        lateness, busy = self._lateness, self._busy
        frame = 1
        timer: Timer | None = None

        def on_frame() -> None:
            nonlocal frame, timer
            try:
                deadline = t0 + frame * frame_dt
                now = clock.now()
                lateness.append(now - deadline)
                began = time.perf_counter()
                self._frame(max(now, deadline), t0)
                busy.append(time.perf_counter() - began)
                frame += 1
                timer = clock.call_at(t0 + frame * frame_dt, on_frame)
            except Exception as exc:  # handed to the awaiting task below
                if not failed.done():
                    failed.set_exception(exc)

        timer = clock.call_at(t0 + frame * frame_dt, on_frame)
        try:
            await failed
        finally:
            timer.cancel()  # the pending frame: nothing runs after the loop ends

    async def _wait_stop(self) -> None:
        await self._stop.wait()
        raise _StopRequestedError

    async def run(self, ready: asyncio.Event | None = None) -> None:
        """Serve until :meth:`stop`; ``ready`` is set once the servers listen and frame 0 ran.

        Raises:
            OSError: a server port cannot be bound.
        """
        try:
            if self._serve:
                await self._open()
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._loop(ready), name="sim.loop")
                tg.create_task(self._wait_stop(), name="sim.stop")
        except* _StopRequestedError:
            pass
        finally:
            await self._close()
            for pair in self._pairs:
                pair.app.close()


class _ForwardSource:
    # the Ping1D core asks its source for ``ping1d()``; this one answers with the forward beam
    __slots__ = ("_sim",)

    def __init__(self, sim: Simulation) -> None:
        self._sim = sim

    def ping1d(self) -> Ping1DReading:
        return self._sim.ping1d_forward()


class _SendTo:
    # sink adapter: what the core emits leaves through the sim end of a memory pair
    __slots__ = ("_end",)

    def __init__(self, end: MemoryDatagramEnd) -> None:
        self._end = end

    def deliver(self, data: bytes) -> None:
        # try/except, not contextlib.suppress: this runs for every datagram the sim sends
        try:  # noqa: SIM105
            self._end.send_nowait(data)
        except ConnectionError:
            pass  # the app closed its end: datagrams are lost, as on a closed socket


def _signing(ep: EndpointsConfig, boot_time: float) -> AutopilotSigning | None:
    """The emulated autopilot's signing from ``[sim.endpoints] signing_key_file`` (or none).

    Raises:
        SigningKeyError: the key file is missing, not owner-only or malformed.
    """
    if not ep.signing_key_file:
        return None
    key = load_signing_key(ep.signing_key_file)  # the same owner-only rule as rovapp run
    trusted = _is_tcp if ep.signing_unsigned_tcp else None
    # Wall-clock start, like a vehicle whose clock is set: the app's session starts from the
    # wall clock too, and a new stream may begin at most one minute behind the other side.
    return AutopilotSigning(
        key, timestamp=signing_timestamp(), boot_time=boot_time, trusted_links=trusted
    )


def _is_tcp(link: object) -> bool:
    return isinstance(link, _TcpConnection)


class _Ring:
    """The latest ``size`` floats, in chronological order, in memory allocated once.

    A ``deque(maxlen=...)`` of floats holds a 24-byte object per sample: at 100 frames/s two of
    them grew the process by ~12 MiB over the first 33 minutes of every run (the soak's
    "growth after warm-up"); here a sample is 8 bytes of an array allocated up front.
    """

    __slots__ = ("_data", "_n")

    def __init__(self, size: int) -> None:
        self._data = array("d", bytes(8 * size))
        self._n = 0

    def append(self, value: float) -> None:
        self._data[self._n % len(self._data)] = value
        self._n += 1

    def values(self) -> tuple[float, ...]:
        size = len(self._data)
        if self._n <= size:
            return tuple(self._data[: self._n])
        split = self._n % size
        return tuple(self._data[split:]) + tuple(self._data[:split])


def _factory(server: UdpCoreServer) -> Callable[[], UdpCoreServer]:
    return lambda: server


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)
