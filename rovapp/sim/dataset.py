"""Sonar wall/corner data set following the paper's protocol, from the simulator.

The paper collected 788 five-angle sweeps "while the BlueROV2 is moving at constant speed of
30 mm/s across the closest wall/corner ... at different depth and locations", low-pass filtered.
This generator reproduces that protocol:

* **passes**: the vehicle follows one wall (on the configured sector side) at 30 mm/s, either
  in the middle of the wall or into the next corner, whichever class is short so far; wall,
  wall distance (0.45–1.5 m), depth (0.2–3.0 m) and the stretch of wall are drawn at random
  for each pass;
* **motion**: the pose is scripted kinematically (not flown by a controller), with the
  imperfections a wall-following controller leaves: heading, wall distance, roll and pitch wander
  as Ornstein–Uhlenbeck processes (3°, 3 cm, 1°, 1° with 5–10 s correlation times);
* **sonar**: every beam of every sweep is a full simulated Ping360 echo profile (speckle,
  multipath, clutter, absorption, ring-down) at the paper's 7.5 mm sample spacing (400 samples
  of 10 µs, 3 m), pinged at the device's real pace over a 115200 baud link while the vehicle
  keeps moving; the range is what a driver extracts (:mod:`rovapp.sim.echo_detect`); a missed
  detection repeats the beam's last range, as a driver would hold it;
* **filter**: each beam's range series is low-pass filtered within a pass (first order,
  time constant 1 s);
* **labels** come from ground truth (:meth:`Simulation.truth`): corner when the most forward
  beam's centre ray meets the next wall. Nothing is tuned towards a classification accuracy.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from rovapp.sim.config import SimConfig, StartPose
from rovapp.sim.echo_detect import detect_first_return, sample_spacing_m
from rovapp.sim.engine import Simulation
from rovapp.sim.sensor_models import ping360_reply_time_s

__all__ = [
    "DatasetSpec",
    "GeneratedDataset",
    "describe_geometry",
    "describe_noise",
    "generate_dataset",
    "spec_dict",
]


@dataclass(frozen=True, slots=True)
class DatasetSpec:
    """Parameters of the collection protocol (defaults: the paper's)."""

    records: int = 788
    seed: int = 0
    speed_m_s: float = 0.03
    sample_period_ticks: int = 400
    number_of_samples: int = 400
    gain_setting: int = 1
    baud: int | None = 115200
    filter_time_constant_s: float = 1.0
    wall_distance_m: tuple[float, float] = (0.45, 1.5)
    depth_m: tuple[float, float] = (0.2, 3.0)
    records_per_pass: tuple[int, int] = (25, 70)
    heading_sigma_deg: float = 3.0
    heading_tau_s: float = 8.0
    distance_sigma_m: float = 0.03
    distance_tau_s: float = 10.0
    tilt_sigma_deg: float = 1.0
    tilt_tau_s: float = 5.0
    blanking_m: float = 0.3
    threshold_counts: float = 40.0


@dataclass(frozen=True)
class GeneratedDataset:
    """Records of one generation run, ready for ``write_sonar_csv``."""

    ranges_m: NDArray[np.float64]
    labels: NDArray[np.int64]
    depth_m: NDArray[np.float64]
    angles_deg: tuple[float, ...]
    provenance: dict[str, list[object]]
    stats: dict[str, object] = field(default_factory=dict)


#: Body origin to the bow of the standard BlueROV2 frame, m.
_NOSE_M = 0.23


class _OU:
    """Ornstein–Uhlenbeck process with stationary std ``sigma`` and correlation time ``tau``."""

    def __init__(self, sigma: float, tau: float, rng: np.random.Generator) -> None:
        self.sigma, self.tau, self.rng = sigma, tau, rng
        self.x = float(rng.normal(0.0, sigma)) if sigma > 0 else 0.0

    def step(self, dt: float) -> float:
        if self.sigma > 0:
            a = math.exp(-dt / self.tau)
            self.x = a * self.x + self.sigma * math.sqrt(1.0 - a * a) * float(self.rng.normal())
        return self.x


def _pose(
    cfg: SimConfig, wall: int, ahead: float, dist: float, side: str
) -> tuple[float, float, float]:
    """(x, y, yaw_deg) of a vehicle following ``wall`` at ``dist`` with ``ahead`` to the next."""
    length, width = cfg.tank.length_x_m, cfg.tank.width_y_m
    if side == "port":  # clockwise circuit
        table = {
            4: (length - ahead, dist, 0.0),
            1: (length - dist, width - ahead, 90.0),
            2: (ahead, width - dist, 180.0),
            3: (dist, ahead, 270.0),
        }
    else:  # anticlockwise circuit, followed wall on starboard
        table = {
            2: (length - ahead, width - dist, 0.0),
            1: (length - dist, ahead, 270.0),
            4: (ahead, dist, 180.0),
            3: (dist, width - ahead, 90.0),
        }
    return table[wall]


def _wall_length(cfg: SimConfig, wall: int) -> float:
    return cfg.tank.length_x_m if wall in (2, 4) else cfg.tank.width_y_m


def generate_dataset(spec: DatasetSpec, config: SimConfig | None = None) -> GeneratedDataset:
    """Run the protocol and return the records.

    Args:
        spec: protocol parameters; ``spec.seed`` seeds both the motion and the sensors.
        config: simulator configuration (tank, sonar model); defaults to the paper's.

    Returns:
        the records, labels from ground truth, provenance and summary statistics.
    """
    base = config or SimConfig()
    cfg = base.model_copy(update={"seed": spec.seed})
    sim = Simulation(cfg)
    rng = np.random.default_rng(np.random.SeedSequence(spec.seed).spawn(6)[5])
    p360 = cfg.sensors.ping360
    angles = tuple(p360.sector_angles_deg)
    heads = [sim.ping360_head_angle(a) for a in angles]
    spacing = sample_spacing_m(spec.sample_period_ticks, cfg.tank.sound_speed_m_s)
    fallback_range = spec.number_of_samples * spacing
    # Real pace of the device: every ping steps the head from the previous angle.
    steps = [abs(heads[i] - heads[i - 1]) for i in range(len(heads))]
    ping_dt = [
        ping360_reply_time_s(
            spec.sample_period_ticks, spec.number_of_samples, step_grad=s, baud=spec.baud
        )
        for s in steps
    ]
    sweep_dt = float(sum(ping_dt))
    alpha = 1.0 - math.exp(-sweep_dt / spec.filter_time_constant_s)

    ranges: list[list[float]] = []
    labels: list[int] = []
    depths: list[float] = []
    prov: dict[str, list[object]] = {k: [] for k in ("x_m", "y_m", "yaw_deg", "t_s", "source")}
    misses = 0
    t = 0.0
    n_pass = 0
    while len(labels) < spec.records:
        n_pass += 1
        # Alternate, but favour whichever class is short so far: "about half each".
        corners = sum(labels)
        kind = "corner" if corners < len(labels) - corners else "wall"
        wall = int(rng.integers(1, 5))
        d0 = float(rng.uniform(*spec.wall_distance_m))
        depth0 = float(rng.uniform(*spec.depth_m))
        count = min(int(rng.integers(*spec.records_per_pass)), spec.records - len(labels))
        travel = count * sweep_dt * spec.speed_m_s
        wl = _wall_length(cfg, wall)
        if kind == "corner":
            # Run into the corner until the nose is 0.1-0.3 m from the next wall: the forward
            # beam (32° ahead of perpendicular) only meets the next wall within 0.62·d of it.
            end = float(rng.uniform(0.1, 0.3)) + _NOSE_M
        else:
            lo, hi = 0.4, max(0.4, wl - 0.4 - travel)
            end = float(rng.uniform(lo, hi))
        ahead = end + travel
        heading = _OU(math.radians(spec.heading_sigma_deg), spec.heading_tau_s, rng)
        wander = _OU(spec.distance_sigma_m, spec.distance_tau_s, rng)
        roll = _OU(math.radians(spec.tilt_sigma_deg), spec.tilt_tau_s, rng)
        pitch = _OU(math.radians(spec.tilt_sigma_deg), spec.tilt_tau_s, rng)
        filt: list[float] | None = None
        last = [fallback_range] * len(angles)
        source = f"sim:pass{n_pass}:wall{wall}:{kind}"
        for _ in range(count):
            raw: list[float] = []
            for j, head in enumerate(heads):
                dt = ping_dt[j]
                t += dt
                ahead -= spec.speed_m_s * dt
                x, y, yaw = _pose(cfg, wall, ahead, d0 + wander.step(dt), p360.sector_side)
                sim.reset(
                    StartPose(
                        x_m=x,
                        y_m=y,
                        depth_m=depth0,
                        yaw_deg=yaw + math.degrees(heading.step(dt)),
                        roll_deg=math.degrees(roll.step(dt)),
                        pitch_deg=math.degrees(pitch.step(dt)),
                    )
                )
                prof = sim.ping360(
                    head,
                    sample_period_ticks=spec.sample_period_ticks,
                    number_of_samples=spec.number_of_samples,
                    gain_setting=spec.gain_setting,
                    speed_of_sound=cfg.tank.sound_speed_m_s,
                )
                det = detect_first_return(
                    prof, spacing, blanking_m=spec.blanking_m, threshold=spec.threshold_counts
                )
                if det is None:
                    misses += 1
                else:
                    last[j] = det.range_m
                raw.append(last[j])
            if filt is None:
                filt = list(raw)
            else:
                filt = [f + alpha * (r - f) for f, r in zip(filt, raw, strict=True)]
            truth = sim.truth()
            bar = sim.bar30()
            tank = cfg.tank
            ranges.append(list(filt))
            labels.append(truth.label)
            depths.append(
                (bar.pressure_pa - tank.atmospheric_pressure_pa)
                / (tank.water_density_kg_m3 * tank.gravity_m_s2)
            )
            prov["x_m"].append(truth.position[0])
            prov["y_m"].append(truth.position[1])
            prov["yaw_deg"].append(math.degrees(truth.attitude[2]) % 360.0)
            prov["t_s"].append(round(t, 4))
            prov["source"].append(source)
    lab = np.asarray(labels, dtype=np.int64)
    stats: dict[str, object] = {
        "records": len(labels),
        "passes": n_pass,
        "corner_records": int(lab.sum()),
        "wall_records": int(len(lab) - lab.sum()),
        "missed_detections": misses,
        "sweep_time_s": sweep_dt,
        "filter_alpha": alpha,
        "sample_spacing_m": spacing,
        "head_angles_grad": heads,
    }
    return GeneratedDataset(
        ranges_m=np.asarray(ranges, dtype=np.float64),
        labels=lab,
        depth_m=np.asarray(depths, dtype=np.float64),
        angles_deg=angles,
        provenance=prov,
        stats=stats,
    )


def spec_dict(spec: DatasetSpec) -> dict[str, object]:
    """The spec as a JSON-friendly dict (for the metadata sidecar)."""
    return asdict(spec)


def describe_noise(config: SimConfig) -> dict[str, object]:
    """Sensor and noise parameters recorded in the metadata sidecar."""
    return {"ping360": config.sensors.ping360.model_dump(mode="json")}


def describe_geometry(config: SimConfig) -> dict[str, object]:
    """Tank geometry recorded in the metadata sidecar."""
    return config.tank.model_dump(mode="json")
