"""Live view: a Foxglove WebSocket server (``foxglove-sdk``) publishing bus topics while running.

Off by default (``[ops.live] enabled``), bound to a configured address (loopback by default: on
the vehicle, bind the tether's address, never the world). Each selected topic becomes a JSON
channel with the message class's JSON Schema, so Foxglove's panels see typed fields: pose
(attitude, depth, heading), sonar scans and ranges, behaviour commands, fused commands and
activations (``arbiter.debug``), vehicle status and sensor health.

The SDK's server runs on its own threads; logging a message only hands bytes to it, and messages
for a slow client are dropped by the SDK's bounded per-client backlog, so the control loop never
waits for a viewer. Channels live in a private :class:`foxglove.Context`, not the SDK's global one.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from typing import Any

import foxglove
from foxglove.websocket import Capability, ServerListener

from rovapp.bus import BoundedQueue, Bus, Topic
from rovapp.clock import Clock
from rovapp.errors import ConfigError
from rovapp.logs import get_logger
from rovapp.ops.config import LiveConfig
from rovapp.ops.encoding import builtin_topics, dumps, json_schema, select_topics

__all__ = ["LiveView"]


class _Listener(ServerListener):
    """Forwards the SDK's subscribe callbacks (on its threads) to the event loop."""

    def __init__(self, view: LiveView, loop: asyncio.AbstractEventLoop) -> None:
        self._view = view
        self._loop = loop

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self._loop.call_soon_threadsafe(self._view._subscribed, channel.topic)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self._loop.call_soon_threadsafe(self._view._unsubscribed, channel.topic)


class LiveView:
    """Service: serves the selected topics to Foxglove over WebSocket.

    Args:
        bus: the bus to publish from.
        clock: the app clock.
        config: the ``[ops.live]`` section.
        extra_topics: topics beyond the built-in ones that may be selected.
        log: a logger (default ``ops.live``).

    Raises:
        ConfigError: a selected topic name is unknown.
    """

    name = "ops.live"

    def __init__(
        self,
        bus: Bus,
        clock: Clock,
        config: LiveConfig,
        extra_topics: Sequence[Topic[Any]] = (),
        log: Any = None,
    ) -> None:
        try:
            self.topics = select_topics(config.topics, [*builtin_topics(), *extra_topics])
        except ValueError as exc:
            raise ConfigError("[ops.live] topics", str(exc)) from None
        self._bus = bus
        self._clock = clock
        self.config = config
        self._log = log if log is not None else get_logger("ops.live")
        self.port: int | None = None
        self.published = 0
        self.subscriptions: dict[str, int] = {}
        self.subscribed = asyncio.Event()  # set at the first client subscription (tests, logs)

    def _subscribed(self, topic: str) -> None:
        self.subscriptions[topic] = self.subscriptions.get(topic, 0) + 1
        self._log.info("live_subscribe", topic=topic)
        self.subscribed.set()

    def _unsubscribed(self, topic: str) -> None:
        self.subscriptions[topic] = max(0, self.subscriptions.get(topic, 0) - 1)

    async def _forward(self, channel: foxglove.Channel, sub: BoundedQueue[Any]) -> None:
        async for message in sub:
            if channel.has_sinks():  # no client on this topic: skip the encoding entirely
                channel.log(dumps(message), log_time=round(self._clock.now() * 1e9))
                self.published += 1

    async def run(self, ready: asyncio.Event) -> None:
        """Serve until cancelled."""
        context = foxglove.Context()
        listener = _Listener(self, asyncio.get_running_loop())
        # Binding the socket is done on a thread: it is the SDK's call, and not ours to trust.
        server = await asyncio.to_thread(
            foxglove.start_server,
            name="rovapp",
            host=self.config.host,
            port=self.config.port,
            capabilities=[Capability.Time],
            server_listener=listener,
            context=context,
        )
        try:
            self.port = server.port
            channels = [
                (
                    foxglove.Channel(t.name, schema=json_schema(t.type), context=context),
                    self._bus.queue(t, "ops.live", maxsize=64),
                )
                for t in self.topics
            ]
            self._log.info("live_view", host=self.config.host, port=self.port, topics=len(channels))
            ready.set()
            try:
                async with asyncio.TaskGroup() as tg:
                    for channel, sub in channels:
                        tg.create_task(
                            self._forward(channel, sub), name=f"ops.live.{channel.topic()}"
                        )
            finally:
                for channel, sub in channels:
                    sub.close()
                    channel.close()
        finally:
            await asyncio.to_thread(server.stop)
