"""MAVLink 2 signing: the key file (owner-only or refused), the verifier, the session set-up.

The key file holds 32 raw bytes, 64 hex digits, or a passphrase; a passphrase becomes
``SHA-256(passphrase)`` as MAVProxy's ``signing setup`` makes it. QGroundControl 5 derives its
passphrase keys differently (PBKDF2 with its own salt): give it the 64 hex digits instead (its
"raw key"). A key readable by anyone but its owner is refused: whoever can read it can drive the
vehicle.

:class:`VerifyingMAVLink` is pymavlink's parser with the signature check done in the order of
the MAVLink C library that ArduPilot runs (``mavlink_signature_check``): the HMAC first, then the
replay rules. pymavlink 2.4 records a stream's timestamp *before* comparing the HMAC, so a single
forged frame with a far-future timestamp would make every later genuine frame of that stream
look like a replay (a denial of service by anyone on the tether), and every forged
``(link id, sysid, compid)`` would add a stream entry. The rules themselves are the library's:
a known stream must move its timestamp forward (a replayed frame is refused), a new stream may
start at most one minute behind our own timestamp, and our timestamp follows the newest one
accepted. Unsigned frames, and frames whose check failed, go to the accept-unsigned callback;
every refusal is counted by reason in :class:`SigningCounters`.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from collections.abc import Iterable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.errors import RovappError
from rovapp.owner_only import read_owner_only

__all__ = [
    "ARDUPILOT_UNSIGNED_OK",
    "NEW_STREAM_WINDOW",
    "SigningCounters",
    "SigningKeyError",
    "SigningMismatchError",
    "VerifyingMAVLink",
    "check_signing_mismatch",
    "enable_signing",
    "key_from_bytes",
    "load_signing_key",
    "make_signing",
    "signing_timestamp",
    "unsigned_hint",
]

#: Seconds from the Unix epoch to the MAVLink signing epoch, 2015-01-01 00:00:00 UTC.
_SIGNING_EPOCH = 1420070400
_MAX_KEY_FILE = 4096
#: Signing timestamp ticks per second (10 µs units).
TICKS_PER_S = 100_000
#: How far behind our own timestamp a new stream's first frame may be: one minute, as in the
#: MAVLink C library and pymavlink.
NEW_STREAM_WINDOW = 60 * TICKS_PER_S
#: What ArduPilot lets through unsigned on a signed link (``GCS_Signing.cpp`` ``accept_list``):
#: the telemetry radio's own RADIO_STATUS and RADIO, which carry no command.
ARDUPILOT_UNSIGNED_OK: frozenset[int] = frozenset(
    {mavlink.MAVLINK_MSG_ID_RADIO_STATUS, mavlink.MAVLINK_MSG_ID_RADIO}
)
_SIG_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN  # link id (1) + timestamp (6) + HMAC (6)


class SigningKeyError(RovappError):
    """The signing key file is missing, unreadable, malformed or not owner-only."""


class SigningMismatchError(RovappError):
    """The autopilot and rovapp do not share a signing key (or only one of them signs)."""


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte signing key in ``path``.

    Raises:
        SigningKeyError: missing, not a regular file, group/other may access it, not owned by
            us, or empty/too large.
    """
    raw = read_owner_only(
        path,
        what=f"signing key file {path}",
        refusing="refusing to start",
        max_bytes=_MAX_KEY_FILE,
        error=SigningKeyError,
    )
    return key_from_bytes(raw, str(path))


def key_from_bytes(raw: bytes, where: str = "key") -> bytes:
    """32 raw bytes as they are, 64 hex digits decoded, anything else hashed as a passphrase.

    Raises:
        SigningKeyError: empty.
    """
    if len(raw) == 32:
        return raw
    text = raw.strip()
    if not text:
        raise SigningKeyError(f"signing key file {where}: empty")
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    return hashlib.sha256(text).digest()


def signing_timestamp(now_s: float | None = None) -> int:
    """The MAVLink signing timestamp for Unix time ``now_s`` (10 µs units since 2015)."""
    t = time.time() if now_s is None else now_s
    return max(0, int((t - _SIGNING_EPOCH) * 100_000))


def enable_signing(session: Any, config: Any) -> None:
    """Load ``config.signing_key_file`` and switch ``session`` to signed MAVLink 2.

    Raises:
        SigningKeyError: see :func:`load_signing_key`.
    """
    key = load_signing_key(config.signing_key_file)
    session.enable_signing(
        key,
        link_id=config.signing_link_id,
        timestamp=signing_timestamp(),
        accept_unsigned=config.signing_accept_unsigned,
    )


@dataclass(slots=True)
class SigningCounters:
    """Frames seen by a verifying parser, by outcome (shared by all parsers of one endpoint).

    Attributes:
        good: signed with our key, timestamp acceptable.
        unsigned: unsigned (or MAVLink 1) and refused.
        bad_signature: signed, but not with our key (or altered on the way).
        replayed: correct HMAC, but the timestamp did not move forward on its stream.
        stale: correct HMAC, a new stream starting more than a minute behind our timestamp.
        let_through: refused by the checks above but accepted by the accept-unsigned rule.
    """

    good: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0
    stale: int = 0
    let_through: int = 0

    @property
    def rejected(self) -> int:
        """Frames dropped for their signature (all reasons)."""
        return self.unsigned + self.bad_signature + self.replayed + self.stale

    def as_dict(self) -> dict[str, int]:
        """The counters by name (for logs and status)."""
        return {f.name: int(getattr(self, f.name)) for f in fields(self)}


def make_signing(key: bytes, *, link_id: int, timestamp: int, sign_outgoing: bool) -> Any:
    """A pymavlink ``MAVLinkSigning`` state for ``key``; share it between the parsers of a link.

    Raises:
        ValueError: ``key`` is not 32 bytes, ``link_id`` not 0..255.
    """
    if len(key) != 32:
        raise ValueError(f"MAVLink signing key must be 32 bytes, got {len(key)}")
    if not 0 <= link_id <= 255:
        raise ValueError(f"MAVLink signing link id must be 0..255, got {link_id}")
    state = mavlink.MAVLinkSigning()
    state.secret_key = bytes(key)
    state.link_id = link_id
    state.timestamp = timestamp
    state.sign_outgoing = sign_outgoing
    return state


class VerifyingMAVLink(mavlink.MAVLink):  # type: ignore[misc]  # pymavlink is untyped here
    """pymavlink's codec with the C library's signature check (see the module docstring).

    Args:
        src_system: our sysid (for frames this parser would pack; it only parses).
        src_component: our component id.
        signing: the shared signing state (:func:`make_signing`).
        counters: where outcomes are counted (shared between parsers of one endpoint).
        accept_unsigned: message ids let through when the check fails; ``None`` accepts all
            (migration), an empty set none.
    """

    def __init__(
        self,
        src_system: int,
        src_component: int,
        *,
        signing: Any,
        counters: SigningCounters,
        accept_unsigned: Iterable[int] | None = (),
    ) -> None:
        super().__init__(None, srcSystem=src_system, srcComponent=src_component)
        self.robust_parsing = True
        self.signing = signing
        self.counters = counters
        self._accept: frozenset[int] | None = (
            None if accept_unsigned is None else frozenset(accept_unsigned)
        )
        self._failure: str | None = None
        # pymavlink calls this with the parser itself for unsigned frames and for frames whose
        # check failed; a plain function, so a state shared by several parsers serves them all.
        self.signing.allow_unsigned_callback = _unsigned_callback

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        """HMAC first, then the stream's timestamp; state changes only for a genuine frame."""
        state = self.signing
        block = bytes(msgbuf[-_SIG_LEN:])
        expected = hashlib.sha256(state.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, block[7:]):
            self._failure = "bad_signature"
            return False
        link_id = block[0]
        timestamp = int.from_bytes(block[1:7], "little")
        stream = (link_id, srcSystem, srcComponent)
        last = state.stream_timestamps.get(stream)
        if last is None:
            if timestamp + NEW_STREAM_WINDOW < state.timestamp:
                self._failure = "stale"
                return False
        elif timestamp <= last:
            self._failure = "replayed"
            return False
        state.stream_timestamps[stream] = timestamp
        state.timestamp = max(state.timestamp, timestamp)
        self.counters.good += 1
        return True


def _unsigned_callback(mav: Any, msg_id: int) -> bool:
    # Called right after a failed check_signature of the same parser, or for an unsigned frame.
    if not isinstance(mav, VerifyingMAVLink):
        return False
    reason, mav._failure = mav._failure or "unsigned", None
    counters = mav.counters
    if mav._accept is None or msg_id in mav._accept:
        counters.let_through += 1
        return True
    setattr(counters, reason, getattr(counters, reason) + 1)
    return False


def check_signing_mismatch(session: Any, now: float, config: Any) -> None:
    """Refuse to go on when only frames failing the signature check come from the link.

    Called while waiting for the first autopilot HEARTBEAT: if frames have been rejected for
    ``config.heartbeat_timeout_s`` and none passed, the keys differ (or the autopilot does not
    sign). Waiting longer would not help, and driving without our own telemetry is not an
    option, so this ends the start-up with what to fix.

    Raises:
        SigningMismatchError: see above.
    """
    counters: SigningCounters | None = getattr(session, "signing", None)
    first = getattr(session, "first_rejected_at", None)
    if counters is None or first is None or session.autopilot is not None:
        return
    if now - first < config.heartbeat_timeout_s or counters.good:
        return
    parts = []
    if counters.bad_signature:
        parts.append(f"{counters.bad_signature} signed with another key")
    if counters.unsigned:
        parts.append(f"{counters.unsigned} unsigned")
    if counters.replayed or counters.stale:
        parts.append(f"{counters.replayed + counters.stale} with old timestamps (replays?)")
    why = (
        "the autopilot signs with a different key"
        if counters.bad_signature
        else "the autopilot does not sign (set its key, or signing_accept_unsigned = true"
        " while migrating)"
        if counters.unsigned
        else "its signing timestamps went backwards"
    )
    raise SigningMismatchError(
        f"no autopilot frame passed the MAVLink signature check in"
        f" {now - first:.1f} s ({', '.join(parts)}): {why};"
        f" [vehicle] signing_key_file = {config.signing_key_file!r}"
    )


def unsigned_hint(session: Any) -> str:
    """Why an unsigned session's commands may go unanswered ('' when there is no sign of it)."""
    if getattr(session, "signing", None) is not None or not session.signed_frames_seen:
        return ""
    return (
        f"the autopilot signs its messages ({session.signed_frames_seen} signed frames seen)"
        " and ignores unsigned commands: set [vehicle] signing_key_file to its key"
    )
