"""`rovapp run` against `rovapp sim`, as systemd would run it: READY, status, STOPPING on SIGTERM.

Two real processes on loopback with free ports; every wait is on an event (a datagram on the
fake NOTIFY_SOCKET, a process exit) bounded by a generous timeout, never a sleep.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from rovapp.bench.stack import free_port
from rovapp.commands.status import query_status
from rovapp.mission import Phase
from tests.helpers import SIM_MAIN

pytestmark = pytest.mark.slow


def _receive_until(sock: socket.socket, key: str) -> list[dict[str, str]]:
    got = []
    while True:
        data = sock.recv(65536)  # bounded by the socket timeout
        fields = dict(line.split("=", 1) for line in data.decode().splitlines() if line)
        got.append(fields)
        if key in fields:
            return got


@pytest.fixture
def notify(tmp_path: Path) -> Iterator[socket.socket]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "notify.sock"))
    sock.settimeout(60)
    yield sock
    sock.close()


def test_run_against_sim_notifies_and_answers_status(tmp_path: Path, notify: socket.socket) -> None:
    ping_port = free_port(socket.SOCK_DGRAM)
    sim_cfg = tmp_path / "sim.toml"
    sim_cfg.write_text(
        "[sim.endpoints]\n"
        f"mavlink_udp_port = {free_port(socket.SOCK_DGRAM)}\n"
        f"mavlink_tcp_port = {free_port(socket.SOCK_STREAM)}\n"
        f"ping1d_port = {ping_port}\n"
        f"ping360_port = {free_port(socket.SOCK_DGRAM)}\n"
    )
    run_cfg = tmp_path / "run.toml"
    run_cfg.write_text(
        '[app]\nlog_format = "json"\nready_timeout_s = 30.0\n'
        f'[sensors.ping1d]\nconnect = "udp:127.0.0.1:{ping_port}"\n'
    )
    env = {
        **os.environ,
        "NOTIFY_SOCKET": str(tmp_path / "notify.sock"),
        "WATCHDOG_USEC": "30000000",
        "RUNTIME_DIRECTORY": str(tmp_path / "run"),
    }
    sim = subprocess.Popen(
        [sys.executable, "-c", SIM_MAIN, str(sim_cfg)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    app = subprocess.Popen(
        [sys.executable, "-m", "rovapp", "run", "--config", str(run_cfg)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        start = _receive_until(notify, "READY")
        assert start[0] == {"STATUS": "starting"}
        assert start[-1] == {"READY": "1", "STATUS": "running"}

        _receive_until(notify, "WATCHDOG")  # sent after a completed control cycle
        answer = query_status(tmp_path / "run" / "status.sock")
        # Mission progress, as `rovapp status` promises (published by every cycle).
        assert answer["mission"]["circuits_planned"] == 4
        assert answer["mission"]["phase"] in {p.value for p in Phase}
        ping = answer["sensors"]["ping1d"]
        assert ping["state"] in {"ok", "degraded"} and ping["report_age_s"] >= 0
        assert answer["topics"]["sensors.ping1d"]["count"] > 0
        mode = (tmp_path / "run" / "status.sock").stat().st_mode & 0o777
        assert mode == 0o600

        app.send_signal(signal.SIGTERM)
        assert "STOPPING" in {k for m in _receive_until(notify, "STOPPING") for k in m}
        assert app.wait(timeout=30) == 0
    finally:
        for proc in (app, sim):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if proc.stderr is not None:
                proc.stderr.close()
