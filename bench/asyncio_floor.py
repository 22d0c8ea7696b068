"""The CPU floor of an asyncio process that only wakes as often as ``rovapp run`` does.

``rovapp bench`` reports the app's CPU share at nominal rates. Part of it is the cost of
waking up at all: an epoll wait that returns, a datagram read, a ``sendto`` on loopback, a
timer. This script measures that part alone on the machine it runs on: a receiver process
that gets ``--rx`` datagrams a second from a sender process, answers ``--tx`` of them and wakes
on ``--timers`` timers a second, and does nothing else. The defaults are the rates measured
for ``rovapp run`` against ``rovapp sim`` (55 MAVLink + ~15 Ping replies + the rest; 43 RC
overrides + ~15 Ping requests + heartbeats; the supervisor, the Ping1D poll and the control
loop's idle periods).

    python bench/asyncio_floor.py [--seconds 20] [--rx 89] [--tx 74] [--timers 34]

Prints the receiver's CPU time over wall time (share of one core).
"""

from __future__ import annotations

import argparse
import asyncio
import socket
import subprocess
import sys
import time
from typing import Any


def _send(port: int, rate: float, seconds: float) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    payload = b"\xfd" + bytes(39)  # the size of an ATTITUDE frame
    next_t = time.monotonic()
    end = next_t + seconds
    while (now := time.monotonic()) < end:
        sock.sendto(payload, ("127.0.0.1", port))
        next_t += 1.0 / rate
        time.sleep(max(0.0, next_t - now))


async def _receive(sock: socket.socket, args: argparse.Namespace) -> float:
    loop = asyncio.get_running_loop()
    answer_every = args.rx / args.tx if args.tx > 0 else float("inf")

    class Protocol(asyncio.DatagramProtocol):
        def __init__(self) -> None:
            self.count = 0.0
            self.transport: Any = None

        def connection_made(self, transport: asyncio.BaseTransport) -> None:
            self.transport = transport

        def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
            self.count += 1.0
            if self.count >= answer_every and self.transport is not None:
                self.count -= answer_every
                self.transport.sendto(data[:40], addr)

    transport, _ = await loop.create_datagram_endpoint(Protocol, sock=sock)

    timer: asyncio.TimerHandle | None = None

    def tick() -> None:  # a bare timer, as a sleeping task's wake-up costs at least this
        nonlocal timer
        timer = loop.call_later(1.0 / args.timers, tick)

    if args.timers > 0:
        tick()
    try:
        await asyncio.sleep(2.0)  # the sender starts, the loop settles
        c0, t0 = time.process_time(), time.monotonic()
        await asyncio.sleep(args.seconds)
        share = (time.process_time() - c0) / (time.monotonic() - t0)
    finally:
        if timer is not None:
            timer.cancel()
        transport.close()
    return share


def main() -> int:
    """Run the receiver here and the sender as a child process; print the share."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rx", type=float, default=89.0, help="datagrams in per second")
    parser.add_argument("--tx", type=float, default=74.0, help="datagrams out per second")
    parser.add_argument("--timers", type=float, default=34.0, help="timer wake-ups per second")
    parser.add_argument("--send-to", type=int, help=argparse.SUPPRESS)  # the child's role
    args = parser.parse_args()
    if args.send_to is not None:
        _send(args.send_to, args.rx, args.seconds + 4.0)
        return 0
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    role = ["--send-to", str(port), "--rx", str(args.rx), "--seconds", str(args.seconds)]
    child = subprocess.Popen([sys.executable, __file__, *role])
    try:
        share = asyncio.run(_receive(sock, args))
    finally:
        child.terminate()
        child.wait()
    print(
        f"asyncio floor: {share:.4f} of one core "
        f"({args.rx:g} datagrams/s in, {args.tx:g} out, {args.timers:g} timer wake-ups/s, "
        f"{args.seconds:g} s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
