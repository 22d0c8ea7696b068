"""Fuzzing the parsers of device bytes: Ping protocol, MAVLink input, NMEA.

Property: whatever arrives, the parser returns (no exception past its boundary), and what it
buffers stays bounded.
"""

from __future__ import annotations

import contextlib
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rovapp.clock import VirtualClock
from rovapp.messages import Topics
from rovapp.ping_protocol import (
    CHECKSUM_LENGTH,
    HEADER_LENGTH,
    MAX_PAYLOAD,
    PING1D_DEFINITIONS,
    PING360_DEFINITIONS,
    PingFrameParser,
    decode_payload,
)
from rovapp.sensors.compass_nmea import MAX_LINE, NmeaCompass, NmeaCompassConfig, NmeaLineSplitter
from rovapp.sensors.fakes import FakeByteLink, FakeOpener
from rovapp.sensors.health import HealthTracker
from rovapp.sensors.ping_client import PingClient
from rovapp.vehicle.session import MavlinkSession
from tests.fuzz.seeds import mavlink_frames, ping_frames
from tests.fuzz.strategies import wire
from tests.sensors.helpers import context

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
chunks = st.lists(wire(ping_frames()), min_size=1, max_size=6)


@FUZZ
@given(chunks=chunks)
def test_ping_frame_parser_never_raises_and_stays_bounded(chunks: list[bytes]) -> None:
    parser = PingFrameParser()
    for chunk in chunks:
        for frame in parser.feed(chunk):
            for table in (PING1D_DEFINITIONS, PING360_DEFINITIONS):
                # KeyError and struct.error (a ValueError) are its documented refusals
                with contextlib.suppress(KeyError, ValueError):
                    decode_payload(table, frame)
        assert len(parser._buf) <= HEADER_LENGTH + MAX_PAYLOAD + CHECKSUM_LENGTH


@FUZZ
@given(chunks=chunks)
def test_ping_client_feed_never_raises(chunks: list[bytes]) -> None:
    clock = VirtualClock()
    ctx = context("p", clock)
    client = PingClient(
        FakeByteLink(), PING1D_DEFINITIONS, clock, HealthTracker("p", ctx.bus, clock)
    )
    for chunk in chunks:
        client.feed(chunk)


@FUZZ
@given(chunks=st.lists(wire(mavlink_frames()), min_size=1, max_size=6))
def test_mavlink_session_receive_never_raises(chunks: list[bytes]) -> None:
    session = MavlinkSession()
    for i, chunk in enumerate(chunks):
        for msg in session.receive(chunk, float(i)):
            assert msg.get_srcSystem() == 1
        state = session.autopilot
        if state is not None:
            assert 0 <= state.base_mode <= 255 and math.isfinite(state.stamp)
        assert len(session._rx.buf) - session._rx.buf_index <= 280 + len(chunk)


@FUZZ
@given(chunks=st.lists(st.binary(max_size=200), min_size=1, max_size=8))
def test_nmea_splitter_never_raises_and_stays_bounded(chunks: list[bytes]) -> None:
    splitter = NmeaLineSplitter()
    for chunk in chunks:
        for line in splitter.feed(chunk):
            assert line.startswith("$") and len(line) <= MAX_LINE
        assert len(splitter._buf) <= MAX_LINE


@FUZZ
@given(line=st.one_of(st.text(max_size=90), st.from_regex(r"\$[A-Z]{5},[-0-9.,A-Z]*\*[0-9A-F]{2}")))
def test_nmea_sentence_handling_never_raises(line: str) -> None:
    for require in (True, False):
        ctx = context("nmea")
        cfg = NmeaCompassConfig(require_checksum=require)
        driver = NmeaCompass(cfg, ctx, opener=FakeOpener([FakeByteLink()]))
        published = driver.handle_line(line, 0.0)
        reading = ctx.bus.last(Topics.HEADING)
        if published:
            assert reading is not None and 0.0 <= reading.heading_deg < 360.0
