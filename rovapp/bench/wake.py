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
from collections.abc import Callable
from typing import Any

__all__ = ["wake_penalty"]


def _python_work() -> int:
    d = {}
    for i in range(300):
        d[i] = i * 2
    return sum(d.values())


def _first_and_warm(
    action: Callable[[], object],
    samples: int,
    idle_s: float,
    after: Callable[[], object] = lambda: None,
) -> tuple[float, float]:
    """Mean seconds of ``action`` right after ``idle_s`` of sleep, and of a second one at once."""
    first = warm = 0.0
    for _ in range(samples):
        time.sleep(idle_s)
        t0 = time.perf_counter()
        action()
        t1 = time.perf_counter()
        action()
        t2 = time.perf_counter()
        first += t1 - t0
        warm += t2 - t1
        after()
    return first / samples, warm / samples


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
        send = _first_and_warm(
            lambda: tx.sendto(payload, addr), samples, idle_s, lambda: _drain(rx)
        )
    work = _first_and_warm(_python_work, samples, idle_s)
    return {
        "idle_s": idle_s,
        "samples": samples,
        "sendto_us": {"first": send[0] * 1e6, "warm": send[1] * 1e6},
        "python_work_us": {"first": work[0] * 1e6, "warm": work[1] * 1e6},
        "ratios": {
            "sendto_first/warm": send[0] / send[1] if send[1] else None,
            "python_first/warm": work[0] / work[1] if work[1] else None,
        },
    }


def _drain(sock: socket.socket) -> None:
    while True:
        try:
            sock.recv(2048)
        except BlockingIOError:
            return
