"""MAVLink 2 signing of the emulated autopilot, as ArduPilot does it (``GCS_Signing.cpp``).

With a key, ArduPilot signs everything it sends and its parsers drop every incoming frame that
is unsigned, signed with another key, or replayed — silently: no ACK, no STATUSTEXT, the
command just does not happen. The exceptions are its ``accept_list`` (RADIO_STATUS and RADIO,
which a telemetry radio injects unsigned) and channel 0, "assumed to be secure" (USB on a flight
controller, SERIAL0 = TCP 5760 in SITL): there everything unsigned is accepted.
The signing state (key, timestamp, per-stream timestamps) is shared by all links, as ArduPilot
shares ``signing_streams``, so a frame captured on one link cannot be replayed on another.

Timestamps: ArduPilot starts one minute past the timestamp it last saved (it saves every 30 s),
raises it from GPS time when it has a fix, and follows the newest timestamp it accepted. Here
the owner passes the start (``rovapp sim``: the wall clock) and :meth:`AutopilotSigning.tick`
keeps it at least as far on as the emulator's own clock has moved — a vehicle with a clock.

Kept apart from the emulator's loop: the emulator only asks this module for its parsers and
hands it its packer once; nothing here runs per tick but one comparison.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.safety.signing import (
    ARDUPILOT_UNSIGNED_OK,
    TICKS_PER_S,
    SigningCounters,
    VerifyingMAVLink,
    make_signing,
)

__all__ = ["AutopilotSigning"]


class AutopilotSigning:
    """Signing of one emulated autopilot: verifying parsers, a signing packer, counters.

    Args:
        key: the 32-byte secret.
        timestamp: signing timestamp at ``boot_time`` (10 µs units since 2015-01-01 UTC).
        boot_time: clock time the timestamp refers to.
        link_id: the link id the autopilot signs with (ArduPilot: its channel number; the
            emulator sends the same frames on every link, so one id).
        trusted_links: a predicate naming the links treated as ArduPilot's channel 0
            (unsigned accepted); default none.
    """

    def __init__(
        self,
        key: bytes,
        *,
        timestamp: int,
        boot_time: float = 0.0,
        link_id: int = 0,
        trusted_links: Any = None,
    ) -> None:
        self.state = make_signing(key, link_id=link_id, timestamp=timestamp, sign_outgoing=True)
        self.counters = SigningCounters()
        self._start = timestamp
        self._boot = boot_time
        self._trusted = trusted_links

    def parser(self, link: Any, sysid: int, compid: int) -> Any:
        """A verifying parser for client ``link``, sharing this autopilot's signing state."""
        trusted = self._trusted is not None and bool(self._trusted(link))
        return VerifyingMAVLink(
            sysid,
            compid,
            signing=self.state,
            counters=self.counters,
            accept_unsigned=None if trusted else ARDUPILOT_UNSIGNED_OK,
        )

    def sign_with(self, mav: mavlink.MAVLink) -> None:
        """Make ``mav`` (the emulator's packer) sign every frame it packs."""
        mav.signing = self.state

    def tick(self, now: float) -> None:
        """Keep the timestamp at least at the start plus the time since boot."""
        clock_ts = self._start + int((now - self._boot) * TICKS_PER_S)
        self.state.timestamp = max(self.state.timestamp, clock_ts)

    @property
    def timestamp(self) -> int:
        """The timestamp the next frame is signed with."""
        return int(self.state.timestamp)
