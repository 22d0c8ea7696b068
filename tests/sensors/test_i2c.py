"""SMBusDevice over an smbus2-like handle: calls run in worker threads, bounded by the limiter."""

from __future__ import annotations

import asyncio
import threading

from rovapp.clock import VirtualClock
from rovapp.sensors.i2c import SMBusDevice, ThreadLimiter


class BlockingHandle:
    """Stands in for ``smbus2.SMBus``: synchronous calls that block until released."""

    def __init__(self, loop: asyncio.AbstractEventLoop, limit_seen: asyncio.Event) -> None:
        self._loop = loop
        self._limit_seen = limit_seen
        self.release = threading.Event()
        self.lock = threading.Lock()
        self.active = 0
        self.max_active = 0
        self.threads: set[int] = set()
        self.closed = False

    def read_i2c_block_data(self, address: int, register: int, length: int) -> list[int]:
        with self.lock:
            self.active += 1
            self.max_active = max(self.max_active, self.active)
            self.threads.add(threading.get_ident())
            if self.active == 2:
                self._loop.call_soon_threadsafe(self._limit_seen.set)
        self.release.wait(10)
        with self.lock:
            self.active -= 1
        return [address, register, length][:length]

    def write_byte(self, address: int, value: int) -> None:
        self.threads.add(threading.get_ident())

    def close(self) -> None:
        self.closed = True


async def test_calls_run_in_threads_and_never_more_than_the_limit() -> None:
    loop = asyncio.get_running_loop()
    limit_seen = asyncio.Event()
    handle = BlockingHandle(loop, limit_seen)
    device = SMBusDevice(handle, 0x76, ThreadLimiter(2))
    reads = [
        asyncio.create_task(device.read_block(0xA0 + 2 * i, 2), name=f"test.read{i}")
        for i in range(5)
    ]
    async with asyncio.timeout(10):
        await limit_seen.wait()
    await VirtualClock().settle()  # run the loop dry: a third call must still be held back
    assert handle.max_active == 2
    handle.release.set()
    async with asyncio.timeout(10):
        results = await asyncio.gather(*reads)
    assert results == [bytes([0x76, 0xA0 + 2 * i]) for i in range(5)]
    assert handle.max_active == 2
    assert threading.get_ident() not in handle.threads  # never on the event loop's thread
    await device.write_byte(0x1E)
    await device.aclose()
    assert handle.closed
