"""Simulator speed in lockstep: physics and sensor models alone, the runner, and with the app.

Three real-time factors from one run (simulated seconds per wall second, and per CPU second of
this process, which is the figure a busy shared machine does not distort):

* ``models``: :class:`~rovapp.sim.Simulation` stepped directly, every sensor at its real rate
  and the Ping360 pinging back to back at the device's own pace (the paper's sector);
* ``runner``: :class:`~rovapp.sim.runner.SimRunner` on a virtual clock (emulated ArduSub and
  telemetry to one in-memory client; the Pings idle);
* ``with_app``: the whole ``rovapp demo`` stack (:func:`rovapp.demo.lockstep.run_lockstep`).
"""

from __future__ import annotations

import asyncio
import time
import tomllib
from pathlib import Path
from typing import Any

__all__ = ["models_rtf", "runner_rtf", "simulator_figures", "with_app_rtf"]

SECTOR = (180.0, 172.0, 164.0, 156.0, 148.0)


def models_rtf(
    seconds: float,
    ticks: int = 400,
    samples: int = 400,
    baud: int | None = 115200,
    rate_hz: float = 100.0,
    *,
    sonar: bool = True,
) -> tuple[float, float]:
    """(wall, CPU) real-time factor of the physics and sensor models at their real rates."""
    from rovapp.sim import SimConfig, Simulation, StartPose  # noqa: PLC0415
    from rovapp.sim.sensor_models import ping360_reply_time_s  # noqa: PLC0415

    sim = Simulation(
        SimConfig(physics_rate_hz=rate_hz, start=StartPose(x_m=1.0, y_m=0.65, depth_m=1.5))
    )
    heads = [sim.ping360_head_angle(a) for a in SECTOR]
    ping_dt = ping360_reply_time_s(ticks, samples, step_grad=9, baud=baud)
    sim.set_motor_pwm([1480, 1480, 1520, 1520, 1500, 1500])  # creep along the wall
    dt = sim.physics_dt
    periods = {"ping1d": 0.1, "compass": 0.02, "bar30": 0.02, "state": 0.02, "truth": 0.1}
    due = dict.fromkeys(periods, 0.0)
    due["ping360"] = 0.0 if sonar else float("inf")
    k = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for i in range(int(seconds / dt)):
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


async def _runner(seconds: float) -> tuple[float, float]:
    from rovapp.clock import VirtualClock  # noqa: PLC0415
    from rovapp.sim.config import SimConfig  # noqa: PLC0415
    from rovapp.sim.runner import SimRunner  # noqa: PLC0415

    clock = VirtualClock()
    runner = SimRunner(SimConfig(), clock, serve=False)
    ready = asyncio.Event()
    async with asyncio.TaskGroup() as tg:
        tg.create_task(runner.run(ready), name="bench.sim")
        await ready.wait()
        link = runner.memory_link("mavlink")
        t0, c0 = time.perf_counter(), time.process_time()
        while clock.now() < seconds:
            await clock.advance(0.1)
            while link.recv_nowait() is not None:
                pass
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        runner.stop()
    return seconds / wall, seconds / cpu


def runner_rtf(seconds: float) -> tuple[float, float]:
    """(wall, CPU) real-time factor of the simulator runner alone on a virtual clock."""
    return asyncio.run(_runner(seconds))


def with_app_rtf(config: Path, seconds: float, seed: int = 1) -> tuple[float, float, float]:
    """(wall, CPU, simulated seconds) of ``rovapp demo --seed`` for at most ``seconds``."""
    from rovapp.config import parse_config  # noqa: PLC0415
    from rovapp.demo import variants  # noqa: PLC0415
    from rovapp.demo.lockstep import run_in_lockstep_loop, run_lockstep  # noqa: PLC0415

    data = tomllib.loads(config.read_text(encoding="utf-8"))
    merged = variants.apply(data, dict(variants.start_overrides(seed, data)))
    merged.setdefault("app", {})["log_level"] = "warning"
    loaded = parse_config(merged, str(config))
    t0, c0 = time.perf_counter(), time.process_time()
    # On the event loop `rovapp demo` runs on (set-up, model loading and the run itself).
    result = run_in_lockstep_loop(run_lockstep(loaded, max_sim_s=seconds))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim_s = float(result.summary.get("sim_time_s") or seconds)
    return sim_s / wall, sim_s / cpu, sim_s


def simulator_figures(config: Path, quick: bool = False) -> dict[str, Any]:
    """The three lockstep real-time factors (see the module docstring).

    Args:
        config: the config file whose mission the ``with_app`` figure runs.
        quick: a few simulated seconds each (a smoke run).
    """
    seconds = 2.0 if quick else 60.0
    m_wall, m_cpu = models_rtf(seconds)
    r_wall, r_cpu = runner_rtf(seconds)
    a_wall, a_cpu, sim_s = with_app_rtf(config, 5.0 if quick else 3600.0)
    return {
        "models": {"seconds": seconds, "rtf_wall": m_wall, "rtf_cpu": m_cpu},
        "runner": {"seconds": seconds, "rtf_wall": r_wall, "rtf_cpu": r_cpu},
        "with_app": {"seconds": sim_s, "rtf_wall": a_wall, "rtf_cpu": a_cpu, "seed": 1},
    }
