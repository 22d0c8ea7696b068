"""MAVLink 2 signing: owner-only keys, signed frames out, unsigned/replayed refused, end to end."""

from __future__ import annotations

import hashlib
import os
import select
import signal
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import structlog
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.safety.signing import SigningKeyError, key_from_bytes, load_signing_key
from rovapp.sim.autopilot import ArduSubEmulator
from rovapp.sim.autopilot.signing import AutopilotSigning
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import AutopilotSettings
from rovapp.sim.engine import Simulation
from rovapp.sim.runner import SimRunner
from rovapp.vehicle.config import VehicleConfig
from rovapp.vehicle.link import VehicleLink
from rovapp.vehicle.session import MavlinkSession

KEY = bytes(range(32))


def _key_file(tmp_path: Path, mode: int, content: bytes = KEY) -> Path:
    path = tmp_path / "mavlink.key"
    path.write_bytes(content)
    path.chmod(mode)
    return path


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_key_readable_by_others_is_refused_with_the_fix(tmp_path: Path, mode: int) -> None:
    path = _key_file(tmp_path, mode)
    with pytest.raises(SigningKeyError, match=r"refusing to start.*chmod 600"):
        load_signing_key(path)


def test_owner_only_key_loads(tmp_path: Path) -> None:
    assert load_signing_key(_key_file(tmp_path, 0o600)) == KEY
    assert load_signing_key(_key_file(tmp_path, 0o400, KEY.hex().encode() + b"\n")) == KEY


def test_passphrase_becomes_its_sha256_and_empty_is_refused() -> None:
    assert key_from_bytes(b"correct horse\n") == hashlib.sha256(b"correct horse").digest()
    with pytest.raises(SigningKeyError, match="empty"):
        key_from_bytes(b"  \n")


def test_missing_key_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SigningKeyError, match="not found"):
        load_signing_key(tmp_path / "nope.key")


def _pair(rx_key: bytes | None) -> tuple[MavlinkSession, MavlinkSession]:
    # "autopilot" side: a session with swapped ids so our frames count as the autopilot's.
    ours = MavlinkSession(source_system=255, source_component=191)
    ours.enable_signing(KEY, link_id=1, timestamp=1000)
    autopilot = MavlinkSession(
        source_system=1, source_component=1, target_system=255, target_component=191
    )
    if rx_key is not None:
        autopilot.enable_signing(rx_key, link_id=2, timestamp=1000)
    return ours, autopilot


def test_signed_frames_are_accepted_with_the_key_and_rejected_without() -> None:
    ours, autopilot = _pair(KEY)
    frame = ours.heartbeat()
    assert len(frame) > 13 + 9 and frame[2] & 0x01  # MAVLINK_IFLAG_SIGNED
    assert [m.get_type() for m in autopilot.receive(frame, 0.0)] == ["HEARTBEAT"]
    _, wrong = _pair(bytes(32))
    assert wrong.receive(ours.heartbeat(), 0.0) == []
    assert wrong.bad_frames == 1 and wrong.received == 0


def test_unsigned_frames_are_refused_once_signing_is_on() -> None:
    _ours, autopilot = _pair(KEY)
    plain = MavlinkSession(source_system=255, source_component=191).heartbeat()
    assert autopilot.receive(plain, 0.0) == []
    assert autopilot.bad_frames == 1 and autopilot.received == 0


async def test_link_refuses_to_start_with_a_group_readable_key(tmp_path: Path) -> None:
    path = _key_file(tmp_path, 0o640)
    config = VehicleConfig(connection="udpin:127.0.0.1:0", signing_key_file=str(path))
    clock = VirtualClock()
    link = VehicleLink(config, Bus(clock), clock)
    with pytest.raises(SigningKeyError, match="mode 0640"):
        async with link:
            pass


# -- end to end: the app stack against the simulator's signing autopilot ----------------------

ROOT = Path(__file__).resolve().parents[2]
OTHER_KEY = bytes(range(100, 132))
NEUTRAL = 1500
DRIVEN = (2, 3, 4, 5)  # throttle, yaw, forward, lateral (0-based)


@pytest.fixture(scope="module")
def shipped() -> dict[str, Any]:
    return tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))


def _write_key(tmp_path: Path, name: str, key: bytes) -> str:
    path = tmp_path / name
    path.write_bytes(key)
    path.chmod(0o600)
    return str(path)


@dataclass
class Watch:
    """What the simulated autopilot did, sampled after every lockstep advance."""

    armed: bool = False
    driven: bool = False
    samples: int = 0

    def __call__(self, now: float, runner: SimRunner, app: Any) -> None:
        ap = runner.autopilot
        self.samples += 1
        self.armed |= ap.armed
        self.driven |= any(ap.channels(now)[i] != NEUTRAL for i in DRIVEN)


async def _run(
    shipped: dict[str, Any], overrides: dict[str, Any], max_sim_s: float
) -> tuple[Any, Watch, list[dict[str, Any]]]:
    watch = Watch()
    loaded = parse_config(variants.apply(shipped, overrides), "config.toml")
    with structlog.testing.capture_logs() as logs:
        result = await run_lockstep(loaded, max_sim_s=max_sim_s, step_s=0.05, on_step=watch)
    return result, watch, logs


def _signing_overrides(app_key: str, sim_key: str) -> dict[str, Any]:
    return {"vehicle.signing_key_file": app_key, "sim.endpoints.signing_key_file": sim_key}


async def test_same_key_arms_and_drives_the_simulated_vehicle(
    tmp_path: Path, shipped: dict[str, Any]
) -> None:
    key = _write_key(tmp_path, "vehicle.key", KEY.hex().encode())  # hex here, raw in the sim
    sim_key = _write_key(tmp_path, "sim.key", KEY)
    result, watch, _ = await _run(shipped, _signing_overrides(key, sim_key), 25.0)
    assert result.exit_status == 0
    assert watch.armed and watch.driven  # the mission ran: arm, mode and overrides accepted
    ap_counters = result.runner.autopilot.signing.counters
    assert ap_counters.good > 400 and ap_counters.rejected == 0  # 20 Hz overrides for ~20 s
    link = result.app.parts.vehicle[0]
    assert link.session.signing.good > 200 and link.session.signing.rejected == 0


async def test_wrong_key_nothing_is_accepted_and_the_app_says_why(
    tmp_path: Path, shipped: dict[str, Any]
) -> None:
    app_key = _write_key(tmp_path, "vehicle.key", KEY)
    sim_key = _write_key(tmp_path, "sim.key", OTHER_KEY)
    result, watch, logs = await _run(shipped, _signing_overrides(app_key, sim_key), 20.0)
    assert result.exit_status == 1 and not result.app.ready.is_set()
    assert not watch.armed and not watch.driven and watch.samples > 50
    ap = result.runner.autopilot
    assert ap.signing.counters.good == 0 and ap.signing.counters.bad_signature > 0
    failed = [e for e in logs if e["event"] == "failed"]  # expected: one line, no traceback
    assert failed and failed[0]["kind"] == "SigningMismatchError"
    assert "signed with another key" in failed[0]["error"] and "exc_info" not in failed[0]
    assert not [e for e in logs if e["event"] == "crashed"]


async def test_unsigned_app_gets_no_command_through_and_is_told_to_set_the_key(
    tmp_path: Path, shipped: dict[str, Any]
) -> None:
    sim_key = _write_key(tmp_path, "sim.key", KEY)
    result, watch, logs = await _run(shipped, _signing_overrides("", sim_key), 30.0)
    assert result.exit_status == 1 and not result.app.ready.is_set()
    assert not watch.armed and not watch.driven
    counters = result.runner.autopilot.signing.counters
    assert counters.good == 0 and counters.unsigned > 10  # heartbeats, param read, mode command
    failed = [e for e in logs if e["event"] == "failed"]
    assert failed and "ignores unsigned commands" in failed[0]["error"]


async def test_signing_app_refuses_an_autopilot_that_does_not_sign(
    tmp_path: Path, shipped: dict[str, Any]
) -> None:
    app_key = _write_key(tmp_path, "vehicle.key", KEY)
    result, watch, logs = await _run(shipped, _signing_overrides(app_key, ""), 20.0)
    assert result.exit_status == 1 and not watch.armed
    failed = [e for e in logs if e["event"] == "failed"]
    assert failed and "the autopilot does not sign" in failed[0]["error"]


# -- the emulator's signing rules, frame by frame ----------------------------------------------


def _emulator(trusted: Any = None, timestamp: int = 10_000_000) -> ArduSubEmulator:
    signing = AutopilotSigning(KEY, timestamp=timestamp, trusted_links=trusted)
    settings = AutopilotSettings(boot_time=0.0)
    return ArduSubEmulator(Simulation(SimConfig()), settings, signing=signing)


def _gcs(key: bytes | None, timestamp: int = 10_000_000, link_id: int = 1) -> Any:
    gcs = mavlink.MAVLink(None, 255, 190)
    if key is not None:
        gcs.signing.secret_key = key
        gcs.signing.link_id = link_id
        gcs.signing.timestamp = timestamp
        gcs.signing.sign_outgoing = True
    return gcs


def _arm(gcs: Any, arm: bool = True) -> bytes:
    msg = gcs.command_long_encode(1, 1, 400, 0, 1.0 if arm else 0.0, 0, 0, 0, 0, 0, 0)
    return bytes(msg.pack(gcs))


def _acks(ap: ArduSubEmulator) -> list[int]:
    reader = mavlink.MAVLink(None, 255, 190)
    out = []
    for frame in ap.drain():
        assert frame[2] & 0x01  # every frame the signing autopilot sends is signed
        for msg in reader.parse_buffer(frame) or []:
            if msg.get_type() == "COMMAND_ACK":
                out.append(int(msg.result))
    return out


def test_replayed_signed_command_is_rejected_on_any_link() -> None:
    ap, gcs = _emulator(), _gcs(KEY)
    arm = _arm(gcs)
    ap.feed(arm, 0.1, "udp-a")
    assert ap.armed and _acks(ap) == [0]
    ap.feed(_arm(gcs, arm=False), 0.2, "udp-a")
    assert not ap.armed and _acks(ap) == [0]
    ap.feed(arm, 0.3, "udp-a")  # the captured arm frame, same timestamp: a replay
    ap.feed(arm, 0.4, "tcp-b")  # and on another link: the stream table is shared
    assert not ap.armed and _acks(ap) == []  # ignored silently, as ArduPilot does
    assert ap.signing is not None and ap.signing.counters.replayed == 2


def test_unsigned_wrong_key_and_stale_streams_are_dropped_radio_status_let_through() -> None:
    ap = _emulator()
    ap.feed(_arm(_gcs(None)), 0.1, "x")
    ap.feed(_arm(_gcs(OTHER_KEY)), 0.1, "x")
    ap.feed(_arm(_gcs(KEY, timestamp=10_000_000 - 6_000_001)), 0.1, "x")  # > 1 min behind
    radio = _gcs(None)
    ap.feed(bytes(radio.radio_status_encode(200, 180, 50, 40, 30, 0, 0).pack(radio)), 0.1, "x")
    assert not ap.armed and _acks(ap) == []
    assert ap.signing is not None
    assert ap.signing.counters.as_dict() == {
        "good": 0,
        "unsigned": 1,
        "bad_signature": 1,
        "replayed": 0,
        "stale": 1,
        "let_through": 1,
    }


def test_a_forged_far_future_frame_does_not_lock_out_the_key_holder() -> None:
    # pymavlink's own check records the stream's timestamp before the HMAC: one forged frame
    # with a huge timestamp would make every genuine frame of that stream a "replay".
    ap, gcs = _emulator(), _gcs(KEY)
    forged = bytearray(_arm(_gcs(OTHER_KEY, timestamp=2**47)))
    ap.feed(bytes(forged), 0.1, "x")
    ap.feed(_arm(gcs), 0.2, "x")
    assert ap.armed and _acks(ap) == [0]
    plain = mavlink.MAVLink(None, 1, 1)  # the same two frames through pymavlink's check
    plain.signing.secret_key, plain.signing.timestamp = KEY, 10_000_000
    plain.robust_parsing = True
    plain.parse_buffer(bytes(forged))
    kinds = [m.get_type() for m in plain.parse_buffer(_arm(_gcs(KEY, timestamp=10_000_001)))]
    assert kinds == ["BAD_DATA"]  # locked out: the reason for VerifyingMAVLink


def test_trusted_link_accepts_unsigned_like_ardupilots_channel_0() -> None:
    ap = _emulator(trusted=lambda link: link == "usb")
    ap.feed(_arm(_gcs(None)), 0.1, "udp")
    assert not ap.armed
    ap.feed(_arm(_gcs(None)), 0.2, "usb")
    assert ap.armed


def test_signing_timestamp_follows_the_clock_and_the_newest_accepted() -> None:
    signing = AutopilotSigning(KEY, timestamp=1_000, boot_time=5.0)
    signing.tick(7.0)
    assert signing.timestamp == 1_000 + 200_000
    ap = ArduSubEmulator(Simulation(SimConfig()), AutopilotSettings(), signing=signing)
    ap.feed(_arm(_gcs(KEY, timestamp=900_000)), 7.0, "x")
    sent = len(ap.drain())  # the ACK and "Arming motors", signed at 900_000 and 900_001
    assert sent == 2 and signing.timestamp == 900_000 + sent  # max(ours, newest accepted) + 1/frame


# -- a real pymavlink client against `rovapp sim` -----------------------------------------------

SIM_CONFIG = """
[sim]
seed = 3

[sim.endpoints]
mavlink_udp_port = 0
mavlink_tcp_port = 0
mavlink_udp_out = []
ping1d_port = 0
ping360_port = 0
signing_key_file = "{key}"

[sim.endpoints.autopilot]
boot_time = 0.0
"""


def _start_sim(config: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "rovapp.commands.sim", "--config", str(config)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _udp_port(proc: subprocess.Popen[str]) -> int:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], 30)
    assert ready, "rovapp sim did not announce its ports"
    line = proc.stdout.readline()
    mavlink_part = next(p for p in line.split() if p.startswith("mavlink="))
    return int(mavlink_part.rpartition(":")[2])


def test_pymavlink_client_with_the_key_drives_rovapp_sim_without_it_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Without MAVLINK20 mavutil starts on MAVLink 1 and, at the first MAVLink 2 frame, swaps
    # in a new codec that has lost the signing set-up: every signed frame then goes unchecked.
    monkeypatch.setenv("MAVLINK20", "1")
    key_file = _write_key(tmp_path, "sim.key", b"correct horse battery staple\n")
    config = tmp_path / "config.toml"
    config.write_text(SIM_CONFIG.format(key=key_file))
    proc = _start_sim(config)
    try:
        port = _udp_port(proc)
        good = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega"
        )
        bad = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega"
        )
        try:
            # MAVProxy's passphrase rule: the key is SHA-256 of the phrase
            good.setup_signing(hashlib.sha256(b"correct horse battery staple").digest())
            bad.mav.heartbeat_send(6, 8, 0, 0, 4)  # unsigned: heard, but ignored
            hb = bad.wait_heartbeat(timeout=10)
            assert hb is not None and bad.mav.signing.sig_count > 0  # signed, not secret
            bad.arducopter_arm()
            assert bad.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.5) is None
            good.mav.heartbeat_send(6, 8, 0, 0, 4)
            hb = good.wait_heartbeat(timeout=10)
            assert hb is not None and good.mav.signing.goodsig_count > 0
            good.arducopter_arm()
            ack = good.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
            assert ack is not None and ack.result == 0
            assert good.motors_armed_wait() is None and good.motors_armed()
        finally:
            good.close()
            bad.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=30)
    assert proc.returncode == 0


def test_rovapp_sim_refuses_a_key_file_others_can_read(tmp_path: Path) -> None:
    key_file = _key_file(tmp_path, 0o644)
    config = tmp_path / "config.toml"
    config.write_text(SIM_CONFIG.format(key=key_file))
    proc = _start_sim(config)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert "refusing to start" in err and f"chmod 600 {key_file}" in err


def test_an_app_clock_minutes_behind_recovers_after_the_first_autopilot_frame() -> None:
    # A Pi without RTC on an isolated tether may boot minutes behind the autopilot's signing
    # time: its first frame opens a stream too old to accept. Sending and receiving share one
    # signing state, so once an autopilot frame is in, our timestamps follow it.
    ap = _emulator(timestamp=100_000_000)
    app = MavlinkSession(source_system=255, source_component=191)
    app.enable_signing(KEY, link_id=3, timestamp=100_000_000 - 10 * 60 * 100_000)
    ap.feed(app.heartbeat(), 3.0, "x")
    assert ap.signing is not None and ap.signing.counters.stale == 1
    ap.tick(3.0)  # the autopilot's 1 Hz HEARTBEAT and streams
    for frame in ap.drain():
        app.receive(frame, 3.0)
    assert app.autopilot is not None and app.signing is not None and app.signing.good > 0
    ap.feed(app.arm_disarm(True), 3.1, "x")
    assert ap.armed and ap.signing.counters.good == 1


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    flips=st.lists(st.tuples(st.integers(0, 62), st.integers(1, 255)), min_size=1, max_size=4),
    cut=st.integers(0, 63),
)
def test_mangled_signed_frames_never_raise_and_are_never_accepted(
    flips: list[tuple[int, int]], cut: int
) -> None:
    # Any byte changed in a signed frame (header, payload, CRC, link id, timestamp or HMAC)
    # must end as a counted rejection or a CRC failure, never an exception or an accepted frame.
    gcs = _gcs(KEY, timestamp=20_000_000)
    original = _arm(gcs)
    frame = bytearray(original)
    for at, xor in flips:
        frame[at % len(frame)] ^= xor
    assume(bytes(frame) != original)
    ap = _emulator()
    ap.feed(bytes(frame[: max(cut, 1)] if cut < len(frame) else frame), 0.1, "x")
    ap.feed(bytes(frame), 0.2, "x")
    app = MavlinkSession(source_system=1, source_component=1, target_system=255)
    app.enable_signing(KEY, link_id=0, timestamp=20_000_000)
    app.receive(bytes(frame), 0.3)
    assert not ap.armed
    assert ap.signing is not None and ap.signing.counters.good == 0
