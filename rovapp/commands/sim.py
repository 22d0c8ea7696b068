"""``rovapp sim``: the simulated BlueROV2 in real time, serving its endpoints on loopback."""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from rovapp.errors import ConfigError

if TYPE_CHECKING:
    from rovapp.sim.config import SimConfig
    from rovapp.sim.endpoints_config import EndpointsConfig
    from rovapp.sim.runner import SimRunner

__all__ = ["read_sim_config", "register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sim`` command."""
    parser = sub.add_parser(
        "sim",
        help="run the simulated tank and BlueROV2 in real time (ArduSub + Ping endpoints)",
        description="Run the simulator as its own process, in real time: an ArduSub-like "
        "MAVLink endpoint (UDP and TCP) and Ping1D / Ping360 UDP servers on loopback, so that "
        "`rovapp run` and other clients talk to it as to the vehicle. Stops on SIGINT or "
        "SIGTERM with exit status 0; 2 on a bad config or a port that cannot be bound.",
    )
    parser.add_argument(
        "--config",
        "-c",
        dest="file",
        default=None,
        metavar="FILE",
        help="config file whose [sim] table (and [sim.endpoints]) to use; defaults otherwise",
    )
    parser.set_defaults(handler=run)


def read_sim_config(path: Path | None) -> tuple[SimConfig, EndpointsConfig]:
    """The ``[sim]`` section of a config file as (physics config, endpoints config).

    The whole file is validated as ``rovapp run`` would validate it, so one file serves both
    processes. With no file, both are defaults.

    Raises:
        ConfigError: the file is missing, not TOML, or a value is invalid.
    """
    from rovapp.config import SimSection, load_config

    section = SimSection() if path is None else load_config(path).root.sim
    return section, section.endpoints


def run(args: argparse.Namespace) -> int:
    """Handler of ``rovapp sim``: serve until SIGINT/SIGTERM, then exit 0."""
    path = Path(args.file) if getattr(args, "file", None) else None
    config, endpoints = read_sim_config(path)
    return asyncio.run(_serve(config, endpoints))


async def _serve(config: SimConfig, endpoints: EndpointsConfig) -> int:
    from rovapp.clock import WallClock
    from rovapp.sim.runner import SimRunner

    runner = SimRunner(config, WallClock(), endpoints=endpoints)
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, runner.stop)
    ready = asyncio.Event()
    try:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(runner.run(ready), name="sim.runner")
            tg.create_task(_announce(runner, ready), name="sim.announce")
    except* OSError as group:
        exc = group.exceptions[0]
        raise ConfigError("[sim.endpoints]", f"cannot open a server: {exc}") from exc
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    return 0


async def _announce(runner: SimRunner, ready: asyncio.Event) -> None:
    # one line a supervisor or a test can read to learn the bound ports (0 = ephemeral)
    await ready.wait()
    parts = [f"{name}={host}:{port}" for name, (host, port) in runner.addresses.items()]
    out = ", ".join(runner.endpoints_config.mavlink_udp_out) or "none"
    print(f"rovapp sim: listening {' '.join(parts)} mavlink_out={out}", flush=True)


if __name__ == "__main__":  # pragma: no cover - `python -m rovapp.commands.sim` until cli lists it
    _parser = argparse.ArgumentParser(prog="rovapp")
    register(_parser.add_subparsers())
    _args = _parser.parse_args(["sim", *sys.argv[1:]])
    try:
        sys.exit(run(_args))
    except ConfigError as _exc:  # the same one-line message as the rovapp CLI
        print(f"rovapp: error: {_exc}", file=sys.stderr)
        sys.exit(_exc.exit_code)
