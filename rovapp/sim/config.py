"""Configuration of the simulator: tank, vehicle, sensors, rates and seed (pydantic v2, frozen).

Every default reproduces the paper's set-up: a 2.5 m × 2.5 m × 3.5 m tank of salty water
(≈1028 kg/m³), a standard (vectored, six-thruster) BlueROV2 with the Wu 2018 hydrodynamic
parameters, a Ping1D looking at the followed wall, a Ping360-like scanning sonar reading the
five-angle sector [180°, 172°, 164°, 156°, 148°], a 0.2° RMS compass and a Bar30. The
conventions (frames, mounts, head angle) are documented in ``docs/simulator.md``.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = [
    "Bar30Config",
    "BoxObstacle",
    "CompassConfig",
    "CylinderObstacle",
    "ForwardPing1DConfig",
    "Obstacle",
    "Ping1DConfig",
    "Ping360Config",
    "SensorsConfig",
    "SimConfig",
    "StartPose",
    "TankConfig",
    "ThrusterConfig",
    "VehicleConfig",
]

#: A coordinate or offset in metres (tank or body frame).
_Coord = Annotated[float, Field(ge=-100.0, le=100.0)]
#: A strictly positive length, inertia or similar.
_Pos = Annotated[float, Field(gt=0.0, le=1000.0)]
#: A published coefficient magnitude (added mass, damping): never negative.
_Mag = Annotated[float, Field(ge=0.0, le=10000.0)]
#: An offset in the body frame, metres (a BlueROV2 is half a metre long).
_Offset = Annotated[float, Field(ge=-2.0, le=2.0)]
Vec3 = tuple[_Coord, _Coord, _Coord]
BodyVec3 = tuple[_Offset, _Offset, _Offset]
PosVec3 = tuple[_Pos, _Pos, _Pos]
Vec6 = tuple[_Mag, _Mag, _Mag, _Mag, _Mag, _Mag]
_Angle = Annotated[float, Field(ge=0.0, le=360.0)]
_Motor = Annotated[int, Field(ge=1, le=6)]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class BoxObstacle(_Frozen):
    """An axis-aligned box in the tank (tank frame NED)."""

    kind: Literal["box"] = Field(default="box", description="Discriminator: a box.")
    center_m: Vec3 = Field(description="Centre of the box (x north, y east, z down), m.")
    size_m: PosVec3 = Field(description="Edge lengths along x, y, z, m (each > 0).")


class CylinderObstacle(_Frozen):
    """A vertical cylinder (a pile or a pipe standing on the floor)."""

    kind: Literal["cylinder"] = Field(default="cylinder", description="Discriminator.")
    center_xy_m: tuple[_Coord, _Coord] = Field(description="Axis position (x north, y east), m.")
    radius_m: float = Field(gt=0.0, le=10.0, description="Radius, m.")
    z_top_m: float = Field(ge=0.0, le=100.0, description="Depth of the top face, m.")
    z_bottom_m: float = Field(ge=0.0, le=100.0, description="Depth of the bottom face, m.")


Obstacle = Annotated[BoxObstacle | CylinderObstacle, Field(discriminator="kind")]


class TankConfig(_Frozen):
    """The water container: walls x = 0, x = length, y = 0, y = width; floor at z = depth."""

    length_x_m: float = Field(default=2.5, gt=0.5, le=100.0, description="North extent, m.")
    width_y_m: float = Field(default=2.5, gt=0.5, le=100.0, description="East extent, m.")
    depth_m: float = Field(default=3.5, gt=0.3, le=100.0, description="Water depth, m.")
    water_density_kg_m3: float = Field(
        default=1028.0, ge=990.0, le=1050.0, description="Water density (paper: salty, ≈1028)."
    )
    water_temperature_c: float = Field(
        default=20.0, ge=-2.0, le=40.0, description="Water temperature, °C (Bar30 reads it)."
    )
    sound_speed_m_s: float = Field(
        default=1500.0,
        ge=1400.0,
        le=1600.0,
        description="True speed of sound in the tank, m/s (salt water at 20 °C is ≈1521).",
    )
    atmospheric_pressure_pa: float = Field(
        default=101325.0, ge=80000.0, le=110000.0, description="Air pressure at the surface, Pa."
    )
    gravity_m_s2: float = Field(default=9.80665, ge=9.7, le=9.9, description="Gravity, m/s².")
    wall_reflectivity: float = Field(
        default=1.0, ge=0.0, le=1.0, description="Acoustic backscatter strength of walls/floor."
    )
    obstacles: tuple[Obstacle, ...] = Field(
        default=(), max_length=64, description="Boxes and vertical cylinders inside the tank."
    )
    wall_friction: float = Field(
        default=0.5,
        ge=0.0,
        le=1.0,
        description="Fraction of the tangential velocity lost at each step in contact.",
    )


class ThrusterConfig(_Frozen):
    """T200 thrusters of the vectored frame."""

    time_constant_s: float = Field(
        default=0.1, ge=0.0, le=2.0, description="First-order thrust response time constant, s."
    )
    reversed_motors: tuple[_Motor, ...] = Field(
        default=(),
        max_length=6,
        description="Motors (1..6) whose positive command is the T200's weaker reverse direction.",
    )
    pwm_min_us: float = Field(default=1100.0, ge=900.0, le=1500.0, description="Lowest PWM.")
    pwm_max_us: float = Field(default=1900.0, ge=1500.0, le=2100.0, description="Highest PWM.")


class VehicleConfig(_Frozen):
    """Rigid body, added mass, damping and restoring data (default: Wu 2018).

    Tables are magnitudes: added mass and damping coefficients are entered positive, as
    published; the model applies Fossen's signs.
    """

    parameter_set: str = Field(
        default="wu2018", max_length=64, description="Name of the published parameter set."
    )
    mass_kg: float = Field(default=11.5, gt=1.0, le=100.0, description="Dry mass m, kg.")
    displaced_volume_m3: float = Field(
        default=114.8 / (1028.0 * 9.80665),
        gt=0.001,
        le=0.1,
        description="Displaced volume V (B = ρ g V); default gives Wu's B = 114.8 N in 1028 kg/m³.",
    )
    cg_m: BodyVec3 = Field(default=(0.0, 0.0, 0.02), description="Centre of gravity r_g (body), m.")
    cb_m: BodyVec3 = Field(default=(0.0, 0.0, 0.0), description="Centre of buoyancy r_b (body), m.")
    inertia_kg_m2: PosVec3 = Field(
        default=(0.16, 0.16, 0.16), description="I_x, I_y, I_z about the body origin, kg m²."
    )
    added_mass: Vec6 = Field(
        default=(5.5, 12.7, 14.57, 0.12, 0.12, 0.12),
        description="|X_u̇|, |Y_v̇|, |Z_ẇ| (kg) and |K_ṗ|, |M_q̇|, |N_ṙ| (kg m²).",
    )
    linear_damping: Vec6 = Field(
        default=(4.03, 6.22, 5.18, 0.07, 0.07, 0.07),
        description="|X_u|, |Y_v|, |Z_w| (N s/m) and |K_p|, |M_q|, |N_r| (N m s).",
    )
    quadratic_damping: Vec6 = Field(
        default=(18.18, 21.66, 36.99, 1.55, 1.55, 1.55),
        description="|X_u|u||, ... (N s²/m²) and |K_p|p||, ... (N m s²).",
    )
    munk_moment: bool = Field(
        default=False,
        description=(
            "Include the Munk moment (Z_ẇ−X_u̇)uw of the diagonal added mass; with the published "
            "sets it overpowers the BG restoring moment above ≈0.5 m/s and flips the model."
        ),
    )
    size_m: PosVec3 = Field(
        default=(0.457, 0.338, 0.254),
        description="Length, width, height of the collision box (standard BlueROV2), m.",
    )
    thrusters: ThrusterConfig = Field(
        default_factory=ThrusterConfig, description="Thruster response and limits."
    )
    battery_voltage_v: float = Field(
        default=16.0, ge=10.0, le=20.0, description="Supply voltage of the T200s, V (4S pack)."
    )

    @classmethod
    def von_benzon_2022(cls) -> VehicleConfig:
        """The von Benzon et al. 2022 (Heavy, lab-validated) set, for comparison runs."""
        return cls(
            parameter_set="vonbenzon2022",
            mass_kg=13.5,
            displaced_volume_m3=0.0134,
            cg_m=(0.0, 0.0, 0.0),
            cb_m=(0.0, 0.0, -0.01),
            inertia_kg_m2=(0.26, 0.23, 0.37),
            added_mass=(6.36, 7.12, 18.68, 0.189, 0.135, 0.222),
            linear_damping=(13.7, 0.0, 33.0, 0.0, 0.8, 0.0),
            quadratic_damping=(141.0, 217.0, 190.0, 1.19, 0.47, 1.5),
        )


class Ping1DConfig(_Frozen):
    """Ping1D echosounder (single beam)."""

    position_m: BodyVec3 = Field(
        default=(0.0, -0.17, 0.05), description="Transducer position in the body frame, m."
    )
    yaw_deg: float = Field(
        default=-90.0,
        ge=-180.0,
        le=180.0,
        description="Beam bearing from the bow, clockwise + (-90 = port, the followed wall).",
    )
    pitch_deg: float = Field(
        default=0.0, ge=-90.0, le=90.0, description="Beam elevation, positive up (-90 = down)."
    )
    beam_width_deg: float = Field(
        default=30.0, gt=0.0, le=60.0, description="Full cone angle of the beam, degrees."
    )
    # The modelled device is the original Ping (Ping1D firmware 3.x): 30 m range and a 30° beam,
    # as Blue Robotics' technical guide gave them before Ping2 (100 m, 25°; same page, now:
    # https://bluerobotics.com/learn/ping-sonar-technical-guide/), and its 0.5 m minimum range
    # (datasheet). The app's [behaviours.edge] min_range_m is the same 0.5 m: docs/sensors.md.
    min_range_m: float = Field(
        default=0.5, ge=0.0, le=5.0, description="Blind zone, m (the Ping's published 0.5 m)."
    )
    max_range_m: float = Field(default=30.0, ge=1.0, le=100.0, description="Maximum range, m.")
    noise_fraction: float = Field(
        default=0.005, ge=0.0, le=0.1, description="Range noise standard deviation / range."
    )
    dropout_probability: float = Field(
        default=0.01, ge=0.0, le=1.0, description="Probability that a reading is invalid."
    )
    rate_hz: float = Field(default=10.0, gt=0.0, le=50.0, description="Measurement rate, Hz.")


class Ping360Config(_Frozen):
    """Ping360-like mechanically scanned sonar."""

    position_m: BodyVec3 = Field(
        default=(0.1, 0.0, 0.17),
        description="Transducer position in the body frame, m (under the frame, forward).",
    )
    head_zero_yaw_deg: float = Field(
        default=0.0,
        ge=-180.0,
        le=180.0,
        description="Bearing from the bow (clockwise +) of head angle 0 (Ping360 upright: bow).",
    )
    head_clockwise: bool = Field(
        default=True,
        description="Head angle grows clockwise seen from above (upright); False if inverted.",
    )
    sector_side: Literal["port", "starboard"] = Field(
        default="port", description="Side of the followed wall for the paper's sector angles."
    )
    sector_angles_deg: tuple[_Angle, ...] = Field(
        default=(180.0, 172.0, 164.0, 156.0, 148.0),
        min_length=2,
        max_length=32,
        description="Paper's sector angles; 180° is perpendicular to the wall, 90° is the bow.",
    )
    beam_width_h_deg: float = Field(
        default=3.0, gt=0.1, le=30.0, description="Horizontal -3 dB beam width (paper: 3°)."
    )
    beam_width_v_deg: float = Field(
        default=25.0, gt=0.1, le=60.0, description="Vertical -3 dB beam width (Ping360: 25°)."
    )
    rays_h: int = Field(default=5, ge=1, le=31, description="Rays across the beam horizontally.")
    rays_v: int = Field(default=17, ge=1, le=61, description="Rays across the beam vertically.")
    source_level_db: float = Field(
        default=80.0, ge=0.0, le=200.0, description="Echo level of a normal wall at 1 m, dB."
    )
    noise_floor_db: float = Field(
        default=20.0, ge=0.0, le=100.0, description="Mean electronic/ambient noise level, dB."
    )
    speckle: bool = Field(default=True, description="Rayleigh speckle on every sample.")
    multipath_db: float = Field(
        default=-12.0,
        ge=-80.0,
        le=0.0,
        description="Level of the second (wall-vehicle-wall) echo relative to the first, dB.",
    )
    absorption_db_per_m: float = Field(
        default=0.2, ge=0.0, le=5.0, description="Two-way absorption per metre at 750 kHz, dB/m."
    )
    clutter_per_m: float = Field(
        default=0.02,
        ge=0.0,
        le=10.0,
        description="Mean spurious point echoes (bubbles, particles, fittings) per metre per ping.",
    )
    clutter_level_db: float = Field(
        default=-40.0,
        ge=-80.0,
        le=20.0,
        description="Mean level of a clutter echo relative to a normal wall at 1 m, dB (±8 dB).",
    )
    gain_step_db: float = Field(
        default=10.0, ge=0.0, le=40.0, description="Receiver gain step between settings 0/1/2, dB."
    )
    db_per_count: float = Field(
        default=0.5, gt=0.0, le=5.0, description="Output scale: dB per intensity count."
    )
    blanking_m: float = Field(
        default=0.1, ge=0.0, le=2.0, description="Ring-down region with transmit leakage, m."
    )


class CompassConfig(_Frozen):
    """Magnetic heading sensor."""

    noise_rms_deg: float = Field(default=0.2, ge=0.0, le=10.0, description="White noise RMS.")
    bias_deg: float = Field(default=0.5, ge=-30.0, le=30.0, description="Constant heading bias.")
    declination_deg: float = Field(
        default=0.0,
        ge=-180.0,
        le=180.0,
        description="Magnetic heading of tank north (+x), degrees.",
    )
    rate_hz: float = Field(default=50.0, gt=0.0, le=400.0, description="Output rate, Hz.")


class Bar30Config(_Frozen):
    """Bar30 (MS5837-30BA) pressure and temperature sensor."""

    position_m: BodyVec3 = Field(
        default=(-0.2, 0.0, -0.05), description="Sensor port position in the body frame, m."
    )
    resolution_pa: float = Field(
        default=20.0, ge=0.0, le=1000.0, description="Quantisation step (0.2 mbar ≈ 2 mm), Pa."
    )
    noise_std_pa: float = Field(default=8.0, ge=0.0, le=1000.0, description="White noise, Pa.")
    temperature_noise_c: float = Field(
        default=0.01, ge=0.0, le=1.0, description="Temperature noise, °C."
    )
    rate_hz: float = Field(default=50.0, gt=0.0, le=100.0, description="Output rate, Hz.")


class ForwardPing1DConfig(Ping1DConfig):
    """A second, forward-looking Ping1D (obstacle avoidance, the paper's Fig. 8b); off by default.

    Same model as the wall-side one; the defaults put it on the bow looking straight ahead.
    """

    enabled: bool = Field(default=False, description="Simulate the forward Ping1D at all.")
    position_m: BodyVec3 = Field(
        default=(0.23, 0.0, 0.05), description="Transducer position in the body frame (bow), m."
    )
    yaw_deg: float = Field(
        default=0.0, ge=-180.0, le=180.0, description="Beam bearing from the bow (0 = ahead)."
    )


class SensorsConfig(_Frozen):
    """All sensor models."""

    ping1d: Ping1DConfig = Field(default_factory=Ping1DConfig, description="Echosounder.")
    ping1d_forward: ForwardPing1DConfig = Field(
        default_factory=ForwardPing1DConfig,
        description="Optional forward-looking echosounder (enabled = true to simulate it).",
    )
    ping360: Ping360Config = Field(default_factory=Ping360Config, description="Scanning sonar.")
    compass: CompassConfig = Field(default_factory=CompassConfig, description="Compass.")
    bar30: Bar30Config = Field(default_factory=Bar30Config, description="Depth sensor.")


class BatteryConfig(_Frozen):
    """The vehicle's battery (``[sim.battery]``).

    ``constant`` keeps ``[sim.vehicle] battery_voltage_v`` for ever, with the telemetry of a
    vehicle without a current sensor (the paper's runs and the recorded contract). ``discharge``
    draws the T200s' charted current (and ``hotel_current_a``) from a Li-ion pack of
    ``cells`` × ``capacity_ah``; its voltage is the cells' open-circuit curve at the charge left
    minus the internal resistance's drop, and the thrust curve follows it. ``profile`` scripts
    the voltage (``profile``: time, volts pairs, linear between, held after the last) and still
    counts the charge drawn.
    """

    model: Literal["constant", "discharge", "profile"] = Field(
        default="constant", description="constant, discharge (drawn by thrust) or profile."
    )
    cells: int = Field(default=4, ge=1, le=12, description="Series cells (4S: BlueROV2).")
    capacity_ah: float = Field(
        default=18.0, gt=0.0, le=200.0, description="Capacity, Ah (Blue Robotics 18 Ah pack)."
    )
    initial_charge: float = Field(
        default=1.0, ge=0.0, le=1.0, description="Charge at the start, fraction of capacity."
    )
    internal_resistance_ohm: float = Field(
        default=0.05, ge=0.0, le=2.0, description="Pack, wiring and tether resistance, ohm."
    )
    hotel_current_a: float = Field(
        default=0.8, ge=0.0, le=20.0, description="Electronics' draw (Pi, autopilot, sonars), A."
    )
    profile: tuple[tuple[Annotated[float, Field(ge=0.0)], Annotated[float, Field(gt=0.0)]], ...] = (
        Field(default=(), description="(time s, volts) pairs for model = profile, times rising.")
    )

    @model_validator(mode="after")
    def _profile_rules(self) -> BatteryConfig:
        if self.model == "profile":
            if not self.profile:
                msg = "model = 'profile' needs profile = [[t_s, volts], ...] (at least one pair)"
                raise ValueError(msg)
            times = [t for t, _ in self.profile]
            if times != sorted(times) or len(set(times)) != len(times):
                msg = f"profile times must rise strictly, got {times}"
                raise ValueError(msg)
        return self


class StartPose(_Frozen):
    """Pose the vehicle starts at (and is reset to)."""

    x_m: float = Field(default=1.25, ge=-100.0, le=100.0, description="North position, m.")
    y_m: float = Field(default=0.8, ge=-100.0, le=100.0, description="East position, m.")
    depth_m: float = Field(default=1.0, ge=-1.0, le=100.0, description="Depth, m (down +).")
    yaw_deg: float = Field(
        default=0.0, ge=-360.0, le=360.0, description="Heading, 0 = tank north, clockwise +."
    )
    roll_deg: float = Field(default=0.0, ge=-90.0, le=90.0, description="Roll, starboard down +.")
    pitch_deg: float = Field(default=0.0, ge=-89.0, le=89.0, description="Pitch, bow up +.")


class SimConfig(_Frozen):
    """Everything the simulator needs; defaults are the paper's tank and devices."""

    tank: TankConfig = Field(default_factory=TankConfig, description="Tank and water.")
    vehicle: VehicleConfig = Field(default_factory=VehicleConfig, description="BlueROV2 model.")
    sensors: SensorsConfig = Field(default_factory=SensorsConfig, description="Sensor models.")
    battery: BatteryConfig = Field(default_factory=BatteryConfig, description="Battery model.")
    physics_rate_hz: float = Field(
        default=100.0, ge=20.0, le=2000.0, description="Native fixed physics step rate, Hz."
    )
    seed: int = Field(default=0, ge=0, le=2**63 - 1, description="Seed of every noise stream.")
    start: StartPose = Field(default_factory=StartPose, description="Initial pose.")
