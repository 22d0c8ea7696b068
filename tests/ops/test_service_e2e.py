"""`rovapp run` against `rovapp sim`, as systemd would run it: READY, status, STOPPING on SIGTERM.

Two real processes on loopback with free ports; every wait is on an event (a datagram on the
fake NOTIFY_SOCKET, a process exit) bounded by a generous timeout, never a sleep.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from rovapp.bench.stack import bench_config
from rovapp.commands.config import to_toml
from rovapp.commands.status import query_status
from rovapp.mission import Phase
from tests.helpers import SIM_MAIN

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


def _receive_until(sock: socket.socket, key: str) -> list[dict[str, str]]:
    got = []
    while True:
        data = sock.recv(65536)  # bounded by the socket timeout
        fields = dict(line.split("=", 1) for line in data.decode().splitlines() if line)
        got.append(fields)
        if key in fields:
            return got


def _mission(*args: str) -> subprocess.CompletedProcess[str]:
    """``rovapp mission ARGS`` as the operator runs it."""
    return subprocess.run(
        [sys.executable, "-m", "rovapp", "mission", *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def _receive_until_status(sock: socket.socket, prefix: str) -> str:
    """The first STATUS= line starting with ``prefix`` (bounded by the socket timeout)."""
    while True:
        for fields in _receive_until(sock, "STATUS"):
            if fields.get("STATUS", "").startswith(prefix):
                return fields["STATUS"]


@pytest.fixture
def notify(tmp_path: Path) -> Iterator[socket.socket]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "notify.sock"))
    sock.settimeout(60)
    yield sock
    sock.close()


def _on_mavsdk(path: Path) -> None:
    """Point the app of ``path`` at the simulator's UDP port through the MAVSDK backend.

    MAVSDK refuses ``udpin`` (it cannot lock its peer), so it talks first, as to BlueOS.
    """
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    port = data["sim"]["endpoints"]["mavlink_udp_port"]
    data["vehicle"].update(backend="mavsdk", connection=f"udpout:127.0.0.1:{port}")
    path.write_text(to_toml(data), encoding="utf-8")


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_run_against_sim_notifies_and_answers_status(
    tmp_path: Path, notify: socket.socket, backend: str
) -> None:
    # The shipped config with the simulator and the app on free loopback ports (one file for
    # both, as `rovapp bench` does): every driver of the real service, the installed start.
    config = bench_config(ROOT / "config.toml", tmp_path, {"app.start": "operator"})
    if backend == "mavsdk":
        _on_mavsdk(config)
    sim_cfg = run_cfg = config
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
        # The installed service's start: idle, disarmed, waiting for an operator.
        assert start[-1]["READY"] == "1"
        assert start[-1]["STATUS"].startswith("idle, waiting for START: mode MANUAL, disarmed")

        _receive_until(notify, "WATCHDOG")  # sent after a completed control cycle
        answer = query_status(tmp_path / "status.sock")
        # Mission progress, as `rovapp status` promises (published by every cycle).
        assert answer["mission"]["circuits_planned"] == 4
        assert answer["mission"]["phase"] in {p.value for p in Phase}
        ping = answer["sensors"]["ping1d"]
        assert ping["state"] in {"ok", "degraded"} and ping["report_age_s"] >= 0
        assert answer["topics"]["sensors.ping1d"]["count"] > 0
        mode = (tmp_path / "status.sock").stat().st_mode & 0o777
        assert mode == 0o600
        assert answer["lifecycle"]["state"] == "idle" and answer["armed"] is False

        # The operator's CLI over the same socket: exit codes, answers, the STATUS= line.
        sock = str(tmp_path / "status.sock")
        refused = _mission("pause", "--socket", sock)
        assert refused.returncode == 1 and "not allowed in state idle" in refused.stdout
        started = _mission("start", "--json", "--socket", sock)
        answer = json.loads(started.stdout)
        assert started.returncode == 0, answer
        assert answer["accepted"] and answer["state"] == "running"
        assert answer["who"] == f"uid {os.getuid()}"
        status = _receive_until_status(notify, "running")
        assert "armed" in status and "ALT_HOLD" in status
        assert query_status(tmp_path / "status.sock")["armed"] is True
        paused = _mission("pause", "--socket", sock)
        assert paused.returncode == 0 and "state paused" in paused.stdout
        stopped = _mission("stop", "--socket", sock)
        assert stopped.returncode == 0 and "state idle" in stopped.stdout
        bad = _mission("launch")
        assert bad.returncode == 2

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


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_a_lost_autopilot_ends_the_run_with_one_line(
    tmp_path: Path, notify: socket.socket, backend: str
) -> None:
    # A mission running, then the autopilot gone for good (the simulator killed): the output
    # stage goes neutral, the app exits 1 with one `failed` line naming the lost heartbeat.
    config = bench_config(ROOT / "config.toml", tmp_path, {"app.start": "operator"})
    if backend == "mavsdk":
        _on_mavsdk(config)
    env = {**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify.sock")}
    env["RUNTIME_DIRECTORY"] = str(tmp_path / "run")
    sim = subprocess.Popen([sys.executable, "-c", SIM_MAIN, str(config)], stderr=subprocess.PIPE)
    app = subprocess.Popen(
        [sys.executable, "-m", "rovapp", "run", "--config", str(config)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _receive_until(notify, "READY")
        started = _mission("start", "--socket", str(tmp_path / "status.sock"))
        assert started.returncode == 0, started.stdout
        _receive_until_status(notify, "running")
        sim.kill()
        sim.wait(timeout=30)
        assert app.wait(timeout=60) == 1
        assert app.stderr is not None
        lines = [json.loads(line) for line in app.stderr.read().splitlines() if line[:1] == "{"]
        events = [e for e in lines if e.get("component") == "app"]
        last = events[-1]
        assert last["event"] == "failed" and last["kind"] == "VehicleLinkLostError", last
        assert last["exit_code"] == 1 and "heartbeat" in last["error"].lower()
        assert not [e for e in lines if e["event"] == "crashed"]
    finally:
        for proc in (app, sim):
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=30)
            if proc.stderr is not None:
                proc.stderr.close()
