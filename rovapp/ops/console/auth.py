"""Who may send mission commands to the console: the token file and the per-request check.

Two modes, chosen by ``[ops.console] token_file``:

* **token**: every command needs ``Authorization: Bearer <token>``; the token is the file's
  content (whitespace stripped), read once at start. The file must be owner-only, like the
  MAVLink signing key (:func:`rovapp.safety.signing.load_signing_key`).
* **loopback** (no token file; the config allows it only on a loopback address): commands are
  taken from loopback clients only, and only when the ``Host`` header names a loopback address and
  the ``Origin`` header, if the browser sends one, is that same host. A page from elsewhere that
  the operator has open cannot post a command (its ``Origin`` differs), nor reach us through a
  name that resolves to 127.0.0.1 (DNS rebinding: its ``Host`` is not loopback).
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from rovapp.errors import RovappError
from rovapp.ops.config import is_loopback_host
from rovapp.owner_only import read_owner_only

__all__ = ["MIN_TOKEN_LENGTH", "ConsoleTokenError", "Verdict", "check_command", "load_token"]

#: A shorter token is refused: `openssl rand -hex 32` gives 64 characters.
MIN_TOKEN_LENGTH = 16
_MAX_TOKEN_FILE = 4096


class ConsoleTokenError(RovappError):
    """The console's token file is missing, unreadable, not owner-only or too short."""


def load_token(path: str | Path) -> str:
    """The bearer token in ``path`` (its text, whitespace stripped).

    Raises:
        ConsoleTokenError: missing, not a regular file, group/other may access it, not owned by
            us, empty, too short or too large.
    """
    where = f"[ops.console] token_file {path}"
    raw = read_owner_only(
        path,
        what=where,
        refusing="refusing to serve commands",
        max_bytes=_MAX_TOKEN_FILE,
        error=ConsoleTokenError,
    )
    try:
        token = raw.decode("ascii").strip()
    except UnicodeDecodeError:
        raise ConsoleTokenError(f"{where}: not ASCII text") from None
    if len(token) < MIN_TOKEN_LENGTH or any(ch.isspace() for ch in token):
        raise ConsoleTokenError(
            f"{where}: the token must be one word of at least {MIN_TOKEN_LENGTH} characters"
            " (e.g. the output of: openssl rand -hex 32)"
        )
    return token


@dataclass(frozen=True, slots=True)
class Verdict:
    """The answer to "may this request send a command?"."""

    allowed: bool
    status: int = 200  # 401 (token missing or wrong) or 403 (loopback mode: not from here)
    reason: str = ""


def _host_name(host_header: str) -> str:
    """The name part of a ``Host`` header (``[::1]:8089`` → ``::1``, ``a:80`` → ``a``)."""
    if host_header.startswith("["):
        return host_header[1:].split("]", 1)[0]
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header


def check_command(
    token: str | None,
    authorization: str | None,
    remote: str | None,
    host_header: str | None,
    origin: str | None,
) -> Verdict:
    """Whether a command request may go through (see the module docstring for the rules).

    Args:
        token: the configured token, or ``None`` in loopback mode.
        authorization: the request's ``Authorization`` header.
        remote: the client's address.
        host_header: the request's ``Host`` header.
        origin: the request's ``Origin`` header (browsers send it with a cross-site POST).
    """
    if token is not None:
        scheme, _, given = (authorization or "").partition(" ")
        if scheme.lower() != "bearer" or not given.strip():
            return Verdict(False, 401, "missing bearer token")
        if not hmac.compare_digest(given.strip().encode(), token.encode()):
            return Verdict(False, 401, "wrong bearer token")
        return Verdict(True)
    if remote is None or not is_loopback_host(remote):
        return Verdict(False, 403, "no token file: commands only from loopback clients")
    if not host_header or not is_loopback_host(_host_name(host_header)):
        return Verdict(False, 403, f"no token file: Host {host_header!r} is not a loopback name")
    # "null" is the opaque origin of a sandboxed frame or a file: page, never ours.
    same_origin = origin is not None and urlsplit(origin).netloc.lower() == host_header.lower()
    if origin is not None and (origin == "null" or not same_origin):
        return Verdict(False, 403, f"no token file: cross-origin request from {origin!r}")
    return Verdict(True)
