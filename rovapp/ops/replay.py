"""Reading recordings back: MCAP segments → typed bus messages → a bus under a ``VirtualClock``.

This is the input half of ``rovapp replay``: :func:`read_recording` decodes the recorder's JSON
back into the message dataclasses (``null`` floats become NaN again) in ``publish_time`` order,
and :func:`feed` publishes the chosen topics on a bus, advancing a
:class:`~rovapp.clock.VirtualClock` to each message's recorded clock time first, so whatever
runs on that bus and clock (behaviours, arbiter, control loop) sees the dive's inputs at the
dive's times, deterministically. :func:`replay_decisions` runs a control loop that way and
returns its arbiter decisions, so a re-run with another config or model can be compared with the
recorded ones.

Recorded times are nanoseconds, which cannot hold every clock float exactly; when a message's own
``stamp`` is within a microsecond of its recorded arrival, the stamp *is* the arrival time (drivers
and the simulator stamp on publication), and replay uses that exact float, so the order of a
message and a control cycle at the same instant is the recorded one.
"""

from __future__ import annotations

import asyncio
import dataclasses
import io
import json
import math
import os
import types
import typing
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any, Protocol

from mcap.reader import NonSeekingReader

from rovapp.bus import Bus, Topic
from rovapp.clock import VirtualClock
from rovapp.errors import UsageError
from rovapp.messages import ArbiterDebug, Topics
from rovapp.ops.encoding import builtin_topics

__all__ = [
    "SENSOR_TOPICS",
    "ControlService",
    "Divergence",
    "RecordedMessage",
    "RecordingError",
    "compare_decisions",
    "feed",
    "from_jsonable",
    "read_recording",
    "replay_decisions",
]

#: What a replay feeds by default: the measurements, not what the app computed from them.
SENSOR_TOPICS = (
    "sensors.ping1d",
    "sensors.sonar",
    "sensors.heading",
    "sensors.depth",
    "sensors.health",
    "vehicle.attitude",
    "vehicle.status",
    "vehicle.telemetry",
)


@dataclass(frozen=True)
class RecordedMessage:
    """One message read back: recorded clock time, topic and the decoded message."""

    time: float
    topic: Topic[Any]
    message: Any


def _decode(annotation: Any, value: Any) -> Any:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        return _decode(next(a for a in args if a is not type(None)), value)
    if annotation is float:
        return math.nan if value is None else float(value)
    if isinstance(annotation, type) and issubclass(annotation, Enum):
        return annotation(value)
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
        return from_jsonable(annotation, value)
    if origin is tuple:
        return tuple(_decode(args[0], v) for v in value)
    if origin is list:
        return [_decode(args[0], v) for v in value]
    if origin is dict:
        return {_decode(args[0], k): _decode(args[1], v) for k, v in value.items()}
    return value


def from_jsonable(cls: type[Any], data: dict[str, Any]) -> Any:
    """Rebuild a message dataclass from :func:`rovapp.ops.encoding.to_jsonable` output."""
    hints = typing.get_type_hints(cls)
    kwargs = {
        f.name: _decode(hints[f.name], data[f.name])
        for f in dataclasses.fields(cls)
        if f.name in data
    }
    return cls(**kwargs)


#: Largest recording segment read (the recorder rotates at ``segment_mb``, 64 MiB by default).
_MAX_SEGMENT = 1 << 30


class RecordingError(UsageError):
    """A recording is truncated, corrupt or not an rovapp MCAP file (found by fuzzing)."""


def read_recording(
    paths: Sequence[Path], extra_topics: Iterable[Topic[Any]] = ()
) -> Iterator[RecordedMessage]:
    """Every message of known topics in ``paths`` (segments in order), by recorded clock time.

    Topics this rovapp does not know are skipped (a recording from a newer version).
    """
    known = {t.name: t for t in [*builtin_topics(), *extra_topics]}
    out: list[tuple[int, int, RecordedMessage]] = []
    for path in paths:
        try:
            _read_segment(path, known, out)
        except RecordingError:
            raise
        except OSError as exc:
            raise RecordingError(f"{path}: cannot read: {exc.strerror or exc}") from None
        except Exception as exc:
            raise RecordingError(f"{path}: not a valid rovapp recording: {exc!r:.200}") from None
    out.sort(key=lambda x: (x[0], x[1]))
    for _, _, item in out:
        yield item


def _read_segment(
    path: Path, known: dict[str, Topic[Any]], out: list[tuple[int, int, RecordedMessage]]
) -> None:
    with path.open("rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > _MAX_SEGMENT:
            raise RecordingError(f"{path}: {size} bytes, more than a segment can be")
        data = fh.read()
    # In memory, every read is bounded by the file: a corrupt length inside a record (a chunk's
    # data_length) made the file reader allocate gigabytes (fuzzing found MemoryError there).
    reader = NonSeekingReader(io.BytesIO(data), record_size_limit=max(len(data), 1))
    for _, channel, message in reader.iter_messages():
        topic = known.get(channel.topic)
        if topic is None:
            continue
        fields = json.loads(message.data)
        if not isinstance(fields, dict):
            raise RecordingError(f"{path}: a {topic.name} message is not a JSON object")
        decoded = from_jsonable(topic.type, fields)
        t = message.publish_time / 1e9
        stamp = getattr(decoded, "stamp", None)
        if isinstance(stamp, float) and abs(stamp - t) < 1e-6:
            t = stamp
        item = RecordedMessage(t, topic, decoded)
        out.append((message.publish_time, len(out), item))


async def feed(
    bus: Bus,
    clock: VirtualClock,
    messages: Iterable[RecordedMessage],
    topics: Iterable[str] = SENSOR_TOPICS,
) -> int:
    """Publish the ``topics`` among ``messages`` at their recorded times; returns the count."""
    wanted = set(topics)
    count = 0
    for item in messages:
        if item.topic.name not in wanted:
            continue
        if item.time > clock.now():
            await clock.advance_to(item.time)
        bus.publish(item.topic, item.message)
        count += 1
    await clock.settle()
    return count


class ControlService(Protocol):
    """What :func:`replay_decisions` runs: ``rovapp.control.ControlLoop`` or anything alike."""

    async def run(self, ready: asyncio.Event) -> None:
        """Cycle until cancelled; set ``ready`` before the first cycle."""
        ...


async def replay_decisions(
    messages: Sequence[RecordedMessage],
    loop: ControlService,
    bus: Bus,
    clock: VirtualClock,
    topics: Iterable[str] = SENSOR_TOPICS,
    ready_timeout_s: float = 30.0,
) -> list[ArbiterDebug]:
    """Feed ``messages`` to ``loop`` (built on ``bus`` and ``clock``); return its decisions.

    Messages recorded before the clock's current time (set it to the recorded loop's first
    cycle) are published first; then the loop is started and awaited ready (model loading may
    take real time on a thread; virtual time stands still meanwhile), the remaining messages are
    fed at their times, and the loop is cancelled after the last one.
    """
    decisions = bus.queue(Topics.ARBITER_DEBUG, "ops.replay", maxsize=1_000_000)
    wanted = set(topics)
    start = clock.now()
    # What arrived before the loop's first cycle is on the bus when that cycle runs.
    for item in messages:
        if item.time < start and item.topic.name in wanted:
            bus.publish(item.topic, item.message)
    later = [m for m in messages if m.time >= start]
    ready = asyncio.Event()
    task = asyncio.ensure_future(loop.run(ready))
    try:
        waiter = asyncio.ensure_future(ready.wait())
        try:
            async with asyncio.timeout(ready_timeout_s):  # wall clock: bounds model loading only
                await asyncio.wait({task, waiter}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            waiter.cancel()
        if task.done():
            task.result()  # the loop failed before it was ready: raise that
        await feed(bus, clock, later, wanted)
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
    out = []
    while (d := decisions.poll()) is not None:
        out.append(d)
    decisions.close()
    return out


@dataclass(frozen=True)
class Divergence:
    """Where two decision sequences first differ."""

    index: int
    stamp: float | None
    fields: tuple[str, ...]  # "activations.edge", "fused.yaw", "rule_strengths.r3", "length"


def _flat(debug: ArbiterDebug) -> dict[str, Any]:
    out: dict[str, Any] = {"stamp": debug.stamp}
    out |= {f"activations.{k}": v for k, v in debug.activations.items()}
    out |= {f"rule_strengths.{k}": v for k, v in debug.rule_strengths.items()}
    out |= {
        f"fused.{f.name}": getattr(debug.fused, f.name) for f in dataclasses.fields(debug.fused)
    }
    return out


def compare_decisions(
    recorded: Sequence[ArbiterDebug], replayed: Sequence[ArbiterDebug]
) -> Divergence | None:
    """The first cycle where ``replayed`` differs from ``recorded`` (``None``: identical).

    Only the cycles both contain are compared; a replay that stops early is not a divergence.
    """
    for index, (a, b) in enumerate(zip(recorded, replayed, strict=False)):
        if a != b:
            fa, fb = _flat(a), _flat(b)
            keys = sorted(k for k in fa.keys() | fb.keys() if fa.get(k) != fb.get(k))
            return Divergence(index, a.stamp, tuple(keys))
    return None
