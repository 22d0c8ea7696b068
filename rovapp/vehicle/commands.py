"""Arm, disarm, mode and stream-rate commands of :class:`~rovapp.vehicle.link.VehicleLink`.

Kept apart from the link's transport and task handling; :class:`LinkCommands` is a mixin that
only uses the link's :meth:`command`, its session, clock, config and STATUSTEXT history.
"""

from __future__ import annotations

import functools
from collections import deque
from collections.abc import Callable
from typing import Any

from rovapp.clock import Clock
from rovapp.vehicle.config import VehicleConfig
from rovapp.vehicle.errors import CommandRejectedError, CommandTimeoutError
from rovapp.vehicle.session import MAV_RESULT_NAMES, AutopilotState, MavlinkSession, mode_number

__all__ = ["LinkCommands"]

_ACCEPTED = 0
_RETRYABLE_ARM = (1, 4)  # TEMPORARILY_REJECTED, FAILED ("Arm: Battery 1 unhealthy" at boot)
_MAV_CMD_ARM = 400
_MAV_CMD_DO_SET_MODE = 176
_MAV_CMD_SET_MESSAGE_INTERVAL = 511


class LinkCommands:
    """The command methods of the vehicle link (a mixin; see :class:`VehicleLink`)."""

    config: VehicleConfig
    clock: Clock
    session: MavlinkSession
    statustext: deque[tuple[float, int, str]]
    log: Any
    _stream_ids: dict[str, int]
    streams_requested: int

    async def command(
        self,
        what: str,
        command_id: int,
        build: Callable[[int], bytes],
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> int:
        """Send a command until its COMMAND_ACK arrives (implemented by the link)."""
        raise NotImplementedError

    async def _next_heartbeat(self, timeout_s: float) -> bool:
        raise NotImplementedError

    def _rejected(self, what: str, result: int, since: float) -> CommandRejectedError:
        texts = [text for stamp, _, text in self.statustext if stamp >= since]
        return CommandRejectedError(what, result, MAV_RESULT_NAMES.get(result, "?"), texts)

    async def arm(self, *, force: bool = False, confirm: bool = True) -> None:
        """Arm, retrying while ArduSub refuses (it does for ~2 s after boot).

        Raises:
            CommandRejectedError: still refused after ``arm_attempts`` tries, or DENIED/UNSUPPORTED.
            CommandTimeoutError: no ACK, or no armed HEARTBEAT within ``confirm_timeout_s``.
        """
        cfg = self.config
        for attempt in range(cfg.arm_attempts):
            since = self.clock.now()
            result = await self.command(
                "arm",
                _MAV_CMD_ARM,
                lambda c: self.session.arm_disarm(True, force=force, confirmation=c),
            )
            if result == _ACCEPTED:
                break
            if result not in _RETRYABLE_ARM or attempt == cfg.arm_attempts - 1:
                raise self._rejected("arm", result, since)
            await self.clock.sleep(cfg.arm_retry_interval_s)
        if confirm:
            await self._confirm("arm", lambda s: s.armed)
        self.log.info("armed")

    async def disarm(
        self,
        *,
        force: bool = False,
        confirm: bool = True,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> None:
        """Disarm (``force`` sets param2 = 21196); ``timeout_s``/``retries`` override config.

        Raises:
            CommandRejectedError: the autopilot refused.
            CommandTimeoutError: no ACK, or no disarmed HEARTBEAT within ``confirm_timeout_s``.
        """
        since = self.clock.now()
        result = await self.command(
            "disarm",
            _MAV_CMD_ARM,
            lambda c: self.session.arm_disarm(False, force=force, confirmation=c),
            timeout_s=timeout_s,
            retries=retries,
        )
        if result != _ACCEPTED:
            raise self._rejected("disarm", result, since)
        if confirm:
            await self._confirm("disarm", lambda s: not s.armed)
        self.log.info("disarmed")

    async def set_mode(self, name: str, *, confirm: bool = True) -> None:
        """Set an ArduSub flight mode with MAV_CMD_DO_SET_MODE (custom-mode flag set).

        Raises:
            ValueError: not an ArduSub mode name.
            CommandRejectedError: e.g. 4 FAILED "Mode change failed: POSHOLD requires position".
            CommandTimeoutError: no ACK, or no HEARTBEAT in the new mode in ``confirm_timeout_s``.
        """
        number = mode_number(name)
        since = self.clock.now()
        what = f"set mode {name.upper()}"
        result = await self.command(
            what, _MAV_CMD_DO_SET_MODE, lambda c: self.session.set_mode(number, confirmation=c)
        )
        if result != _ACCEPTED:
            raise self._rejected(what, result, since)
        if confirm:
            await self._confirm(what, lambda s: s.custom_mode == number)
        self.log.info("mode set", mode=name.upper())

    async def request_streams(self) -> dict[str, int]:
        """Request every configured stream rate with SET_MESSAGE_INTERVAL.

        Returns:
            MAV_RESULT per message name (``-1`` when no ACK came).
        """
        results: dict[str, int] = {}
        for name, hz in self.config.streams.items():
            msg_id = self._stream_ids[name]
            try:
                results[name] = await self.command(
                    f"stream {name}",
                    _MAV_CMD_SET_MESSAGE_INTERVAL,
                    functools.partial(self._interval_frame, msg_id, hz),
                )
            except CommandTimeoutError:
                results[name] = -1
        bad = {k: v for k, v in results.items() if v != _ACCEPTED}
        if bad:
            self.log.warning("stream requests not accepted", results=bad)
        self.streams_requested += 1
        return results

    def _interval_frame(self, msg_id: int, hz: float, confirmation: int) -> bytes:
        return self.session.set_message_interval(msg_id, hz, confirmation)

    async def _confirm(self, what: str, predicate: Callable[[AutopilotState], bool]) -> None:
        # ArduSub shows a new arm state or mode only in its next 1 Hz HEARTBEAT (contract:
        # 0.29-1.0 s after the ACK), so an ACK alone does not mean the vehicle is there yet.
        deadline = self.clock.now() + self.config.confirm_timeout_s
        while True:
            state = self.session.autopilot
            if state is not None and predicate(state):
                return
            remaining = deadline - self.clock.now()
            if remaining <= 0 or not await self._next_heartbeat(remaining):
                raise CommandTimeoutError(
                    f"{what} (HEARTBEAT confirmation)", self.config.confirm_timeout_s, 1
                )
