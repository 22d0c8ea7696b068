"""``rovapp sim`` as its own process: serves on loopback, real clients connect, SIGTERM → 0."""

from __future__ import annotations

import argparse
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from brping import Ping1D
from brping import definitions as d
from pymavlink import mavutil

from rovapp.commands.sim import read_sim_config, register
from rovapp.errors import ConfigError

CONFIG = """
[sim]
seed = 3
physics_rate_hz = 200.0

[sim.endpoints]
mavlink_udp_port = 0
mavlink_tcp_port = 0
mavlink_udp_out = []
ping1d_port = 0
ping360_port = 0

[sim.endpoints.autopilot]
boot_time = 0.0
"""


def _start(config: Path) -> tuple[subprocess.Popen[str], dict[str, tuple[str, int]]]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "rovapp.commands.sim", "--config", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], 30)
    assert ready, "rovapp sim did not announce its ports"
    line = proc.stdout.readline()
    assert line.startswith("rovapp sim: listening"), line
    addresses = {}
    for part in line.split()[3:]:
        name, _, addr = part.partition("=")
        if name != "mavlink_out":
            host, _, port = addr.rpartition(":")
            addresses[name] = (host, int(port))
    return proc, addresses


def test_rovapp_sim_process_serves_real_clients_and_stops_on_sigterm(tmp_path: Path) -> None:
    config = tmp_path / "config.toml"
    config.write_text(CONFIG)
    proc, addr = _start(config)
    try:
        assert {"mavlink", "mavlink_tcp", "ping1d", "ping360"} <= set(addr)
        assert all(host == "127.0.0.1" for host, _ in addr.values())
        host, port = addr["mavlink"]
        m = mavutil.mavlink_connection(
            f"udpout:{host}:{port}", source_system=255, dialect="ardupilotmega"
        )
        m.mav.heartbeat_send(6, 8, 0, 0, 4)
        hb = m.wait_heartbeat(timeout=10)
        assert hb is not None and hb.type == 12
        m.arducopter_arm()
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        assert ack is not None and ack.result == 0
        pressure = m.recv_match(type="SCALED_PRESSURE2", blocking=True, timeout=5)
        assert pressure is not None and pressure.press_abs > 1013.0  # the vehicle is under water
        m.close()
        ping = Ping1D(payload_dict=d.payload_dict_ping1d)
        ping.connect_udp(*addr["ping1d"])
        assert ping.get_distance() is not None
        ping.iodev.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err


def test_sim_config_table_is_validated(tmp_path: Path) -> None:
    good = tmp_path / "good.toml"
    good.write_text(CONFIG)
    sim, endpoints = read_sim_config(good)
    assert sim.seed == 3 and endpoints.mavlink_udp_port == 0
    assert endpoints.bind_address == "127.0.0.1" and endpoints.autopilot.gcs_sysid == 255
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim.endpoints]\nping1d_port = 70000\n")
    with pytest.raises(ConfigError, match=r"sim\.endpoints\.ping1d_port"):
        read_sim_config(bad)
    with pytest.raises(ConfigError, match="file not found"):
        read_sim_config(tmp_path / "missing.toml")


def test_sim_command_registers_with_help() -> None:
    parser = argparse.ArgumentParser(prog="rovapp")
    register(parser.add_subparsers())
    args = parser.parse_args(["sim", "--config", "x.toml"])
    assert args.files == ["x.toml"] and callable(args.handler)
