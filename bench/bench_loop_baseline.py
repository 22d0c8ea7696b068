"""The host's own event-loop wake-up jitter: a bare asyncio loop at 100 Hz, nothing else.

Run: ``.venv/bin/python bench/bench_loop_baseline.py [--seconds S]``. Read the simulator's
real-time jitter (``bench/bench_sim_realtime.py``) against this: no asyncio program on the host
can wake up more punctually than this loop does.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import time


async def _measure(seconds: float, rate_hz: float) -> list[float]:
    period = 1.0 / rate_hz
    late: list[float] = []
    t0 = time.monotonic()
    for n in range(1, int(seconds * rate_hz) + 1):
        deadline = t0 + n * period
        await asyncio.sleep(max(0.0, deadline - time.monotonic()))
        late.append(time.monotonic() - deadline)
    return late


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=100.0)
    args = parser.parse_args()
    late = sorted(asyncio.run(_measure(args.seconds, args.rate)))
    pct = {p: late[min(len(late) - 1, int(p / 100 * len(late)))] * 1e3 for p in (50, 99)}
    print(
        f"bare asyncio loop at {args.rate:g} Hz for {args.seconds:g} s: wake-up lateness ms "
        f"p50 {pct[50]:.3f}  p99 {pct[99]:.3f}  max {late[-1] * 1e3:.3f}  "
        f"(load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)"
    )


if __name__ == "__main__":
    main()
