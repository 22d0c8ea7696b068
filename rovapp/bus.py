"""In-process event bus with typed topics and declared delivery semantics.

A :class:`Topic` pairs a name with the one message class it carries. :meth:`Bus.publish` never
blocks and never awaits a subscriber: it stores the message in each subscription and wakes its
reader, nothing more, so a slow or dead subscriber cannot delay a driver or another subscriber.
Subscribers run in their own tasks; an exception there stays there.

Two subscription kinds:

* :class:`LatestValue` — for sensor readings: holds only the newest message; a reader always gets
  the newest one and older unread ones are overwritten (counted as ``overwritten``, not a drop).
* :class:`BoundedQueue` — for streams where every message matters (commands, debug records,
  recording): a FIFO of ``maxsize`` messages; on overflow the *oldest* is dropped and counted.

Either kind can take an ``accept`` predicate: a message it rejects is never stored and never wakes
the reader (nor counts as delivered or dropped). It runs inside :meth:`Bus.publish`, in the
publisher's call, so it must be cheap and must not raise (a field test on the message). A topic
that carries several kinds of record (``vehicle.telemetry``: every MAVLink message name) then
wakes each reader only for its own.

Per-topic statistics (:class:`TopicStats`) keep the message count, a smoothed rate, the time of the
latest message and drops per subscriber, so "is this stale?" is one call: :meth:`Bus.age`.
"""

from __future__ import annotations

import asyncio
import fnmatch
from collections import deque
from collections.abc import AsyncIterator, Callable, Iterable
from dataclasses import dataclass
from typing import Generic, TypeVar

from rovapp.clock import Clock, WallClock

__all__ = [
    "BoundedQueue",
    "Bus",
    "LatestValue",
    "Subscription",
    "SubscriptionClosed",
    "SubscriptionStats",
    "Topic",
    "TopicStats",
    "Watch",
]

T = TypeVar("T")

#: Time constant of the smoothed message rate, s: long enough to ignore jitter, short enough for
#: a health check to notice a sensor slowing down within a few seconds.
_RATE_TAU_S = 2.0


@dataclass(frozen=True, slots=True)
class Topic(Generic[T]):
    """A named channel carrying exactly one message type.

    Attributes:
        name: dotted name, e.g. ``"sensors.ping1d"``.
        type: the message class; :meth:`Bus.publish` rejects anything else.
    """

    name: str
    type: type[T]

    def __str__(self) -> str:
        return self.name


class SubscriptionClosed(Exception):  # noqa: N818 - reads as a state, like StopIteration
    """Raised by :meth:`Subscription.get` once the subscription is closed."""


@dataclass(frozen=True, slots=True)
class SubscriptionStats:
    """Counters of one subscription."""

    name: str
    kind: str
    delivered: int
    dropped: int
    overwritten: int
    pending: int


class Subscription(Generic[T]):
    """Base of the two subscription kinds; an async iterator of messages.

    Not created directly: use :meth:`Bus.latest` or :meth:`Bus.queue`.
    """

    kind = "base"

    def __init__(
        self, bus: Bus, topic: Topic[T], name: str, accept: Callable[[T], bool] | None = None
    ) -> None:
        self._bus = bus
        self.topic = topic
        self.name = name
        #: Messages this returns False for are not offered (see the module docstring).
        self.accept = accept
        self._waiter: asyncio.Future[None] | None = None
        self._closed = False
        self.delivered = 0
        self.dropped = 0
        self.overwritten = 0

    # -- publisher side (called synchronously from Bus.publish) --------------------------------
    def _offer(self, message: T) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def _wake(self) -> None:
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    # -- reader side ----------------------------------------------------------------------------
    def _take(self) -> T | None:  # pragma: no cover - overridden
        raise NotImplementedError

    def poll(self) -> T | None:
        """Return the next message without waiting, or ``None`` if there is none."""
        message = self._take()
        if message is not None:
            self.delivered += 1
        return message

    async def get(self) -> T:
        """Wait for and return the next message.

        Raises:
            SubscriptionClosed: the subscription was closed (before or while waiting).
        """
        while True:
            message = self.poll()
            if message is not None:
                return message
            if self._closed:
                raise SubscriptionClosed(self.name)
            self._waiter = asyncio.get_running_loop().create_future()
            try:
                await self._waiter
            finally:
                self._waiter = None

    def __aiter__(self) -> AsyncIterator[T]:
        return self._iterate()

    async def _iterate(self) -> AsyncIterator[T]:
        while True:
            try:
                message = await self.get()
            except SubscriptionClosed:
                return
            yield message

    def close(self) -> None:
        """Stop receiving; a waiting reader is released. Idempotent."""
        if not self._closed:
            self._closed = True
            self._bus._unsubscribe(self)
            self._wake()

    def stats(self) -> SubscriptionStats:
        """Return this subscription's counters."""
        return SubscriptionStats(
            self.name, self.kind, self.delivered, self.dropped, self.overwritten, self.pending
        )

    @property
    def pending(self) -> int:  # pragma: no cover - overridden
        """Messages waiting to be read."""
        raise NotImplementedError


class LatestValue(Subscription[T]):
    """Latest-value subscription: a reader always gets the newest message, at most once."""

    kind = "latest"

    def __init__(
        self, bus: Bus, topic: Topic[T], name: str, accept: Callable[[T], bool] | None = None
    ) -> None:
        super().__init__(bus, topic, name, accept)
        self._value: T | None = None
        self._fresh = False

    def _offer(self, message: T) -> None:
        if self._fresh:
            self.overwritten += 1
        self._value = message
        self._fresh = True
        self._wake()

    def _take(self) -> T | None:
        if not self._fresh:
            return None
        self._fresh = False
        return self._value

    def peek(self) -> T | None:
        """The newest message seen, read or not (``None`` before the first one)."""
        return self._value

    @property
    def pending(self) -> int:
        """1 if an unread message is held, else 0."""
        return int(self._fresh)


class BoundedQueue(Subscription[T]):
    """FIFO subscription of at most ``maxsize`` messages; overflow drops the oldest (counted)."""

    kind = "queue"

    def __init__(
        self,
        bus: Bus,
        topic: Topic[T],
        name: str,
        maxsize: int,
        accept: Callable[[T], bool] | None = None,
    ) -> None:
        if maxsize < 1:
            msg = f"maxsize must be >= 1, got {maxsize}"
            raise ValueError(msg)
        super().__init__(bus, topic, name, accept)
        self._items: deque[T] = deque()
        self.maxsize = maxsize

    def _offer(self, message: T) -> None:
        if len(self._items) >= self.maxsize:
            self._items.popleft()
            self.dropped += 1
        self._items.append(message)
        self._wake()

    def _take(self) -> T | None:
        return self._items.popleft() if self._items else None

    @property
    def pending(self) -> int:
        """Number of queued messages."""
        return len(self._items)


@dataclass(frozen=True, slots=True)
class TopicStats:
    """Statistics of one topic at the moment they were taken."""

    name: str
    count: int
    rate_hz: float
    last_time: float | None
    age_s: float | None
    subscribers: tuple[SubscriptionStats, ...]


class Watch:
    """Calls a function after every publish on the topics whose names match some patterns.

    Not created directly: use :meth:`Bus.watch`. The callback runs synchronously inside
    :meth:`Bus.publish`, so it must be quick and must not raise; it gets no message (read it
    from a subscription). Made for wake-ups: the control loop's "a sensor reading arrived".
    """

    def __init__(self, bus: Bus, patterns: tuple[str, ...], callback: Callable[[], None]) -> None:
        self._bus = bus
        self.patterns = patterns
        self.callback = callback

    def matches(self, name: str) -> bool:
        """True when topic ``name`` matches one of the patterns (shell-style, as in recording)."""
        return any(fnmatch.fnmatchcase(name, p) for p in self.patterns)

    def close(self) -> None:
        """Stop calling the callback. Idempotent."""
        self._bus._unwatch(self)


class _TopicState:
    __slots__ = ("count", "last", "last_time", "rate", "subscribers", "topic", "watchers")

    def __init__(self, topic: Topic[object]) -> None:
        self.topic = topic
        self.subscribers: list[Subscription[object]] = []
        self.watchers: list[Callable[[], None]] = []
        self.count = 0
        self.rate = 0.0
        self.last_time: float | None = None
        self.last: object | None = None


class Bus:
    """The in-process bus.

    Single event loop and not thread-safe by design: drivers that own threads hand results over
    with ``loop.call_soon_threadsafe``.

    Args:
        clock: the clock that stamps arrivals (statistics and staleness).
    """

    def __init__(self, clock: Clock | None = None) -> None:
        self._clock: Clock = clock if clock is not None else WallClock()
        self._topics: dict[str, _TopicState] = {}
        self._watches: list[Watch] = []

    def _state(self, topic: Topic[T]) -> _TopicState:
        state = self._topics.get(topic.name)
        if state is None:
            state = _TopicState(topic)  # type: ignore[arg-type]
            state.watchers = [w.callback for w in self._watches if w.matches(topic.name)]
            self._topics[topic.name] = state
        elif state.topic.type is not topic.type:
            msg = (
                f"topic {topic.name!r} already carries {state.topic.type.__name__}, "
                f"not {topic.type.__name__}"
            )
            raise TypeError(msg)
        return state

    def publish(self, topic: Topic[T], message: T) -> None:
        """Deliver ``message`` to every subscription of ``topic``; never blocks.

        Raises:
            TypeError: ``message`` is not an instance of the topic's type.
        """
        state = self._state(topic)
        if type(message) is not topic.type and not isinstance(message, topic.type):
            msg = f"{topic.name} carries {topic.type.__name__}, got {type(message).__name__}"
            raise TypeError(msg)
        now = self._clock.now()
        last = state.last_time
        if last is not None:
            dt = now - last
            if dt > 0:
                # Exponentially weighted rate; the weight follows dt so irregular streams work,
                # and the first interval seeds it so a new stream reads right at once.
                alpha = 1.0 if state.rate == 0.0 else min(1.0, dt / _RATE_TAU_S)
                state.rate += alpha * (1.0 / dt - state.rate)
        state.last_time = now
        state.last = message
        state.count += 1
        for sub in state.subscribers:
            accept = sub.accept
            if accept is None or accept(message):
                sub._offer(message)
        for callback in state.watchers:
            callback()

    def latest(
        self, topic: Topic[T], name: str, *, accept: Callable[[T], bool] | None = None
    ) -> LatestValue[T]:
        """Subscribe with latest-value semantics; ``name`` identifies the reader in statistics.

        ``accept``: only messages it returns True for are kept (default: all).
        """
        sub = LatestValue(self, topic, name, accept)
        self._state(topic).subscribers.append(sub)  # type: ignore[arg-type]
        return sub

    def queue(
        self,
        topic: Topic[T],
        name: str,
        maxsize: int = 64,
        *,
        accept: Callable[[T], bool] | None = None,
    ) -> BoundedQueue[T]:
        """Subscribe with a bounded FIFO that drops the oldest message on overflow.

        ``accept``: only messages it returns True for are queued (default: all).
        """
        sub = BoundedQueue(self, topic, name, maxsize, accept)
        self._state(topic).subscribers.append(sub)  # type: ignore[arg-type]
        return sub

    def watch(self, patterns: Iterable[str], callback: Callable[[], None]) -> Watch:
        """Call ``callback()`` after each publish on a topic matching one of ``patterns``.

        Patterns are topic names or shell patterns (``"sensors.*"``); topics that appear later
        are matched when they first appear. See :class:`Watch` for the callback's rules.
        """
        watch = Watch(self, tuple(patterns), callback)
        self._watches.append(watch)
        for name, state in self._topics.items():
            if watch.matches(name):
                state.watchers.append(callback)
        return watch

    def _unwatch(self, watch: Watch) -> None:
        if watch in self._watches:
            self._watches.remove(watch)
            for state in self._topics.values():
                if watch.callback in state.watchers:
                    state.watchers.remove(watch.callback)

    def _unsubscribe(self, sub: Subscription[T]) -> None:
        state = self._topics.get(sub.topic.name)
        if state is not None and sub in state.subscribers:
            state.subscribers.remove(sub)  # type: ignore[arg-type]

    def last(self, topic: Topic[T]) -> T | None:
        """The latest message published on ``topic`` (``None`` if none yet)."""
        state = self._topics.get(topic.name)
        return None if state is None else state.last  # type: ignore[return-value]

    def age(self, topic: Topic[T]) -> float | None:
        """Seconds since the latest message on ``topic`` (``None`` if none yet)."""
        state = self._topics.get(topic.name)
        if state is None or state.last_time is None:
            return None
        return self._clock.now() - state.last_time

    def is_stale(self, topic: Topic[T], max_age_s: float) -> bool:
        """True when ``topic`` has no message younger than ``max_age_s``."""
        age = self.age(topic)
        return age is None or age > max_age_s

    def stats(self, topic: Topic[T]) -> TopicStats:
        """Statistics of one topic."""
        state = self._state(topic)
        age = None if state.last_time is None else self._clock.now() - state.last_time
        return TopicStats(
            topic.name,
            state.count,
            state.rate,
            state.last_time,
            age,
            tuple(s.stats() for s in state.subscribers),
        )

    def all_stats(self) -> list[TopicStats]:
        """Statistics of every topic seen so far, sorted by name."""
        return [self.stats(s.topic) for _, s in sorted(self._topics.items())]
