"""``[safety]``: the one failsafe policy — every fault, its reaction, its maximum reaction time.

Reactions, mildest first (:class:`Reaction`):

* ``pause_hold`` — neutral sticks (in ALT_HOLD ArduSub then holds depth and heading) and the
  mission's clocks stop; when the fault clears the mission resumes where it was.
* ``neutral`` — neutral sticks while the fault lasts; the mission keeps running.
* ``abort`` — the mission aborts: it surfaces with its own behaviours, then neutral and disarm.
* ``surface`` — the mission aborts and the output sends a fixed climb (no sensor needed),
  latched until the run ends.
* ``disarm`` — the output stage latches neutral and disarms; the mission aborts.

``max_reaction_s`` is the longest time from *detection* to the autopilot receiving the reaction;
the fault tests (``tests/faults``) assert it on the simulated autopilot.
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field, model_validator

from rovapp.models import StrictModel

__all__ = [
    "SENSOR_NAMES",
    "FaultRule",
    "Reaction",
    "ReactionsConfig",
    "SafetyConfig",
    "SensorWatchConfig",
    "SensorsWatchConfig",
    "ThrusterWatchConfig",
]


class Reaction(StrEnum):
    """What the supervisor does about a fault (see the module docstring)."""

    NONE = "none"
    PAUSE_HOLD = "pause_hold"
    NEUTRAL = "neutral"
    ABORT = "abort"
    SURFACE = "surface"
    DISARM = "disarm"


class FaultRule(StrictModel):
    """The reaction to one fault and how quickly it must reach the autopilot."""

    reaction: Reaction
    max_reaction_s: float = Field(0.5, gt=0, le=60, description="detection to autopilot, s")


class ReactionsConfig(StrictModel):
    """``[safety.reactions]``: one rule per fault kind."""

    sensor_fault: FaultRule = FaultRule(reaction=Reaction.PAUSE_HOLD, max_reaction_s=0.5)
    sensor_lost: FaultRule = FaultRule(reaction=Reaction.SURFACE, max_reaction_s=0.5)
    link_lost: FaultRule = FaultRule(reaction=Reaction.DISARM, max_reaction_s=0.5)
    autopilot_reset: FaultRule = FaultRule(reaction=Reaction.DISARM, max_reaction_s=0.5)
    leak: FaultRule = FaultRule(reaction=Reaction.SURFACE, max_reaction_s=0.5)
    depth_limit: FaultRule = FaultRule(reaction=Reaction.SURFACE, max_reaction_s=0.5)
    wall_too_close: FaultRule = FaultRule(reaction=Reaction.PAUSE_HOLD, max_reaction_s=0.5)
    # A hold that does not end by itself (held at neutral the vehicle may never move away from
    # what caused it; the soak found one at a wall) aborts after hold_max_s.
    hold_timeout: FaultRule = FaultRule(reaction=Reaction.ABORT, max_reaction_s=0.5)
    # A dead thruster does not heal. Disarmed, the buoyant vehicle floats up level; an active
    # climb on one vertical thruster rolls it hard (nothing cancels that thruster's moment).
    thruster_fault: FaultRule = FaultRule(reaction=Reaction.DISARM, max_reaction_s=0.5)


class SensorWatchConfig(StrictModel):
    """How one sensor's bus topic is judged healthy."""

    stale_s: float = Field(1.0, gt=0, le=60, description="no valid reading this long: a fault")
    stuck_s: float = Field(
        10.0, ge=0, le=600, description="bit-identical readings this long: stuck (0: off)"
    )
    min_value: float = Field(-1e9, description="readings below are out of range")
    max_value: float = Field(1e9, description="readings above are out of range")
    alive_reject: str = Field(
        "",
        description="a driver rejection whose reason contains this is a sign of life, not a"
        " fault (an echosounder replying 'confidence 0 %': no wall in the beam); empty: none",
    )


#: The sensors the supervisor watches, by the bus topic they publish (see ``supervisor.py``).
SENSOR_NAMES = ("ping1d", "sonar", "heading", "depth")


class Ping1dWatchConfig(SensorWatchConfig):
    """``[safety.sensors.ping1d]``.

    Rejected replies (no wall in the beam) count as signs of life, but they are only seen in
    the driver's 1 Hz health records: hence 2 s for the Ping devices.
    """

    stale_s: float = Field(2.0, gt=0, le=60)
    min_value: float = 0.0
    max_value: float = 50.0
    alive_reject: str = "confidence"


class SonarWatchConfig(SensorWatchConfig):
    """``[safety.sensors.sonar]``: a still vehicle sees the same quantised ranges: no stuck."""

    stale_s: float = Field(2.0, gt=0, le=60)
    stuck_s: float = Field(0.0, ge=0, le=600)
    min_value: float = 0.0
    max_value: float = 50.0
    alive_reject: str = "no wall return"


class HeadingWatchConfig(SensorWatchConfig):
    """``[safety.sensors.heading]``: degrees."""

    min_value: float = 0.0
    max_value: float = 360.0


class DepthWatchConfig(SensorWatchConfig):
    """``[safety.sensors.depth]``: metres."""

    min_value: float = -1.0
    max_value: float = 300.0


class SensorsWatchConfig(StrictModel):
    """``[safety.sensors.<name>]``: one table per watched sensor topic."""

    ping1d: Ping1dWatchConfig = Ping1dWatchConfig()
    sonar: SonarWatchConfig = SonarWatchConfig()
    heading: HeadingWatchConfig = HeadingWatchConfig()
    depth: DepthWatchConfig = DepthWatchConfig()


class ThrusterWatchConfig(StrictModel):
    """``[safety.thrusters]``: the dead-thruster detector (:mod:`rovapp.safety.thrusters`).

    It needs ``SERVO_OUTPUT_RAW`` and ``ATTITUDE`` in ``[vehicle] telemetry`` (the defaults).
    The yaw model is the healthy vehicle's steady turn rate, ``yaw_rate_gain_deg_s ·
    sqrt(|yaw effort| − yaw_dead_band)`` (thrust past the dead band against quadratic drag);
    the defaults are fitted to turns of fault-free simulator missions: measure
    them on the vehicle.
    """

    enabled: bool = Field(True, description="run the detector")
    effort_max_age_s: float = Field(
        0.5, gt=0, le=5, description="a SERVO_OUTPUT_RAW older than this is not the effort now"
    )
    roll_limit_deg: float = Field(
        2.5, gt=0, le=45, description="vertical test: a roll beyond this (healthy: < 0.3)"
    )
    roll_effort_min: float = Field(
        0.04, gt=0, le=1, description="... while the autopilot's roll effort opposes it by this"
    )
    roll_hold_s: float = Field(2.0, gt=0, le=60, description="... for this long (leaky count)")
    yaw_effort_min: float = Field(
        0.10, gt=0, le=1, description="horizontal test: turn samples from this yaw effort ..."
    )
    yaw_effort_max: float = Field(0.3, gt=0, le=1, description="... up to this one")
    yaw_cross_max: float = Field(
        0.035, ge=0, le=1, description="... with forward and lateral effort at most this"
    )
    yaw_steady_deg_s: float = Field(
        4.0, gt=0, le=90, description="... and a yaw rate that changed less than this in 0.3 s"
    )
    yaw_effort_steady: float = Field(
        0.05,
        ge=0,
        le=2,
        description="... and a yaw effort that stayed within this for 0.3 s (simulator: steady "
        "turns wobble 0.02-0.04, also with a horizontal lost; turns sampled while the effort "
        "moved more read authorities of 0.29-0.39 at 6x noise); the rate is judged against "
        "the smallest effort of those 0.3 s (a turn still speeding up is not a weak one)",
    )
    yaw_rate_min_deg_s: float = Field(
        8.0,
        ge=0,
        le=90,
        description="... turning at least this fast, in the effort's direction (a rate loop "
        "with an integrator holds effort against a disturbance without turning)",
    )
    yaw_rate_gain_deg_s: float = Field(
        207.0, gt=0, le=5000, description="healthy steady turn rate per sqrt(effort) past ..."
    )
    yaw_dead_band: float = Field(
        0.086, ge=0, lt=1, description="... this dead band (of yaw effort)"
    )
    yaw_authority_min: float = Field(
        0.92,
        gt=0,
        le=1,
        description="median measured/expected turn rate below this: a horizontal thruster lost"
        " (simulator, median of 3: healthy 0.96-1.19, one lost 0.83-0.94; sqrt(3/4) = 0.87)",
    )
    yaw_samples: int = Field(3, ge=1, le=100, description="median over this many turn samples")
    yaw_window_s: float = Field(
        60.0, gt=0, le=3600, description="turn samples older than this are forgotten"
    )

    @model_validator(mode="after")
    def _yaw_band(self) -> ThrusterWatchConfig:
        if not self.yaw_dead_band < self.yaw_effort_min < self.yaw_effort_max:
            msg = (
                f"need yaw_dead_band < yaw_effort_min < yaw_effort_max, got {self.yaw_dead_band}"
                f" / {self.yaw_effort_min} / {self.yaw_effort_max}"
            )
            raise ValueError(msg)
        return self


class SafetyConfig(StrictModel):
    """``[safety]``: the failsafe supervisor (``rovapp.safety``)."""

    enabled: bool = Field(True, description="run the supervisor")
    rate_hz: float = Field(20.0, ge=1, le=200, description="supervision rate")
    sensor_lost_s: float = Field(
        10.0, gt=0, le=600, description="a sensor fault lasting this long becomes sensor_lost"
    )
    hold_max_s: float = Field(
        10.0, gt=0, le=600, description="a pause_hold/neutral fault lasting this long: hold_timeout"
    )
    max_depth_m: float = Field(3.0, gt=0, le=300, description="depth limit")
    min_wall_distance_m: float = Field(
        0.45,
        ge=0,
        le=10,
        description="the followed wall nearer than this (0: off), by the sonar's side beams and"
        " the Ping1D; following at d_w = 0.65 m they read ~0.82 / 0.65 m, and it is clear of the"
        " Ping360's 0.3 m blanking (inside it: a phantom double echo, 0.30-0.51 m measured)",
    )
    wall_hold_s: float = Field(
        1.0,
        ge=0,
        le=60,
        description="that close for this long: longer than single close scans (glints, <= 0.2"
        " s), short enough to catch a push before it ends (the scenario: 1.4 s from 0.45 m)",
    )
    wall_clear_margin_m: float = Field(
        0.15,
        ge=0,
        le=10,
        description="sonar hysteresis: a close episode (and its hold) lasts until the side beams"
        " read this far past min_wall_distance_m — past the phantom of the 0.3 m blanking (up to"
        " 2 x 0.3 m); the Ping1D has no phantom and clears 0.05 m past it",
    )
    wall_beam_tolerance_deg: float = Field(
        10.0,
        ge=0,
        le=90,
        description="sonar beams this close to perpendicular (180°) count: 180° and 172° by"
        " default; the forward ones see the next wall at corners (the mission's front net)",
    )
    wall_max_age_s: float = Field(
        0.5,
        gt=0,
        le=10,
        description="a sonar scan or Ping1D reading older than this does not count (5 Hz scans)",
    )
    wall_turn_deg: float = Field(
        30.0,
        gt=0,
        le=180,
        description="readings while the heading swung more than this within wall_turn_window_s"
        " do not count if the mission turned within it (scan, align, turn, reacquire): a corner"
        " turn (~90°) brings the next wall into the side beams, down to ~0.36 m, receding after"
        " it; a push while following a wall counts however far it swings",
    )
    wall_corner_m: float = Field(
        0.32,
        ge=0,
        le=10,
        description="in the corner turn and wall_turn_window_s after it only a wall nearer than"
        " this (and min_wall_distance_m) starts a close episode: the turn ends with the next"
        " wall ~0.4 m off (0.36-0.43 m measured; tuned gains come to 0.32-0.35 m), the"
        " reacquisition pulls away from it; the Ping360 reads 0.30 m at its blanking's edge",
    )
    wall_turn_window_s: float = Field(
        3.0,
        gt=0,
        le=60,
        description="the window of wall_turn_deg and, after the corner turn, of wall_corner_m,"
        " s: long enough for the reacquisition to pull away from the new wall (0.47 m off 0.5 s"
        " after the turn) and for a heading settling out of a turn not to count as steady",
    )
    surface_heave: float = Field(
        0.5, gt=0, le=1, description="climb command of the surface reaction (of full stick)"
    )
    expect_mode: bool = Field(
        True, description="a flight mode other than [app] flight_mode counts as an autopilot reset"
    )
    sensors: SensorsWatchConfig = SensorsWatchConfig()
    thrusters: ThrusterWatchConfig = ThrusterWatchConfig()
    reactions: ReactionsConfig = ReactionsConfig()
