"""The real ArduSub firmware (SITL) as a test tool: find it, start it, stop it; its constants.

See :mod:`rovapp.testing_sitl` for the whole picture.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import time
import weakref
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Self

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from rovapp.sim.sitl.instances import SitlError, SitlPorts, free_instance, log_tail, sitl_ports
from rovapp.sim.sitl.instances import end_group as _end_group
from rovapp.sim.sitl.instances import instance_free as _instance_free
from rovapp.sim.sitl.instances import lock_instance as _lock_instance
from rovapp.sim.sitl.instances import pdeathsig_prefix as _pdeathsig_prefix

#: Environment variable naming the SITL launcher (a ``run-sitl`` script).
SITL_ENV = "ROVAPP_SITL"

#: RC input and output neutral (µs).
NEUTRAL_PWM = 1500
#: RC_CHANNELS_OVERRIDE value that hands a channel back to the RC receiver (channels 1-8).
#: ArduSub (measured): with a receiver the channel shows the receiver's value at once; with none
#: since boot (SIM_RC_FAIL=1, a BlueROV2 driven from the surface) it keeps the last override
#: until RC_OVERRIDE_TIME, as if nothing had been sent.
RC_RELEASE = 0
#: RC_CHANNELS_OVERRIDE value that leaves a channel as it is (any channel).
RC_IGNORE = 65535

#: ArduSub's channel map (1-based): the channels rovapp drives.
CHANNEL_THROTTLE = 3
CHANNEL_YAW = 4
CHANNEL_FORWARD = 5
CHANNEL_LATERAL = 6
ROVAPP_CHANNELS: tuple[int, ...] = (CHANNEL_THROTTLE, CHANNEL_YAW, CHANNEL_FORWARD, CHANNEL_LATERAL)


VEHICLE_IDS = (1, 1)  # the firmware's sysid / compid


class SitlTimeoutError(SitlError, TimeoutError):
    """A bounded wait ran out."""


class _BootExitError(SitlError):
    """The launcher exited before the firmware was ready."""


# --------------------------------------------------------------------------------------------
# Finding the launcher


def find_sitl() -> Path | None:
    """The SITL launcher named by ``$ROVAPP_SITL``, or None when unset or not a file.

    A relative path is taken relative to the current directory.
    """
    value = os.environ.get(SITL_ENV, "").strip()
    if not value:
        return None
    path = Path(value).expanduser()
    return path.resolve() if path.is_file() else None


def sitl_skip_reason() -> str:
    """Why SITL tests cannot run here, and how to enable them (for ``pytest.skip``)."""
    value = os.environ.get(SITL_ENV, "").strip()
    how = (
        f"set {SITL_ENV} to the path of a run-sitl launcher for an ArduSub SITL build "
        "(in ArduPilot's sources: ./waf configure --board sitl && ./waf sub; the launcher "
        "starts build/sitl/bin/ardusub with --serial0 tcp:0 --serial1 tcp:2 --serial2 tcp:3)"
    )
    if not value:
        return f"ArduSub SITL not configured: {how}"
    return f"ArduSub SITL launcher {SITL_ENV}={value!r} is not a file: {how}"


# --------------------------------------------------------------------------------------------
# The firmware process


def _read_heartbeat(port: int, timeout: float) -> bool:
    """Whether a HEARTBEAT from the vehicle arrives on ``port`` within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection(("127.0.0.1", port), timeout=min(timeout, 1.0))
    except OSError:
        return False
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    with sock:
        while (left := deadline - time.monotonic()) > 0:
            sock.settimeout(left)
            try:
                data = sock.recv(4096)
            except OSError:
                return False
            if not data:
                return False
            for msg in parser.parse_buffer(data) or ():
                src = (msg.get_srcSystem(), msg.get_srcComponent())
                if msg.get_type() == "HEARTBEAT" and src == VEHICLE_IDS:
                    return True
    return False


def accepts(port: int) -> bool:
    """Whether a TCP server on loopback ``port`` accepts a connection now."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=1.0):
            return True
    except OSError:
        return False


class SitlProcess:
    """The ArduSub SITL firmware, started by its launcher, as a context manager.

    ``with SitlProcess(find_sitl()) as sitl:`` picks a free instance (see :func:`free_instance`),
    starts the launcher in its own process group with ``SITL_INSTANCE``, ``SITL_SPEEDUP`` and a
    private ``SITL_WORKDIR``, and returns once all three TCP servers accept and SERIAL0 has sent a
    HEARTBEAT. Leaving the block (normally or by an exception) sends SIGTERM to the process group,
    waits up to ``stop_grace`` s and then SIGKILLs it, so nothing is left running; the work
    directory (eeprom, logs, the launcher's output) is removed.

    Args:
        launcher: the ``run-sitl`` script.
        instance: the SITL instance; None picks the first free one (retrying the next free one
            if the firmware exits during boot, e.g. because another process took the ports).
        speedup: ``SITL_SPEEDUP`` (1 = real time; the timing tests need 1).
        args: extra launcher arguments (e.g. ``["--model", "JSON:127.0.0.1"]``).
        boot_timeout: bound on the wait for the ports and the first HEARTBEAT (s).
        stop_grace: bound on the wait after SIGTERM before SIGKILL (s).
        env: extra environment for the launcher.
        params: parameters in effect from boot (e.g. ``{"SIM_RC_FAIL": 1}``: no RC receiver, as on
            a BlueROV2 driven from the surface). They are written to a defaults file layered over
            ``defaults`` with ``--defaults base,extra``; some (SIM_RC_FAIL) only act from boot.
        defaults: the launcher's own defaults file, needed with ``params``; default ``sub.parm``
            beside the launcher (as ``run-sitl`` uses).
    """

    def __init__(
        self,
        launcher: Path,
        *,
        instance: int | None = None,
        speedup: float = 1.0,
        args: Sequence[str] = (),
        boot_timeout: float = 30.0,
        stop_grace: float = 8.0,
        env: Mapping[str, str] | None = None,
        params: Mapping[str, float] | None = None,
        defaults: Path | None = None,
    ) -> None:
        self.launcher = Path(launcher)
        self.speedup = speedup
        self.args = tuple(args)
        self.boot_timeout = boot_timeout
        self.stop_grace = stop_grace
        self.env = dict(env or {})
        self.params = dict(params or {})
        self.defaults = defaults if defaults is not None else self.launcher.parent / "sub.parm"
        self._wanted_instance = instance
        self._instance: int | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._lock: IO[bytes] | None = None
        self._workdir: Path | None = None
        self._finalizer: weakref.finalize[Any, Any] | None = None
        #: Wall-clock time (time.time()) of the launch and of the first HEARTBEAT.
        self.started_at: float | None = None
        self.ready_at: float | None = None

    # -- properties

    @property
    def instance(self) -> int:
        """The SITL instance in use."""
        if self._instance is None:
            raise SitlError("SITL is not running")
        return self._instance

    @property
    def ports(self) -> SitlPorts:
        """The three MAVLink TCP ports (SERIAL0, SERIAL1, SERIAL2)."""
        return sitl_ports(self.instance)

    @property
    def pid(self) -> int:
        """The launcher's pid (also its process group id)."""
        if self._proc is None:
            raise SitlError("SITL is not running")
        return self._proc.pid

    @property
    def running(self) -> bool:
        """Whether the launcher is still running."""
        return self._proc is not None and self._proc.poll() is None

    def log_tail(self, lines: int = 40) -> str:
        """The last ``lines`` lines of the launcher's and firmware's output."""
        return log_tail(self._workdir, lines)

    # -- lifecycle

    def start(self) -> Self:
        """Start the firmware and wait until it is ready (see the class docstring).

        Raises:
            SitlError: the firmware exited or was not ready within ``boot_timeout``.
        """
        if self._proc is not None:
            raise SitlError("SITL already started")
        attempts = 1 if self._wanted_instance is not None else 3
        first = 0
        for attempt in range(attempts):
            instance = self._claim(first)
            try:
                self._launch(instance)
                self._wait_ready()
            except _BootExitError:
                self.stop()
                if attempt == attempts - 1:
                    raise
                first = instance + 1  # perhaps lost a race for the ports: try the next one
                continue
            except BaseException:
                self.stop()
                raise
            return self
        raise SitlError("unreachable")  # pragma: no cover

    def _claim(self, first: int) -> int:
        if self._wanted_instance is not None:
            self._lock = _lock_instance(self._wanted_instance)
            return self._wanted_instance
        for _ in range(40):
            instance = free_instance(first)
            lock = _lock_instance(instance)
            if lock is not None:
                if _instance_free(instance):
                    self._lock = lock
                    return instance
                lock.close()
            first = instance + 1
        raise SitlError("no free SITL instance")

    def _launch(self, instance: int) -> None:
        self._instance = instance
        self._workdir = Path(tempfile.mkdtemp(prefix=f"rovapp-sitl{instance}-"))
        env = dict(os.environ)
        env.update(self.env)
        env.update(
            SITL_INSTANCE=str(instance),
            SITL_SPEEDUP=f"{self.speedup:g}",
            SITL_WORKDIR=str(self._workdir),
        )
        cmd = [str(self.launcher), *self.args]
        if not os.access(self.launcher, os.X_OK):
            cmd = ["bash", *cmd]
        if self.params:
            if not self.defaults.is_file():
                raise SitlError(f"params need a defaults file to layer over: no {self.defaults}")
            extra = self._workdir / "boot.parm"
            extra.write_text("".join(f"{k} {v:g}\n" for k, v in self.params.items()))
            cmd += ["--defaults", f"{self.defaults.resolve()},{extra}"]
        cmd = [*_pdeathsig_prefix(), *cmd]
        with (self._workdir / "sitl.log").open("wb") as log:
            self.started_at = time.time()
            self._proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                start_new_session=True,  # its own process group, ended as a whole
            )
        self._finalizer = weakref.finalize(self, _end_group, self._proc.pid, None, 2.0)

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.boot_timeout
        ports = self.ports
        heartbeat = False
        while time.monotonic() < deadline:
            if not self.running:
                raise _BootExitError(
                    f"SITL exited during boot (code {self._proc and self._proc.returncode}):\n"
                    + self.log_tail()
                )
            if not heartbeat:
                heartbeat = _read_heartbeat(ports.serial0, min(2.0, deadline - time.monotonic()))
                if not heartbeat:
                    time.sleep(0.05)  # not accepting yet: poll again shortly
                    continue
            if accepts(ports.serial1) and accepts(ports.serial2):
                self.ready_at = time.time()
                return
            time.sleep(0.05)
        raise SitlTimeoutError(
            f"SITL instance {self._instance} not ready within {self.boot_timeout} s "
            f"(heartbeat seen: {heartbeat}):\n" + self.log_tail()
        )

    def stop(self) -> None:
        """End the launcher's process group (SIGTERM, then SIGKILL) and clean up; idempotent."""
        proc, self._proc = self._proc, None
        if proc is not None:
            _end_group(proc.pid, proc, self.stop_grace)
        if self._finalizer is not None:
            self._finalizer.detach()
            self._finalizer = None
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


# --------------------------------------------------------------------------------------------
# Records
