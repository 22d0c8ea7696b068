"""Soak: the mission in lockstep for 2 h of simulated time (repeated circuits); print figures.

Prints RSS at start, after warm-up and at the end (and every 10 simulated minutes), the
control loop's compute time per cycle (wall-clock percentiles: what a real-time loop must fit
in its 50 ms), control-loop overruns, drops per topic (bus statistics) and every failsafe event.

Usage: ``python bench/soak.py [--sim-s 7200] [--warmup-s 600] [--circuits 60]``

Note: the lockstep harness's trace sampler keeps the whole trajectory in memory (it is the
evaluation record, not part of the service); its size is printed so RSS growth can be read
without it.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep

ROOT = Path(__file__).resolve().parents[1]


def rss_mib() -> float:
    """Resident set size of this process, MiB."""
    with open("/proc/self/statm", encoding="ascii") as fh:
        pages = int(fh.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _deep_size(obj: Any, seen: set[int] | None = None) -> int:
    """Approximate bytes held by ``obj`` and what it references (dataclasses, containers)."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    size = sys.getsizeof(obj)
    if isinstance(obj, dict):
        size += sum(_deep_size(k, seen) + _deep_size(v, seen) for k, v in obj.items())
    elif isinstance(obj, list | tuple | set | frozenset):
        size += sum(_deep_size(v, seen) for v in obj)
    elif hasattr(obj, "__slots__"):
        size += sum(_deep_size(getattr(obj, s), seen) for s in obj.__slots__ if hasattr(obj, s))
    elif hasattr(obj, "__dict__"):
        size += _deep_size(vars(obj), seen)
    return size


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


async def main(sim_s: float, warmup_s: float, circuits: int) -> int:
    data = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    more = variants.start_overrides(1, data) | {
        "mission.circuits_per_depth": circuits,
        "mission.timeouts.mission_s": sim_s + 3600.0,
    }
    loaded = parse_config(variants.apply(data, more), "config.toml")
    rss: list[tuple[float, float, int]] = [(0.0, rss_mib(), 0)]
    cycle_s: list[float] = []
    state: dict[str, Any] = {"wrapped": False, "next": 600.0, "warm": None}

    def on_step(now: float, runner: Any, app: Any) -> None:
        if not state["wrapped"] and app.parts.control:
            control = app.parts.control[0]
            inner = control.cycle

            def timed(t: float) -> Any:
                t0 = time.perf_counter()
                try:
                    return inner(t)
                finally:
                    cycle_s.append(time.perf_counter() - t0)

            control.cycle = timed  # the bench measures the real cycle, unchanged
            state["wrapped"] = True
        if now >= state["next"]:
            state["next"] += 600.0
            rss.append((now, rss_mib(), 0))
            print(f"  t={now:7.0f} s  RSS {rss[-1][1]:7.1f} MiB", flush=True)
        if state["warm"] is None and now >= warmup_s:
            state["warm"] = rss_mib()

    wall0 = time.perf_counter()
    result = await run_lockstep(loaded, max_sim_s=sim_s, step_s=1.0, on_step=on_step)
    wall = time.perf_counter() - wall0
    end = rss_mib()
    app = result.app
    control = app.parts.control[0]
    supervisor = next((s for s in app.parts.control if getattr(s, "name", "") == "safety"), None)
    events = list(getattr(supervisor, "events", []))
    warm = state["warm"] if state["warm"] is not None else end
    print(
        f"simulated {result.summary['sim_time_s']:.0f} s in {wall:.0f} s wall;"
        f" exit: {result.exit_reason}"
    )
    print(f"circuits completed {result.summary.get('circuits_completed')}")
    print(
        f"RSS start {rss[0][1]:.1f} MiB, after warm-up ({warmup_s:.0f} s) {warm:.1f} MiB,"
        f" end {end:.1f} MiB: growth after warm-up {100 * (end - warm) / warm:+.2f} %"
    )
    kept = len(result.trace.samples) + len(result.trace.classifications)
    trace = result.trace
    trace_mib = (
        sum(
            len(records) * _deep_size(records[-1])
            for records in (trace.samples, trace.classifications)
            if records
        )
        / 2**20
    )
    print(
        f"trace records kept by the harness (not the service): {kept},"
        f" ≈ {trace_mib:.1f} MiB; RSS growth after warm-up without them"
        f" {100 * (end - warm - trace_mib * (1 - warmup_s / sim_s)) / warm:+.2f} %"
    )
    us = [c * 1e6 for c in cycle_s]
    print(
        f"control cycle compute ({len(us)} cycles): p50 {_pct(us, 0.5):.0f} µs,"
        f" p95 {_pct(us, 0.95):.0f} µs, p99 {_pct(us, 0.99):.0f} µs,"
        f" max {max(us, default=float('nan')):.0f} µs;"
        f" overruns {getattr(control, 'overruns', '?')}"
    )
    print("drops per topic (subscriber: dropped / overwritten):")
    any_drop = False
    for ts in app.bus.all_stats():
        for sub in ts.subscribers:
            if sub.dropped:
                any_drop = True
                print(f"  {ts.name:<22} {sub.name:<20} dropped {sub.dropped}")
    if not any_drop:
        print("  none dropped (latest-value subscribers overwrite by design)")
    print(f"failsafe transitions: {len(events)}")
    for e in events:
        print(
            f"  t={e.stamp:8.1f} {e.fault}:{e.source} -> {e.reaction}"
            f" {'ON ' if e.active else 'off'} {e.detail}"
        )
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-s", type=float, default=7200.0, help="simulated seconds")
    parser.add_argument("--warmup-s", type=float, default=600.0, help="warm-up, simulated s")
    parser.add_argument("--circuits", type=int, default=60, help="circuits per depth")
    args = parser.parse_args()
    sys.exit(asyncio.run(main(args.sim_s, args.warmup_s, args.circuits)))
