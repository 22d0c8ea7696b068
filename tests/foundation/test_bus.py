from __future__ import annotations

import asyncio
from dataclasses import dataclass

import pytest

from rovapp.bus import Bus, SubscriptionClosed, Topic
from rovapp.clock import VirtualClock


@dataclass(frozen=True, slots=True)
class Reading:
    stamp: float
    value: int


@dataclass(frozen=True, slots=True)
class Other:
    stamp: float


TOPIC = Topic("test.reading", Reading)


def test_latest_value_keeps_only_the_newest() -> None:
    bus = Bus(VirtualClock())
    sub = bus.latest(TOPIC, "reader")
    assert sub.poll() is None
    for i in range(5):
        bus.publish(TOPIC, Reading(0.0, i))
    got = sub.poll()
    assert got is not None and got.value == 4
    assert sub.poll() is None  # each value is delivered once
    assert sub.peek() == Reading(0.0, 4)  # but can still be looked at
    stats = sub.stats()
    assert (stats.delivered, stats.overwritten, stats.dropped) == (1, 4, 0)


def test_bounded_queue_drops_oldest_and_counts() -> None:
    bus = Bus(VirtualClock())
    sub = bus.queue(TOPIC, "recorder", maxsize=3)
    for i in range(7):
        bus.publish(TOPIC, Reading(0.0, i))
    assert [m.value for m in iter(sub.poll, None)] == [4, 5, 6]
    assert sub.dropped == 4
    assert bus.stats(TOPIC).subscribers[0].dropped == 4


def test_fan_out_reaches_every_subscriber_with_its_own_semantics() -> None:
    bus = Bus(VirtualClock())
    latest = [bus.latest(TOPIC, f"l{i}") for i in range(2)]
    queues = [bus.queue(TOPIC, f"q{i}", maxsize=10) for i in range(2)]
    for i in range(3):
        bus.publish(TOPIC, Reading(0.0, i))
    assert [s.poll() for s in latest] == [Reading(0.0, 2)] * 2
    for q in queues:
        assert [m.value for m in iter(q.poll, None)] == [0, 1, 2]


async def test_slow_subscriber_never_blocks_publisher_or_others() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    slow = bus.queue(TOPIC, "slow", maxsize=2)  # never read
    fast = bus.queue(TOPIC, "fast", maxsize=1000)
    received: list[int] = []

    async def reader() -> None:
        async for msg in fast:
            received.append(msg.value)

    task = asyncio.create_task(reader(), name="test.reader")
    for i in range(100):
        bus.publish(TOPIC, Reading(clock.now(), i))  # synchronous: would hang if it awaited
        await clock.advance(0.01)
    fast.close()
    await task
    assert received == list(range(100))
    assert slow.pending == 2 and slow.dropped == 98


async def test_subscriber_that_raises_breaks_nobody_else() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    bad = bus.latest(TOPIC, "bad")
    good = bus.queue(TOPIC, "good", maxsize=10)

    async def bad_reader() -> None:
        await bad.get()
        raise RuntimeError("subscriber bug")

    task = asyncio.create_task(bad_reader(), name="test.bad")
    bus.publish(TOPIC, Reading(0.0, 1))
    await clock.settle()
    with pytest.raises(RuntimeError, match="subscriber bug"):
        await task
    bus.publish(TOPIC, Reading(0.0, 2))  # publisher unaffected
    assert [m.value for m in iter(good.poll, None)] == [1, 2]


async def test_get_waits_and_close_releases_waiter() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    sub = bus.latest(TOPIC, "w")
    waiter = asyncio.create_task(sub.get(), name="test.waiter")
    await clock.settle()
    assert not waiter.done()
    bus.publish(TOPIC, Reading(0.0, 7))
    assert (await waiter).value == 7
    waiter2 = asyncio.create_task(sub.get(), name="test.waiter2")
    await clock.settle()
    sub.close()
    with pytest.raises(SubscriptionClosed):
        await waiter2
    bus.publish(TOPIC, Reading(0.0, 8))  # closed subscriptions get nothing
    assert sub.poll() is None
    assert bus.stats(TOPIC).subscribers == ()


async def test_staleness_and_rate_follow_the_clock() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    assert bus.age(TOPIC) is None and bus.is_stale(TOPIC, 1.0)
    for i in range(50):  # 10 Hz for 5 s
        bus.publish(TOPIC, Reading(clock.now(), i))
        await clock.advance(0.1)
    stats = bus.stats(TOPIC)
    assert stats.count == 50
    assert stats.rate_hz == pytest.approx(10.0, rel=0.02)
    assert bus.age(TOPIC) == pytest.approx(0.1)
    assert not bus.is_stale(TOPIC, 0.5)
    await clock.advance(1.0)
    assert bus.is_stale(TOPIC, 0.5)
    assert bus.last(TOPIC) == Reading(pytest.approx(4.9), 49)


def test_wrong_message_type_is_refused() -> None:
    bus = Bus(VirtualClock())
    with pytest.raises(TypeError, match="carries Reading"):
        bus.publish(TOPIC, Other(0.0))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="already carries"):
        bus.latest(Topic("test.reading", Other), "x")


def test_queue_needs_room() -> None:
    with pytest.raises(ValueError, match="maxsize"):
        Bus(VirtualClock()).queue(TOPIC, "x", maxsize=0)


async def test_accept_filter_keeps_rejected_messages_out_and_never_wakes_the_reader() -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    evens = bus.queue(TOPIC, "evens", maxsize=2, accept=lambda m: m.value % 2 == 0)
    newest_odd = bus.latest(TOPIC, "odd", accept=lambda m: m.value % 2 == 1)
    everything = bus.queue(TOPIC, "all", maxsize=10)
    waiter = asyncio.create_task(evens.get(), name="test.evens")
    await clock.settle()
    bus.publish(TOPIC, Reading(0.0, 1))
    await clock.settle()
    assert not waiter.done()  # an odd value neither queued nor woke the even reader
    bus.publish(TOPIC, Reading(0.0, 2))
    assert (await waiter).value == 2
    for i in (3, 4, 5, 6, 8):
        bus.publish(TOPIC, Reading(0.0, i))
    # Only accepted messages count towards the queue's room and its drops.
    assert [m.value for m in iter(evens.poll, None)] == [6, 8]
    assert (evens.delivered, evens.dropped) == (3, 1)
    assert newest_odd.poll() == Reading(0.0, 5)
    assert newest_odd.overwritten == 2  # 1 and 3
    assert len(list(iter(everything.poll, None))) == 7
