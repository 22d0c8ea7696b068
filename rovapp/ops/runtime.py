"""The service entrypoint's ops layer: systemd notify, watchdog, status, console, recording, live.

:func:`build_ops` constructs the ops services from ``[ops]`` (no I/O); :func:`run_with_ops` runs
them around :meth:`rovapp.app.App.run`:

* ops services (status socket, operator console, recorder, live view) start **before** the app
  and stop **after** it, the recorder last, bounded by ``[app.shutdown] logs_s`` — so the whole
  run, shutdown included, is recorded and ``rovapp status`` answers while the vehicle starts up;
* ``READY=1`` is sent once ``app.ready`` is set, i.e. every driver delivered data, the autopilot
  link is up and the control loop started; ``STOPPING=1`` as soon as a stop is requested or the
  app ends; ``STATUS=`` shows the lifecycle state and a one-line summary, on every lifecycle
  change and every ``status_period_s``;
* the :class:`~rovapp.ops.watchdog.WatchdogPinger` runs throughout but pings only on the control
  loop's heartbeats (hand ``ops.watchdog`` to the control loop as its ``heartbeat``).
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rovapp import __version__
from rovapp.app import App, Service, StartupTimeoutError
from rovapp.bus import Bus, Topic
from rovapp.clock import Clock, next_tick
from rovapp.lifecycle.states import CommandRelay
from rovapp.logs import get_logger
from rovapp.messages import Topics
from rovapp.ops.config import OpsConfig
from rovapp.ops.notify import Notifier
from rovapp.ops.status import StatusServer, default_socket_path, status_snapshot
from rovapp.ops.watchdog import WatchdogPinger
from rovapp.wakeup import Wakeup

__all__ = ["Ops", "build_ops", "run_with_ops", "summary_line"]


@dataclass
class Ops:
    """The constructed ops layer.

    Attributes:
        notifier: the systemd notifier (inert outside systemd).
        watchdog: the heartbeat sink to give the control loop.
        services: status server, recorder, live view — whichever are enabled, in start order.
        status_period_s: seconds between ``STATUS=`` summaries while running.
    """

    notifier: Notifier
    watchdog: WatchdogPinger
    services: list[Service] = field(default_factory=list)
    status_period_s: float = 10.0
    #: Where the status socket (``rovapp mission``) and the console send operator commands;
    #: point ``commands.target`` at the lifecycle controller once the app is built.
    commands: CommandRelay | None = None


def build_ops(
    config: OpsConfig,
    bus: Bus,
    clock: Clock,
    *,
    notifier: Notifier | None = None,
    environ: Mapping[str, str] | None = None,
    extra_topics: Sequence[Topic[Any]] = (),
    mission_topic: Topic[Any] | None = None,
) -> Ops:
    """Construct the ops layer (constructors only, no I/O).

    Args:
        config: the ``[ops]`` section.
        bus: the app's bus.
        clock: the app's clock.
        notifier: overrides the one built from ``environ`` (tests).
        environ: environment to read ``NOTIFY_SOCKET``, ``WATCHDOG_USEC``, the systemd
            directories from (default: ``os.environ``).
        extra_topics: topics beyond :class:`~rovapp.messages.Topics` that may be recorded/shown.
        mission_topic: the mission progress topic for ``rovapp status``.

    Raises:
        ConfigError: a recording or live topic name is unknown.
    """
    notifier = notifier if notifier is not None else Notifier.from_environ(environ)
    services: list[Service] = []
    commands = CommandRelay(clock)
    if config.status.enabled:
        path = default_socket_path(config.status.socket, environ)
        services.append(StatusServer(bus, clock, path, mission_topic, commands=commands))
    if config.console.enabled:
        from rovapp.ops.console import ConsoleServer  # noqa: PLC0415 - aiohttp only when used

        status = next((s for s in services if isinstance(s, StatusServer)), None)

        def without_socket() -> dict[str, Any]:
            life = commands.snapshot()
            return status_snapshot(bus, clock, {}, mission_topic, lifecycle=life)

        snapshot = status.snapshot if status is not None else without_socket
        services.append(ConsoleServer(config.console, commands, snapshot, bus, clock))
    topics = [*extra_topics, *([mission_topic] if mission_topic is not None else [])]
    if config.recording.enabled:
        from rovapp.ops.recorder import Recorder, recording_directory  # noqa: PLC0415 - mcap only when used

        directory = recording_directory(config.recording.directory, environ)
        services.append(Recorder(bus, clock, config.recording, directory, extra_topics=topics))
    if config.live.enabled:
        from rovapp.ops.live import LiveView  # noqa: PLC0415 - foxglove only when used

        services.append(LiveView(bus, clock, config.live, extra_topics=topics))
    return Ops(
        notifier,
        WatchdogPinger(notifier, clock),
        services,
        config.status.status_period_s,
        commands,
    )


def summary_line(snapshot: Mapping[str, Any]) -> str:
    """A one-line status for ``systemctl status`` (``STATUS=``): the lifecycle state first."""
    sensors = snapshot.get("sensors") or {}
    ok = sum(1 for s in sensors.values() if s.get("state") == "ok")
    active = ",".join(snapshot.get("behaviours", {}).get("active") or []) or "none"
    armed = snapshot.get("armed")
    life = snapshot.get("lifecycle") or {}
    state = str(life.get("state") or "running")
    if state == "starting":  # start-up still waits (the vehicle, a driver): say for what
        return f"starting, waiting for {life.get('reason') or 'start-up'}"
    if state == "idle":
        state = "idle, waiting for START"
    return (
        f"{state}: mode {snapshot.get('mode') or '?'}, "
        f"{'armed' if armed else 'disarmed' if armed is not None else 'no heartbeat'}, "
        f"sensors ok {ok}/{len(sensors)}, active {active}"
    )


async def _announce(app: App, stop: asyncio.Event, ops: Ops, status: StatusServer | None) -> None:
    """READY=1 when the app is ready (or waits, saying for what), periodic STATUS= while running.

    With ``[app] not_ready = "wait"`` a start-up that outlasts ``ready_timeout_s`` is ready in
    systemd's sense too: the process is up and answers ``rovapp status``, STATUS= names what it
    waits for, and no start timeout or restart limit turns a late autopilot into a failed unit.
    """
    ready = asyncio.ensure_future(app.ready.wait())
    waiting = asyncio.ensure_future(app.waiting.wait())
    stopped = asyncio.ensure_future(stop.wait())
    try:
        await asyncio.wait({ready, waiting, stopped}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for fut in (ready, waiting, stopped):
            fut.cancel()
    if stop.is_set():
        return
    clock = app.clock

    def line() -> str:
        snap = (
            status.snapshot() if status is not None else status_snapshot(app.bus, clock, {}, None)
        )
        return summary_line(snap)

    ops.notifier.ready(line())
    # Every lifecycle change shows at once (an operator watching `systemctl status`), else a
    # summary every status_period_s.
    wake = Wakeup(clock)
    watch = app.bus.watch((Topics.LIFECYCLE.name,), wake.set)
    try:
        if not app.ready.is_set():  # waiting: say so until ready, and at once when it is
            ready = asyncio.ensure_future(app.ready.wait())
            try:
                while not app.ready.is_set():
                    tick = asyncio.ensure_future(
                        wake.wait_until(next_tick(clock.now(), ops.status_period_s))
                    )
                    await asyncio.wait({ready, tick}, return_when=asyncio.FIRST_COMPLETED)
                    tick.cancel()
                    ops.notifier.status(line())
            finally:
                ready.cancel()
        while True:
            await wake.wait_until(next_tick(clock.now(), ops.status_period_s))
            ops.notifier.status(line())
    finally:
        watch.close()


async def run_with_ops(app: App, stop: asyncio.Event, ops: Ops) -> int:
    """Run ``app`` inside the ops layer; returns the app's exit status.

    Raises:
        StartupTimeoutError: an ops service (or the watchdog) was not ready within
            ``[app] ready_timeout_s``; the app was not started (exit status 1, one line).
    """
    log = get_logger("ops")
    notifier = ops.notifier
    limit = app.config.root.app.shutdown.logs_s
    timeout_s = app.config.root.app.ready_timeout_s
    # The journal says which code runs (an upgrade's restart shows the new version here).
    log.info("service starting", version=__version__, pid=os.getpid())
    notifier.status("starting")
    status = next((s for s in ops.services if isinstance(s, StatusServer)), None)
    tasks: list[asyncio.Task[None]] = []
    not_ready: list[str] = []
    code = 1
    try:
        async with asyncio.TaskGroup() as tg:
            events: dict[str, asyncio.Event] = {}
            for svc in ops.services:
                ready = asyncio.Event()
                tasks.append(tg.create_task(_guarded(svc, ready, log), name=svc.name))
                events[svc.name] = ready
            wd_ready = events[ops.watchdog.name] = asyncio.Event()
            tasks.append(tg.create_task(ops.watchdog.run(wd_ready), name=ops.watchdog.name))
            not_ready = await _not_ready_after(events, timeout_s)
            if not_ready:
                for task in tasks:  # nothing of the vehicle has started: just end them
                    task.cancel()
            else:
                code = await _run_app(app, stop, ops, status, tg, tasks, limit, log)
    finally:
        notifier.close()
    if not_ready:
        raise StartupTimeoutError(
            f"ops start-up timed out after {timeout_s:g} s; not ready: {', '.join(not_ready)}",
            not_ready,
        )
    return code


async def _not_ready_after(events: dict[str, asyncio.Event], timeout_s: float) -> list[str]:
    """The names whose event is still unset after ``timeout_s`` (wall clock: ``rovapp run``)."""
    waits = {name: asyncio.ensure_future(event.wait()) for name, event in events.items()}
    try:
        await asyncio.wait(waits.values(), timeout=timeout_s)
    finally:
        for fut in waits.values():
            fut.cancel()
    return [name for name, event in events.items() if not event.is_set()]


async def _run_app(
    app: App,
    stop: asyncio.Event,
    ops: Ops,
    status: StatusServer | None,
    tg: asyncio.TaskGroup,
    tasks: list[asyncio.Task[None]],
    limit: float,
    log: Any,
) -> int:
    """The app's run with the announcer beside it; the ops services end after it, last first."""
    notifier = ops.notifier
    announcer = tg.create_task(_announce(app, stop, ops, status), name="ops.announce")
    stopping = tg.create_task(_stopping(stop, notifier), name="ops.stopping")
    try:
        return await app.run(stop)
    finally:
        announcer.cancel()
        if not stopping.done():
            stopping.cancel()
            notifier.stopping(f"stopping: {app.exit_reason or 'app ended'}")
        # Recorder and live view stop last, so they capture the whole shutdown.
        for task in reversed(tasks):
            task.cancel()
        _, pending = await asyncio.wait(tasks, timeout=limit)
        if pending:
            stuck = [t.get_name() for t in pending]
            log.error("shutdown_stage_timeout", stage="ops", stuck=stuck)


async def _guarded(svc: Service, ready: asyncio.Event, log: Any) -> None:
    """Run an ops service; its failure is logged, never allowed to cancel the vehicle's app."""
    try:
        await svc.run(ready)
    except Exception as exc:  # an ops failure must not take the control path down with it
        log.error("ops_service_failed", service=svc.name, error=repr(exc), exc_info=exc)
        ready.set()  # start-up must not wait for a service that is gone


async def _stopping(stop: asyncio.Event, notifier: Notifier) -> None:
    await stop.wait()
    notifier.stopping("stopping: stop requested")
