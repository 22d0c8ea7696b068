"""The wall-too-close check of the supervisor: the followed wall nearer than a limit, for a while.

Pure: the supervisor feeds headings and hands in the newest sonar scan and Ping1D reading; no
clock and no bus here, so the rule is tested with plain numbers.

Two things keep it honest. The Ping360 blanks below 0.3 m and, with the wall inside that,
reports the wall-vehicle-wall echo (twice the distance: up to ~0.6 m): so a close episode
starts below the threshold and, on the sonar, lasts until the range is ``wall_clear_margin_m``
past it — a phantom above the threshold neither restarts the hold nor clears the fault. (The
Ping1D reports nothing inside its blind zone, and reads 0.17 m less than the sonar, so its
normal 0.5-0.7 m must not hold an episode: it clears at the plain hysteresis.) And a corner
turn swings the next wall into the side beams, close by design of the corner (the mission's
front-distance net turns at ``front_stop_m``) and receding as the wall-distance behaviour takes
over. So readings taken while the heading swung more than ``wall_turn_deg`` within
``wall_turn_window_s`` do not count if the mission turned the vehicle on purpose within that
window (:data:`MISSION_TURNS`). And in the corner turn itself (:data:`CORNER_TURN`) and for
``wall_turn_window_s`` after it, only a wall closer than ``wall_corner_m`` (0.32 m: the
blanking's edge reads 0.30 m) starts an episode: the turn ends when the heading is on the next
wall's, often still within 0.45 m of that wall, and the reacquisition pulls away from it
(wall-clock runs against ``rovapp sim``, ground truth: 0.36-0.43 m from the sonar head through
the turn, 0.47 m 0.5 s after its end; the fair comparison's tuned IT2 gains come to 0.32-0.35 m,
which a 0.35 m limit paused and then aborted on ``hold_timeout``). With the swing alone, a turn
that crept onto its heading (under 30° in the last 3 s) with the wall still at ~0.4 m fired
``wall_too_close`` 1 s later, in about 1 wall-clock run in 9; a vehicle that ends a turn inside
the blanking (a dead thruster's drift) is still caught. The swing alone cannot tell a corner
from a push: a current or a collision that slews the vehicle onto the wall it follows swings
the heading too, and then the ranges are what matters. The ranges cannot tell them apart
either (in a turn the side beams close on the next wall, down to ``front_stop_m``, just as in
a push), so the mission's phase does: a swing while it follows a wall (or approaches one, or
changes depth) is a push.
"""

from __future__ import annotations

import math
from collections import deque

from rovapp.messages import RangeReading, SonarScan
from rovapp.safety.config import SafetyConfig

__all__ = ["CORNER_TURN", "MISSION_TURNS", "WallWatch"]

#: Mission phases (:class:`rovapp.mission.Phase` values) that turn the vehicle on purpose: the
#: initial scan and alignment, the corner turn and the reacquisition of the next wall.
MISSION_TURNS = frozenset({"scan", "align", "turn", "reacquire"})
#: The corner turn (a :class:`rovapp.mission.Phase` value): the next wall is close by design.
CORNER_TURN = "turn"

#: (stamp, degrees) kept for the turn window; bounded in case nobody prunes it.
_HEADINGS_KEPT = 4096
#: The Ping1D's wall-check hysteresis: no phantom to ride through (it reports nothing inside
#: its blind zone), and its normal readings sit just above the sonar's wider band.
_PING1D_HYSTERESIS_M = 0.05


class WallWatch:
    """Judges the followed wall's distance (``[safety] min_wall_distance_m`` and friends).

    Args:
        config: the ``[safety]`` section.
    """

    def __init__(self, config: SafetyConfig) -> None:
        self.config = config
        self._close_since: float | None = None
        self._headings: deque[tuple[float, float]] = deque(maxlen=_HEADINGS_KEPT)
        self._mission_turned = -math.inf
        self._cornered = -math.inf

    def heading(self, stamp: float, deg: float) -> None:
        """Offer one heading reading (degrees) for the turn window."""
        self._headings.append((stamp, deg))

    def mission_turning(self, stamp: float) -> None:
        """The mission turns the vehicle on purpose at ``stamp`` (a phase in MISSION_TURNS)."""
        self._mission_turned = stamp

    def mission_cornering(self, stamp: float) -> None:
        """The mission is in its corner turn at ``stamp`` (the phase :data:`CORNER_TURN`)."""
        self._cornered = stamp

    def check(self, now: float, scan: SonarScan | None, ping: RangeReading | None) -> str | None:
        """The fault's detail once the wall has been too close for ``wall_hold_s``, else None.

        The detail names the closest range and what saw it: ``"0.38 m (sonar 180°)"``.
        """
        c = self.config
        ranges = self._wall_ranges(now, scan, ping)
        # A swing counts as a turn only if the mission turned within the window (its settling
        # out included); without one it is a push, and the readings count.
        turned = now - self._mission_turned <= c.wall_turn_window_s
        turning = turned and self._heading_swing(now) > c.wall_turn_deg
        near = [(d, what) for d, what, clear in ranges if d < clear]
        if turning or not near:
            self._close_since = None
            return None
        if self._close_since is None:
            # In the corner turn and the window after it the next wall is close by design:
            # only a wall inside wall_corner_m starts an episode there.
            cornering = now - self._cornered <= c.wall_turn_window_s
            limit = c.min_wall_distance_m
            if cornering:
                limit = min(c.wall_corner_m, limit)
            if not any(d < limit for d, _ in near):
                return None  # in a hysteresis band, but no close episode to continue
            self._close_since = now
        if now - self._close_since < c.wall_hold_s:
            return None
        d, what = min(near, key=lambda x: x[0])  # ties: the first (180°)
        by = "ping1d" if what is None else f"sonar {what:g}°"
        return f"{d:.2f} m ({by})"

    def _wall_ranges(
        self, now: float, scan: SonarScan | None, ping: RangeReading | None
    ) -> list[tuple[float, float | None, float]]:
        """Fresh ranges to the followed wall: (metres, sonar angle or ``None``, clear level).

        ``None`` stands for the Ping1D. This runs every check, so labels wait for a fault.

        The sonar beams within ``wall_beam_tolerance_deg`` of perpendicular (180°) and the
        Ping1D (its beam looks at the followed wall); the forward beams see the next wall at
        corners, which is the mission's front-distance net's business.
        """
        c = self.config
        sonar_clear = c.min_wall_distance_m + c.wall_clear_margin_m
        seen: list[tuple[float, float | None, float]] = []
        if scan is not None and now - scan.stamp <= c.wall_max_age_s:
            seen += [
                (d, a, sonar_clear)
                for a, d in zip(scan.angles_deg, scan.ranges_m, strict=False)
                if abs(a - 180.0) <= c.wall_beam_tolerance_deg and math.isfinite(d) and d >= 0
            ]
        fresh = ping is not None and now - ping.stamp <= c.wall_max_age_s
        if ping is not None and fresh and math.isfinite(ping.distance_m) and ping.distance_m >= 0:
            seen.append((ping.distance_m, None, c.min_wall_distance_m + _PING1D_HYSTERESIS_M))
        return seen

    def _heading_swing(self, now: float) -> float:
        """Largest heading change, degrees, between now and any reading in the turn window."""
        window = self.config.wall_turn_window_s
        while self._headings and self._headings[0][0] < now - window:
            self._headings.popleft()
        if not self._headings:
            return 0.0
        last = self._headings[-1][1]
        return max(abs((last - h + 180.0) % 360.0 - 180.0) for _, h in self._headings)
