"""IT2 fuzzy PD vs type-1 fuzzy PD vs PID on the whole mission, at three sensor-noise levels.

Runs the navigation stack in lockstep against ``rovapp.sim.engine.Simulation`` (the harness of
``tests/navigation/lockstep.py``: sensor models on the bus, ArduSub's ALT_HOLD mode controller
and mixer on the motors) from seeded random start poses and prints one table row per
(controller, noise) pair. The T1 and PID gains are the IT2 controllers' linearised gains, not
tuned separately: the same G_e, G_Δe, G_U for T1; kp = G_U·G_Δe/2, ki = G_U·G_e/(2·dt) (or
kd = G_U·G_Δe·dt/2 for the positional edge controller) for the PID.

    .venv/bin/python bench/nav_compare.py --seeds 3
"""

from __future__ import annotations

import argparse
import asyncio
import math
import random
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rovapp.behaviours.depth import DepthConfig
from rovapp.behaviours.edge import EdgeConfig
from rovapp.behaviours.heading import HeadingConfig
from rovapp.control import NavigationConfig
from rovapp.fuzzy.controllers import IT2FuzzyPDConfig
from rovapp.mission import MissionConfig
from rovapp.sim.config import Ping1DConfig, Ping360Config, SimConfig, StartPose
from tests.navigation.lockstep import build, run

DT = 0.05
NOISE = {"low": 1.0, "mid": 3.0, "high": 6.0}


def _it2(behaviour: str) -> IT2FuzzyPDConfig:
    model = {"heading": HeadingConfig, "depth": DepthConfig, "edge": EdgeConfig}[behaviour]
    cfg = model().controller
    assert isinstance(cfg, IT2FuzzyPDConfig)
    return cfg


def controller_tables(kind: str) -> dict[str, dict[str, object]]:
    tables: dict[str, dict[str, object]] = {"cruise": {}, "contour": {}}
    for name in ("heading", "depth", "edge"):
        c = _it2(name)
        if kind == "it2":
            spec: dict[str, object] = {"kind": "it2_fpd"}
        elif kind == "t1":
            spec = {"kind": "t1_fpd", "ge": c.ge, "gde": c.gde, "gu": c.gu}
            spec["output_mode"] = c.output_mode
        elif c.output_mode == "positional":
            spec = {"kind": "pid", "kp": c.gu * c.ge / 2, "kd": c.gu * c.gde * DT / 2}
        else:
            spec = {"kind": "pid", "kp": c.gu * c.gde / 2, "ki": c.gu * c.ge / (2 * DT)}
        tables[name] = {} if kind == "it2" else {"controller": spec}
    return tables


def noisy(level: float, direction: str = "1-2-3-4") -> SimConfig:
    base = SimConfig()
    s = base.sensors
    if direction == "4-3-2-1":  # the followed wall is on starboard: so are the sensors
        s = s.model_copy(
            update={
                "ping1d": Ping1DConfig(yaw_deg=90.0, position_m=(0.0, 0.17, 0.05)),
                "ping360": Ping360Config(sector_side="starboard"),
            }
        )
    p1, co, b30, p360 = s.ping1d, s.compass, s.bar30, s.ping360
    sensors = s.model_copy(
        update={
            "ping1d": p1.model_copy(update={"noise_fraction": p1.noise_fraction * level}),
            "compass": co.model_copy(update={"noise_rms_deg": co.noise_rms_deg * level}),
            "bar30": b30.model_copy(update={"noise_std_pa": b30.noise_std_pa * level}),
            "ping360": p360.model_copy(
                update={"noise_floor_db": p360.noise_floor_db + 10 * math.log10(level)}
            ),
        }
    )
    return base.model_copy(update={"sensors": sensors})


async def one(kind: str, level: float, seed: int, direction: str) -> dict[str, float]:
    rng = random.Random(seed)
    start = StartPose(
        x_m=rng.uniform(0.7, 1.8),
        y_m=rng.uniform(0.7, 1.8),
        depth_m=rng.uniform(0.3, 1.5),
        yaw_deg=rng.uniform(-180, 180),
    )
    sim, bus, clock, loop = build(
        start,
        seed=seed,
        behaviours=controller_tables(kind),
        sim_config=noisy(level, direction),
        navigation=NavigationConfig(mission=MissionConfig(direction=direction)),
    )
    trace = await run(sim, bus, clock, loop, 900.0)
    st = loop.mission.status(clock.now())
    walls = [
        d - 0.17 - 0.65
        for p, d in zip(trace.phase, trace.wall_distance, strict=True)
        if p == "follow" and math.isfinite(d)
    ]
    zoff = sim.config.sensors.bar30.position_m[2]  # depth sensor above the body origin
    depths = [
        z + zoff - ref
        for z, ref, p in zip(trace.z, trace.depth_ref, trace.phase, strict=True)
        if p == "follow"
    ]
    taken = st.corners_detected + st.corners_forced
    return {
        "complete": float(st.finished and not st.aborted),
        "circuits": st.circuits_completed / st.circuits_planned,
        "collisions": float(sim.state.collisions),
        "wall_rmse": math.sqrt(statistics.fmean(e * e for e in walls)) if walls else math.nan,
        "depth_rmse": math.sqrt(statistics.fmean(e * e for e in depths)) if depths else math.nan,
        "recall": st.corners_detected / taken if taken else math.nan,
        "by_classifier": float(st.corners_detected),
        "forced": float(st.corners_forced),
        "sim_s": clock.now(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="start poses per cell (seeded)")
    parser.add_argument("--kinds", default="it2,t1,pid", help="controllers to compare")
    parser.add_argument("--noise", default="low,mid,high", help="noise levels (1x, 3x, 6x)")
    parser.add_argument("--direction", default="1-2-3-4", choices=["1-2-3-4", "4-3-2-1"])
    parser.add_argument("--per-seed", action="store_true", help="also print every run")
    args = parser.parse_args()
    print(
        "controller noise  complete circuits collisions wall_rmse_m depth_rmse_m "
        "classifier_corner_share wall_s"
    )
    for kind in args.kinds.split(","):
        for noise in args.noise.split(","):
            t0 = time.perf_counter()
            rows = []
            for seed in range(1, args.seeds + 1):
                row = asyncio.run(one(kind, NOISE[noise], seed, args.direction))
                rows.append(row)
                if args.per_seed:
                    print(
                        f"  seed {seed}: circuits {row['circuits']:.2f} collisions "
                        f"{row['collisions']:.0f} corners {row['by_classifier']:.0f} by "
                        f"classifier / {row['forced']:.0f} forced, wall RMSE "
                        f"{row['wall_rmse']:.3f} m, depth RMSE {row['depth_rmse']:.3f} m",
                        flush=True,
                    )
            mean = {k: statistics.fmean(r[k] for r in rows) for k in rows[0]}
            print(
                f"{kind:10s} {noise:5s} {mean['complete']:8.2f} {mean['circuits']:8.2f} "
                f"{mean['collisions']:10.2f} {mean['wall_rmse']:11.3f} {mean['depth_rmse']:12.3f} "
                f"{mean['recall']:23.2f} {time.perf_counter() - t0:6.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
