"""Simulator benchmark: lockstep real-time factor with every sensor at its real rate.

Run: ``.venv/bin/python bench/bench_sim.py [--seconds 120]`` (prints figures; no pass/fail).
Figures are given against wall time and against this process's CPU time; on a shared machine
the CPU figure is the one that reflects the simulator (the wall figure includes waiting for a
core). The stepping loop lives in :mod:`rovapp.bench.simulator` (also run by ``rovapp bench``).
Target (issue 3): ≥ 200× real time with physics at its native rate and all sensors at their real
rates: Ping1D 10 Hz, compass 50 Hz, Bar30 50 Hz, state snapshots 50 Hz (telemetry), ground truth
10 Hz, and the Ping360 pinging back to back at the device's own pace for the profile settings
(motor step, listening time and serial transfer; see ``ping360_reply_time_s``).
"""

from __future__ import annotations

import argparse
import platform
import statistics

from rovapp.bench.simulator import models_rtf
from rovapp.sim.sensor_models import ping360_reply_time_s


def run(
    seconds: float, ticks: int, samples: int, baud: int | None, rate_hz: float
) -> tuple[float, float]:
    """Simulated seconds per wall second and per CPU second of this process."""
    return models_rtf(seconds, ticks, samples, baud, rate_hz)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=120.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per configuration")
    args = parser.parse_args()
    print(f"python {platform.python_version()} on {platform.machine()}, {args.seconds:g} s runs")
    cases = [
        ("paper sector: 400 samples x 10 us (3 m, 7.5 mm), 115200 baud", 400, 400, 115200, 100.0),
        ("paper sector over USB/Ethernet (no serial limit)", 400, 400, None, 100.0),
        ("1200 samples, 2 m (89 ticks), 3 Mbaud (BlueOS)", 89, 1200, 3_000_000, 100.0),
        ("physics + cheap sensors only (no Ping360)", 400, 400, 115200, 100.0),
    ]
    for name, ticks, samples, baud, rate in cases:
        if "no Ping360" in name:
            rtf = [run_no_sonar(args.seconds, rate) for _ in range(args.repeats)]
            pings = 0.0
        else:
            rtf = [run(args.seconds, ticks, samples, baud, rate) for _ in range(args.repeats)]
            pings = 1.0 / ping360_reply_time_s(ticks, samples, step_grad=9, baud=baud)
        wall = [w for w, _ in rtf]
        cpu = [c for _, c in rtf]
        print(
            f"{name}: physics {rate:g} Hz, Ping360 {pings:.1f} pings/s -> real-time factor "
            f"wall median {statistics.median(wall):.0f}x (min {min(wall):.0f}x), "
            f"CPU median {statistics.median(cpu):.0f}x"
        )


def run_no_sonar(seconds: float, rate_hz: float) -> tuple[float, float]:
    """Real-time factor of physics plus Ping1D/compass/Bar30/state/truth, no echo profiles."""
    return models_rtf(seconds, rate_hz=rate_hz, sonar=False)


if __name__ == "__main__":
    main()
