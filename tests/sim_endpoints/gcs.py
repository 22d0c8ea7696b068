"""A tiny GCS for tests: encodes as sysid 255 / compid 190, decodes what the vehicle sends."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.sim.transports import MemoryDatagramEnd


class Gcs:
    def __init__(self, link: MemoryDatagramEnd, sysid: int = 255, compid: int = 190) -> None:
        self.link = link
        self.enc = mavlink.MAVLink(None, sysid, compid)
        self.parser = mavlink.MAVLink(None, sysid, compid)
        self.raw: list[bytes] = []
        self.messages: list[Any] = []
        self.by_type: dict[str, list[Any]] = defaultdict(list)

    def send(self, msg: Any) -> None:
        self.link.send_nowait(bytes(msg.pack(self.enc)))

    def pump(self) -> list[Any]:
        new: list[Any] = []
        while (data := self.link.recv_nowait()) is not None:
            self.raw.append(data)
            for msg in self.parser.parse_buffer(data) or ():
                new.append(msg)
                self.messages.append(msg)
                self.by_type[msg.get_type()].append(msg)
        return new

    def last(self, mtype: str) -> Any:
        self.pump()
        return self.by_type[mtype][-1]

    def texts(self) -> list[str]:
        self.pump()
        return [m.text for m in self.by_type["STATUSTEXT"]]

    # -- commands ----------------------------------------------------------------------

    def command(self, command: int, *params: float, target: int = 1) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.enc.command_long_encode(target, 1, command, 0, *p))

    def ack(self, command: int) -> int | None:
        self.pump()
        acks = [m.result for m in self.by_type["COMMAND_ACK"] if m.command == command]
        return acks[-1] if acks else None

    def arm(self) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def set_mode(self, mode: int) -> None:
        self.command(mavlink.MAV_CMD_DO_SET_MODE, 1, mode)

    def heartbeat(self) -> None:
        self.send(self.enc.heartbeat_encode(6, 8, 0, 0, 4))

    def rc(self, *chans: int) -> None:
        values = list(chans) + [1500] * (8 - len(chans))
        self.send(self.enc.rc_channels_override_encode(1, 1, *values))

    def manual(self, x: int = 0, y: int = 0, z: int = 500, r: int = 0, target: int = 1) -> None:
        self.send(self.enc.manual_control_encode(target, x, y, z, r, 0))
