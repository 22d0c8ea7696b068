"""One run's firmware: an instance, its JSON socket, the process, and all of it ended after.

``async with SitlSession(config) as sitl:`` claims a SITL instance, binds the JSON physics
socket, starts the firmware and, on the way out (normally, by an error or a cancellation), ends
the firmware's process group, closes the socket and releases the instance. The firmware's
MAVLink is then at :attr:`SitlSession.connection`, as a vehicle's would be.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import IO, Self

from rovapp.errors import ConfigError
from rovapp.sim.sitl.backend import ServoLink, open_servo_link
from rovapp.sim.sitl.config import SitlConfig, resolve_launcher
from rovapp.sim.sitl.firmware import Firmware
from rovapp.sim.sitl.instances import (
    SitlError,
    SitlPorts,
    free_instance,
    instance_free,
    json_port,
    lock_instance,
    sitl_ports,
)

__all__ = ["SitlSession"]


class SitlSession:
    """The firmware of one run as an async context manager (see the module docstring).

    Args:
        config: ``[sim.sitl]``.
        speedup: overrides ``config.speedup`` (``rovapp sim`` runs in real time: 1).
        file: the config file named by errors.
    """

    def __init__(
        self, config: SitlConfig, *, speedup: float | None = None, file: str = "[sim.sitl]"
    ) -> None:
        self.config = config
        self.speedup = config.speedup if speedup is None else speedup
        self.file = file
        self._instance: int | None = None
        self._lock: IO[bytes] | None = None
        self._link: ServoLink | None = None
        self._firmware: Firmware | None = None

    @property
    def instance(self) -> int:
        """The SITL instance in use."""
        if self._instance is None:
            raise SitlError("the SITL session is not open")
        return self._instance

    @property
    def ports(self) -> SitlPorts:
        """The firmware's MAVLink TCP ports (SERIAL0-2)."""
        return sitl_ports(self.instance)

    @property
    def connection(self) -> str:
        """The ``[vehicle] connection`` that reaches the firmware (SERIAL0, TCP)."""
        return f"tcp:127.0.0.1:{self.ports.serial0}"

    @property
    def link(self) -> ServoLink:
        """The JSON physics socket."""
        if self._link is None:
            raise SitlError("the SITL session is not open")
        return self._link

    @property
    def firmware(self) -> Firmware:
        """The firmware process."""
        if self._firmware is None:
            raise SitlError("the SITL session is not open")
        return self._firmware

    def _claim(self) -> int:
        wanted = self.config.instance
        if wanted is not None:
            self._lock = lock_instance(wanted)
            if self._lock is None or not instance_free(wanted):
                raise SitlError(
                    f"{self.file}: sim.sitl.instance = {wanted}: its ports are in use "
                    "(another SITL or rovapp run); choose another or leave it unset"
                )
            return wanted
        first = 0
        for _ in range(40):
            instance = free_instance(first)
            lock = lock_instance(instance)
            if lock is not None:
                if instance_free(instance):
                    self._lock = lock
                    return instance
                lock.close()
            first = instance + 1
        raise SitlError("no free SITL instance (every port set 0..39 is in use)")

    async def __aenter__(self) -> Self:
        """Claim an instance, bind the socket, start the firmware."""
        launcher = resolve_launcher(self.config, self.file)
        defaults = None
        if self.config.defaults.strip():
            defaults = resolve_path(self.config.defaults, "sim.sitl.defaults", self.file)
        self._instance = self._claim()
        try:
            self._link = await open_servo_link(json_port(self._instance))
            self._firmware = Firmware(
                launcher,
                instance=self._instance,
                speedup=self.speedup,
                frame_rate_hz=self.config.frame_rate_hz,
                params=dict(self.config.params),
                defaults=defaults,
            )
            await self._firmware.start()
        except BaseException:
            await self._close()
            raise
        return self

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """End the firmware, close the socket, release the instance."""
        await self._close()

    async def _close(self) -> None:
        if self._firmware is not None:
            await self._firmware.stop()
        if self._link is not None:
            self._link.close()
        if self._lock is not None:
            self._lock.close()
            self._lock = None


def resolve_path(value: str, key: str, file: str) -> Path:
    """``value`` as an existing file.

    Raises:
        ConfigError: it does not exist.
    """
    path = Path(value).expanduser()
    if not path.is_file():
        raise ConfigError(file, f"{key} = {value!r}: no such file")
    return path.resolve()
