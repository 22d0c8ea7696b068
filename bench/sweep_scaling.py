"""Sweep throughput at 1 job and at N jobs: runs per minute, scaling efficiency, where time goes.

    python bench/sweep_scaling.py [--runs 8] [--sim-s 120] [--jobs 1 2 ...]

Runs the same small sweep (``--runs`` seeds of the shipped mission, ``--sim-s`` simulated
seconds each) once per ``--jobs`` value, each into a fresh directory (no resumed cells), and
prints, per job count: the sweep's wall time, runs/min, the speed-up and efficiency against one
job (efficiency = speed-up / jobs; the issue's goal is >= 0.8), and the sum of the runs' own
wall times (``wall_time_s`` of each summary). Their ratio says where the time goes: a sum that grows
with the job count means each run got slower (cores shared, memory bandwidth), a wall time
above sum / jobs means time outside the runs (process start-up, imports, scheduling, the
tail of the last stage). It also checks that every job count gave bit-equal results.

Needs an otherwise idle host to mean anything: on a loaded one every number only measures the
load. The load average before and after each sweep is printed with it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _spec(runs: int, sim_s: float) -> str:
    base = (ROOT / "config.toml").as_posix()
    return (
        f'[sweep]\nbase = ["{base}"]\nout = "out"\nmax_sim_s = {sim_s}\nlog_level = "error"\n'
        f"[axes]\nseed = {{ start = 1, count = {runs} }}\n"
    )


def _sweep(spec: Path, out: Path, jobs: int) -> float:
    cmd = [sys.executable, "-m", "rovapp", "sweep", str(spec), "--out", str(out)]
    cmd += ["--jobs", str(jobs), "--no-progress"]
    began = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - began


def _runs(out: Path) -> list[dict[str, object]]:
    return [json.loads(p.read_text()) for p in sorted((out / "runs").glob("*.json"))]


def _run_wall_s(run: dict[str, object]) -> float:
    summary = run.get("summary")
    return float(summary["wall_time_s"]) if isinstance(summary, dict) else 0.0


def main() -> int:
    """Run the sweeps and print the table (exit 1 if the results differ between job counts)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=8, help="seeds in the sweep (default 8)")
    parser.add_argument("--sim-s", type=float, default=120.0, help="simulated s per run")
    cores = os.cpu_count() or 1
    parser.add_argument(
        "--jobs", type=int, nargs="+", default=[1, cores], help=f"job counts (default 1 {cores})"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rovapp-scaling-") as tmp:
        spec = Path(tmp) / "spec.toml"
        spec.write_text(_spec(args.runs, args.sim_s), encoding="utf-8")
        rows = []
        reference: list[object] | None = None
        equal = True
        for jobs in args.jobs:
            load0 = os.getloadavg()[0]
            out = Path(tmp) / f"jobs-{jobs}"
            wall = _sweep(spec, out, jobs)
            runs = _runs(out)
            failed = [r["cell_id"] for r in runs if r["status"] != "ok"]
            run_s = sum(_run_wall_s(r) for r in runs)
            digests = [(r["cell_id"], r["trace_sha256"]) for r in runs]
            if reference is None:
                reference = digests
            equal = equal and digests == reference
            rows.append((jobs, wall, len(runs), len(failed), run_s, load0, os.getloadavg()[0]))
    print(f"{cores} cores; {args.runs} runs of {args.sim_s:g} simulated s each")
    print("jobs  wall s  runs/min  speed-up  efficiency  sum of run wall s  load before/after")
    one = rows[0][1] if rows and rows[0][0] == 1 else None
    for jobs, wall, n, failed, run_s, l0, l1 in rows:
        speed = one / wall if one else float("nan")
        print(
            f"{jobs:4d}  {wall:6.1f}  {60.0 * n / wall:8.2f}  {speed:8.2f}  {speed / jobs:10.2f}"
            f"  {run_s:17.1f}  {l0:.1f} / {l1:.1f}" + (f"  ({failed} failed)" if failed else "")
        )
    print("results bit-equal across job counts:", "yes" if equal else "NO")
    return 0 if equal else 1


if __name__ == "__main__":
    raise SystemExit(main())
