"""Sensor drivers and their transports.

Drivers (sensor plugins, entry-point group ``rovapp.sensors``): ``ping1d``
(:class:`~rovapp.sensors.ping1d.Ping1DDriver`), ``ping360``
(:class:`~rovapp.sensors.ping360.Ping360Driver`), ``compass_mavlink``, ``compass_nmea``,
``depth_mavlink``, ``bar30_i2c``. Transports: :mod:`rovapp.sensors.links` (UDP, serial),
:mod:`rovapp.sensors.i2c` (smbus2 in threads), :mod:`rovapp.sensors.mavlink_feed` (autopilot
telemetry from the bus); fakes fed with bytes in :mod:`rovapp.sensors.fakes`. See
``docs/sensors.md``.
"""

from __future__ import annotations

__all__: list[str] = []
