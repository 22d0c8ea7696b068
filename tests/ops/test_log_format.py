"""``log_format = "auto"``: console lines on a terminal, JSON lines for journald and pipes.

The choice on real file descriptors (a pty, a pipe, a socket named by ``JOURNAL_STREAM`` as
systemd names the journal's), then ``rovapp run`` itself in a pty and in a pipe.
"""

from __future__ import annotations

import json
import os
import pty
import select
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

import pytest

from rovapp.logs import choose_format


def _journal_env(stream: TextIO) -> dict[str, str]:
    st = os.fstat(stream.fileno())
    return {"JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}", "INVOCATION_ID": "0123abcd"}


@pytest.fixture
def tty() -> Iterator[TextIO]:
    main, other = pty.openpty()
    with open(other, "w", encoding="utf-8") as stream:
        yield stream
    os.close(main)


def test_a_terminal_gets_console_lines(tty: TextIO) -> None:
    assert choose_format("auto", tty, {}) == "console"
    # a shell started from a unit inherits JOURNAL_STREAM; its terminal is still a terminal
    journal = socket.socketpair()
    with journal[0], journal[1], open(journal[0].fileno(), "w", closefd=False) as sock:
        assert choose_format("auto", tty, _journal_env(sock)) == "console"


def test_a_pipe_gets_json_lines() -> None:
    read, write = os.pipe()
    with open(write, "w") as stream, open(read):
        assert choose_format("auto", stream, {}) == "json"


def test_journald_gets_json_lines_and_explicit_formats_win(tty: TextIO) -> None:
    ours, journald = socket.socketpair()
    with ours, journald, open(ours.fileno(), "w", closefd=False) as stream:
        env = _journal_env(stream)
        assert choose_format("auto", stream, env) == "json"
        assert choose_format("console", stream, env) == "console"
    assert choose_format("json", tty, {}) == "json"


def _run_in(stderr_kind: str, tmp_path: Path) -> str:
    """``rovapp run`` on a missing config (one line, then exit 2), stderr on a pty or pipe."""
    args = [sys.executable, "-m", "rovapp", "run", "--config", str(tmp_path / "none.toml")]
    env = {k: v for k, v in os.environ.items() if k not in ("JOURNAL_STREAM", "INVOCATION_ID")}
    if stderr_kind == "pipe":
        done = subprocess.run(args, capture_output=True, env=env, timeout=60, check=False)
        assert done.returncode == 2
        return done.stderr.decode()
    main, other = pty.openpty()
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=other, env=env)
    os.close(other)
    out = b""
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([main], [], [], deadline - time.monotonic())
            if not ready:
                break
            try:
                chunk = os.read(main, 4096)
            except OSError:  # EIO: the child closed its end
                break
            if not chunk:
                break
            out += chunk
        assert proc.wait(timeout=60) == 2
    finally:
        os.close(main)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return out.decode()


@pytest.mark.slow
def test_rovapp_run_on_a_terminal_and_in_a_pipe(tmp_path: Path) -> None:
    console = _run_in("pty", tmp_path)
    assert "failed" in console and "file not found" in console
    assert not console.lstrip().startswith("{")  # not JSON: a line a person reads
    assert "\x1b[" in console  # coloured, as on a terminal
    piped = _run_in("pipe", tmp_path)
    (line,) = piped.splitlines()
    assert json.loads(line)["event"] == "failed"
