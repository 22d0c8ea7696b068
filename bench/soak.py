"""Soak: the mission in lockstep for 2 h of simulated time (repeated circuits); print figures.

Prints the process's RSS every ``--sample-s`` simulated seconds (a series, so a bounded warm-up
shows as a plateau and a leak as a slope), RSS after warm-up and at the end with the growth
between them, the control loop's compute time per cycle (wall-clock percentiles: what a
real-time loop must fit in its period), overruns, circuits, drops per topic (bus statistics)
and every failsafe event.

By default nothing that grows with the run is kept by the harness: the demo's trace sampler is
not run (``--keep-trace`` runs it, as ``rovapp demo`` does), cycle times go into a
constant-memory :class:`~rovapp.demo.trace.LatencyHistogram`, and circuits are read from the
mission's last status on the bus. So the RSS growth is the app's and the simulator's own.

``--tracemalloc`` traces every allocation from the start (slower: use a shorter
``--sim-s``), snapshots after warm-up and at the end (after a full garbage collection) and
prints the allocation sites that grew most (file:line, size and block-count difference); RSS
figures of such a run include tracemalloc's own overhead.

Usage::

    python bench/soak.py [--sim-s 7200] [--warmup-s 600] [--sample-s 600] [--circuits 60]
                         [--keep-trace] [--tracemalloc [--top 25] [--frames 1]] 2>soak.log

Logs (structlog, the config's ``[app] log_level``, JSON lines) go to standard error.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import os
import sys
import time
import tomllib
import tracemalloc
from pathlib import Path
from typing import Any

from rovapp.config import parse_config
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.demo.trace import LatencyHistogram
from rovapp.logs import configure_logging
from rovapp.mission import MISSION_STATUS

ROOT = Path(__file__).resolve().parents[1]


def rss_mib() -> float:
    """Resident set size of this process, MiB."""
    with open("/proc/self/statm", encoding="ascii") as fh:
        pages = int(fh.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _where(filename: str) -> str:
    """A short file name: relative to the checkout, or from ``site-packages`` on."""
    path = Path(filename)
    try:
        return str(path.relative_to(ROOT))
    except ValueError:
        parts = path.parts
        if "site-packages" in parts:
            return "/".join(parts[parts.index("site-packages") + 1 :])
        return filename


def _snapshot() -> tracemalloc.Snapshot:
    gc.collect()  # unreachable cycles awaiting collection are not growth
    return tracemalloc.take_snapshot().filter_traces(
        [
            tracemalloc.Filter(False, tracemalloc.__file__),
            tracemalloc.Filter(False, "<frozen importlib._bootstrap*>"),
        ]
    )


def _print_growth(before: tracemalloc.Snapshot, after: tracemalloc.Snapshot, top: int) -> None:
    group = "lineno" if after.traceback_limit <= 1 else "traceback"
    diffs = [d for d in after.compare_to(before, group) if d.size_diff > 0]
    total = sum(d.size_diff for d in after.compare_to(before, "filename"))
    print(
        f"tracemalloc: traced {sum(s.size for s in after.statistics('filename')) / 2**20:.1f} MiB"
        f" at the end, net change since warm-up {total / 2**10:+.1f} KiB;"
        f" top {min(top, len(diffs))} growing sites (size diff, blocks diff, size now):"
    )
    for d in diffs[:top]:
        frames = list(d.traceback)
        head = frames[0]
        print(
            f"  {d.size_diff / 2**10:+10.1f} KiB {d.count_diff:+9d} blocks"
            f" {d.size / 2**10:10.1f} KiB  {_where(head.filename)}:{head.lineno}"
        )
        for frame in frames[1:]:
            print(f"{'':46}<- {_where(frame.filename)}:{frame.lineno}")


async def main(args: argparse.Namespace) -> int:
    data = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    more = variants.start_overrides(1, data) | {
        "mission.circuits_per_depth": args.circuits,
        "mission.timeouts.mission_s": args.sim_s + 3600.0,
    }
    loaded = parse_config(variants.apply(data, more), "config.toml")
    # As ``rovapp run`` does: the configured level, so filtered-out debug calls cost what they
    # cost in the service (and nothing floods the terminal).
    configure_logging(loaded.root.app.log_level, "json", sys.stderr)
    if args.tracemalloc:
        tracemalloc.start(args.frames)
    cycles = LatencyHistogram(lo=1e-7, hi=10.0, resolution=0.01)
    series: list[tuple[float, float, int]] = []
    state: dict[str, Any] = {"wrapped": False, "next": 0.0, "warm": None, "snap": None}
    # Drops per (topic, subscriber), read while the app runs: its subscriptions are closed (and
    # leave the bus statistics) on shutdown. Counters only grow, so the last reading is kept.
    drops: dict[tuple[str, str], int] = {}

    def read_drops(app: Any) -> None:
        for ts in app.bus.all_stats():
            for sub in ts.subscribers:
                if sub.kind == "queue":
                    key = (ts.name, sub.name)
                    drops[key] = max(drops.get(key, 0), sub.dropped)

    def sample(now: float) -> None:
        rss = rss_mib()
        series.append((now, rss, len(gc.get_objects())))
        warm = state["warm"]
        vs = f"  {100 * (rss - warm) / warm:+6.2f} % vs warm-up" if warm else ""
        traced = (
            f"  traced {tracemalloc.get_traced_memory()[0] / 2**20:6.1f} MiB"
            if tracemalloc.is_tracing()
            else ""
        )
        print(
            f"  t={now:7.0f} s  RSS {rss:7.1f} MiB  gc objects {series[-1][2]:8d}{vs}{traced}",
            flush=True,
        )

    def on_step(now: float, runner: Any, app: Any) -> None:
        read_drops(app)
        if not state["wrapped"] and app.parts.control:
            control = app.parts.control[0]
            inner = control.cycle

            def timed(t: float) -> Any:
                t0 = time.perf_counter()
                try:
                    return inner(t)
                finally:
                    cycles.add(time.perf_counter() - t0)

            control.cycle = timed  # the bench measures the real cycle, unchanged
            state["wrapped"] = True
        if state["warm"] is None and now >= args.warmup_s:
            state["warm"] = rss_mib()
            if args.tracemalloc:
                state["snap"] = _snapshot()
        if now >= state["next"]:
            state["next"] += args.sample_s
            sample(now)

    print(
        f"soak: {args.sim_s:.0f} s simulated, warm-up {args.warmup_s:.0f} s,"
        f" trace {'kept' if args.keep_trace else 'not kept'}"
        f"{', tracemalloc on' if args.tracemalloc else ''}",
        flush=True,
    )
    wall0 = time.perf_counter()
    result = await run_lockstep(
        loaded, max_sim_s=args.sim_s, step_s=1.0, on_step=on_step, keep_trace=args.keep_trace
    )
    wall = time.perf_counter() - wall0
    end = rss_mib()
    sample(result.summary["sim_time_s"])
    app = result.app
    control = app.parts.control[0]
    supervisor = next((s for s in app.parts.control if getattr(s, "name", "") == "safety"), None)
    status = app.bus.last(MISSION_STATUS)
    warm = state["warm"] if state["warm"] is not None else end
    print(
        f"simulated {result.summary['sim_time_s']:.0f} s in {wall:.0f} s wall"
        f" ({result.summary['sim_time_s'] / wall:.1f}x real time); exit: {result.exit_reason}"
    )
    if status is not None:
        print(
            f"circuits completed {status.circuits_completed} of {status.circuits_planned}"
            f" planned; corners detected {status.corners_detected},"
            f" forced {status.corners_forced}; last phase {status.phase}"
            f"{' (aborted: ' + status.reason + ')' if status.aborted else ''}"
        )
    print(f"collisions {result.summary['collisions']}")
    print(
        f"RSS start {series[0][1]:.1f} MiB, after warm-up ({args.warmup_s:.0f} s) {warm:.1f} MiB,"
        f" end {end:.1f} MiB: growth after warm-up {100 * (end - warm) / warm:+.2f} %"
    )
    half = next(((t, r) for t, r, _ in series if t >= args.sim_s / 2), None)
    if half is not None and half[0] < series[-1][0]:
        print(f"RSS second half ({half[0]:.0f} s -> end): {100 * (end - half[1]) / half[1]:+.2f} %")
    if args.keep_trace:
        kept = len(result.trace.samples) + len(result.trace.classifications)
        print(f"trace records kept by the harness (not the service): {kept}")
    us = 1e6
    print(
        f"control cycle compute ({cycles.count} cycles, histogram ±1 %):"
        f" p50 {cycles.quantile(0.5) * us:.0f} µs, p95 {cycles.quantile(0.95) * us:.0f} µs,"
        f" p99 {cycles.quantile(0.99) * us:.0f} µs, p99.9 {cycles.quantile(0.999) * us:.0f} µs,"
        f" max {cycles.max * us:.0f} µs; overruns {getattr(control, 'overruns', '?')}"
    )
    read_drops(app)
    print(f"topics (messages; bounded-queue subscribers: dropped), {sum(drops.values())} dropped:")
    for ts in app.bus.all_stats():
        subs = ", ".join(f"{n} {d}" for (t, n), d in sorted(drops.items()) if t == ts.name)
        print(f"  {ts.name:<24} {ts.count:9d}  {subs or '-'}")
    events = list(getattr(supervisor, "events", []))
    counts = dict(getattr(supervisor, "counts", {}))
    print(f"failsafe transitions: {len(events)} kept; counts by fault {counts or '{}'}")
    for e in events:
        print(
            f"  t={e.stamp:8.1f} {e.fault}:{e.source} -> {e.reaction}"
            f" {'ON ' if e.active else 'off'} {e.detail}"
        )
    if args.tracemalloc and state["snap"] is not None:
        _print_growth(state["snap"], _snapshot(), args.top)
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=(__doc__ or "soak").splitlines()[0])
    parser.add_argument("--sim-s", type=float, default=7200.0, help="simulated seconds")
    parser.add_argument("--warmup-s", type=float, default=600.0, help="warm-up, simulated s")
    parser.add_argument(
        "--sample-s", type=float, default=600.0, help="RSS sample period, simulated s"
    )
    parser.add_argument("--circuits", type=int, default=60, help="circuits per depth")
    parser.add_argument(
        "--keep-trace", action="store_true", help="run the demo's trace sampler (grows)"
    )
    parser.add_argument(
        "--tracemalloc", action="store_true", help="print the top growing allocation sites"
    )
    parser.add_argument("--top", type=int, default=25, help="sites printed by --tracemalloc")
    parser.add_argument("--frames", type=int, default=1, help="traceback depth of --tracemalloc")
    return parser


if __name__ == "__main__":
    parsed = _parser().parse_args()
    for key in ("sim_s", "sample_s"):
        if getattr(parsed, key) <= 0:
            _parser().error(f"--{key.replace('_', '-')} must be > 0")
    sys.exit(asyncio.run(main(parsed)))
