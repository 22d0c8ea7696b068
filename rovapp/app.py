"""The composition root: run every component in one TaskGroup and shut it down in stages.

:func:`build_plugins` builds drivers and behaviours from config; :class:`App` runs them with the
vehicle link, output stage and control loop.

Start order: sensor drivers start at once; the vehicle stage starts in order — link (ready at
the first autopilot heartbeat), output stage (neutral flows from then on), then mode and arming;
the control loop starts only once all of them and every driver signalled readiness. Shutdown
order on SIGINT/SIGTERM, a crash, or the mission finishing: **output to neutral and disarm
first**, then the control loop, then drivers, then the vehicle link, then logs — each stage
bounded by its timeout from ``[app.shutdown]``, so a stuck component can delay the exit but
never the neutral command.

Constructors here and in every component do no I/O; everything happens in :meth:`App.run`.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from rovapp.bus import Bus
from rovapp.clock import Clock, WallClock
from rovapp.config import LoadedConfig, PluginInstance
from rovapp.errors import RovappError
from rovapp.logs import get_logger
from rovapp.messages import SensorHealth, Topics
from rovapp.ops.watchdog import NULL_HEARTBEAT, Heartbeat
from rovapp.plugins import Behaviour, PluginContext, SensorDriver

__all__ = [
    "App",
    "AppParts",
    "OutputStage",
    "Service",
    "StartupTimeoutError",
    "build_plugins",
    "first_error",
    "install_signal_handlers",
]


#: Start-up wakes this often while it waits (wall clock), to beat the watchdog.
_BEAT_S = 1.0
#: ``still_waiting`` is repeated at most this often after the first report.
_REPORT_EVERY_S = 60.0


class StartupTimeoutError(RovappError):
    """A component was not ready within ``[app] ready_timeout_s`` with ``not_ready = "exit"``.

    Exit status 1. With the default ``not_ready = "wait"`` start-up reports and keeps waiting.

    Attributes:
        not_ready: each component not ready, with what its driver last said of itself.
    """

    def __init__(self, message: str, not_ready: Sequence[str]) -> None:
        super().__init__(message)
        self.not_ready = list(not_ready)


def first_error(group: BaseExceptionGroup[Exception]) -> Exception:
    """The first leaf of a (possibly nested) exception group: the failure that ended a run.

    A service with its own TaskGroup (the supervisor's disarm, the link's readers) fails as a
    group inside the app's group; the cause an operator needs is the exception at its bottom.
    """
    first: BaseException = group
    while isinstance(first, BaseExceptionGroup):
        first = first.exceptions[0]
    assert isinstance(first, Exception)  # except* Exception groups hold only Exceptions
    return first


@runtime_checkable
class Service(Protocol):
    """A long-running component the app owns (vehicle link, control loop, recorder, …)."""

    name: str

    async def run(self, ready: asyncio.Event) -> None:
        """Run until cancelled; set ``ready`` once dependants may start."""
        ...


@runtime_checkable
class OutputStage(Service, Protocol):
    """The one component that commands thrusters; it owns the safe state."""

    async def safe_stop(self) -> None:
        """Latch neutral thrust, send it, then disarm. Must be safe to call at any time."""
        ...

    async def shutdown(self) -> None:
        """On the way out: :meth:`safe_stop` if it commands the vehicle, else send nothing."""
        ...


@dataclass
class AppParts:
    """Everything :class:`App` runs, already constructed (no I/O done yet).

    Attributes:
        sensors: sensor driver instances.
        behaviours: behaviour instances (stepped by the control loop, not run as tasks).
        vehicle: services started first and stopped last (the vehicle link).
        output: the output stage, if any (started with the vehicle services).
        control: services started once all sensors are ready (the control loop, mission).
        commands: the operator command service (the lifecycle controller), if any.
        heartbeat: the watchdog's heartbeat (``rovapp run``), beaten by start-up while it waits.
    """

    sensors: list[SensorDriver] = field(default_factory=list)
    behaviours: list[Behaviour] = field(default_factory=list)
    vehicle: list[Service] = field(default_factory=list)
    output: OutputStage | None = None
    control: list[Service] = field(default_factory=list)
    commands: Any = None
    #: What start-up beats while it waits (the control loop beats it once running).
    heartbeat: Heartbeat = NULL_HEARTBEAT


def build_plugins(
    instances: Sequence[PluginInstance],
    bus: Bus,
    clock: Clock,
    services: Mapping[str, object],
    kind: str,
) -> list[Any]:
    """Construct plugin objects from validated config (no I/O: constructors only)."""
    built = []
    for inst in instances:
        ctx = PluginContext(
            name=inst.name,
            bus=bus,
            clock=clock,
            log=get_logger(f"{kind}.{inst.name}", plugin=inst.info.name),
            services=services,
        )
        obj = inst.info.factory(inst.config, ctx)
        if getattr(obj, "name", None) is None:
            obj.name = inst.name
        built.append(obj)
    return built


class App:
    """Runs :class:`AppParts` under one TaskGroup with staged, bounded shutdown.

    Args:
        config: the validated configuration.
        parts: the constructed components.
        bus: the bus the parts share.
        clock: the clock every loop uses.
    """

    def __init__(
        self, config: LoadedConfig, parts: AppParts, bus: Bus, clock: Clock | None = None
    ) -> None:
        self.config = config
        self.parts = parts
        self.bus = bus
        self.clock: Clock = clock if clock is not None else WallClock()
        self.ready = asyncio.Event()
        self.log = get_logger("app")
        self.exit_reason = ""
        self._readiness: dict[str, asyncio.Event] = {}
        #: Set at the first ``still_waiting`` report (``[app] not_ready = "wait"``).
        self.waiting = asyncio.Event()
        #: What the last ``still_waiting`` report named (empty once ready).
        self.waiting_for: list[str] = []
        self._health: dict[str, SensorHealth] = {}
        self._services: dict[str, Any] = {}  # by task name
        # Subscribed here so the drivers' first records (published as they start) are kept.
        self._health_sub = bus.queue(Topics.HEALTH, "app.readiness", maxsize=256)

    async def _start(
        self,
        tg: asyncio.TaskGroup,
        services: Sequence[Any],
        stage: str,
        tasks: list[asyncio.Task[None]],
    ) -> list[asyncio.Event]:
        events = []
        for svc in services:
            ready = asyncio.Event()
            tasks.append(tg.create_task(svc.run(ready), name=f"{stage}.{svc.name}"))
            self._services[f"{stage}.{svc.name}"] = svc
            events.append(ready)
            self._readiness[str(svc.name)] = ready
        return events

    async def _wait_ready(self, events: Sequence[asyncio.Event], what: str) -> None:
        """Wait for ``events``; after ``ready_timeout_s`` report what is missing (see below).

        ``[app] not_ready = "exit"``: raise TimeoutError then. ``"wait"``: log
        ``still_waiting`` with each component and what its driver says, set :attr:`waiting`
        (the ops layer sends READY=1 with a STATUS= saying what is missing) and keep waiting,
        reporting again every ``max(ready_timeout_s, 60 s)``. Meanwhile the start-up beats the
        watchdog: nothing drives the vehicle yet, and the event loop is alive.

        Raises:
            TimeoutError: not ready in time with ``not_ready = "exit"``.
        """
        cfg = self.config.root.app
        loop = asyncio.get_running_loop()
        # Readiness is measured on the wall clock on purpose: it bounds how long a real device
        # may take to answer; under a virtual clock nothing would ever time out.
        started = loop.time()
        report_at = cfg.ready_timeout_s
        # Wake to beat only when a watchdog listens (rovapp run): in lockstep runs (demo,
        # sweeps) a wake-up at a wall-clock instant would reorder the instant's callbacks and
        # break the run's bit-for-bit determinism; one timer per report, as before, does not.
        beating = self.parts.heartbeat is not NULL_HEARTBEAT
        while pending := [e for e in events if not e.is_set()]:
            waits = [asyncio.ensure_future(e.wait()) for e in pending]
            left = report_at - (loop.time() - started)
            try:
                await asyncio.wait(waits, timeout=max(min(_BEAT_S, left) if beating else left, 0))
            finally:
                for fut in waits:
                    fut.cancel()
            self.parts.heartbeat.heartbeat()
            waited = loop.time() - started
            if waited < report_at or all(e.is_set() for e in events):
                continue
            if cfg.not_ready == "exit":
                raise TimeoutError
            self.waiting_for = self.not_ready()
            self.log.warning(
                "still_waiting", stage=what, waited_s=round(waited), not_ready=self.waiting_for
            )
            self.waiting.set()
            report_at = waited + max(cfg.ready_timeout_s, _REPORT_EVERY_S)
        self.waiting_for = []
        self.log.info("ready", stage=what, count=len(events))

    def starting(self) -> list[str]:
        """What start-up still waits for (empty once running): operator commands wait too."""
        if self.ready.is_set():
            return []
        return self.not_ready() or ["start-up"]

    def not_ready(self) -> list[str]:
        """Each started component not ready yet, with what its driver last said of itself.

        ``"ping1d: degraded, 0.0 Hz, 20 timeouts, 40 bad checksums, 3 rejected (...)"``, or
        ``"setup: not ready"`` for a component that publishes no health record.
        """
        while (record := self._health_sub.poll()) is not None:
            self._health[record.sensor] = record
        out = []
        for name, ready in self._readiness.items():
            if ready.is_set():
                continue
            h = self._health.get(name)
            if h is None:
                out.append(f"{name}: not ready, no health report")
                continue
            counts = [
                f"{n} {label}"
                for n, label in (
                    (h.timeouts, "timeouts"),
                    (h.bad_checksums, "bad checksums"),
                    (h.rejected, "rejected"),
                    (h.reconnects, "reconnects"),
                )
                if n
            ]
            text = f"{name}: {h.state.value}, {h.rate_hz:.1f} Hz" + "".join(
                f", {c}" for c in counts
            )
            out.append(text + (f" ({h.detail})" if h.detail else ""))
        return out

    async def run(self, stop: asyncio.Event) -> int:
        """Run until ``stop`` is set or a component fails; return the exit status.

        The run's last log line says how it ended, with the exit status systemd sees:
        ``stopped`` (0: a requested stop, or a service that finished, with its reason),
        ``failed`` (an expected failure: its cause and kind, no traceback) or ``crashed``
        (a bug: with the traceback).
        """
        shutdown = self.config.root.app.shutdown
        vehicle_tasks: list[asyncio.Task[None]] = []
        sensor_tasks: list[asyncio.Task[None]] = []
        control_tasks: list[asyncio.Task[None]] = []
        failed: BaseException | None = None
        try:
            async with asyncio.TaskGroup() as tg:
                watcher = tg.create_task(stop.wait(), name="app.stop-signal")
                # Model files first: a missing or bad one fails before a socket is opened or
                # anything armed, not once the vehicle is ready to go.
                await self._prepare()
                sready = await self._start(tg, self.parts.sensors, "sensor", sensor_tasks)
                try:
                    # The vehicle stage starts in order: the link (ready at the first autopilot
                    # heartbeat), then the output stage (sending neutral from then on), then
                    # the rest (mode and arming) — so nothing is armed before neutral flows.
                    front = [*self.parts.vehicle[:1]]
                    if self.parts.output is not None:
                        front.append(self.parts.output)
                    front += self.parts.vehicle[1:]
                    for svc in front:
                        ready = await self._start(tg, [svc], "vehicle", vehicle_tasks)
                        await self._race(self._wait_ready(ready, svc.name), watcher)
                        if stop.is_set():
                            break
                    await self._race(self._wait_ready(sready, "drivers"), watcher)
                    if not stop.is_set():
                        cready = await self._start(tg, self.parts.control, "control", control_tasks)
                        await self._race(self._wait_ready(cready, "control"), watcher)
                        self.ready.set()
                        self.log.info("running")
                        await self._race(
                            self._until_any_done([*vehicle_tasks, *sensor_tasks, *control_tasks]),
                            watcher,
                        )
                except TimeoutError:
                    waiting = self.not_ready()
                    timeout_s = self.config.root.app.ready_timeout_s
                    self.exit_reason = f"start-up timed out after {timeout_s:g} s; not ready: " + (
                        "; ".join(waiting) or "-"
                    )
                    failed = StartupTimeoutError(self.exit_reason, waiting)
                if stop.is_set() and not self.exit_reason:
                    self.exit_reason = "stop requested"
                await self._shutdown(shutdown, vehicle_tasks, sensor_tasks, control_tasks)
                watcher.cancel()
        except* Exception as group:
            failed = first_error(group)
            self.exit_reason = str(failed) if isinstance(failed, RovappError) else repr(failed)
            # The TaskGroup has cancelled everything; make sure the thrusters end neutral anyway.
            await self._safe_output(shutdown.output_s)
        return self._exit_line(failed)

    def _exit_line(self, failed: BaseException | None) -> int:
        """Log the run's last line and return its exit status."""
        if failed is None:
            self.log.info("stopped", reason=self.exit_reason or "-", exit_code=0)
            return 0
        if isinstance(failed, RovappError):
            # expected (link lost, signing mismatch, start-up timeout, ...): one line with its
            # cause and the exit status; tracebacks are for bugs
            fields: dict[str, Any] = {"kind": type(failed).__name__, "exit_code": failed.exit_code}
            if isinstance(failed, StartupTimeoutError):
                fields["not_ready"] = failed.not_ready
            self.log.error("failed", error=str(failed), **fields)
            return failed.exit_code
        self.log.error("crashed", error=repr(failed), exit_code=1, exc_info=failed)
        return 1

    async def _prepare(self) -> None:
        """Each control service's ``prepare()`` (model loading), if it has one."""
        for svc in self.parts.control:
            prepare = getattr(svc, "prepare", None)
            if callable(prepare):
                await prepare()

    async def _race(self, main: Any, stop_task: asyncio.Task[Any]) -> None:
        """Await ``main`` unless the stop signal comes first."""
        task: asyncio.Task[Any] = asyncio.ensure_future(main)
        try:
            await asyncio.wait({task, stop_task}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            if not task.done():
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
        if task.done() and not task.cancelled() and (exc := task.exception()) is not None:
            raise exc

    async def _until_any_done(self, tasks: Sequence[asyncio.Task[None]]) -> None:
        if not tasks:
            await asyncio.Event().wait()  # nothing to supervise: wait for the stop signal
        done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            if not task.cancelled() and task.exception() is None:
                # A service that returns on its own (e.g. the mission finished) ends the run;
                # one that says why (``exit_reason``: "mission complete", "failsafe leak:…")
                # names it in the last line.
                why = getattr(self._services.get(task.get_name()), "exit_reason", "")
                self.exit_reason = f"{task.get_name()} finished" + (f": {why}" if why else "")

    async def _safe_output(self, limit_s: float) -> None:
        if self.parts.output is None:
            return
        try:
            async with asyncio.timeout(limit_s):
                await self.parts.output.shutdown()
        except TimeoutError:
            self.log.error("shutdown_stage_timeout", stage="output", timeout_s=limit_s)

    async def _shutdown(
        self,
        cfg: Any,
        vehicle: list[asyncio.Task[None]],
        sensors: list[asyncio.Task[None]],
        control: list[asyncio.Task[None]],
    ) -> None:
        self.log.info("shutdown", reason=self.exit_reason)
        await self._safe_output(cfg.output_s)
        await _cancel_stage("control", control, cfg.behaviours_s, self.log)
        await _cancel_stage("sensors", sensors, cfg.drivers_s, self.log)
        await _cancel_stage("vehicle", vehicle, cfg.drivers_s, self.log)


async def _cancel_stage(
    stage: str, tasks: Sequence[asyncio.Task[None]], limit_s: float, log: Any
) -> None:
    for task in tasks:
        task.cancel()
    if not tasks:
        return
    _, pending = await asyncio.wait(tasks, timeout=limit_s)
    if pending:
        log.error("shutdown_stage_timeout", stage=stage, stuck=[t.get_name() for t in pending])


def install_signal_handlers(stop: asyncio.Event, signals: Sequence[int]) -> Callable[[], None]:
    """Set ``stop`` on each signal; returns a function that removes the handlers."""
    loop = asyncio.get_running_loop()
    for sig in signals:
        loop.add_signal_handler(sig, stop.set)

    def remove() -> None:
        for sig in signals:
            loop.remove_signal_handler(sig)

    return remove
