"""The paper's mission on the emulator and on the real ArduSub firmware, side by side.

Run: ROVAPP_SITL=../shared/ardusub/run-sitl .venv/bin/python bench/sitl_missions.py
     [--seeds 1-5] [--directions 1-2-3-4,4-3-2-1] [--autopilots emulator,sitl] [--json FILE]

Each cell is one ``rovapp demo --seed N --direction D --autopilot A --json`` in its own
process (lockstep; the firmware runs with ArduPilot's JSON physics). Prints a markdown table
per autopilot and direction: circuits, collisions, corners, the RMSEs after settling, on-board
accuracy, simulated time and real-time factor, then the mean of each column.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
_COLUMNS = (
    ("circuits", lambda s: f"{s['circuits_completed']}/{s['circuits_planned']}"),
    ("collisions", lambda s: str(s["collisions"])),
    (
        "corners d/m/f",
        lambda s: "{detected}/{missed}/{false}".format(**s["corners"]),
    ),
    ("wall RMSE m", lambda s: _num(s["wall_distance_rmse_m"])),
    ("depth RMSE m", lambda s: _num(s["depth_rmse_m"])),
    ("heading RMSE °", lambda s: _num(s["heading_rmse_deg"])),
    ("accuracy", lambda s: _num(s["onboard_accuracy"])),
    ("sim s", lambda s: _num(s["sim_time_s"])),
    ("× real time", lambda s: _num(s["real_time_factor"])),
)
_MEANS = ("wall_distance_rmse_m", "depth_rmse_m", "heading_rmse_deg", "onboard_accuracy")


def _num(v: Any) -> str:
    return "n/a" if v is None else f"{v:g}"


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-", 1)
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def run_cell(autopilot: str, seed: int, direction: str) -> dict[str, Any]:
    """One demo run in a fresh process; its summary (or the error it ended with)."""
    cmd = [
        sys.executable, "-m", "rovapp", "demo", "--json", "--seed", str(seed),
        "--direction", direction, "--autopilot", autopilot,
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    try:
        summary: dict[str, Any] = json.loads(proc.stdout)
    except json.JSONDecodeError:
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        return {"error": lines[-1] if lines else f"exit {proc.returncode}"}
    summary["exit_status"] = proc.returncode
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-5")
    parser.add_argument("--directions", default="1-2-3-4,4-3-2-1")
    parser.add_argument("--autopilots", default="emulator,sitl")
    parser.add_argument("--json", type=Path, help="also write every summary to this file")
    args = parser.parse_args()
    autopilots = args.autopilots.split(",")
    if "sitl" in autopilots and not os.environ.get("ROVAPP_SITL"):
        print("bench/sitl_missions.py: ROVAPP_SITL is not set: the sitl column is skipped")
        autopilots = [a for a in autopilots if a != "sitl"]
    results: list[dict[str, Any]] = []
    for autopilot in autopilots:
        for direction in args.directions.split(","):
            rows = []
            for seed in _seeds(args.seeds):
                s = run_cell(autopilot, seed, direction)
                s.update(autopilot=autopilot, seed=seed, direction=direction)
                results.append(s)
                rows.append(s)
                print(
                    f"  {autopilot} {direction} seed {seed}: "
                    + (s["error"] if "error" in s else _COLUMNS[0][1](s)),
                    file=sys.stderr,
                )
            print(f"\n### {autopilot}, {direction}\n")
            print("| seed | " + " | ".join(name for name, _ in _COLUMNS) + " |")
            print("|---" * (len(_COLUMNS) + 1) + "|")
            for s in rows:
                cells = (
                    [s["error"]] + [""] * (len(_COLUMNS) - 1)
                    if "error" in s
                    else [fmt(s) for _, fmt in _COLUMNS]
                )
                print(f"| {s['seed']} | " + " | ".join(cells) + " |")
            ok = [s for s in rows if "error" not in s]
            means = []
            for key in _MEANS:
                vals = [s[key] for s in ok if s.get(key) is not None]
                means.append(f"{key} {statistics.mean(vals):.4g}" if vals else f"{key} n/a")
            done = sum(s["circuits_completed"] >= s["circuits_planned"] for s in ok)
            hits = sum(s["collisions"] for s in ok)
            print(f"\n{done}/{len(rows)} complete, {hits} collisions; means: " + ", ".join(means))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
