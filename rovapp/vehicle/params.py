"""Autopilot parameters read at set-up, and the RC_OVERRIDE_TIME check before arming.

rovapp's promise "link killed → thrusters neutral within ``rc_override_time_max_s``" is kept by
ArduSub, not by us: once nothing we send arrives, ArduSub holds our last RC override for
``RC_OVERRIDE_TIME`` seconds (default 3 s, contract §4) and only then returns the sticks to
neutral. So before arming, :func:`check_rc_override_time` reads the parameter
(PARAM_REQUEST_READ → PARAM_VALUE) and, per ``[vehicle] rc_override_time_check``, logs a
structured warning or refuses to arm when it breaks the promise (docs/vehicle-link.md).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from typing import TYPE_CHECKING, Any

from rovapp.vehicle.errors import CommandTimeoutError, VehicleError

if TYPE_CHECKING:
    from rovapp.vehicle.link import VehicleLink

__all__ = ["ParamCheckError", "check_rc_override_time", "read_param"]

RC_OVERRIDE_TIME = "RC_OVERRIDE_TIME"


class ParamCheckError(VehicleError):
    """A vehicle parameter breaks what rovapp relies on; arming refused (exit status 1)."""


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).rstrip("\x00")


async def read_param(
    link: VehicleLink, name: str, *, timeout_s: float | None = None, retries: int | None = None
) -> float:
    """Read one autopilot parameter by name.

    ArduSub answers PARAM_REQUEST_READ with one PARAM_VALUE and an unknown name with nothing
    at all (contract §0), so silence after every resend is a timeout, not a zero.

    Raises:
        CommandTimeoutError: no PARAM_VALUE for ``name`` after ``1 + retries`` requests.
    """
    from rovapp.vehicle.link import wait_with_clock  # noqa: PLC0415 - link imports us lazily

    timeout_s = link.config.command_timeout_s if timeout_s is None else timeout_s
    retries = link.config.command_retries if retries is None else retries
    loop = asyncio.get_running_loop()
    target = link.session.target_system, link.session.target_component
    for _ in range(retries + 1):
        fut: asyncio.Future[float] = loop.create_future()

        def on_message(msg: Any, _now: float, fut: asyncio.Future[float] = fut) -> None:
            if (
                msg.get_type() == "PARAM_VALUE"
                and (msg.get_srcSystem(), msg.get_srcComponent()) == target
                and _name(msg.param_id) == name
                and not fut.done()
            ):
                fut.set_result(float(msg.param_value))

        link.listeners.append(on_message)
        try:
            await link.send(link.session.param_request_read(name))
            value = await wait_with_clock(fut, timeout_s, link.clock)
        finally:
            with contextlib.suppress(ValueError):
                link.listeners.remove(on_message)
        if value is not None:
            return value
    raise CommandTimeoutError(f"read parameter {name}", timeout_s, retries + 1)


async def check_rc_override_time(link: VehicleLink, log: Any) -> float | None:
    """Read RC_OVERRIDE_TIME and act on it per ``[vehicle] rc_override_time_check``.

    The value breaks the promise when it is above ``rc_override_time_max_s`` or negative
    (ArduSub: overrides never expire); 0 disables RC override altogether, so rovapp could not
    drive. Unreadable counts as breaking it (we cannot know). Shorter than two output periods
    only warns: overrides may lapse between our frames.

    Returns:
        The value read (``None`` when the check is off or the parameter could not be read).

    Raises:
        ParamCheckError: the check is ``"refuse"`` and the value breaks the promise.
    """
    cfg = link.config
    action = cfg.rc_override_time_check
    if action == "off":
        return None
    limit = cfg.rc_override_time_max_s
    try:
        value: float | None = await read_param(link, RC_OVERRIDE_TIME)
    except CommandTimeoutError as exc:
        value, problem = None, f"cannot read it ({exc})"
    else:
        assert value is not None
        if value == 0:
            problem = "0 disables RC override: the vehicle would ignore every command we send"
        elif value < 0 or math.isinf(value):
            problem = f"{value:g} means overrides never expire: a dead link keeps driving"
        elif value > limit:
            problem = (
                f"{value:g} s: after a link loss ArduSub keeps driving on our last command for"
                f" {value:g} s, longer than the {limit:g} s rovapp promises"
            )
        else:
            period = 1.0 / cfg.output.rate_hz
            if value < 2 * period:
                # allowed, but an override may expire before the next one arrives: twitching
                log.warning("rc_override_time_short", value_s=value, output_period_s=period)
            else:
                log.info("rc_override_time_ok", value_s=value, max_s=limit)
            return value
    fix = (
        f"set the vehicle parameter RC_OVERRIDE_TIME to at most {limit:g} (e.g. MAVProxy"
        f" 'param set RC_OVERRIDE_TIME {limit:g}'), or raise [vehicle] rc_override_time_max_s"
    )
    if action == "refuse":
        log.error("rc_override_time_refused", value_s=value, max_s=limit, problem=problem, fix=fix)
        raise ParamCheckError(f"RC_OVERRIDE_TIME {problem}; refusing to arm. Fix: {fix}")
    log.warning("rc_override_time_too_long", value_s=value, max_s=limit, problem=problem, fix=fix)
    return value
