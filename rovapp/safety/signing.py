"""MAVLink 2 signing: the key file (owner-only or refused) and the session set-up.

The key file holds 32 raw bytes, 64 hex digits, or a passphrase; a passphrase becomes
``SHA-256(passphrase)`` as in MAVProxy's ``signing setup`` and QGroundControl, so the same
phrase configures the autopilot. A key readable by anyone but its owner is refused: whoever can
read it can drive the vehicle.
"""

from __future__ import annotations

import hashlib
import os
import stat
import time
from pathlib import Path
from typing import Any

from rovapp.errors import RovappError

__all__ = [
    "SigningKeyError",
    "enable_signing",
    "key_from_bytes",
    "load_signing_key",
    "signing_timestamp",
]

#: Seconds from the Unix epoch to the MAVLink signing epoch, 2015-01-01 00:00:00 UTC.
_SIGNING_EPOCH = 1420070400
_MAX_KEY_FILE = 4096


class SigningKeyError(RovappError):
    """The signing key file is missing, unreadable, malformed or not owner-only."""


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte signing key in ``path``.

    Raises:
        SigningKeyError: missing, not a regular file, group/other may access it, not owned by
            us, or empty/too large.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {path}: not found") from None
    except OSError as exc:
        raise SigningKeyError(f"signing key file {path}: cannot open: {exc.strerror}") from None
    try:
        st = os.fstat(fd)  # of the file we opened: no check-then-open race
        if not stat.S_ISREG(st.st_mode):
            raise SigningKeyError(f"signing key file {path}: not a regular file")
        if st.st_mode & 0o077:
            mode = stat.S_IMODE(st.st_mode)
            raise SigningKeyError(
                f"signing key file {path} has mode {mode:04o}: group or others may read it;"
                f" refusing to start. Fix: chmod 600 {path}"
            )
        if st.st_uid != os.geteuid():
            raise SigningKeyError(
                f"signing key file {path} is owned by uid {st.st_uid}, not by us"
                f" ({os.geteuid()}); refusing to start"
            )
        raw = os.read(fd, _MAX_KEY_FILE + 1)
    finally:
        os.close(fd)
    if len(raw) > _MAX_KEY_FILE:
        raise SigningKeyError(f"signing key file {path}: larger than {_MAX_KEY_FILE} bytes")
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
