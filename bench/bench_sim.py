"""Simulator benchmark: lockstep real-time factor with every sensor at its real rate.

Run: ``.venv/bin/python bench/bench_sim.py [--seconds 120]`` (prints figures; no pass/fail).
Figures are given against wall time and against this process's CPU time; on a shared machine
the CPU figure is the one that reflects the simulator (the wall figure includes waiting for a
core).
Target (issue 3): ≥ 200× real time with physics at its native rate and all sensors at their real
rates: Ping1D 10 Hz, compass 50 Hz, Bar30 50 Hz, state snapshots 50 Hz (telemetry), ground truth
10 Hz, and the Ping360 pinging back to back at the device's own pace for the profile settings
(motor step, listening time and serial transfer; see ``ping360_reply_time_s``).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from rovapp.sim import SimConfig, Simulation, StartPose
from rovapp.sim.sensor_models import ping360_reply_time_s

SECTOR = (180.0, 172.0, 164.0, 156.0, 148.0)


def run(
    seconds: float, ticks: int, samples: int, baud: int | None, rate_hz: float
) -> tuple[float, float]:
    """Simulated seconds per wall second and per CPU second of this process."""
    sim = Simulation(
        SimConfig(physics_rate_hz=rate_hz, start=StartPose(x_m=1.0, y_m=0.65, depth_m=1.5))
    )
    heads = [sim.ping360_head_angle(a) for a in SECTOR]
    ping_dt = ping360_reply_time_s(ticks, samples, step_grad=9, baud=baud)
    sim.set_motor_pwm([1480, 1480, 1520, 1520, 1500, 1500])  # creep along the wall
    dt = sim.physics_dt
    periods = {"ping1d": 0.1, "compass": 0.02, "bar30": 0.02, "state": 0.02, "truth": 0.1}
    due = dict.fromkeys(periods, 0.0)
    due["ping360"] = 0.0
    k = 0
    steps = int(seconds / dt)
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(steps):
        sim.step(1)
        now = (i + 1) * dt
        if now >= due["ping1d"]:
            sim.ping1d()
            due["ping1d"] += periods["ping1d"]
        if now >= due["compass"]:
            sim.compass()
            due["compass"] += periods["compass"]
        if now >= due["bar30"]:
            sim.bar30()
            due["bar30"] += periods["bar30"]
        if now >= due["state"]:
            _ = sim.state
            due["state"] += periods["state"]
        if now >= due["truth"]:
            sim.truth()
            due["truth"] += periods["truth"]
        while now >= due["ping360"]:
            sim.ping360(
                heads[k % len(heads)],
                sample_period_ticks=ticks,
                number_of_samples=samples,
                gain_setting=1,
            )
            k += 1
            due["ping360"] += ping_dt
    return seconds / (time.perf_counter() - t0), seconds / (time.process_time() - c0)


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
    """Real-time factor of physics plus Ping1D/compass/Bar30/state, no echo profiles."""
    sim = Simulation(SimConfig(physics_rate_hz=rate_hz))
    dt = sim.physics_dt
    steps = int(seconds / dt)
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(steps):
        sim.step(1)
        if i % 10 == 0:
            sim.ping1d()
        if i % 2 == 0:
            sim.compass()
            sim.bar30()
            _ = sim.state
    return seconds / (time.perf_counter() - t0), seconds / (time.process_time() - c0)


if __name__ == "__main__":
    main()
