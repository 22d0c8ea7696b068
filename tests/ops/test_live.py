"""The Foxglove live view: a WebSocket client subscribes and receives a bus message."""

from __future__ import annotations

import asyncio
import json
import struct

import pytest
import websockets

from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.errors import ConfigError
from rovapp.messages import HeadingReading, Topics
from rovapp.ops.config import LiveConfig
from rovapp.ops.live import LiveView


async def test_client_receives_a_published_message() -> None:
    clock = VirtualClock(5.0)
    bus = Bus(clock)
    view = LiveView(bus, clock, LiveConfig(enabled=True, port=0, topics=["sensors.heading"]))
    ready = asyncio.Event()
    task = asyncio.create_task(view.run(ready), name="test.live")
    async with asyncio.timeout(20):  # a wall-clock guard on real sockets, not a timing assertion
        await ready.wait()
        assert view.port
        uri = f"ws://127.0.0.1:{view.port}"
        async with websockets.connect(uri, subprotocols=["foxglove.sdk.v1"]) as ws:  # type: ignore[list-item]
            channel = None
            while channel is None:
                frame = json.loads(await ws.recv())
                if frame.get("op") == "advertise":
                    channel = next(c for c in frame["channels"] if c["topic"] == "sensors.heading")
            schema = json.loads(channel["schema"])
            assert channel["encoding"] == "json" and schema["title"] == "HeadingReading"
            await ws.send(
                json.dumps(
                    {"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]}
                )
            )
            await view.subscribed.wait()
            bus.publish(Topics.HEADING, HeadingReading(clock.now(), 93.5, "compass"))
            await clock.advance(0.0)
            while True:
                frame = await ws.recv()
                if isinstance(frame, bytes) and frame[0] == 0x01:
                    break
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            payload = json.loads(frame[13:])
    assert sub_id == 7 and log_time == round(5.0 * 1e9)
    assert payload == {"stamp": 5.0, "heading_deg": 93.5, "source": "compass"}
    assert view.published == 1
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task


def test_unknown_topic_is_a_config_error() -> None:
    clock = VirtualClock()
    with pytest.raises(ConfigError, match="unknown topic"):
        LiveView(Bus(clock), clock, LiveConfig(topics=["nope"]))
