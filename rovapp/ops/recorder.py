"""Record bus topics to MCAP files that open in Foxglove, without ever blocking the control loop.

Each selected topic gets a bounded bus queue; one small task per topic moves arriving messages
into a hand-off queue, stamped with the clock time of arrival. A writer thread (not the event
loop) encodes them as JSON, writes MCAP with a JSON Schema per message class (derived from the
dataclass, see :mod:`rovapp.ops.encoding`), and rotates segments by size and by time. When the
writer falls behind, the hand-off queue is bounded too: messages are dropped and counted, never
waited for.

Times in the file: ``publish_time`` is the app clock's time in nanoseconds (what replay feeds a
``VirtualClock`` with); ``log_time`` is that plus the wall-clock offset captured at start, so
Foxglove's timeline shows real dates. The offset is stored in the ``rovapp`` metadata record.
Segments are written as ``*.mcap.part`` and renamed to ``*.mcap`` once finished, so a file that
opens is always complete; after a power cut, ``mcap recover`` rescues a ``.part``.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import json
import os
import queue
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from rovapp import __version__
from rovapp.bus import BoundedQueue, Bus, Topic
from rovapp.clock import Clock
from rovapp.errors import ConfigError
from rovapp.logs import get_logger
from rovapp.ops.config import RecordingConfig
from rovapp.ops.encoding import builtin_topics, dumps, json_schema, select_topics

__all__ = ["Recorder", "RecorderStats", "recording_directory"]

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
_STOP = object()
_CHUNK_BYTES = 256 * 1024  # a chunk is the unit of loss on power failure; keep it small


def recording_directory(configured: str = "", environ: Mapping[str, str] | None = None) -> Path:
    """Where segments go: configured, else ``$STATE_DIRECTORY/recordings``, else ``recordings``."""
    if configured:
        return Path(configured)
    env = os.environ if environ is None else environ
    state = env.get("STATE_DIRECTORY", "").split(":")[0]
    return Path(state) / "recordings" if state else Path("recordings")


@dataclass(frozen=True)
class RecorderStats:
    """Counters of a recorder."""

    received: int
    written: int
    dropped: int
    bus_dropped: int
    segments: tuple[str, ...]
    errors: int


class _Segment:
    """One MCAP file being written (writer thread only)."""

    def __init__(self, path: Path, compression: CompressionType, offset_ns: int) -> None:
        self.part = path.with_name(path.name + ".part")
        self.path = path
        self._fh: IO[bytes] = self.part.open("wb")
        self._writer = Writer(self._fh, chunk_size=_CHUNK_BYTES, compression=compression)
        self._writer.start(profile="", library=f"rovapp {__version__}")
        self._writer.add_metadata(
            "rovapp", {"version": __version__, "clock_offset_ns": str(offset_ns)}
        )
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self.first_ns: int | None = None

    def write(self, topic: Topic[Any], clock_ns: int, log_ns: int, data: bytes) -> None:
        channel = self._channels.get(topic.name)
        if channel is None:
            schema = json_schema(topic.type)
            schema_id = self._writer.register_schema(
                name=f"rovapp.{topic.type.__name__}",
                encoding="jsonschema",
                data=json.dumps(schema).encode(),
            )
            channel = self._writer.register_channel(
                topic=topic.name, message_encoding="json", schema_id=schema_id
            )
            self._channels[topic.name] = channel
        if self.first_ns is None:
            self.first_ns = clock_ns
        self._sequence += 1
        self._writer.add_message(channel, log_ns, data, clock_ns, self._sequence)

    def size(self) -> int:
        return self._fh.tell()

    def close(self) -> Path:
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._fh.close()
        os.replace(self.part, self.path)
        return self.path


class Recorder:
    """Service: records the configured topics into rotating MCAP segments.

    Args:
        bus: the bus to record.
        clock: the app clock (arrival times).
        config: the ``[ops.recording]`` section.
        directory: where segments go (created if missing).
        extra_topics: topics beyond the built-in ones that may be selected.
        epoch_offset_s: wall time minus clock time; default measured at construction.
        log: a logger (default ``ops.recorder``).

    Raises:
        ConfigError: a selected topic name is unknown.
    """

    name = "ops.recorder"

    def __init__(
        self,
        bus: Bus,
        clock: Clock,
        config: RecordingConfig,
        directory: Path,
        extra_topics: Sequence[Topic[Any]] = (),
        epoch_offset_s: float | None = None,
        log: Any = None,
    ) -> None:
        try:
            self.topics = select_topics(config.topics, [*builtin_topics(), *extra_topics])
        except ValueError as exc:
            raise ConfigError("[ops.recording] topics", str(exc)) from None
        self._clock = clock
        self.config = config
        self.directory = directory
        offset = time.time() - clock.now() if epoch_offset_s is None else epoch_offset_s
        self._offset_ns = round(offset * 1e9)
        self._log = log if log is not None else get_logger("ops.recorder")
        self._subs: list[tuple[Topic[Any], BoundedQueue[Any]]] = [
            (t, bus.queue(t, "ops.recorder", maxsize=config.buffer)) for t in self.topics
        ]
        self._pending: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._lock = threading.Lock()  # counters shared with the writer thread
        self.received = 0
        self.written = 0
        self.dropped = 0
        self.errors = 0
        self.segments: list[str] = []

    def stats(self) -> RecorderStats:
        """Current counters (``bus_dropped``: overflow of the per-topic bus queues)."""
        with self._lock:
            return RecorderStats(
                self.received,
                self.written,
                self.dropped,
                sum(s.dropped for _, s in self._subs),
                tuple(self.segments),
                self.errors,
            )

    def _offer(self, topic: Topic[Any], message: object) -> None:
        self.received += 1
        if self._pending.qsize() >= self.config.buffer:
            with self._lock:
                self.dropped += 1  # the writer is behind: drop, never wait
            return
        self._pending.put((topic, round(self._clock.now() * 1e9), message))

    async def _collect(self, topic: Topic[Any], sub: BoundedQueue[Any]) -> None:
        async for message in sub:
            self._offer(topic, message)

    async def run(self, ready: asyncio.Event) -> None:
        """Record until cancelled; the current segment is finished on the way out."""
        await asyncio.to_thread(self.directory.mkdir, parents=True, exist_ok=True)
        writer = asyncio.ensure_future(asyncio.to_thread(self._write_loop))
        self._log.info("recording", directory=str(self.directory), topics=len(self.topics))
        try:
            async with asyncio.TaskGroup() as tg:
                for topic, sub in self._subs:
                    tg.create_task(self._collect(topic, sub), name=f"ops.recorder.{topic.name}")
                ready.set()
        finally:
            for _, sub in self._subs:
                sub.close()
            self._pending.put(_STOP)
            # Shielded: a second cancellation must not abandon the segment half-written.
            await asyncio.shield(writer)
            self._log.info("recording_stopped", **self.stats().__dict__)

    # -- writer thread ---------------------------------------------------------------------------
    def _segment_path(self, clock_ns: int, index: int) -> Path:
        wall = dt.datetime.fromtimestamp((clock_ns + self._offset_ns) / 1e9, tz=dt.UTC)
        return self.directory / f"rovapp-{wall:%Y%m%d-%H%M%S}-{index:04d}.mcap"

    def _write_loop(self) -> None:
        segment: _Segment | None = None
        index = 0
        max_bytes = self.config.segment_mb * 1024 * 1024
        max_ns = self.config.segment_s * 1e9
        compression = _COMPRESSION[self.config.compression]
        while (item := self._pending.get()) is not _STOP:
            topic, clock_ns, message = item
            try:
                if segment is not None and (
                    segment.size() >= max_bytes
                    or (segment.first_ns is not None and clock_ns - segment.first_ns >= max_ns)
                ):
                    self._finish(segment)
                    segment = None
                if segment is None:
                    index += 1
                    path = self._segment_path(clock_ns, index)
                    segment = _Segment(path, compression, self._offset_ns)
                segment.write(topic, clock_ns, clock_ns + self._offset_ns, dumps(message))
                with self._lock:
                    self.written += 1
            except (OSError, TypeError, ValueError) as exc:
                # A full SD card or an unencodable message costs a record, not the recorder.
                with self._lock:
                    self.errors += 1
                if self.errors == 1 or self.errors % 1000 == 0:
                    self._log.error("recording_error", error=repr(exc), errors=self.errors)
        if segment is not None:
            self._finish(segment)

    def _finish(self, segment: _Segment) -> None:
        path = segment.close()
        with self._lock:
            self.segments.append(path.name)
        self._prune()

    def _prune(self) -> None:
        keep = self.config.keep_mb * 1024 * 1024
        files = sorted(self.directory.glob("rovapp-*.mcap"), key=lambda p: p.stat().st_mtime)
        total = sum(p.stat().st_size for p in files)
        for old in files[:-1]:  # never the segment just finished
            if total <= keep:
                break
            total -= old.stat().st_size
            with contextlib.suppress(FileNotFoundError):
                old.unlink()
            self._log.info("recording_pruned", file=old.name)
