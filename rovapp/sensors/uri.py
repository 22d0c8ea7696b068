"""``connect`` URIs: how a driver's config names its transport.

``udp:HOST:PORT`` (BlueOS exposes Ping devices this way), ``serial:DEVICE:BAUD``, ``i2c:BUS:ADDR``
(address decimal or ``0x..``) and ``mavlink:`` (telemetry fanned out by the vehicle link).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["ConnectSpec", "check_connect_uri", "parse_connect_uri"]

Kind = Literal["udp", "serial", "i2c", "mavlink"]


@dataclass(frozen=True, slots=True)
class ConnectSpec:
    """A parsed ``connect`` URI.

    Attributes:
        kind: the transport.
        host: UDP host.
        port: UDP port.
        device: serial device path.
        baud: serial baud rate.
        bus: I2C bus number (``/dev/i2c-<bus>``).
        address: 7-bit I2C address.
    """

    kind: Kind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0
    bus: int = 0
    address: int = 0

    def __str__(self) -> str:
        if self.kind == "udp":
            return f"udp:{self.host}:{self.port}"
        if self.kind == "serial":
            return f"serial:{self.device}:{self.baud}"
        if self.kind == "i2c":
            return f"i2c:{self.bus}:0x{self.address:02x}"
        return "mavlink:"


def _int(text: str, what: str, low: int, high: int) -> int:
    try:
        value = int(text, 0)
    except ValueError:
        msg = f"{what} must be an integer, got {text!r}"
        raise ValueError(msg) from None
    if not low <= value <= high:
        msg = f"{what} must be in {low}..{high}, got {value}"
        raise ValueError(msg)
    return value


def parse_connect_uri(uri: str) -> ConnectSpec:
    """Parse a ``connect`` URI.

    Raises:
        ValueError: the URI is malformed; the message says what is expected.
    """
    kind, _, rest = uri.partition(":")
    if kind == "udp":
        host, sep, port = rest.rpartition(":")
        if not sep or not host:
            msg = f"expected udp:HOST:PORT, got {uri!r}"
            raise ValueError(msg)
        return ConnectSpec("udp", host=host, port=_int(port, "UDP port", 1, 65535))
    if kind == "serial":
        device, sep, baud = rest.rpartition(":")
        if not sep or not device:
            msg = f"expected serial:DEVICE:BAUD, got {uri!r}"
            raise ValueError(msg)
        return ConnectSpec("serial", device=device, baud=_int(baud, "baud rate", 300, 4_000_000))
    if kind == "i2c":
        bus, sep, address = rest.partition(":")
        if not sep:
            msg = f"expected i2c:BUS:ADDRESS, got {uri!r}"
            raise ValueError(msg)
        return ConnectSpec(
            "i2c", bus=_int(bus, "I2C bus", 0, 255), address=_int(address, "I2C address", 3, 0x77)
        )
    if kind == "mavlink" and rest in ("", "vehicle"):
        return ConnectSpec("mavlink")
    msg = f"unknown connect URI {uri!r}: use udp:HOST:PORT, serial:DEVICE:BAUD, i2c:BUS:ADDR"
    raise ValueError(msg)


def check_connect_uri(uri: str, kinds: tuple[str, ...]) -> str:
    """Validate ``uri`` for a config field that accepts only the transports in ``kinds``.

    Raises:
        ValueError: malformed, or a transport this driver cannot use.
    """
    spec = parse_connect_uri(uri)
    if spec.kind not in kinds:
        msg = f"this driver connects over {' or '.join(k + ':' for k in kinds)}, not {spec.kind}:"
        raise ValueError(msg)
    return uri
