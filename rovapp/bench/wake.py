"""What waking up costs on this machine: the same work right after an idle pause and warm.

The app is idle between events: ~80 wake-ups a second, each doing a little work (one datagram,
one control cycle). On a bare-metal board the first instructions after a wake-up cost about what
they cost warm. On a virtual machine whose idle vCPU is halted and handed back to the host,
they can cost several times more: the caches, TLB and branch predictors were someone else's
meanwhile, and the first system calls run cold. This section measures that factor directly, so
the CPU shares of ``rovapp bench`` can be read for what they are:

* ``sendto``: one 50-byte UDP datagram to a local socket nobody waits on (no receiver to wake),
  timed first after a pause and again at once;
* ``python``: a fixed piece of interpreter work (300 dict inserts and a sum), the same way.

The ``first/warm`` ratios are the machine's wake-up penalty; ~1 where idle costs nothing.
"""

from __future__ import annotations

import socket
import time
from typing import Any

__all__ = ["wake_penalty"]


def _python_work() -> int:
    d = {}
    for i in range(300):
        d[i] = i * 2
    return sum(d.values())


def wake_penalty(quick: bool = False, *, idle_s: float = 0.025) -> dict[str, Any]:
    """Time ``sendto`` and a fixed Python workload first after ``idle_s`` of sleep, then warm.

    Blocks for about ``2 · samples · idle_s`` seconds (10 s; 1 s with ``quick``); run it
    outside any event loop.
    """
    samples = 20 if quick else 200
    payload = b"x" * 50
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
    ):
        rx.bind(("127.0.0.1", 0))
        rx.setblocking(False)
        addr = rx.getsockname()
        send_first = send_warm = work_first = work_warm = 0.0
        for _ in range(samples):
            time.sleep(idle_s)
            t0 = time.perf_counter()
            tx.sendto(payload, addr)
            t1 = time.perf_counter()
            tx.sendto(payload, addr)
            t2 = time.perf_counter()
            send_first += t1 - t0
            send_warm += t2 - t1
            _drain(rx)
        for _ in range(samples):
            time.sleep(idle_s)
            t0 = time.perf_counter()
            _python_work()
            t1 = time.perf_counter()
            _python_work()
            t2 = time.perf_counter()
            work_first += t1 - t0
            work_warm += t2 - t1
    us = 1e6 / samples
    return {
        "idle_s": idle_s,
        "samples": samples,
        "sendto_us": {"first": send_first * us, "warm": send_warm * us},
        "python_work_us": {"first": work_first * us, "warm": work_warm * us},
        "ratios": {
            "sendto_first/warm": send_first / send_warm if send_warm else None,
            "python_first/warm": work_first / work_warm if work_warm else None,
        },
    }


def _drain(sock: socket.socket) -> None:
    while True:
        try:
            sock.recv(2048)
        except BlockingIOError:
            return
