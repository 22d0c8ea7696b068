"""``rovapp probe SENSOR``: run one sensor driver alone and print what it reads.

The first thing to run on the vehicle to check the wiring: it loads the driver plugin exactly as
``rovapp run`` would (entry point, its own config model), connects it to ``--connect`` (or the
driver's default — the simulator's endpoints on loopback), and prints every reading as a line of
text or JSON, and every change of the driver's health. Drivers fed by autopilot telemetry
(``compass_mavlink``, ``depth_mavlink``) get a vehicle link of their own; ``--connect`` then
names the MAVLink connection (``udpout:127.0.0.1:14550`` by default).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import json
import math
import sys
from typing import Any, TextIO

__all__ = ["probe", "register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``probe`` command."""
    parser = sub.add_parser(
        "probe",
        help="run one sensor driver alone and print its readings (check the wiring)",
        description="Run one sensor driver plugin on its own and print its readings and health "
        "changes. Built-in sensors: ping1d, ping360, compass_mavlink, compass_nmea, "
        "depth_mavlink, bar30_i2c. Exit 0 after --count readings, 1 if none arrives in "
        "--timeout seconds, 2 on a bad sensor name or URI.",
    )
    parser.add_argument("sensor", metavar="SENSOR", help="sensor plugin name, e.g. ping1d")
    parser.add_argument(
        "--connect",
        metavar="URI",
        default=None,
        help="where the device is: udp:127.0.0.1:9090, serial:/dev/ttyUSB0:115200, i2c:1:0x76; "
        "for MAVLink-fed sensors a vehicle connection such as udpout:127.0.0.1:14550 "
        "(default: the driver's own default, i.e. the simulator on loopback)",
    )
    parser.add_argument("--json", action="store_true", help="print JSON lines instead of text")
    parser.add_argument(
        "--count", type=int, default=10, metavar="N", help="stop after N readings (0: run on)"
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="fail if no reading arrives within S seconds (default 10)",
    )
    parser.add_argument(
        "--calibrate-surface",
        action="store_true",
        help="depth sensors: measure the surface pressure (vehicle at the surface) and print it",
    )
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from rovapp.logs import configure_logging

    configure_logging("warning", "console")
    try:
        return asyncio.run(probe(args, sys.stdout))
    except KeyboardInterrupt:
        return 0


def _config(info: Any, uri: str | None) -> tuple[Any, str | None]:
    """The driver's config with ``connect`` set, and the vehicle connection if it needs one."""
    from pydantic import ValidationError

    from rovapp.errors import UsageError

    model = info.config_model
    direct = "connect" in model.model_fields
    data = {"connect": uri} if direct and uri is not None else {}
    try:
        config = model.model_validate(data)
    except ValidationError as exc:
        msg = f"--connect {uri!r}: " + "; ".join(e["msg"] for e in exc.errors())
        raise UsageError(msg) from None
    return config, None if direct else (uri or "udpout:127.0.0.1:14550")


def _value(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, tuple | list):
        return [_value(v) for v in x]
    return x.value if hasattr(x, "value") else x


def _text(topic: str, msg: Any) -> str:
    from rovapp.messages import DepthReading, HeadingReading, RangeReading, SensorHealth, SonarScan

    head = f"{msg.stamp:12.3f}  "
    if isinstance(msg, RangeReading):
        return head + f"distance {msg.distance_m:7.3f} m  confidence {msg.confidence:4.0%}"
    if isinstance(msg, SonarScan):
        cells = [
            f"{a:5.1f}°: " + ("  ---  " if math.isnan(r) else f"{r:6.3f} m") + f" ({c:.2f})"
            for a, r, c in zip(msg.angles_deg, msg.ranges_m, msg.confidences, strict=True)
        ]
        return head + "  ".join(cells)
    if isinstance(msg, HeadingReading):
        return head + f"heading {msg.heading_deg:7.2f}°  ({msg.source})"
    if isinstance(msg, DepthReading):
        return head + (
            f"depth {msg.depth_m:8.3f} m  pressure {msg.pressure_pa:10.1f} Pa  "
            f"temperature {msg.temperature_c:6.2f} °C  ({msg.source})"
        )
    if isinstance(msg, SensorHealth):
        return head + (
            f"health {msg.state.value}  bad_checksums {msg.bad_checksums}  timeouts "
            f"{msg.timeouts}  reconnects {msg.reconnects}  rejected {msg.rejected}"
            + (f"  ({msg.detail})" if msg.detail else "")
        )
    return head + f"{topic} {msg}"


def _emit(out: TextIO, as_json: bool, topic: str, msg: Any) -> None:
    if as_json:
        fields = {f.name: _value(getattr(msg, f.name)) for f in dataclasses.fields(msg)}
        out.write(json.dumps({"topic": topic, **fields}) + "\n")
    else:
        out.write(_text(topic, msg) + "\n")
    out.flush()


async def probe(
    args: argparse.Namespace,
    out: TextIO,
    *,
    registry: Any = None,
    services: dict[str, object] | None = None,
) -> int:
    """Run the probe described by ``args``, writing to ``out``; returns the exit status.

    ``registry`` and ``services`` (e.g. a fake link opener) are for tests.

    Raises:
        UsageError: unknown sensor, or a ``--connect`` URI the driver cannot use.
    """
    from contextlib import AsyncExitStack

    from rovapp.bus import Bus
    from rovapp.clock import WallClock
    from rovapp.logs import get_logger
    from rovapp.messages import Topics
    from rovapp.plugins import PluginContext, PluginKind, PluginRegistry

    registry = registry if registry is not None else PluginRegistry.discover()
    info = registry.get(PluginKind.SENSOR, args.sensor)
    config, vehicle_uri = _config(info, args.connect)
    clock = WallClock()
    bus = Bus(clock)
    log = get_logger("probe", sensor=args.sensor)
    ctx = PluginContext(args.sensor, bus, clock, log=log, services=services or {})
    driver = info.factory(config, ctx)
    topics = (Topics.PING1D, Topics.SONAR, Topics.HEADING, Topics.DEPTH)
    merged: asyncio.Queue[tuple[str, Any]] = asyncio.Queue()
    subs = [bus.queue(t, "probe", maxsize=256) for t in (*topics, Topics.HEALTH)]

    async def forward(sub: Any) -> None:
        async for msg in sub:
            await merged.put((sub.topic.name, msg))

    async with AsyncExitStack() as stack:
        if vehicle_uri is not None:
            from rovapp.vehicle.config import VehicleConfig
            from rovapp.vehicle.link import VehicleLink

            link = VehicleLink(VehicleConfig(connection=vehicle_uri), bus, clock)
            await stack.enter_async_context(link)
        async with asyncio.TaskGroup() as tg:
            ready = asyncio.Event()
            tasks = [tg.create_task(driver.run(ready), name=f"probe.{args.sensor}")]
            tasks += [
                tg.create_task(forward(s), name=f"probe.forward.{s.topic.name}") for s in subs
            ]
            try:
                status = await _print_loop(args, out, driver, merged)
            finally:
                for task in tasks:
                    task.cancel()
        return status


async def _print_loop(
    args: argparse.Namespace, out: TextIO, driver: Any, merged: asyncio.Queue[tuple[str, Any]]
) -> int:
    from rovapp.messages import SensorHealth

    readings = 0
    last_state = None
    calibration = None
    if args.calibrate_surface:
        if not hasattr(driver, "calibrate_surface"):
            from rovapp.errors import UsageError

            msg = f"{args.sensor} has no surface calibration"
            raise UsageError(msg)
        calibration = asyncio.create_task(driver.calibrate_surface(), name="probe.calibrate")
    loop = asyncio.get_running_loop()
    deadline = loop.time() + args.timeout  # health records do not count as readings
    try:
        while args.count <= 0 or readings < args.count or calibration is not None:
            try:
                async with asyncio.timeout_at(deadline):
                    topic, msg = await merged.get()
            except TimeoutError:
                health = driver.health()
                out.write(f"no reading within {args.timeout} s: {_text('health', health)}\n")
                return 1
            if isinstance(msg, SensorHealth):
                if msg.state is not last_state:
                    last_state = msg.state
                    _emit(out, args.json, topic, msg)
                continue
            readings += 1
            deadline = loop.time() + args.timeout
            if args.count <= 0 or readings <= args.count:
                _emit(out, args.json, topic, msg)
            if calibration is not None and calibration.done():
                pa = calibration.result()
                out.write(
                    f"surface pressure {pa:.1f} Pa  ->  depth.surface_pressure_pa = {pa:.1f}\n"
                )
                calibration = None
    finally:
        if calibration is not None:
            calibration.cancel()
            await asyncio.gather(calibration, return_exceptions=True)
    return 0
