"""The mission on the real ArduSub firmware, with rovapp's world as its JSON physics.

``[sim] autopilot = "sitl"``: the firmware runs its own mixer, ALT_HOLD controllers, EKF and
failsafes on rovapp's dynamics; ``rovapp run``'s whole app talks MAVLink to it over TCP, in
lockstep on one virtual clock (rovapp.sim.sitl). Skipped without ``ROVAPP_SITL``.
"""

from __future__ import annotations

import os
import signal
import tomllib
from pathlib import Path
from typing import Any

import pytest

from rovapp.app import App
from rovapp.config import LoadedConfig, parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import DemoResult, run_in_lockstep_loop, run_lockstep
from rovapp.sim.runner import SimRunner
from rovapp.sim.sitl.backend import SitlStalledError
from rovapp.sim.sitl.firmware import FirmwareExitedError

ROOT = Path(__file__).resolve().parents[2]


def sitl_config(launcher: Path, **more: Any) -> LoadedConfig:
    """config.toml for seed 1 with the firmware as autopilot (plus dotted ``more`` keys)."""
    data = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    overrides = dict(variants.start_overrides(1, data))
    overrides |= {"sim.autopilot": "sitl", "sim.sitl.launcher": str(launcher)}
    overrides |= {"app.log_level": "warning"} | more
    return parse_config(variants.apply(data, overrides), str(ROOT / "config.toml"))


def firmware_groups() -> set[int]:
    """Process groups of this test process's children that run the firmware's launcher."""
    return firmware_groups_of(os.getpid())


def firmware_groups_of(parent: int) -> set[int]:
    """Process groups of ``parent``'s children that run the firmware's launcher."""
    groups = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == parent and b"JSON:127.0.0.1" in cmdline:
            groups.add(int(fields[2]))
    return groups


def group_alive(pgid: int) -> bool:
    """Whether a live (not zombie) process is in group ``pgid``.

    The firmware outlives its launcher for a moment when the group is killed, and a zombie
    waits for init (PID 1 here may be slow to reap it), so zombies do not count.
    """
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


def run(loaded: LoadedConfig, max_sim_s: float, on_step: Any = None) -> DemoResult:
    return run_in_lockstep_loop(run_lockstep(loaded, max_sim_s=max_sim_s, on_step=on_step))


BACKENDS = ["pymavlink", "mavsdk"]


def on_backend(backend: str) -> dict[str, str]:
    """The ``[vehicle]`` keys for ``backend``; the firmware's TCP replaces the connection.

    MAVSDK refuses the shipped ``udpin`` (it cannot lock its peer), so it gets a TCP one.
    """
    if backend == "pymavlink":
        return {}
    # MAVSDK hands messages over on its own threads, on the wall clock: its delivery delay is a
    # control delay of the firmware's time times the speed-up. As fast as it can go (~3-7x) a run
    # touched a wall once; at 2x, 3 runs of 4 on 2026-12-21 did (one collision each). In real
    # time the delay is what it would be on the vehicle.
    return {
        "vehicle.backend": backend,
        "vehicle.connection": "tcp:127.0.0.1:5760",
        "sim.sitl.speedup": 1.0,
    }


@pytest.mark.parametrize("backend", BACKENDS)
def test_short_mission_acquires_a_wall_follows_it_and_takes_a_corner(
    sitl_launcher: Path, backend: str
) -> None:
    # The dead-thruster detector is off here, as in the lifecycle SITL tests: its healthy-turn
    # model is the emulator's, and on the firmware a healthy scan turn measured 0.87 of it in
    # some runs (a false disarm; the gap is in issue 16's closing note). The 10-mission matrix
    # (bench/sitl_missions.py) runs with it on.
    loaded = sitl_config(
        sitl_launcher, **{"safety.thrusters.enabled": False}, **on_backend(backend)
    )
    result = run(loaded, max_sim_s=110.0)  # the first corner comes at ~45-75 s
    s = result.summary
    # a false corner can happen (the on-board classifier is ~95 % accurate; the firmware's runs
    # vary from run to run): at most one, as in the full missions (docs/demo.md)
    assert s["corners"]["detected"] >= 1 and s["corners"]["false"] <= 1
    assert s["wall_distance_rmse_m"] is not None and s["wall_distance_rmse_m"] < 0.05
    # the stop sequence on the firmware: neutral, then disarmed: the firmware acknowledged the
    # disarm, and the motors it drives are at 1500
    output = result.app.parts.output
    assert output is not None and output.disarmed
    link = result.app.parts.vehicle[0]
    said = [text for _, _, text in link.statustext]
    if backend == "pymavlink":
        # and its STATUSTEXT. MAVSDK hands messages over on its own thread, on the wall clock:
        # this last one can arrive after the lockstep run has closed the link (seen once in CI)
        assert "Disarming motors" in said
    assert result.runner.sim.motor_pwm == (1500.0,) * 6
    assert result.exit_status == 0 and result.exit_reason == "stop requested"
    assert not firmware_groups()
    if backend == "mavsdk" and s["collisions"]:
        # A known gap, not a pass: through MAVSDK (its wall-clock delivery delay is a control
        # delay) the corner sometimes touches the wall even in real time: 1 run of 4 on
        # 2026-12-21 (2 contacts), none of 3 others; at 2x, 3 of 4. pymavlink's never has.
        pytest.xfail(f"MAVSDK backend: {s['collisions']} wall contacts (its control delay)")
    assert s["collisions"] == 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_rc_override_time_refused_then_accepted_from_boot_params(
    sitl_launcher: Path, backend: str
) -> None:
    refuse = {"vehicle.rc_override_time_check": "refuse", **on_backend(backend)}
    result = run(sitl_config(sitl_launcher, **refuse), max_sim_s=15.0)
    assert result.exit_status == 1
    assert "RC_OVERRIDE_TIME" in result.exit_reason and "3" in result.exit_reason
    params = {"sim.sitl.params": {"RC_OVERRIDE_TIME": 0.5, "SIM_BAR2_RND": 0.002}}
    result = run(sitl_config(sitl_launcher, **refuse, **params), max_sim_s=8.0)
    assert result.exit_status == 0, result.exit_reason
    assert result.app.parts.output is not None and result.app.parts.output.command_frames > 0


def test_firmware_exit_ends_the_run_with_one_error_and_nothing_left(sitl_launcher: Path) -> None:
    killed: list[int] = []

    def kill(t: float, runner: SimRunner, app: App) -> None:
        if t >= 4.0 and not killed:
            (pgid,) = firmware_groups()
            killed.append(pgid)
            os.killpg(pgid, signal.SIGKILL)

    with pytest.raises(FirmwareExitedError, match="the ArduSub firmware exited"):
        run(sitl_config(sitl_launcher), max_sim_s=30.0, on_step=kill)
    assert killed and not group_alive(killed[0])


def test_stalled_firmware_ends_the_run_and_is_ended(sitl_launcher: Path) -> None:
    stopped: list[int] = []

    def stall(t: float, runner: SimRunner, app: App) -> None:
        if t >= 4.0 and not stopped:
            (pgid,) = firmware_groups()
            stopped.append(pgid)
            os.killpg(pgid, signal.SIGSTOP)

    loaded = sitl_config(sitl_launcher, **{"sim.sitl.stall_timeout_s": 1.0})
    with pytest.raises(SitlStalledError, match=r"no servo frame from the firmware for 1 s"):
        run(loaded, max_sim_s=30.0, on_step=stall)
    assert stopped and not group_alive(stopped[0])


def test_rovapp_sim_serves_the_firmware_in_real_time_and_ends_it(sitl_launcher: Path) -> None:
    """``rovapp sim --autopilot sitl``: MAVLink on the firmware's TCP port, SIGTERM ends all."""
    import subprocess
    import sys

    from pymavlink import mavutil

    env = dict(os.environ, ROVAPP_SITL=str(sitl_launcher))
    proc = subprocess.Popen(
        [sys.executable, "-m", "rovapp", "sim", "--autopilot", "sitl"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # the first line names the firmware's MAVLink port
        assert "ArduSub SITL instance" in line, line
        port = int(line.split("tcp:127.0.0.1:")[1].split()[0])
        groups = firmware_groups_of(proc.pid)
        assert len(groups) == 1
        link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254)
        try:
            heartbeat = link.wait_heartbeat(timeout=20)
            assert heartbeat is not None and heartbeat.type == 12  # MAV_TYPE_SUBMARINE
            attitude = link.recv_match(type="ATTITUDE", blocking=True, timeout=10)
            assert attitude is not None  # the firmware's EKF runs on rovapp's physics
        finally:
            link.close()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
        assert not any(group_alive(g) for g in groups)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
