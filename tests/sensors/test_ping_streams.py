"""Garbage streams with embedded valid frames: all recovered, nothing raises (hypothesis)."""

from __future__ import annotations

import random

from brping import definitions as d
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rovapp.clock import VirtualClock
from rovapp.messages import Topics
from rovapp.ping_protocol import MAX_PAYLOAD
from rovapp.sensors.fakes import FakeByteLink, FakeOpener
from rovapp.sensors.health import HealthTracker
from rovapp.sensors.ping1d import Ping1DConfig, Ping1DDriver
from rovapp.sensors.ping_client import PingClient
from rovapp.sim.ping_devices import PING1D_DEFINITIONS, encode_message
from tests.sensors.helpers import advance, context, running

distances = st.tuples(st.integers(0, 2**32 - 1), st.integers(0, 2**16 - 1))


def frame(mm: int, confidence: int) -> bytes:
    fields = {
        "distance": mm,
        "confidence": confidence,
        "transmit_duration": 1,
        "ping_number": 2,
        "scan_start": 0,
        "scan_length": 3,
        "gain_setting": 4,
    }
    return encode_message(PING1D_DEFINITIONS, d.PING1D_DISTANCE, fields, src=1)


# garbage that often looks like the start of a frame: 'B', 'R', lengths, ids
garbage = st.lists(
    st.one_of(st.binary(max_size=40), st.sampled_from([b"B", b"BR", b"BR\x18\x00\xbc\x04", b"R"])),
    max_size=6,
).map(b"".join)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    items=st.lists(st.tuples(garbage, distances), min_size=1, max_size=6),
    tail=garbage,
    cuts=st.lists(st.integers(1, 64), min_size=1, max_size=8),
)
def test_every_embedded_frame_is_recovered(
    items: list[tuple[bytes, tuple[int, int]]], tail: bytes, cuts: list[int]
) -> None:
    clock = VirtualClock()
    ctx = context("p", clock)
    client = PingClient(
        FakeByteLink(), PING1D_DEFINITIONS, clock, HealthTracker("p", ctx.bus, clock)
    )
    frames = [frame(*v) for _, v in items]
    # the line keeps going after the last frame (a real device never stops mid-way): a fake
    # header in the garbage claiming up to MAX_PAYLOAD bytes is resolved by the bytes after it
    stream = b"".join(g + f for (g, _), f in zip(items, frames, strict=True)) + tail
    stream += b"\x00" * (MAX_PAYLOAD + 16)
    got = []
    i = k = 0
    while i < len(stream):
        n = cuts[k % len(cuts)]
        got += client.feed(stream[i : i + n])
        i, k = i + n, k + 1
    payloads = [f.payload for f in got if f.message_id == d.PING1D_DISTANCE]
    expected = [f[8:-2] for f in frames]
    it = iter(payloads)
    assert all(any(p == e for p in it) for e in expected), "a valid frame was lost"


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    replies=st.lists(st.tuples(garbage, distances, garbage), min_size=3, max_size=10),
    seed=st.integers(0, 1000),
)
async def test_driver_survives_garbage_and_publishes_only_sent_values(
    replies: list[tuple[bytes, tuple[int, int], bytes]], seed: int
) -> None:
    acks = [
        encode_message(PING1D_DEFINITIONS, d.COMMON_ACK, {"acked_id": i}, src=1)
        for i in (d.PING1D_SET_SPEED_OF_SOUND, d.PING1D_SET_PING_INTERVAL, d.PING1D_SET_MODE_AUTO)
    ]
    script = iter([[a] for a in acks] + [[pre, frame(*v), post] for pre, v, post in replies])
    rng = random.Random(seed)

    def respond(sent: bytes) -> list[bytes]:
        chunks = next(script, [])
        data = b"".join(chunks)
        cut = sorted(rng.sample(range(len(data) + 1), k=min(3, len(data) + 1)))
        return [data[a:b] for a, b in zip([0, *cut], [*cut, len(data)], strict=True)]

    ctx = context("echo")
    clock = ctx.clock
    assert isinstance(clock, VirtualClock)
    driver = Ping1DDriver(
        Ping1DConfig(max_missed=1000), ctx, opener=FakeOpener([FakeByteLink(respond)])
    )
    sub = ctx.bus.queue(Topics.PING1D, "t", maxsize=100)
    async with running(driver):
        await advance(clock, 0.1 * (len(replies) + 2), step=0.05)
    sent_values = {(mm / 1000.0, c / 100.0) for _, (mm, c), _ in replies}
    for reading in iter(sub.poll, None):
        assert (reading.distance_m, reading.confidence) in sent_values
        assert 0.3 <= reading.distance_m <= 50.0 and 0.01 <= reading.confidence <= 1.0
