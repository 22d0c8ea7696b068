"""Dead-thruster detection from behaviour: commanded effort against the measured response.

A BlueROV2 on ArduSub has no ESC telemetry, so a thruster that stopped (cable, propeller,
ESC) is visible only in what the vehicle does with what the autopilot commands. The commanded
effort is ``SERVO_OUTPUT_RAW`` servo1..6 (the mixer's output, which a dead thruster does not
change); the response is ``ATTITUDE`` (roll, yaw rate). On the vectored frame
(``AP_Motors6DOF``, FRAME_CONFIG = 1) the two halves of the frame give two signatures:

* **Vertical thruster (5 or 6) dead.** The two verticals sit at ±0.109 m either side of the
  centre line and push in parallel, so together they give heave and roll. With one of them
  gone the other's thrust also rolls the vehicle, and no roll command can undo it (one
  thruster cannot make heave *and* cancel its own moment). Depth hold keeps pushing (the
  vehicle is trimmed buoyant), so the vehicle settles at a persistent roll while the
  autopilot's roll loop pushes against it: the roll effort ``(servo5 - servo6) / 2`` opposes a
  roll beyond ``roll_limit_deg``. Healthy, the frame is symmetric and both stay near zero.
  Which thruster: the one whose lost moment (``±y · thrust``) has the sign of the roll error.
* **Horizontal thruster (1-4) dead.** In a pure turn each horizontal carries a quarter of the
  yaw moment; with one gone the same yaw effort ``(s1 - s2 - s3 + s4) / 4`` turns the vehicle
  slower (against quadratic drag by sqrt(3/4) ≈ 0.87). The detector compares the steady yaw
  rate with the healthy response ``r = k · sqrt(|effort| − dead band)`` (``[safety.thrusters]``,
  calibrated on the vehicle) and judges the median *authority* (measured / expected) of the
  last turns. The rate lags the effort, so "expected" is the model rate of the smallest effort
  of the last 0.3 s (a turn still speeding up is not a weak one). Under the mission's
  cruise surge (just past the T200 dead band) a dead horizontal gives almost no yaw or sway
  disturbance, so turns — the corners and the wall scan — are where it shows; which of the four
  cannot be told from yaw alone.

No clock and no bus: the supervisor feeds telemetry fields with their stamps and asks.

**Whose time.** Both tests compare samples in time (a rate 0.3 s ago, an effort within
``effort_max_age_s``, seconds of roll). They use the autopilot's own clock, ATTITUDE
``time_boot_ms`` and SERVO_OUTPUT_RAW ``time_usec`` (both counted from the autopilot's boot;
``time_usec`` is 32 bits and wraps every 71.6 min, as ArduSub's ``micros()`` does), not the
arrival stamps: on a loaded companion computer messages are read in bursts, and arrival times
then say little about when the vehicle did what (a busy host once paired a turn's rate with an
effort of another moment and read "yaw authority 0.87"). Fields without those clocks (a test
feeding plain dicts) fall back to the arrival stamps, for both kinds alike.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from collections.abc import Mapping

from rovapp.messages import ThrusterCheck
from rovapp.safety.config import ThrusterWatchConfig

__all__ = ["HORIZONTAL", "ThrusterWatch", "efforts", "servo_pwm"]

#: The source name of a horizontal-thruster fault (yaw authority cannot tell which of 1-4).
HORIZONTAL = "horizontal"
#: Vectored-frame mixer factors of motors 1-4 (yaw, forward, lateral), ``AP_Motors6DOF``.
_YAW = (1.0, -1.0, -1.0, 1.0)
_FORWARD = (-1.0, -1.0, 1.0, 1.0)
_LATERAL = (1.0, -1.0, 1.0, -1.0)
#: Side of the centre line of vertical motors 5 and 6 (+1 starboard): the sign of the roll
#: moment of a positive (downward) command on each.
_VERTICAL_SIDE = {5: 1.0, 6: -1.0}
#: How far back the steadiness of a turn is judged: a yaw rate that still changes is a
#: transient (the response lags the effort), not the steady response the model describes.
_STEADY_LOOKBACK_S = 0.3
_ATTITUDE_MAX_AGE_S = 0.25
_ATTITUDE_KEPT = 16
_EFFORTS_KEPT = 16
#: A clock this far behind the latest sample is a reboot, not a late message.
_REBOOT_BACK_S = 1.0
#: SERVO_OUTPUT_RAW.time_usec is a uint32 of microseconds: it wraps after this many seconds.
_USEC_WRAP_S = 2**32 / 1e6


def efforts(pwm: tuple[float, ...]) -> dict[str, float]:
    """The mixer axes behind servo1..6 PWMs, each of full stick (-1..1).

    ``yaw``, ``forward`` and ``lateral`` are the projections of motors 1-4 on the vectored
    factors (the mix is orthogonal, so this inverts it exactly while nothing clips);
    ``roll = (m5 - m6) / 2`` and ``down = (m5 + m6) / 2`` of the verticals (a positive command
    pushes down). ``m<n>`` is motor n's command, ``(pwm - 1500) / 400``.
    """
    u = [(p - 1500.0) / 400.0 for p in pwm[:6]]
    horizontal = u[:4]
    return {
        "yaw": sum(f * v for f, v in zip(_YAW, horizontal, strict=True)) / 4.0,
        "forward": sum(f * v for f, v in zip(_FORWARD, horizontal, strict=True)) / 4.0,
        "lateral": sum(f * v for f, v in zip(_LATERAL, horizontal, strict=True)) / 4.0,
        "roll": (u[4] - u[5]) / 2.0,
        "down": (u[4] + u[5]) / 2.0,
        "m5": u[4],
        "m6": u[5],
    }


def servo_pwm(fields: Mapping[str, float]) -> tuple[float, ...] | None:
    """servo1..6 of a SERVO_OUTPUT_RAW's fields; ``None`` if any is missing or unset (0)."""
    pwm = tuple(float(fields.get(f"servo{i}_raw", 0.0)) for i in range(1, 7))
    if any(not 800.0 <= p <= 2200.0 for p in pwm):
        return None
    return pwm


class ThrusterWatch:
    """Judges the thrusters from SERVO_OUTPUT_RAW and ATTITUDE (see the module docstring).

    A dead thruster does not heal: once detected the fault stays until the watch is recreated.

    Args:
        config: thresholds (``[safety.thrusters]``).
    """

    def __init__(self, config: ThrusterWatchConfig) -> None:
        self.config = config
        self._attitude: deque[tuple[float, float, float]] = deque(maxlen=_ATTITUDE_KEPT)
        self._yaw_efforts: deque[tuple[float, float]] = deque(maxlen=_EFFORTS_KEPT)
        self._efforts: dict[str, float] | None = None
        self._efforts_time = -math.inf
        self._roll_score = 0.0  # seconds of "rolled and fighting it", leaky
        self._roll_time: float | None = None
        self._authority: deque[tuple[float, float]] = deque(maxlen=max(1, config.yaw_samples))
        #: Whose clock the samples are on: the autopilot's (its messages carry their time) or
        #: the arrival stamps (fields without it); decided by the first message.
        self._autopilot_clock: bool | None = None
        self._latest = -math.inf
        self.detected: tuple[str, str] | None = None
        #: Turn samples judged so far (the horizontal test needs turns to say anything).
        self.turn_samples = 0
        #: Messages left out: without their time field while the autopilot's clock is in use.
        self.untimed = 0
        #: How close each test came to firing: the lowest median yaw authority and the longest
        #: roll count seen (false-alarm margins of fault-free runs).
        self.lowest_authority = math.inf
        self.highest_roll_s = 0.0

    def check(self) -> ThrusterCheck:
        """The margins as published in ``SafetyStatus.thrusters`` (no median yet: ``None``)."""
        lowest = self.lowest_authority if math.isfinite(self.lowest_authority) else None
        return ThrusterCheck(self.turn_samples, lowest, self.highest_roll_s, self.untimed)

    # -- feeding ------------------------------------------------------------------------------
    def offer_attitude(self, fields: Mapping[str, float], stamp: float) -> None:
        """Take one ATTITUDE (``roll`` rad, ``yawspeed`` rad/s) received at ``stamp``."""
        roll = float(fields.get("roll", math.nan))
        rate = float(fields.get("yawspeed", math.nan))
        if not (math.isfinite(roll) and math.isfinite(rate)):
            return
        boot_ms = fields.get("time_boot_ms")
        t = self._time(None if boot_ms is None else float(boot_ms) / 1000.0, stamp)
        if t is None:
            return
        self._attitude.append((t, roll, rate))
        self._judge_roll(roll, t)

    def offer_servo(self, fields: Mapping[str, float], stamp: float) -> None:
        """Take one SERVO_OUTPUT_RAW received at ``stamp``."""
        pwm = servo_pwm(fields)
        if pwm is None:
            return
        usec = fields.get("time_usec")
        raw = None if usec is None else float(usec) / 1e6
        if raw is not None and math.isfinite(self._latest):
            # Unwrap the 32-bit microseconds onto the attitude's millisecond clock.
            raw += round((self._latest - raw) / _USEC_WRAP_S) * _USEC_WRAP_S
        t = self._time(raw, stamp)
        if t is None:
            return
        self._efforts = efforts(pwm)
        self._efforts_time = t
        self._yaw_efforts.append((t, self._efforts["yaw"]))
        self._judge_turn(self._efforts, t)

    def _time(self, autopilot_s: float | None, stamp: float) -> float | None:
        """The sample's time on the watch's clock; ``None`` to leave the sample out."""
        if self._autopilot_clock is None:
            self._autopilot_clock = autopilot_s is not None
        if not self._autopilot_clock:
            t = stamp
        elif autopilot_s is None:
            self.untimed += 1
            return None
        else:
            t = autopilot_s
        if t < self._latest - _REBOOT_BACK_S:
            # The clock went back: the autopilot rebooted. What came before says nothing now.
            self._attitude.clear()
            self._yaw_efforts.clear()
            self._efforts, self._efforts_time, self._roll_time = None, -math.inf, None
            self._latest = t
        else:
            self._latest = max(self._latest, t)
        return t

    # -- the two tests ------------------------------------------------------------------------
    def _judge_roll(self, roll: float, t: float) -> None:
        c = self.config
        last, self._roll_time = self._roll_time, t
        if last is None or self._efforts is None or self.detected is not None:
            return
        dt = min(max(t - last, 0.0), 1.0)
        e = self._efforts
        # An effort older than effort_max_age_s (2.5 periods at 5 Hz) says nothing about now.
        fresh = abs(t - self._efforts_time) <= c.effort_max_age_s
        rolled = abs(roll) >= math.radians(c.roll_limit_deg)
        fighting = e["roll"] * roll < 0 and abs(e["roll"]) >= c.roll_effort_min
        if fresh and rolled and fighting:
            self._roll_score += dt
        else:  # leaky: a brief swing through level (a depth change) does not restart the count
            self._roll_score = max(0.0, self._roll_score - dt)
        self.highest_roll_s = max(self.highest_roll_s, self._roll_score)
        if self._roll_score >= c.roll_hold_s:
            # Thruster k's lost roll moment is -side_k * m_k: the dead one is the thruster whose
            # lost moment has the sign of the roll.
            k = max(
                (5, 6), key=lambda n: -math.copysign(1.0, roll) * _VERTICAL_SIDE[n] * e[f"m{n}"]
            )
            self.detected = (
                f"thruster{k}",
                f"roll {math.degrees(roll):+.1f} deg held against a roll effort of "
                f"{e['roll']:+.2f} for {self._roll_score:.1f} s",
            )

    def _look_back_efforts(self, t: float) -> list[float] | None:
        """The yaw efforts of the look-back: the one it began with and every one since.

        ``None`` while the efforts kept do not reach that far back.
        """
        older = [s for s, _ in self._yaw_efforts if s <= t - _STEADY_LOOKBACK_S + 1e-6]
        if not older:
            return None
        start = older[-1]
        return [e for s, e in self._yaw_efforts if s >= start]

    def _expected_rate(self, yaw: float, t: float) -> float | None:
        """The healthy model's turn rate (deg/s) for a steady ``yaw``; ``None``: no sample.

        The model is a steady turn's. A yaw effort that moved by more than
        ``yaw_effort_steady`` in the look-back (a noisy heading command, a control loop that
        ran late on a busy host) has not produced its rate yet: no sample. Within that band
        the rate still lags the effort, and near the dead band a small step of effort is a
        large one of rate (0.08 -> 0.107 takes the model from 0 to 30 deg/s), so the rate is
        judged against the *smallest* model rate of the look-back's efforts: a turn that is
        still speeding up is never read as a weak one. An effort of the look-back in the dead
        band or the other way makes no sample.
        """
        window = self._look_back_efforts(t)
        if window is None:
            return None
        steady = self.config.yaw_effort_steady
        if any(abs(e - yaw) > steady or e * yaw <= 0 for e in window):
            return None
        past = min(abs(e) for e in window) - self.config.yaw_dead_band
        if past <= 0:
            return None
        return self.config.yaw_rate_gain_deg_s * math.sqrt(past)

    def _judge_turn(self, e: Mapping[str, float], t: float) -> None:
        c = self.config
        if self.detected is not None or not self._attitude:
            return
        yaw = e["yaw"]
        pure = abs(e["forward"]) <= c.yaw_cross_max and abs(e["lateral"]) <= c.yaw_cross_max
        if not (c.yaw_effort_min <= abs(yaw) <= c.yaw_effort_max and pure):
            return
        t_now, _, rate = self._attitude[-1]
        if abs(t - t_now) > _ATTITUDE_MAX_AGE_S:
            return
        before = [a for a in self._attitude if a[0] <= t_now - _STEADY_LOOKBACK_S + 1e-6]
        if not before or abs(math.degrees(rate - before[-1][2])) > c.yaw_steady_deg_s:
            return
        if math.degrees(rate) * math.copysign(1.0, yaw) < c.yaw_rate_min_deg_s:
            # not a turn: ArduSub's rate loop has an integrator, so it holds yaw effort
            # against a steady disturbance (the T200s' weaker reverse thrust while surging)
            # or brakes a turn, without the turn the model describes (measured on SITL:
            # effort +0.11 at -2.7 deg/s); a lost horizontal slows a turn, never stops one
            return
        expected = self._expected_rate(yaw, t)
        if expected is None:
            return
        self.turn_samples += 1
        authority = math.degrees(rate) * math.copysign(1.0, yaw) / expected
        self._authority.append((t, authority))
        while self._authority and t - self._authority[0][0] > c.yaw_window_s:
            self._authority.popleft()
        if len(self._authority) < c.yaw_samples:
            return
        median = statistics.median(a for _, a in self._authority)
        self.lowest_authority = min(self.lowest_authority, median)
        if median < c.yaw_authority_min:
            self.detected = (
                HORIZONTAL,
                f"yaw authority {median:.2f} of nominal over the last {len(self._authority)}"
                f" turn samples (effort {yaw:+.2f}, {math.degrees(rate):+.1f} deg/s)",
            )

    def fault(self) -> tuple[str, str] | None:
        """``(source, detail)`` once a dead thruster was detected (``thruster5``, ...)."""
        return self.detected
