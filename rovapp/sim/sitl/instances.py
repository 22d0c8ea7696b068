"""SITL instances on one machine: their ports, a free one, and ending a launcher's group.

ArduPilot's SITL ``-I N`` moves every port by ``10·N``: MAVLink TCP SERIAL0-2 on 5760, 5762,
5763, the simulated RC receiver on UDP 5501 and the JSON physics on UDP 9002 (all + 10·N).
Several runs on one machine (tests, sweeps) each take a free instance, locked among rovapp
processes with a lock file so two of them never race for the same ports.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from rovapp.errors import RovappError

__all__ = [
    "JSON_PORT",
    "SitlError",
    "SitlPorts",
    "end_group",
    "free_instance",
    "instance_free",
    "json_port",
    "lock_instance",
    "log_tail",
    "pdeathsig_prefix",
    "sitl_ports",
]

_BASE_PORTS = (5760, 5762, 5763)  # SERIAL0-2 of instance 0
_RC_INPUT_UDP = 5501  # the firmware's simulated RC receiver (UDP), + 10·N as well
#: UDP port of the JSON physics backend for instance 0 (the firmware sends servo frames there).
JSON_PORT = 9002


class SitlError(RovappError):
    """The firmware or a client did not behave (did not start, refused a command, closed)."""


@dataclass(frozen=True)
class SitlPorts:
    """The MAVLink TCP ports of one SITL instance (all on 127.0.0.1)."""

    serial0: int
    serial1: int
    serial2: int

    def __iter__(self) -> Iterator[int]:
        return iter((self.serial0, self.serial1, self.serial2))


def sitl_ports(instance: int) -> SitlPorts:
    """The TCP ports of ``SITL_INSTANCE=instance`` (every port + 10·instance)."""
    if instance < 0:
        raise ValueError(f"instance must be >= 0, got {instance}")
    a, b, c = (port + 10 * instance for port in _BASE_PORTS)
    return SitlPorts(a, b, c)


def json_port(instance: int) -> int:
    """The UDP port the firmware of ``instance`` sends its servo frames to (9002 + 10·N)."""
    if instance < 0:
        raise ValueError(f"instance must be >= 0, got {instance}")
    return JSON_PORT + 10 * instance


def _port_free(port: int, kind: socket.SocketKind) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the firmware binds
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def instance_free(instance: int) -> bool:
    """Whether every port of ``instance`` can be bound now (TCP, RC input, JSON physics)."""
    tcp = all(_port_free(port, socket.SOCK_STREAM) for port in sitl_ports(instance))
    udp = (_RC_INPUT_UDP + 10 * instance, json_port(instance))
    return tcp and all(_port_free(port, socket.SOCK_DGRAM) for port in udp)


def lock_instance(instance: int) -> IO[bytes] | None:
    """An exclusive lock on ``instance`` among rovapp processes on this machine, or None."""
    path = Path(tempfile.gettempdir()) / f"rovapp-sitl-instance-{instance}.lock"
    handle = path.open("ab")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


def free_instance(first: int = 0, count: int = 40) -> int:
    """The first SITL instance number from ``first`` whose ports are all free.

    Raises:
        SitlError: none of ``count`` instances is free.
    """
    for instance in range(first, first + count):
        if instance_free(instance):
            return instance
    raise SitlError(f"no free SITL instance in {first}..{first + count - 1}")


def log_tail(workdir: Path | None, lines: int) -> str:
    """The last ``lines`` lines of ``workdir/sitl.log`` (the launcher's and firmware's output)."""
    if workdir is None:
        return ""
    try:
        text = (workdir / "sitl.log").read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.splitlines()[-lines:])


def end_group(pgid: int, proc: subprocess.Popen[bytes] | None, grace: float) -> None:
    """SIGTERM the process group, wait up to ``grace`` s, then SIGKILL what is left."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGTERM)
    deadline = time.monotonic() + grace
    if proc is not None:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=grace)
    while time.monotonic() < deadline:  # the firmware itself, if the launcher went first
        try:
            os.killpg(pgid, 0)
        except (ProcessLookupError, PermissionError):
            break
        time.sleep(0.05)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGKILL)
    if proc is not None and proc.poll() is None:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=5.0)


@functools.cache
def pdeathsig_prefix() -> tuple[str, ...]:
    """A command prefix that has the kernel SIGTERM the launcher if this process dies.

    This covers the one case a ``stop`` cannot: the process killed outright (SIGKILL, or
    SIGTERM from a CI runner); the launcher's own trap then ends the firmware. It uses
    util-linux ``setpriv --pdeathsig`` (Linux) and is empty where that is missing. The signal
    follows the death of the *thread* that started the process, so start SITL from a thread
    that outlives it (pytest fixtures and asyncio's main loop run in the main thread).
    """
    setpriv = shutil.which("setpriv")
    if sys.platform != "linux" or setpriv is None:
        return ()
    try:
        usage = subprocess.run(
            [setpriv, "--help"], capture_output=True, text=True, timeout=5, check=False
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return ()
    return (setpriv, "--pdeathsig", "TERM") if "--pdeathsig" in usage else ()
