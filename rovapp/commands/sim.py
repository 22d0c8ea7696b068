"""``rovapp sim``: the simulated BlueROV2 in real time, serving its endpoints on loopback."""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys
from collections.abc import Coroutine
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rovapp.commands._common import add_config_argument, config_spec, load_from_args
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
    # the [sim] table (and [sim.endpoints]) of the config; the defaults without one
    add_config_argument(parser, default=False)
    parser.add_argument(
        "--autopilot",
        choices=("emulator", "sitl"),
        default=None,
        help="who flies the vehicle (default: the config's [sim] autopilot): rovapp's ArduSub "
        "emulator (MAVLink on the [sim.endpoints] ports), or the real ArduSub firmware (SITL: "
        "[sim.sitl] launcher or $ROVAPP_SITL, in real time, MAVLink on its TCP ports "
        "5760/5762/5763 + 10 per instance) with this simulator as its JSON physics",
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
    spec = config_spec(args)
    config: SimConfig
    if spec.files or spec.sets or spec.directory is not None:
        layers = load_from_args(args)
        section = layers.loaded.root.sim
        config, endpoints, file = section, section.endpoints, layers.layered.main
    else:
        config, endpoints = read_sim_config(None)
        file = "[sim.sitl]"
    autopilot = getattr(args, "autopilot", None) or getattr(config, "autopilot", "emulator")
    if autopilot == "sitl":
        return asyncio.run(_serve_sitl(config, endpoints, file))
    return asyncio.run(_serve(config, endpoints))


async def _serve(config: SimConfig, endpoints: EndpointsConfig) -> int:
    from rovapp.clock import WallClock
    from rovapp.sim.runner import SimRunner

    runner = SimRunner(config, WallClock(), endpoints=endpoints)
    await _serve_runner(runner)
    return 0


async def _serve_runner(runner: SimRunner, *extra: Coroutine[Any, Any, None]) -> None:
    """Run ``runner`` (and ``extra`` tasks) until SIGINT/SIGTERM."""
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, runner.stop)
    ready = asyncio.Event()
    try:
        async with asyncio.TaskGroup() as tg:
            runner_task = tg.create_task(runner.run(ready), name="sim.runner")
            tg.create_task(_announce(runner, ready), name="sim.announce")
            others = [tg.create_task(c, name=f"sim.sitl.{i}") for i, c in enumerate(extra)]
            await runner_task
            for task in others:  # the runner ended (a signal): the firmware goes too
                task.cancel()
    except* OSError as group:
        exc = group.exceptions[0]
        raise ConfigError("[sim.endpoints]", f"cannot open a server: {exc}") from exc
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)


async def _serve_sitl(config: SimConfig, endpoints: EndpointsConfig, file: str) -> int:
    """``rovapp sim --autopilot sitl``: the firmware in real time on this world's physics."""
    from rovapp.clock import WallClock
    from rovapp.config import SimSection
    from rovapp.sim.runner import SimRunner
    from rovapp.sim.sitl.backend import RealtimeDriver, watch_firmware
    from rovapp.sim.sitl.config import firmware_physics
    from rovapp.sim.sitl.instances import SitlError
    from rovapp.sim.sitl.physics import JsonPhysics
    from rovapp.sim.sitl.session import SitlSession

    sitl_cfg = config.sitl if isinstance(config, SimSection) else SimSection().sitl
    physics_cfg = firmware_physics(config, sitl_cfg)
    try:
        async with SitlSession(sitl_cfg, speedup=1.0, file=file) as sitl:
            runner = SimRunner(physics_cfg, WallClock(), endpoints=endpoints, autopilot="sitl")
            driver = RealtimeDriver(
                sitl.link,
                JsonPhysics(runner.sim),
                boot_timeout_s=sitl_cfg.boot_timeout_s,
                stall_timeout_s=sitl_cfg.stall_timeout_s,
            )
            ports = sitl.ports
            print(
                f"rovapp sim: ArduSub SITL instance {sitl.instance}, MAVLink tcp:127.0.0.1:"
                f"{ports.serial0} (SERIAL0), :{ports.serial1}, :{ports.serial2}",
                flush=True,
            )
            await _serve_runner(runner, driver.run(), watch_firmware(sitl.firmware, sitl.link))
    except* SitlError as group:
        raise group.exceptions[0] from None
    return 0


async def _announce(runner: SimRunner, ready: asyncio.Event) -> None:
    # one line a supervisor or a test can read to learn the bound ports (0 = ephemeral)
    await ready.wait()
    parts = [f"{name}={host}:{port}" for name, (host, port) in runner.addresses.items()]
    line = f"rovapp sim: listening {' '.join(parts)}"
    if "mavlink" in runner.endpoints:  # the emulator's; the firmware serves its own TCP ports
        out = ", ".join(runner.endpoints_config.mavlink_udp_out) or "none"
        line += f" mavlink_out={out}"
    print(line, flush=True)


if __name__ == "__main__":  # pragma: no cover - `python -m rovapp.commands.sim` until cli lists it
    _parser = argparse.ArgumentParser(prog="rovapp")
    register(_parser.add_subparsers())
    _args = _parser.parse_args(["sim", *sys.argv[1:]])
    try:
        sys.exit(run(_args))
    except ConfigError as _exc:  # the same one-line message as the rovapp CLI
        print(f"rovapp: error: {_exc}", file=sys.stderr)
        sys.exit(_exc.exit_code)
