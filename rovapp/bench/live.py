"""The app live against ``rovapp sim`` at nominal rates: latency, CPU share, memory, start-up.

* :func:`latency_figures` runs the app in this process (wall clock) against a ``rovapp sim``
  subprocess on loopback. A :class:`TapBus` notes when each sensor reading and each fused
  command is published, a :class:`TimedTransport` around the vehicle link's UDP transport notes
  when each RC_CHANNELS_OVERRIDE datagram leaves. The latency of a reading is the time to the
  first override sent after the first fused command computed after it: what the autopilot
  experiences, including any wait for the control loop or the output stage. Both parts are
  reported too, and the same figures for the fixed-rate peer (``control_trigger = []``).
* :func:`process_figures` runs ``rovapp run`` as its own process (what a user runs): time to
  its ``running`` log line, its CPU time over wall time on the idle machine and next to a
  lowest-priority background load, and its peak RSS next to the simulator's.
"""

from __future__ import annotations

import asyncio
import bisect
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TypeVar

from rovapp.bench.common import percentile
from rovapp.bench.stack import (
    bench_config,
    peak_rss_mb,
    process_cpu_s,
    rovapp_argv,
    running_sim,
    stop_process,
)
from rovapp.bus import Bus, Topic
from rovapp.clock import Clock
from rovapp.vehicle.session import frame_message_id

__all__ = ["TapBus", "TimedTransport", "latency_figures", "process_figures"]

T = TypeVar("T")
SENSOR_TOPICS = ("sensors.ping1d", "sensors.sonar", "sensors.heading", "sensors.depth")
_RC_OVERRIDE = 70  # MAVLink message id of RC_CHANNELS_OVERRIDE


class TapBus(Bus):
    """A :class:`~rovapp.bus.Bus` that records the monotonic time of chosen publishes.

    Args:
        clock: the bus clock.
        topics: names of the topics to record.
    """

    def __init__(self, clock: Clock, topics: tuple[str, ...]) -> None:
        super().__init__(clock)
        self.times: dict[str, list[float]] = {name: [] for name in topics}

    def publish(self, topic: Topic[T], message: T) -> None:
        """Publish as the bus does, noting the time first when the topic is recorded."""
        times = self.times.get(topic.name)
        if times is not None:
            times.append(time.monotonic())
        super().publish(topic, message)


class TimedTransport:
    """Wraps a vehicle-link transport; records when each RC override datagram has been sent.

    Args:
        inner: the real transport (UDP to the simulator).
    """

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self.sent: list[float] = []

    async def send(self, data: bytes) -> None:
        """Send through the inner transport, then note the time of an override."""
        await self._inner.send(data)
        if frame_message_id(data) == _RC_OVERRIDE:
            self.sent.append(time.monotonic())

    async def recv(self) -> bytes:
        """Receive from the inner transport."""
        data: bytes = await self._inner.recv()
        return data

    async def aclose(self) -> None:
        """Close the inner transport."""
        await self._inner.aclose()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)


def _chain(sensor: list[float], fused: list[float], sent: list[float]) -> dict[str, list[float]]:
    total, to_fused, to_sent = [], [], []
    for t in sensor:
        i = bisect.bisect_left(fused, t)
        if i == len(fused):
            continue
        j = bisect.bisect_left(sent, fused[i])
        if j == len(sent):
            continue
        to_fused.append(fused[i] - t)
        to_sent.append(sent[j] - fused[i])
        total.append(sent[j] - t)
    return {"total": total, "sensor_to_fused": to_fused, "fused_to_override": to_sent}


def _ms(values: list[float]) -> dict[str, float]:
    return {
        "p50_ms": percentile(values, 0.5) * 1e3,
        "p99_ms": percentile(values, 0.99) * 1e3,
        "max_ms": max(values, default=float("nan")) * 1e3,
        "n": float(len(values)),
    }


async def _in_process(config: Path, warmup_s: float, seconds: float) -> dict[str, Any]:
    from rovapp.app import App  # noqa: PLC0415
    from rovapp.clock import WallClock  # noqa: PLC0415
    from rovapp.compose import build_parts  # noqa: PLC0415
    from rovapp.config import load_config  # noqa: PLC0415
    from rovapp.vehicle.transports import open_transport  # noqa: PLC0415

    loaded = load_config(config)
    clock = WallClock()
    bus = TapBus(clock, (*SENSOR_TOPICS, "arbiter.fused"))
    transport = TimedTransport(await open_transport(loaded.root.vehicle.connection))
    parts = build_parts(loaded, bus, clock, {"vehicle.transport": transport})
    app = App(loaded, parts, bus, clock)
    stop = asyncio.Event()
    async with asyncio.TaskGroup() as tg:
        task = tg.create_task(app.run(stop), name="bench.app")
        await asyncio.wait_for(app.ready.wait(), 30.0)
        await asyncio.sleep(warmup_s)
        loop, output = parts.control[0], parts.output
        counts0 = _counts(loop, output)
        t0, c0 = time.monotonic(), time.process_time()
        await asyncio.sleep(seconds)
        t1, c1 = time.monotonic(), time.process_time()
        counts1 = _counts(loop, output)
        stop.set()
        await task

    def window(values: list[float]) -> list[float]:
        return [v for v in values if t0 <= v <= t1]

    sensor = sorted(v for name in SENSOR_TOPICS for v in window(bus.times[name]))
    chains = _chain(sensor, bus.times["arbiter.fused"], transport.sent)
    rates = {name: len(window(bus.times[name])) / (t1 - t0) for name in SENSOR_TOPICS}
    rates["rc_override"] = len(window(transport.sent)) / (t1 - t0)
    # Why the loop cycled and why a frame left: a reading (or a new command) vs the period.
    rates |= {k: (counts1[k] - counts0[k]) / (t1 - t0) for k in counts0}
    # The same chain per sensor: which reading's path makes the tail.
    by_topic = {
        name: _ms(
            _chain(window(bus.times[name]), bus.times["arbiter.fused"], transport.sent)["total"]
        )
        for name in SENSOR_TOPICS
    }
    return {
        "seconds": t1 - t0,
        "rates_hz": rates,
        "latency": {k: _ms(v) for k, v in chains.items()} | {"by_topic": by_topic},
        "cpu_share_of_one_core": (c1 - c0) / (t1 - t0),
    }


def _counts(loop: Any, output: Any) -> dict[str, int]:
    return {
        "control_cycles": getattr(loop, "cycles", 0),
        "control_cycles_triggered": getattr(loop, "triggered_cycles", 0),
        "output_frames": output.frames,
        "output_frames_on_command": output.command_frames,
    }


#: The peer run next to the shipped config: the same app with a fixed-rate control loop.
FIXED_RATE_PEER: dict[str, Any] = {"app.control_trigger": []}


async def _latency(
    base: Path, warmup_s: float, seconds: float, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="rovapp-bench-") as tmp:
        config = bench_config(base, Path(tmp), extra)
        async with running_sim(config):
            return await _in_process(config, warmup_s, seconds)


def latency_figures(
    base: Path, seconds: float = 20.0, warmup_s: float = 2.0, *, peer: bool = True
) -> dict[str, Any]:
    """End-to-end control latency and the app's CPU share, in process (see the module doc).

    Args:
        base: the config to run (ports are moved to free ones).
        seconds: the measured window.
        warmup_s: time after READY before the window opens (arming, first sonar sector).
        peer: also run the fixed-rate loop (``control_trigger = []``) right after, and report
            it with the ratios of the two runs (one run, so machine load affects both alike).
    """
    shipped = asyncio.run(_latency(base, warmup_s, seconds))
    if not peer:
        return shipped
    fixed = asyncio.run(_latency(base, warmup_s, seconds, FIXED_RATE_PEER))
    shipped["fixed_rate_peer"] = fixed
    shipped["ratios"] = {
        "p99_fixed/event_driven": fixed["latency"]["total"]["p99_ms"]
        / shipped["latency"]["total"]["p99_ms"],
        "cpu_event_driven/fixed": shipped["cpu_share_of_one_core"] / fixed["cpu_share_of_one_core"],
    }
    return shipped


async def _ready_line(stream: asyncio.StreamReader) -> bool:
    while line := await stream.readline():
        try:
            event = json.loads(line)
        except ValueError:
            continue
        if isinstance(event, dict) and event.get("event") == "running":
            return True
    return False


#: A busy loop at the lowest priority: it keeps every core out of its idle state without taking
#: CPU from anything else (a nice-19 task gets ~1.5 % of a core next to a nice-0 one).
_BACKGROUND_LOAD = "import os\nos.nice(19)\nwhile True:\n    pass\n"


async def _shares(run_pid: int, sim_pid: int, seconds: float) -> tuple[float | None, float | None]:
    c0, s0, t0 = process_cpu_s(run_pid), process_cpu_s(sim_pid), time.monotonic()
    await asyncio.sleep(seconds)
    c1, s1, t1 = process_cpu_s(run_pid), process_cpu_s(sim_pid), time.monotonic()
    run = None if c0 is None or c1 is None else (c1 - c0) / (t1 - t0)
    sim = None if s0 is None or s1 is None else (s1 - s0) / (t1 - t0)
    return run, sim


async def _with_background_load(
    run_pid: int, sim_pid: int, seconds: float
) -> tuple[float | None, float | None]:
    hogs = [
        await asyncio.create_subprocess_exec(sys.executable, "-c", _BACKGROUND_LOAD)
        for _ in range(os.cpu_count() or 1)
    ]
    try:
        await asyncio.sleep(1.0)  # the load is running everywhere
        return await _shares(run_pid, sim_pid, seconds)
    finally:
        for hog in hogs:
            await stop_process(hog)


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or not b else a / b


async def _processes(base: Path, seconds: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="rovapp-bench-") as tmp:
        config = bench_config(base, Path(tmp))
        async with running_sim(config) as sim:
            t_spawn = time.monotonic()
            run = await asyncio.create_subprocess_exec(
                *rovapp_argv("run", "--config", str(config)),
                stdout=asyncio.subprocess.DEVNULL,
                stderr=asyncio.subprocess.PIPE,
            )
            drain: asyncio.Task[bytes] | None = None
            try:
                assert run.stderr is not None
                ready = await asyncio.wait_for(_ready_line(run.stderr), 60.0)
                startup = time.monotonic() - t_spawn if ready else None
                drain = asyncio.create_task(run.stderr.read(), name="bench.run-stderr")
                share, sim_share = await _shares(run.pid, sim.pid, seconds)
                busy, sim_busy = await _with_background_load(run.pid, sim.pid, seconds)
                rss_run, rss_sim = peak_rss_mb(run.pid), peak_rss_mb(sim.pid)
            finally:
                await stop_process(run)
                if drain is not None:
                    await drain
    return {
        "startup_to_ready_s": startup,
        # An otherwise idle machine: every wake-up also pays for the core leaving its idle
        # state (on the reference VM 1.07-1.53x the busy figure; bench/asyncio_floor.py).
        "run_cpu_share_of_one_core": share,
        # The same app with every core kept busy by a nice-19 load, as on a vehicle that
        # streams video: the app's own cost without the idle-exit penalty.
        "run_cpu_share_of_one_core_busy_machine": busy,
        # The simulator serves the same messages over the same windows: the ratio moves far
        # less with the machine's load than either share (both processes see the same load).
        "sim_cpu_share_of_one_core": sim_share,
        "sim_cpu_share_of_one_core_busy_machine": sim_busy,
        "ratios": {
            "cpu_run/sim": _ratio(share, sim_share),
            "cpu_run_idle/busy_machine": _ratio(share, busy),
        },
        "measured_s": seconds,
        "peak_rss_mb": {"rovapp run": rss_run, "rovapp sim": rss_sim},
        "run_exit_status": run.returncode,
    }


def process_figures(base: Path, seconds: float = 20.0) -> dict[str, Any]:
    """``rovapp run`` as a process: start-up to READY, CPU share and peak RSS, next to the sim's.

    The CPU shares are measured twice, ``seconds`` each: on the otherwise idle machine, then
    with a lowest-priority busy loop on every core (a vehicle's video streaming keeps its cores
    busy; an idle core makes every wake-up dearer).

    Args:
        base: the config to run (ports are moved to free ones).
        seconds: how long to measure after READY.
    """
    return asyncio.run(_processes(base, seconds))
