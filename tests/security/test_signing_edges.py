"""Signing edges the main tests leave out, found by mutation testing (room ``signing``)."""

from __future__ import annotations

from rovapp.safety.signing import unsigned_hint
from rovapp.vehicle.session import MavlinkSession


def _sessions(tx_signs: bool, rx_key: bytes | None) -> MavlinkSession:
    key = bytes(range(32))
    autopilot = MavlinkSession(source_system=255, source_component=191)
    if tx_signs:
        autopilot.enable_signing(key, link_id=1, timestamp=1000)
    ours = MavlinkSession(
        source_system=1, source_component=1, target_system=255, target_component=191
    )
    if rx_key is not None:
        ours.enable_signing(rx_key, link_id=2, timestamp=1000)
    ours.receive(autopilot.heartbeat(), 0.0)
    ours.receive(autopilot.heartbeat(), 0.1)
    return ours


def test_the_unsigned_hint_names_the_signed_frames_and_the_key_setting() -> None:
    unsigned = _sessions(tx_signs=True, rx_key=None)
    assert unsigned_hint(unsigned) == (
        "the autopilot signs its messages (2 signed frames seen) and ignores unsigned"
        " commands: set [vehicle] signing_key_file to its key"
    )
    assert unsigned_hint(_sessions(tx_signs=True, rx_key=bytes(range(32)))) == ""  # we sign
    assert unsigned_hint(_sessions(tx_signs=False, rx_key=None)) == ""  # nobody signs
