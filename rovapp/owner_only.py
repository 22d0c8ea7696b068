"""Reading a secret from a file only its owner may read (signing key, console token).

One implementation of the checks both secrets need, on the file that was actually opened (no
check-then-open race): a regular file, not a symlink, no group or other permission bits, owned
by the process's user, not larger than a bound.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

__all__ = ["read_owner_only"]


def read_owner_only(
    path: str | Path,
    *,
    what: str,
    refusing: str,
    max_bytes: int,
    error: Callable[[str], Exception],
) -> bytes:
    """The bytes of ``path`` after the owner-only checks.

    Args:
        path: the file.
        what: how messages name it (``"signing key file /etc/rovapp/key"``).
        refusing: what is refused when the permissions are wrong (``"refusing to start"``).
        max_bytes: a larger file is refused.
        error: builds the exception raised, from its message.

    Raises:
        Exception: ``error(message)``: missing, unreadable, not a regular file, group or others
            may access it, owned by another user, or larger than ``max_bytes``.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        raise error(f"{what}: not found") from None
    except OSError as exc:
        raise error(f"{what}: cannot open: {exc.strerror}") from None
    try:
        st = os.fstat(fd)  # of the file we opened: no check-then-open race
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{what}: not a regular file")
        if st.st_mode & 0o077:
            mode = stat.S_IMODE(st.st_mode)
            raise error(
                f"{what} has mode {mode:04o}: group or others may read it; {refusing}."
                f" Fix: chmod 600 {path}"
            )
        if st.st_uid != os.geteuid():
            raise error(
                f"{what} is owned by uid {st.st_uid}, not by us ({os.geteuid()}); {refusing}"
            )
        raw = os.read(fd, max_bytes + 1)
    finally:
        os.close(fd)
    if len(raw) > max_bytes:
        raise error(f"{what}: larger than {max_bytes} bytes")
    return raw
