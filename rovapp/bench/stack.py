"""A private ``rovapp sim`` on free loopback ports and a config file that points at it.

The live benchmarks (latency, CPU share, memory, start-up) run the real processes. Every port
is picked free, so a bench run does not collide with a simulator someone else is running.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import sys
import tomllib
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

__all__ = [
    "bench_config",
    "free_port",
    "peak_rss_mb",
    "process_cpu_s",
    "rovapp_argv",
    "running_sim",
    "stop_process",
]


def free_port(kind: int) -> int:
    """A loopback port of socket type ``kind`` (SOCK_DGRAM / SOCK_STREAM) free just now."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bench_config(base: Path, directory: Path, extra: dict[str, Any] | None = None) -> Path:
    """Write ``base`` with the simulator and the app moved to free ports; return its path.

    The status socket goes to ``directory`` too; logs are JSON at info level (the start-up
    time is read from the ``running`` line); the simulator sends no ground truth. ``extra``
    holds further dotted-key overrides (a peer configuration, e.g.
    ``{"app.control_trigger": []}``).
    """
    from rovapp.commands.config import to_toml  # noqa: PLC0415
    from rovapp.demo.variants import apply  # noqa: PLC0415

    data = tomllib.loads(base.read_text(encoding="utf-8"))
    udp = [free_port(socket.SOCK_DGRAM) for _ in range(4)]
    overrides: dict[str, Any] = {
        "sim.endpoints.mavlink_udp_port": udp[0],
        "sim.endpoints.mavlink_udp_out": [f"127.0.0.1:{udp[1]}"],
        "sim.endpoints.mavlink_tcp_port": free_port(socket.SOCK_STREAM),
        "sim.endpoints.ping1d_port": udp[2],
        "sim.endpoints.ping360_port": udp[3],
        "vehicle.connection": f"udpin:127.0.0.1:{udp[1]}",
        "sensors.ping1d.connect": f"udp:127.0.0.1:{udp[2]}",
        "sensors.sonar.connect": f"udp:127.0.0.1:{udp[3]}",
        "ops.status.socket": str(directory / "status.sock"),
        "app.log_format": "json",
        "app.log_level": "info",
        # the figures are those of a driving service (a loopback simulator: allowed)
        "app.start": "immediate",
        "ops.console.port": 0,  # a free port: never clash with a console already running
        # A vehicle never sends the simulator's ground truth (DEBUG_VECT/SIMSTATE, ~30 msg/s):
        # decoding it would charge the app for traffic it does not get on the Pi.
        "sim.endpoints.autopilot.ground_truth": False,
        **(extra or {}),
    }
    if "ping1d_forward_port" in data.get("sim", {}).get("endpoints", {}):
        overrides["sim.endpoints.ping1d_forward_port"] = free_port(socket.SOCK_DGRAM)
    path = directory / "bench-config.toml"
    path.write_text(to_toml(apply(data, overrides)), encoding="utf-8")
    return path


def rovapp_argv(*args: str) -> list[str]:
    """The command line of a ``rovapp`` sub-command run by this interpreter."""
    return [sys.executable, "-m", "rovapp", *args]


def _proc_status(pid: int, key: str) -> float | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text(encoding="utf-8")
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith(key + ":"):
            return float(line.split()[1])  # kB
    return None


def peak_rss_mb(pid: int) -> float | None:
    """Peak resident set size (VmHWM) of a live process in MiB; ``None`` off Linux."""
    kb = _proc_status(pid, "VmHWM")
    return None if kb is None else kb / 1024.0


def process_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a live process; ``None`` off Linux."""
    import os  # noqa: PLC0415

    try:
        fields = Path(f"/proc/{pid}/stat").read_text(encoding="utf-8").rpartition(")")[2].split()
    except OSError:
        return None
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


async def stop_process(proc: asyncio.subprocess.Process) -> None:
    """SIGTERM ``proc`` and wait for it (SIGKILL after 10 s)."""
    if proc.returncode is None:
        proc.terminate()
        try:
            await asyncio.wait_for(proc.wait(), 10.0)
        except TimeoutError:
            proc.kill()
            await proc.wait()


@contextlib.asynccontextmanager
async def running_sim(config: Path) -> AsyncIterator[asyncio.subprocess.Process]:
    """Run ``rovapp sim --config config`` until the block ends (SIGTERM, then wait).

    Yields once the simulator has printed its ``listening`` line and its emulated autopilot has
    booted (arming is refused before that).
    """
    from rovapp.config import load_config  # noqa: PLC0415

    boot_s = load_config(config).root.sim.endpoints.autopilot.boot_time
    proc = await asyncio.create_subprocess_exec(
        *rovapp_argv("sim", "--config", str(config)),
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.DEVNULL,
    )
    drain: asyncio.Task[bytes] | None = None
    try:
        assert proc.stdout is not None
        line = await asyncio.wait_for(proc.stdout.readline(), 30.0)
        if b"listening" not in line:
            raise RuntimeError(f"rovapp sim did not start: {line!r}")
        drain = asyncio.create_task(proc.stdout.read(), name="bench.sim-stdout")
        await asyncio.sleep(boot_s + 0.2)
        yield proc
    finally:
        await stop_process(proc)
        if drain is not None:
            await drain
