"""Commands, mode changes, stream requests and parameters, answered as ArduSub 4.7 does."""

from __future__ import annotations

from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.sim.autopilot.constants import MODE_NAMES, POSITION_MODES, Mode
from rovapp.sim.autopilot.host import CommandHost
from rovapp.sim.autopilot.telemetry import autopilot_version, build

__all__ = ["CommandHandler"]

M = mavlink
_FORCE: Final = 21196  # param2 magic of a forced arm/disarm
ACCEPTED: Final[int] = M.MAV_RESULT_ACCEPTED
DENIED: Final[int] = M.MAV_RESULT_DENIED
UNSUPPORTED: Final[int] = M.MAV_RESULT_UNSUPPORTED
FAILED: Final[int] = M.MAV_RESULT_FAILED


class CommandHandler:
    """Everything the emulator receives besides pilot input and heartbeats.

    Args:
        ap: the autopilot whose state the commands change (the emulator).
    """

    def __init__(self, ap: CommandHost) -> None:
        self._ap = ap

    def _for_us(self, msg: Any, *, component: bool = True) -> bool:
        sysid = self._ap.settings.sysid
        if msg.target_system not in (0, sysid):
            return False  # contract: a command to target_system=2 gets no ACK at all
        return not component or msg.target_component in (0, self._ap.settings.compid)

    def handle(self, mtype: str, msg: Any, now: float) -> None:
        """Dispatch one decoded message; unknown types are ignored like ArduSub does."""
        if mtype in ("COMMAND_LONG", "COMMAND_INT"):
            if not self._for_us(msg):
                return
            if mtype == "COMMAND_LONG":
                params = (
                    msg.param1,
                    msg.param2,
                    msg.param3,
                    msg.param4,
                    msg.param5,
                    msg.param6,
                    msg.param7,
                )
            else:
                params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
            result = self._command(msg.command, params, now)
            self._ap.send(
                M.MAVLink_command_ack_message(
                    msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                )
            )
        elif mtype == "SET_MODE":
            # SET_MODE changes the mode but gets no COMMAND_ACK (contract §3)
            if msg.target_system == self._ap.settings.sysid and msg.base_mode & 1:
                self._change_mode(int(msg.custom_mode))
        elif mtype == "REQUEST_DATA_STREAM":
            if self._for_us(msg, component=False):
                self._ap.streams.request_data_stream(
                    msg.req_stream_id, msg.req_message_rate, bool(msg.start_stop), now
                )
        elif mtype == "PARAM_REQUEST_READ":
            if self._for_us(msg, component=False):
                self._param_read(msg)
        elif mtype == "PARAM_REQUEST_LIST":
            if self._for_us(msg, component=False):
                for i, name in enumerate(self._ap.params.names()):
                    self._param_value(name, i)
        elif mtype == "PARAM_SET" and self._for_us(msg, component=False):
            name = _name(msg.param_id)
            if self._ap.params.set(name, msg.param_value):
                self._param_value(name, 65535)

    def _param_read(self, msg: Any) -> None:
        names = self._ap.params.names()
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._param_value(names[msg.param_index], msg.param_index)
            return
        name = _name(msg.param_id)
        if name in self._ap.params:  # an unknown name gets no reply at all (contract §0)
            self._param_value(name, 65535)

    def _param_value(self, name: str, index: int) -> None:
        p = self._ap.params
        self._ap.send(
            M.MAVLink_param_value_message(
                name.encode("ascii"), float(p[name]), p.type_of(name), len(p), index
            )
        )

    def _command(self, command: int, p: tuple[float, ...], now: float) -> int:
        ap = self._ap
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(p[0], p[1], now)
        if command == M.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return DENIED
            return self._change_mode(int(p[1]))
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = ap.streams.set_interval(int(p[0]), p[1], now)
            return ACCEPTED if ok else FAILED
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            interval = ap.streams.interval(int(p[0]))
            us = (
                0
                if not ap.streams.streamable(int(p[0]))
                else -1
                if interval is None
                else round(interval * 1e6)
            )
            ap.send(M.MAVLink_message_interval_message(int(p[0]), us))
            return ACCEPTED
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(int(p[0]), now)
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            ap.send(autopilot_version())
            return ACCEPTED
        return UNSUPPORTED

    def _request_message(self, msg_id: int, now: float) -> int:
        ap = self._ap
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            ap.send(autopilot_version())
            return ACCEPTED
        msg = build(msg_id, ap.context(now))
        if msg is None:
            return FAILED
        ap.send(msg)
        return ACCEPTED

    def _arm_disarm(self, arm: float, magic: float, now: float) -> int:
        ap = self._ap
        forced = round(magic) == _FORCE
        if round(arm) == 1:
            if not ap.armed and not forced and not ap.booted(now):
                ap.statustext(M.MAV_SEVERITY_CRITICAL, "Arm: Battery 1 unhealthy")
                return FAILED
            ap.arm(now)
            return ACCEPTED
        if round(arm) == 0:
            ap.disarm()
            return ACCEPTED
        return DENIED

    def _change_mode(self, mode: int) -> int:
        ap = self._ap
        name = MODE_NAMES.get(mode)
        if name is None:
            ap.statustext(M.MAV_SEVERITY_WARNING, f"No such mode {mode}")
            return FAILED
        if mode in POSITION_MODES:
            # the simulated vehicle has no horizontal position source (no GPS, no DVL)
            ap.statustext(M.MAV_SEVERITY_WARNING, f"Mode change failed: {name} requires position")
            return FAILED
        if mode == Mode.SURFTRAK:
            ap.statustext(M.MAV_SEVERITY_INFO, "waiting for a rangefinder reading")
        ap.set_mode(mode, announce=True)
        return ACCEPTED


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")
