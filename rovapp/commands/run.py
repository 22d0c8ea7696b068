"""``rovapp run``: the service, against the vehicle or ``rovapp sim`` as the config says."""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
from collections.abc import Mapping

from rovapp.commands._common import add_config_argument, load_from_args

__all__ = ["check_service_start", "register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``run`` command."""
    parser = sub.add_parser(
        "run",
        help="run the autonomy service (vehicle or `rovapp sim`, as the config says)",
        description="Run rovapp as the service: sensor drivers, behaviours, fuzzy arbiter and "
        "output stage, in real time, until SIGINT or SIGTERM; shutdown sends neutral thrust "
        "first, then disarms. Exit 0 on a requested stop, 1 on a runtime failure, 2 on a bad "
        "config.",
    )
    add_config_argument(parser)
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from rovapp.errors import RovappError
    from rovapp.logs import configure_logging, get_logger

    # Until the config says otherwise, the defaults: even a config that cannot be read ends
    # as the one `failed` line (JSON for journald, console on a terminal) with its exit code.
    configure_logging(cache=False)
    try:
        layers = load_from_args(args)
        loaded = layers.loaded
        where = layers.layered.source_of(["app", "start"])
        check_service_start(where, loaded.root.app.start, os.environ)
        configure_logging(loaded.root.app.log_level, loaded.root.app.log_format)
        return asyncio.run(_serve(loaded))
    except RovappError as exc:
        # Raised before the app runs (config, plugins, ops set-up); the app logs its own.
        get_logger("app").error(
            "failed", error=str(exc), kind=type(exc).__name__, exit_code=exc.exit_code
        )
        return exc.exit_code


def check_service_start(file: str, start: str, environ: Mapping[str, str]) -> None:
    """Refuse ``start = "immediate"`` when systemd started us: the service waits for an operator.

    systemd sets ``INVOCATION_ID`` for every unit it runs. The loopback rule of the config check
    does not protect a vehicle behind BlueOS's mavlink-router, which rovapp reaches on loopback
    too (``udpin:127.0.0.1:14550``); this one does.

    Raises:
        ConfigError: immediate under systemd.
    """
    from rovapp.errors import ConfigError

    if start == "immediate" and environ.get("INVOCATION_ID"):
        raise ConfigError(
            file,
            'app.start = "immediate": refused under systemd (the installed service arms only '
            'on an operator START); use start = "operator"',
        )


async def _serve(loaded: object) -> int:
    from rovapp.app import App, install_signal_handlers
    from rovapp.bus import Bus
    from rovapp.clock import WallClock
    from rovapp.compose import build_parts
    from rovapp.config import LoadedConfig
    from rovapp.ops.runtime import build_ops, run_with_ops

    assert isinstance(loaded, LoadedConfig)
    clock = WallClock()
    bus = Bus(clock)
    # The ops layer (systemd notify + watchdog, status socket, recorder, live view) wraps the app;
    # the control loop gets the watchdog as its `heartbeat` service.
    from rovapp.mission import MISSION_STATUS, VEHICLE_REQUEST

    # The mission's topics live in rovapp.mission, not rovapp.messages.Topics: name them so
    # `rovapp status` shows mission progress and the recorder can record both.
    ops = build_ops(
        loaded.root.ops, bus, clock, extra_topics=(VEHICLE_REQUEST,), mission_topic=MISSION_STATUS
    )
    parts = build_parts(loaded, bus, clock, {"heartbeat": ops.watchdog})
    app = App(loaded, parts, bus, clock)
    if ops.commands is not None:
        ops.commands.target = parts.commands  # rovapp mission / the console reach the lifecycle
        ops.commands.starting = app.starting  # ... once start-up has all it waits for
    stop = asyncio.Event()
    remove = install_signal_handlers(stop, (signal.SIGINT, signal.SIGTERM))
    try:
        return await run_with_ops(app, stop, ops)
    finally:
        remove()
