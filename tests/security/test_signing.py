"""MAVLink 2 signing: owner-only key files, signed frames out, unsigned frames refused."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.safety.signing import SigningKeyError, key_from_bytes, load_signing_key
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
