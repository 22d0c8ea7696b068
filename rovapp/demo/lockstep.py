"""The paper's experiment in one process: simulator and app on one virtual clock.

Everything the service runs is here unchanged — the sensor drivers speak the Ping protocol, the
vehicle link speaks MAVLink to the emulated ArduSub, the output stage sends RC override — only
the bytes travel through in-memory datagram pairs instead of sockets, and time is a
:class:`~rovapp.clock.VirtualClock` that this module advances as fast as the CPU allows.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
import random
import selectors
import time
import weakref
from collections.abc import Awaitable, Callable, Coroutine, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, TypeVar

from rovapp.app import App
from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.compose import build_parts
from rovapp.config import LoadedConfig
from rovapp.demo.metrics import summarise
from rovapp.demo.trace import Trace, TraceSampler
from rovapp.errors import UsageError
from rovapp.sensors.base import JITTER_SEED_SERVICE
from rovapp.sensors.links import LINK_OPENER_SERVICE, datagram_opener
from rovapp.sim.config import SimConfig, StartPose
from rovapp.sim.runner import SimRunner
from rovapp.sim.sitl.instances import SitlError

if TYPE_CHECKING:
    from _typeshed import FileDescriptorLike

    from rovapp.ops.recorder import Recorder
    from rovapp.sim.sitl.session import SitlSession

__all__ = [
    "DemoResult",
    "LockstepSelector",
    "new_lockstep_loop",
    "random_start",
    "run_in_lockstep_loop",
    "run_lockstep",
]

_T = TypeVar("_T")
#: Event-loop passes between two real polls of the file descriptors while the loop is busy.
_POLL_EVERY = 64
#: Simulated time the firmware runs before the app starts (it boots and opens its ports).
_SITL_BOOT_S = 1.0
#: Virtual time the app gets to stop after the firmware failed (its stop sequence times out).
_SITL_WIND_DOWN_S = 10.0


class LockstepSelector(selectors.BaseSelector):
    """The selector of the lockstep event loop: virtual time moves when the loop is idle.

    A lockstep run makes ~330 event-loop passes per simulated second and none of them needs the
    ``epoll_wait`` the standard selector makes: the bytes travel through in-memory pipes, and a
    callback a thread hands over (``call_soon_threadsafe``: :func:`asyncio.to_thread` for model
    loading, the MCAP recorder) is put on the loop's ready queue directly. So:

    * while callbacks are ready (``select(0)``) or time is advancing, the descriptors are
      polled only every ``poll_every`` passes (the self-pipe a thread writes to is drained, a
      real socket would still be served, just a few passes later);
    * when nothing is ready and :meth:`advance_to` is pending, time moves instead of blocking:
      :meth:`VirtualClock.wake_next` wakes the next instant's sleepers, whose callbacks run in
      this very pass, or the wait ends at its target. This is exactly what the clock's
      :meth:`~rovapp.clock.VirtualClock.advance_to` does (wake once the loop has nothing ready),
      without the advancing task's own pass per loop iteration, so a seeded run is the same;
    * when nothing is ready and nothing advances (start-up, a thread at work), it blocks in the
      real ``select`` like the standard loop.

    Args:
        poll_every: passes between two real polls while the loop is busy or advancing (>= 1).
    """

    def __init__(self, poll_every: int = _POLL_EVERY) -> None:
        if poll_every < 1:
            msg = f"poll_every must be >= 1, got {poll_every}"
            raise ValueError(msg)
        self._inner = selectors.DefaultSelector()
        self._poll_every = poll_every
        self._passes = 0
        self._clock: VirtualClock | None = None
        self._target = 0.0
        self._waiter: asyncio.Future[None] | None = None
        #: Real ``select`` calls made (a blocking wait or a poll).
        self.polls = 0

    def register(
        self, fileobj: FileDescriptorLike, events: int, data: Any = None
    ) -> selectors.SelectorKey:
        """Register ``fileobj`` with the real selector."""
        return self._inner.register(fileobj, events, data)

    def unregister(self, fileobj: FileDescriptorLike) -> selectors.SelectorKey:
        """Unregister ``fileobj`` from the real selector."""
        return self._inner.unregister(fileobj)

    def modify(
        self, fileobj: FileDescriptorLike, events: int, data: Any = None
    ) -> selectors.SelectorKey:
        """Change what ``fileobj`` is watched for."""
        return self._inner.modify(fileobj, events, data)

    def get_map(self) -> Mapping[FileDescriptorLike, selectors.SelectorKey]:
        """The real selector's file object map."""
        return self._inner.get_map()

    def close(self) -> None:
        """Close the real selector."""
        self._inner.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        """Called by the loop once per pass (``timeout`` 0: callbacks are ready); see above."""
        idle = timeout is None or timeout > 0.0
        waiter = self._waiter
        if waiter is not None and waiter.done():  # finished, or its task was cancelled
            waiter = self._waiter = None
        if idle and waiter is None:
            self._passes = 0
            return self._poll(timeout)  # nothing to run and nothing to advance: block
        self._passes += 1
        if self._passes >= self._poll_every:
            self._passes = 0
            events = self._poll(0.0)
            if events:
                return events  # handled first; the loop comes back here when idle again
        if idle and waiter is not None:
            assert self._clock is not None
            if not self._clock.wake_next(self._target):
                self._waiter = None
                waiter.set_result(None)
        return []

    def _poll(self, timeout: float | None) -> list[tuple[selectors.SelectorKey, int]]:
        self.polls += 1
        return self._inner.select(timeout)

    async def advance_to(self, clock: VirtualClock, target: float) -> None:
        """Move ``clock`` to ``target`` as :meth:`VirtualClock.advance_to` does.

        Only one advance may be pending at a time (the lockstep driver's).
        """
        if self._waiter is not None and not self._waiter.done():
            raise RuntimeError("another advance is already pending on this loop")
        waiter: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._clock, self._target, self._waiter = clock, target, waiter
        await waiter


_SELECTORS: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, LockstepSelector] = (
    weakref.WeakKeyDictionary()
)


def new_lockstep_loop() -> asyncio.AbstractEventLoop:
    """A new event loop on a :class:`LockstepSelector`; :func:`run_lockstep` uses it when run on it.

    For lockstep runs only: ``rovapp run`` and ``rovapp sim`` stay on the standard loop.
    """
    selector = LockstepSelector()
    loop = asyncio.SelectorEventLoop(selector)
    _SELECTORS[loop] = selector
    return loop


def run_in_lockstep_loop(main: Coroutine[Any, Any, _T]) -> _T:
    """:func:`asyncio.run` on a new lockstep loop (:func:`new_lockstep_loop`)."""
    with asyncio.Runner(loop_factory=new_lockstep_loop) as runner:
        return runner.run(main)


@dataclass
class DemoResult:
    """One lockstep run: its summary, trace, and what the simulator's autopilot saw."""

    summary: dict[str, Any]
    trace: Trace
    exit_status: int
    exit_reason: str
    runner: SimRunner
    app: App
    #: (time, exit status, reason) of every app that exited before a restart (``restart_s``).
    exits: list[tuple[float, int, str]] = dataclasses.field(default_factory=list)


def random_start(seed: int, length_x: float, width_y: float, margin_m: float = 0.6) -> StartPose:
    """A seeded random start pose inside the tank, ``margin_m`` from every wall."""
    rng = random.Random(seed)
    return StartPose(
        x_m=rng.uniform(margin_m, length_x - margin_m),
        y_m=rng.uniform(margin_m, width_y - margin_m),
        depth_m=rng.uniform(0.3, 1.5),
        yaw_deg=rng.uniform(-180.0, 180.0),
    )


async def _wind_down(
    app_task: asyncio.Task[int],
    stop: asyncio.Event,
    clock: VirtualClock,
    advance_to: Callable[[float], Awaitable[None]],
) -> None:
    """Stop the app and move the clock without the firmware until it ended (bounded)."""
    stop.set()
    for _ in range(2):  # a stop, then a cancellation: each within the bound of virtual time
        limit = clock.now() + _SITL_WIND_DOWN_S
        while not app_task.done() and clock.now() < limit:
            await advance_to(clock.now() + 0.1)
        if app_task.done():
            return
        app_task.cancel()


async def _run_sitl(loaded: LoadedConfig, **kwargs: Any) -> DemoResult:
    """:func:`_run` with the real firmware: its session, and the app's link pointed at it."""
    from rovapp.sim.sitl.session import SitlSession  # noqa: PLC0415 - only with [sim] sitl

    async with SitlSession(loaded.root.sim.sitl, file=loaded.path) as sitl:
        vehicle = loaded.root.vehicle.model_copy(update={"connection": sitl.connection})
        root = loaded.root.model_copy(update={"vehicle": vehicle})
        return await _run(dataclasses.replace(loaded, root=root), sitl=sitl, **kwargs)


def _uri(kind: str, host: str, port: int | None) -> str:
    return f"{kind}:{host}:{port}"


def _recorder(loaded: LoadedConfig, bus: Bus, clock: VirtualClock) -> Recorder | None:
    """The ``[ops.recording]`` recorder when enabled, as ``rovapp run`` would record (or None)."""
    config = loaded.root.ops.recording
    if not config.enabled:
        return None
    from rovapp.mission import MISSION_STATUS, VEHICLE_REQUEST  # noqa: PLC0415
    from rovapp.ops.recorder import Recorder, recording_directory  # noqa: PLC0415 - mcap if used

    directory = recording_directory(config.directory)
    return Recorder(bus, clock, config, directory, extra_topics=(MISSION_STATUS, VEHICLE_REQUEST))


async def run_lockstep(
    loaded: LoadedConfig,
    *,
    max_sim_s: float = 3600.0,
    step_s: float = 1.0,
    on_step: Callable[[float, SimRunner, App], None] | None = None,
    stop: asyncio.Event | None = None,
    keep_trace: bool = True,
    start: Literal["operator", "immediate"] | None = "immediate",
    services: Mapping[str, object] | None = None,
    restart_s: float | None = None,
) -> DemoResult:
    """Run the mission of ``loaded`` against the simulator of ``loaded.root.sim`` in lockstep.

    Args:
        loaded: the full configuration (its ``[sim]`` section is the simulated world).
        max_sim_s: stop (as on SIGTERM) once this much simulated time has passed.
        step_s: how much virtual time each advance covers (every deadline inside it is still
            honoured in order; this only sets how often ``on_step`` runs).
        on_step: called after each advance — tests inject faults or stop requests here (an
            operator script runs as its own task beside the run, on ``app.clock``: commands
            wait for ACKs and HEARTBEATs, which need time to move).
        stop: set it to stop the app as SIGTERM would (the default: a private event).
        keep_trace: run the :class:`TraceSampler`. False for soaks: the trace grows with the
            run and would hide the app's own memory use; the result's trace is then empty, and
            so are the summary's figures computed from it (circuits, corners, RMSEs, accuracy).
        start: ``[app] start`` for this run: ``"immediate"`` (default: the mission starts as
            soon as the app is ready, as the demo always does), ``"operator"`` (idle until a
            START, e.g. from ``on_step``), ``None``: as the config says.
        services: extra shared objects for :func:`~rovapp.compose.build_parts`.
        restart_s: when the app exits with a failure, start a fresh one (new bus, parts and
            vehicle link, the same simulated vehicle) this many seconds later, as systemd's
            ``Restart=on-failure`` with ``RestartSec`` does; the result's ``app`` is the last,
            ``exits`` lists the earlier exits. ``None``: no restart.

    With ``[ops.recording] enabled``, the bus is recorded to MCAP as under ``rovapp run``,
    including the simulator's ground truth (``Topics.GROUND_TRUTH``) the vehicle link receives.
    """
    if start is not None and loaded.root.app.start != start:
        app_cfg = loaded.root.app.model_copy(update={"start": start})
        loaded = dataclasses.replace(loaded, root=loaded.root.model_copy(update={"app": app_cfg}))
    options: dict[str, Any] = {
        "max_sim_s": max_sim_s,
        "step_s": step_s,
        "on_step": on_step,
        "stop": stop,
        "keep_trace": keep_trace,
        "services": services,
        "restart_s": restart_s,
    }
    if loaded.root.sim.autopilot == "sitl":
        try:
            return await _run_sitl(loaded, **options)
        except* SitlError as group:  # one clear error, not a group of one
            raise group.exceptions[0] from None
    return await _run(loaded, **options)


async def _run(
    loaded: LoadedConfig,
    *,
    max_sim_s: float,
    step_s: float,
    on_step: Callable[[float, SimRunner, App], None] | None,
    stop: asyncio.Event | None,
    keep_trace: bool,
    services: Mapping[str, object] | None,
    restart_s: float | None,
    sitl: SitlSession | None = None,
) -> DemoResult:
    """:func:`run_lockstep` with the emulator, or with the firmware of ``sitl``."""
    root = loaded.root
    if sitl is None and root.vehicle.backend == "mavsdk":
        # MAVSDK moves its messages on its own threads, on the wall clock: only a firmware that
        # waits for the physics' answers (SITL's lockstep) keeps the two clocks together.
        raise UsageError(
            "[vehicle] backend = 'mavsdk' needs a real autopilot at the other end: the"
            " emulator runs in lockstep in memory. Use --autopilot sitl, or rovapp sim with"
            " rovapp run"
        )
    clock = VirtualClock()
    sim_config: SimConfig = root.sim
    if sitl is not None:  # the physics steps with the firmware's frames
        from rovapp.sim.sitl.config import firmware_physics  # noqa: PLC0415

        sim_config = firmware_physics(root.sim, sitl.config)
    runner = SimRunner(
        sim_config,
        clock,
        endpoints=root.sim.endpoints,
        serve=False,
        autopilot="emulator" if sitl is None else "sitl",
    )
    ep = root.sim.endpoints
    # The drivers keep their configured URIs (the simulator's endpoints); only the opener maps
    # them to in-memory pairs, so the config under test is the one a user runs.
    ends: dict[str, Callable[[], Any]] = {
        _uri("udp", ep.bind_address, ep.ping1d_port): lambda: runner.memory_link("ping1d"),
        _uri("udp", ep.bind_address, ep.ping360_port): lambda: runner.memory_link("ping360"),
    }
    if runner.ping1d_forward is not None and ep.ping1d_forward_port is not None:
        forward = _uri("udp", ep.bind_address, ep.ping1d_forward_port)
        ends[forward] = lambda: runner.memory_link("ping1d_forward")
    shared: dict[str, object] = {
        JITTER_SEED_SERVICE: root.sim.seed,
        **(services or {}),
        LINK_OPENER_SERVICE: datagram_opener(ends),
    }
    if sitl is None:
        shared["vehicle.transport"] = runner.memory_link("mavlink")
    selector = _SELECTORS.get(asyncio.get_running_loop())
    advance_to: Callable[[float], Awaitable[None]]
    if selector is not None:
        # the loop itself moves time when idle; the same instants, events and order
        lockstep = selector

        async def advance_to(target: float) -> None:
            await lockstep.advance_to(clock, target)

    else:
        advance_to = clock.advance_to
    if sitl is None:

        async def advance(delta: float) -> None:
            await advance_to(clock.now() + delta)

    else:
        from rovapp.sim.sitl.backend import LockstepDriver  # noqa: PLC0415
        from rovapp.sim.sitl.physics import JsonPhysics  # noqa: PLC0415

        driver = LockstepDriver(
            sitl.link,
            JsonPhysics(runner.sim),
            clock,
            advance_to,
            boot_timeout_s=sitl.config.boot_timeout_s,
            stall_timeout_s=sitl.config.stall_timeout_s,
        )
        advance = driver.advance
        await advance(_SITL_BOOT_S)  # the firmware boots on the physics' time before the app
    bus = Bus(clock)
    recorder = _recorder(loaded, bus, clock)  # before the parts: it records from the first message
    parts = build_parts(loaded, bus, clock, shared)
    for service in parts.control:
        prepare = getattr(service, "prepare", None)
        if prepare is not None:
            await prepare()  # model loading off the virtual clock: a deterministic start
    app = App(loaded, parts, bus, clock)
    sampler = (
        TraceSampler(runner.sim, bus, clock, min_activation=root.arbiter.min_activation)
        if keep_trace
        else None
    )
    stop = stop if stop is not None else asyncio.Event()
    wall0 = time.perf_counter()
    status = 1
    exits: list[tuple[float, int, str]] = []
    async with asyncio.TaskGroup() as tg:
        sim_ready = asyncio.Event()
        sim_task = tg.create_task(runner.run(sim_ready), name="demo.sim")
        watcher = None
        if sitl is not None:
            from rovapp.sim.sitl.backend import watch_firmware  # noqa: PLC0415

            watcher = tg.create_task(watch_firmware(sitl.firmware, sitl.link), name="demo.sitl")
        recorder_task = None
        if recorder is not None:
            recorder_ready = asyncio.Event()
            recorder_task = tg.create_task(recorder.run(recorder_ready), name="demo.recorder")
            await recorder_ready.wait()  # a directory made on a thread: no virtual time passes
        sampler_task = (
            tg.create_task(sampler.run(asyncio.Event()), name="demo.trace")
            if sampler is not None
            else None
        )
        await clock.settle()
        app_task = tg.create_task(app.run(stop), name="demo.app")
        try:
            while True:
                while not app_task.done():
                    if clock.now() >= max_sim_s and not stop.is_set():
                        stop.set()
                    await advance(step_s)
                    if on_step is not None:
                        on_step(clock.now(), runner, app)
                status = app_task.result()
                if restart_s is None or status == 0 or stop.is_set() or clock.now() >= max_sim_s:
                    break
                # systemd's Restart=on-failure: after RestartSec a fresh process on the same vehicle
                restart_at = clock.now() + restart_s
                while clock.now() < restart_at:
                    await advance(min(step_s, restart_at - clock.now()))
                    if on_step is not None:
                        on_step(clock.now(), runner, app)
                exits.append((clock.now(), status, app.exit_reason))
                if sitl is None:
                    shared["vehicle.transport"] = runner.memory_link("mavlink")
                bus = Bus(clock)
                parts = build_parts(loaded, bus, clock, shared)
                for service in parts.control:
                    prepare = getattr(service, "prepare", None)
                    if prepare is not None:
                        await prepare()
                app = App(loaded, parts, bus, clock)
                app_task = tg.create_task(app.run(stop), name="demo.app")
            # Keep the world running a little after the app ended: the simulator sees the last
            # neutral frames and the disarm (and its own failsafes act), observed by ``on_step``.
            tail_end = clock.now() + 1.0
            while clock.now() < tail_end:
                await advance(min(step_s, tail_end - clock.now()))
                if on_step is not None:
                    on_step(clock.now(), runner, app)
            if sampler_task is not None:
                sampler_task.cancel()
            if recorder_task is not None:
                recorder_task.cancel()  # finishes the segment on the way out (Recorder.run)
            runner.stop()
            await advance(runner.frame_dt)
            await sim_task
            if watcher is not None:
                watcher.cancel()  # the firmware is ended on purpose next
        except SitlError:
            # The firmware answers no more: end the app on virtual time alone (its stop
            # sequence then times out instead of waiting for ACKs that never come).
            await _wind_down(app_task, stop, clock, advance_to)
            for task in (sampler_task, recorder_task, watcher):
                if task is not None:
                    task.cancel()
            runner.stop()
            await advance_to(clock.now() + runner.frame_dt)
            raise
    wall_s = time.perf_counter() - wall0
    trace = sampler.trace if sampler is not None else Trace()
    summary = summarise(
        trace,
        circuits_planned=root.mission.circuits_per_depth * len(root.mission.depths_m),
        collisions=runner.sim.state.collisions,
        sim_time_s=clock.now(),
        wall_time_s=wall_s,
    )
    summary["exit_reason"] = app.exit_reason
    summary["start_pose"] = root.sim.start.model_dump()
    summary["direction"] = root.mission.direction
    summary["sim_seed"] = root.sim.seed
    summary["real_time_factor"] = round(clock.now() / wall_s, 1) if wall_s > 0 else math.inf
    return DemoResult(summary, trace, status, app.exit_reason, runner, app, exits)
