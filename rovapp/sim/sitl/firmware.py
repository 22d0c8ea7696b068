"""The firmware process of one run: started with the JSON physics model, ended as a group.

:class:`Firmware` starts either a launcher script (``run-sitl``: ArduPilot's options plus the
``SITL_INSTANCE``/``SITL_SPEEDUP``/``SITL_WORKDIR`` environment) or the bare ``ardusub`` binary
(then rovapp passes ``-I``, ``--speedup`` and the three TCP serial ports itself). It runs in
its own process group in a private work directory (eeprom, logs), which :meth:`Firmware.stop`
ends and removes; a finaliser and ``setpriv --pdeathsig`` cover an owner that dies first.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import shutil
import signal
import tempfile
import weakref
from pathlib import Path
from typing import Any

from rovapp.sim.sitl.instances import SitlError, end_group, log_tail, pdeathsig_prefix

__all__ = ["Firmware", "FirmwareExitedError"]


class FirmwareExitedError(SitlError):
    """The firmware ended while the run needed it."""


def _is_script(path: Path) -> bool:
    try:
        with path.open("rb") as handle:
            return handle.read(2) == b"#!"
    except OSError:
        return False


class Firmware:
    """ArduSub SITL with ``--model JSON:127.0.0.1`` for one run.

    Constructing it does no I/O; :meth:`start` launches, :meth:`stop` ends.

    Args:
        launcher: the ``ardusub`` binary or a launcher script (see the module docstring).
        instance: the SITL instance (ports + 10·N).
        speedup: ``--speedup``.
        frame_rate_hz: ``SIM_RATE_HZ`` from boot.
        params: further parameters from boot (layered over ``defaults``).
        defaults: the parameter defaults file; None: ``sub.parm`` beside the launcher.
    """

    def __init__(
        self,
        launcher: Path,
        *,
        instance: int,
        speedup: float,
        frame_rate_hz: int,
        params: dict[str, float] | None = None,
        defaults: Path | None = None,
    ) -> None:
        self.launcher = launcher
        self.instance = instance
        self.speedup = speedup
        self.params = {"SIM_RATE_HZ": float(frame_rate_hz), **(params or {})}
        self.defaults = defaults if defaults is not None else launcher.parent / "sub.parm"
        self._proc: asyncio.subprocess.Process | None = None
        self._workdir: Path | None = None
        self._finalizer: weakref.finalize[Any, Any] | None = None
        self.stopping = False

    @property
    def pid(self) -> int | None:
        """The launcher's pid, also its process group (None before :meth:`start`)."""
        return None if self._proc is None else self._proc.pid

    @property
    def returncode(self) -> int | None:
        """The exit status once the process ended, else None."""
        return None if self._proc is None else self._proc.returncode

    def command(self, workdir: Path) -> list[str]:
        """The command line :meth:`start` runs (``workdir`` holds the extra parameter file)."""
        if not self.defaults.is_file():
            raise SitlError(
                f"the firmware's parameter defaults {self.defaults} do not exist: set "
                "[sim.sitl] defaults to ArduPilot's Tools/autotest/default_params/sub.parm"
            )
        extra = workdir / "rovapp.parm"
        extra.write_text("".join(f"{k} {v:g}\n" for k, v in self.params.items()))
        layered = f"{self.defaults.resolve()},{extra}"
        cmd = [str(self.launcher), "--model", "JSON:127.0.0.1", "--defaults", layered]
        if _is_script(self.launcher):
            if not os.access(self.launcher, os.X_OK):
                cmd.insert(0, "bash")
        else:
            cmd += [
                f"-I{self.instance}",
                "--speedup",
                f"{self.speedup:g}",
                "--serial0",
                "tcp:0",
                "--serial1",
                "tcp:2",
                "--serial2",
                "tcp:3",
            ]
        return [*pdeathsig_prefix(), *cmd]

    async def start(self) -> None:
        """Launch the firmware; it then waits for the physics' answers (never blocks here).

        Raises:
            SitlError: already started, no defaults file, or the process cannot be started.
        """
        if self._proc is not None:
            raise SitlError("the firmware is already started")
        self._workdir = Path(tempfile.mkdtemp(prefix=f"rovapp-sitl{self.instance}-"))
        cmd = self.command(self._workdir)
        env = dict(os.environ)
        env.update(
            SITL_INSTANCE=str(self.instance),
            SITL_SPEEDUP=f"{self.speedup:g}",
            SITL_WORKDIR=str(self._workdir),
        )
        log = (self._workdir / "sitl.log").open("wb")
        try:
            self._proc = await asyncio.create_subprocess_exec(
                *cmd,
                stdin=asyncio.subprocess.DEVNULL,
                stdout=log,
                stderr=asyncio.subprocess.STDOUT,
                env=env,
                cwd=self._workdir,
                start_new_session=True,  # its own process group, ended as a whole
            )
        except OSError as exc:
            raise SitlError(f"cannot start the firmware {self.launcher}: {exc}") from exc
        finally:
            log.close()
        self._finalizer = weakref.finalize(self, end_group, self._proc.pid, None, 2.0)

    async def wait(self) -> int:
        """Wait for the process to end; its exit status."""
        if self._proc is None:
            raise SitlError("the firmware was not started")
        return await self._proc.wait()

    async def stop(self, grace: float = 5.0) -> None:
        """End the process group (SIGTERM, then SIGKILL after ``grace`` s); remove the files."""
        self.stopping = True
        proc = self._proc
        if proc is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGTERM)
                os.killpg(proc.pid, signal.SIGCONT)  # a stopped (stalled) group acts on it now
            try:
                await asyncio.wait_for(proc.wait(), grace)
            except TimeoutError:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(proc.pid, signal.SIGKILL)
                await proc.wait()
            # the launcher may go first: whatever is left of its group goes too
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
        if self._finalizer is not None:
            self._finalizer.detach()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None

    def log_tail(self, lines: int = 15) -> str:
        """The last ``lines`` lines of the firmware's output (empty once stopped)."""
        return log_tail(self._workdir, lines)
