"""Message classes carried on the bus, one per topic, and the topics themselves.

Messages are frozen, slotted dataclasses: measured cheaper to build than pydantic models by a wide
margin (``bench/bench_bus.py`` prints both), and they are only ever built by our own code from
already-validated values, so pydantic's validation would buy nothing on the hot path.

Every message carries ``stamp``: the clock time (``Clock.now()``) at which the value was measured
or computed. Units are SI (metres, seconds, pascals) except angles, which are degrees as in the
paper and on the MAVLink/Ping wire.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from rovapp.bus import Topic

__all__ = [
    "ArbiterDebug",
    "Attitude",
    "BehaviourCommand",
    "CommandAnswer",
    "ContourClass",
    "DepthReading",
    "Dof",
    "FailsafeEvent",
    "FusedCommand",
    "HeadingReading",
    "LifecycleStatus",
    "MavlinkTelemetry",
    "RangeReading",
    "SafetyStatus",
    "SensorHealth",
    "SensorState",
    "SimTruth",
    "SonarScan",
    "ThrusterCheck",
    "Topics",
    "VehicleStatus",
]


class Dof(StrEnum):
    """Controlled degrees of freedom (body frame), in the order of the RC channels they map to."""

    SURGE = "surge"
    SWAY = "sway"
    HEAVE = "heave"
    YAW = "yaw"


class SensorState(StrEnum):
    """Health state of a sensor driver."""

    STARTING = "starting"
    OK = "ok"
    DEGRADED = "degraded"  # readings arrive but some are rejected or late
    LOST = "lost"  # no reading within the driver's timeout; reconnecting
    STOPPED = "stopped"


@dataclass(frozen=True, slots=True)
class RangeReading:
    """A single-beam echosounder (Ping1D) distance."""

    stamp: float
    distance_m: float
    confidence: float  # 0..1
    source: str = "ping1d"


@dataclass(frozen=True, slots=True)
class SonarScan:
    """One sector scan of the scanning sonar: a range per commanded angle.

    ``angles_deg`` are the paper's sector angles (180° perpendicular to the followed wall, the
    others towards the bow); ``ranges_m[i]`` is ``nan`` when no return was detected there.
    """

    stamp: float
    angles_deg: tuple[float, ...]
    ranges_m: tuple[float, ...]
    confidences: tuple[float, ...]
    source: str = "ping360"


@dataclass(frozen=True, slots=True)
class HeadingReading:
    """Magnetic heading in degrees [0, 360), clockwise from north."""

    stamp: float
    heading_deg: float
    source: str


@dataclass(frozen=True, slots=True)
class DepthReading:
    """Depth below the surface (positive down) from a pressure sensor."""

    stamp: float
    depth_m: float
    pressure_pa: float
    temperature_c: float
    source: str


@dataclass(frozen=True, slots=True)
class Attitude:
    """Vehicle attitude reported by the autopilot, radians."""

    stamp: float
    roll: float
    pitch: float
    yaw: float


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """Autopilot state as last seen in its HEARTBEAT."""

    stamp: float
    armed: bool
    mode: str
    custom_mode: int
    link_up: bool


@dataclass(frozen=True, slots=True)
class SensorHealth:
    """Health record a driver publishes about itself."""

    stamp: float
    sensor: str
    state: SensorState
    rate_hz: float
    last_age_s: float | None
    bad_checksums: int = 0
    timeouts: int = 0
    reconnects: int = 0
    rejected: int = 0
    detail: str = ""


@dataclass(frozen=True, slots=True)
class ContourClass:
    """Output of the contour-classification behaviour (0 wall, 1 corner)."""

    stamp: float
    label: int
    confidence: float  # smoothed probability of the chosen label, 0.5..1
    corner_probability: float


@dataclass(frozen=True, slots=True)
class BehaviourCommand:
    """What one behaviour asks for, per degree of freedom, each in [-1, 1]."""

    stamp: float
    behaviour: str
    command: dict[Dof, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class FusedCommand:
    """The arbiter's fused command per degree of freedom, each in [-1, 1]."""

    stamp: float
    surge: float = 0.0
    sway: float = 0.0
    heave: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True, slots=True)
class ArbiterDebug:
    """One arbiter cycle explained: rule firing strengths, activations and the result."""

    stamp: float
    rule_strengths: dict[str, float]
    activations: dict[str, float]
    fused: FusedCommand


@dataclass(frozen=True, slots=True)
class MavlinkTelemetry:
    """A decoded autopilot telemetry message, as fanned out by the vehicle link.

    Sensor drivers fed from the vehicle link (compass from ATTITUDE, depth from SCALED_PRESSURE2)
    subscribe to this instead of opening a second MAVLink connection; ``fields`` holds the
    message's numeric fields by their MAVLink names, so nothing outside ``rovapp.vehicle`` needs
    pymavlink.
    """

    stamp: float
    name: str
    fields: dict[str, float]


@dataclass(frozen=True, slots=True)
class FailsafeEvent:
    """One failsafe transition (``rovapp.safety``): a fault became active or cleared.

    ``fault`` is the fault kind (``sensor_stale``, ``leak``, ``autopilot_reset``, ...), ``source``
    what it concerns (a sensor name, ``autopilot``), ``reaction`` the policy's reaction to it.
    """

    stamp: float
    fault: str
    source: str
    reaction: str
    active: bool
    detail: str = ""
    count: int = 0  # how often this fault/source became active so far


@dataclass(frozen=True, slots=True)
class ThrusterCheck:
    """How near the dead-thruster detector (``[safety.thrusters]``) has come to firing.

    ``turn_samples`` steady turns judged so far (the horizontal test says nothing without
    them); ``lowest_yaw_authority`` the lowest median yaw authority (it fires below
    ``yaw_authority_min``; ``None`` until ``yaw_samples`` turns formed a median);
    ``highest_roll_s`` the longest roll count (it fires at ``roll_hold_s``); ``untimed``
    autopilot messages left out for want of their time field.
    """

    turn_samples: int
    lowest_yaw_authority: float | None
    highest_roll_s: float
    untimed: int = 0


@dataclass(frozen=True, slots=True)
class SafetyStatus:
    """The safety supervisor's state, published on every change and once a second."""

    stamp: float
    output: str  # what the output gate does: pass | neutral | surface | disarmed
    mission_held: bool
    mission_aborted: bool
    active: tuple[str, ...]  # "fault:source" of every active fault
    counts: dict[str, int] = field(default_factory=dict)  # transitions to active per fault kind
    thrusters: ThrusterCheck | None = None  # None: the dead-thruster detector is off


@dataclass(frozen=True, slots=True)
class LifecycleStatus:
    """The mission lifecycle (``rovapp.lifecycle``), published on every change and once a second.

    ``state`` is one of idle, running, paused, finished, aborted, pilot, failsafe; ``engaged``
    is True while rovapp commands the thrusters (running, paused, and an abort or failsafe
    still surfacing); ``reason`` says why the state was entered; ``pilot`` is the last pilot
    sign (``rc_channels ch5=1660``, ``mode MANUAL``, ``disarm``, ``operator``) or empty.
    """

    stamp: float
    state: str
    since: float
    engaged: bool
    reason: str
    start_policy: str  # operator | immediate
    last_command: str  # "start accepted (uid 1000)", or empty
    pilot: str = ""
    suspect_samples: int = 0  # RC_CHANNELS samples that looked like a pilot (all time)
    neutral_interference: int = 0  # pilot samples with a centred stick (a GCS joystick at rest)


@dataclass(frozen=True, slots=True)
class CommandAnswer:
    """One operator command and its answer (recorded: who asked what, and what happened)."""

    stamp: float
    command: str  # start | pause | resume | abort | stop | pilot
    who: str  # "uid 1000" (status socket), "http 127.0.0.1" (console), "config" (start policy)
    accepted: bool
    state: str  # the lifecycle state after the command
    reasons: tuple[str, ...] = ()  # why it was refused (or what happened), one line each


@dataclass(frozen=True, slots=True)
class SimTruth:
    """Simulator ground truth at one instant (sim only): recorded for evaluation, never control.

    The emulated ArduSub sends it as DEBUG_VECT ``GT_WALL`` (and ``GT_NED`` with the same
    ``time_usec``); a real ArduSub never does, so on a vehicle this topic stays silent.
    ``sim_time_s`` is the simulator's ``time_usec`` in seconds since its boot; ``label`` 0 wall,
    1 corner (the most forward sonar beam sees the next wall, as in ``rovapp dataset generate``);
    ``followed_wall`` 1..4 (0 none); ``position_m`` tank-frame NED, ``nan`` without ``GT_NED``.
    """

    stamp: float
    sim_time_s: float
    label: int
    followed_wall: int
    wall_distance_m: float
    position_m: tuple[float, float, float]


class Topics:
    """The built-in topics. Plugins may declare their own ``Topic`` objects the same way."""

    PING1D = Topic("sensors.ping1d", RangeReading)
    SONAR = Topic("sensors.sonar", SonarScan)
    HEADING = Topic("sensors.heading", HeadingReading)
    DEPTH = Topic("sensors.depth", DepthReading)
    ATTITUDE = Topic("vehicle.attitude", Attitude)
    VEHICLE = Topic("vehicle.status", VehicleStatus)
    HEALTH = Topic("sensors.health", SensorHealth)
    CONTOUR = Topic("behaviours.contour", ContourClass)
    BEHAVIOUR = Topic("behaviours.command", BehaviourCommand)
    FUSED = Topic("arbiter.fused", FusedCommand)
    ARBITER_DEBUG = Topic("arbiter.debug", ArbiterDebug)
    TELEMETRY = Topic("vehicle.telemetry", MavlinkTelemetry)
    FAILSAFE = Topic("safety.events", FailsafeEvent)
    SAFETY = Topic("safety.status", SafetyStatus)
    #: Sim only; nothing in the control path subscribes (``docs/dataset.md``).
    GROUND_TRUTH = Topic("sim.truth", SimTruth)
    #: The mission lifecycle state (``rovapp.lifecycle``) and every operator command's answer.
    LIFECYCLE = Topic("mission.lifecycle", LifecycleStatus)
    COMMANDS = Topic("mission.commands", CommandAnswer)
