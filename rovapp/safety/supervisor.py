"""The failsafe supervisor: detects faults on the bus and the link, applies the ``[safety]`` policy.

It runs in the app's control stage (started once every driver is ready) at ``rate_hz``. Each
cycle it judges the four sensor topics (:class:`~rovapp.safety.watch.SensorWatch`), the
autopilot link and HEARTBEAT (link lost, reboot: disarmed or mode changed behind our back),
SYS_STATUS (leak), depth (limit), the followed wall (too close: sonar and Ping1D) and the
thrusters (a dead one, from SERVO_OUTPUT_RAW against ATTITUDE: :mod:`~rovapp.safety.thrusters`),
then sets the reaction:

* the output gate (:class:`~rovapp.safety.gate.SafetyGate`: pass / neutral / surface) — reaches
  the autopilot on the output stage's next frame;
* the mission (``hold`` / ``resume`` / ``abort``);
* for ``disarm``, the output stage's ``safe_stop()`` (latched neutral, then disarm).

Every transition of a fault (active / cleared) is a structured log event, counted, and published
as :class:`~rovapp.messages.FailsafeEvent` on ``Topics.FAILSAFE``; the supervisor's state goes
out as :class:`~rovapp.messages.SafetyStatus` on ``Topics.SAFETY`` (``rovapp status``, MCAP).
"""

from __future__ import annotations

import asyncio
import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from rovapp.bus import BoundedQueue, Bus
from rovapp.clock import Clock, next_tick
from rovapp.logs import get_logger
from rovapp.messages import FailsafeEvent, SafetyStatus, SensorHealth, Topics
from rovapp.safety.config import FaultRule, Reaction, SafetyConfig
from rovapp.safety.gate import GateMode, SafetyGate
from rovapp.safety.protocols import MissionControl, SupervisedLink, SupervisedOutput
from rovapp.safety.thrusters import ThrusterWatch
from rovapp.safety.wall import CORNER_TURN, MISSION_TURNS, WallWatch
from rovapp.safety.watch import RebootWatch, SensorWatch, leak_reported

__all__ = [
    "SUPERVISOR_TELEMETRY",
    "ActiveFault",
    "MissionControl",
    "SafetySupervisor",
    "SupervisedLink",
    "SupervisedOutput",
]

_SEVERITY = {
    Reaction.NONE: 0,
    Reaction.PAUSE_HOLD: 1,
    Reaction.NEUTRAL: 2,
    Reaction.ABORT: 3,
    Reaction.SURFACE: 4,
    Reaction.DISARM: 5,
}
#: Faults whose reaction stays in force after the fault clears (the run cannot safely go on).
_LATCHING = frozenset({Reaction.ABORT, Reaction.SURFACE, Reaction.DISARM})
_STATUS_PERIOD_S = 1.0
_EVENTS_KEPT = 1000
#: Health records name drivers by their config table; the watches by what they measure.
#: Telemetry the supervisor reads: the leak flag, and the dead-thruster detector's effort and
#: response (the app decodes these whatever ``[vehicle] telemetry`` lists).
SUPERVISOR_TELEMETRY = frozenset({"SYS_STATUS", "ATTITUDE", "SERVO_OUTPUT_RAW"})
_HEALTH_NAMES = {"compass": "heading"}


def _always() -> bool:
    return True


@dataclass
class ActiveFault:
    """A fault currently in force."""

    fault: str
    source: str
    rule: FaultRule
    since: float
    detail: str


class SafetySupervisor:
    """Service: watches for faults and enforces the ``[safety]`` policy.

    Args:
        config: the policy.
        bus: sensor topics in; events and status out.
        clock: supervision rate and every age.
        gate: the output stage's writer wrapper.
        output: the output stage (``safe_stop`` for the disarm reaction).
        link: the vehicle link (HEARTBEAT state).
        mission: the mission, or ``None`` to leave mission control out.
        flight_mode: the mode the app set (``[app] flight_mode``); ``None``: not checked.
        log: a structlog logger.
        reboot_gap_s: a HEARTBEAT gap that, before a disarm or mode change, means a reboot.

    Faults are judged all the time, but acted on only while :attr:`engaged` says rovapp
    commands the vehicle (the lifecycle sets it): idle, or with the pilot at the sticks, a
    fault is reported (events, status, START refused) and neither latches nor disarms.
    A disarm or mode change rovapp did not ask for is an ``autopilot_reset`` only after a
    reboot sign (:class:`~rovapp.safety.watch.RebootWatch`); without one it is the pilot's
    doing, and the lifecycle yields to them.
    """

    name = "safety"

    def __init__(
        self,
        config: SafetyConfig,
        bus: Bus,
        clock: Clock,
        *,
        gate: SafetyGate,
        output: SupervisedOutput | None,
        link: SupervisedLink,
        mission: MissionControl | None,
        flight_mode: str | None,
        log: Any = None,
        reboot_gap_s: float = 1.6,
    ) -> None:
        self.config = config
        self.bus = bus
        self.clock = clock
        self.gate = gate
        self.output = output
        self.link = link
        self.mission = mission
        self.flight_mode = flight_mode if config.expect_mode else None
        self.log = log if log is not None else get_logger("safety")
        self.active: dict[tuple[str, str], ActiveFault] = {}
        self.counts: Counter[str] = Counter()
        # The latest transitions, in order (tests, soak); bounded for week-long runs.
        self.events: deque[FailsafeEvent] = deque(maxlen=_EVENTS_KEPT)
        self.latched: Reaction = Reaction.NONE
        self.watches: dict[str, SensorWatch] = {}
        self.thrusters: ThrusterWatch | None = None
        self._subs: list[tuple[str, BoundedQueue[Any]]] = []
        self._seen_link = False
        self._seen_armed = False
        self._leak = False
        self.wall = WallWatch(config)
        self._last_status = -math.inf
        # A DISARM reaction: "asked" by a check, "running" in the disarm task, "done".
        self._disarm: Literal["", "asked", "running", "done"] = ""
        self._disarm_wanted = asyncio.Event()
        self._reboot = RebootWatch(reboot_gap_s)
        #: Whether rovapp commands the vehicle now (the lifecycle replaces it).
        self.engaged: Callable[[], bool] = _always

    # -- service ------------------------------------------------------------------------------
    async def run(self, ready: asyncio.Event) -> None:
        """Supervise at ``rate_hz`` until cancelled; a disarm runs as its own named task.

        Both tasks live in one TaskGroup: a failing disarm ends the supervisor (and with it
        the app, which then sends neutral) instead of vanishing with a dropped task.
        """
        self.start(self.clock.now())
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._disarmer(), name="safety.disarm")
                ready.set()
                await self._checks()
        finally:
            for _, sub in self._subs:
                sub.close()

    async def _checks(self) -> None:
        period = 1.0 / self.config.rate_hz
        while True:
            self.check(self.clock.now())
            # on the shared tick grid: the other periodic loops wake the process with us
            await self.clock.sleep_until(next_tick(self.clock.now(), period))

    async def _disarmer(self) -> None:
        while True:
            await self._disarm_wanted.wait()
            self._disarm_wanted.clear()
            await self.disarm_if_asked()

    async def disarm_if_asked(self) -> None:
        """Carry out the disarm a check asked for, once (``run``'s ``safety.disarm`` task).

        ``check`` stays synchronous: it only records the request, so a test that steps
        ``check`` by hand awaits this to see the disarm happen.
        """
        if self._disarm != "asked" or self.output is None:
            return
        self._disarm = "running"
        await self.output.safe_stop()
        self._disarm = "done"

    def start(self, now: float) -> None:
        """Subscribe and start counting silence from ``now`` (``run`` calls it)."""
        c = self.config.sensors
        self.watches = {
            "ping1d": SensorWatch("ping1d", c.ping1d, now),
            "sonar": SensorWatch("sonar", c.sonar, now, nan_allowed=True),
            "heading": SensorWatch("heading", c.heading, now),
            "depth": SensorWatch("depth", c.depth, now),
        }
        self._subs = [
            ("ping1d", self.bus.queue(Topics.PING1D, "safety", 256)),
            ("sonar", self.bus.queue(Topics.SONAR, "safety", 256)),
            ("heading", self.bus.queue(Topics.HEADING, "safety", 256)),
            ("depth", self.bus.queue(Topics.DEPTH, "safety", 256)),
            # Only what _drain reads: the other ~30 telemetry messages a second stay out.
            (
                "telemetry",
                self.bus.queue(
                    Topics.TELEMETRY,
                    "safety",
                    1024,
                    accept=lambda m: m.name in SUPERVISOR_TELEMETRY,
                ),
            ),
            ("health", self.bus.queue(Topics.HEALTH, "safety", 256)),
        ]
        self._rejected: dict[str, int] = {}
        t = self.config.thrusters
        self.thrusters = ThrusterWatch(t) if t.enabled else None

    # -- one cycle ----------------------------------------------------------------------------
    def check(self, now: float) -> None:
        """Judge everything once and apply the reactions."""
        found: dict[tuple[str, str], tuple[FaultRule, str]] = {}
        # When a sensor's fault began, if earlier than this check (it changed kind meanwhile)
        started: dict[tuple[str, str], float] = {}
        c, r = self.config, self.config.reactions
        self._drain()
        for name, watch in self.watches.items():
            fault = watch.fault(now)
            if fault is None:
                continue
            kind, detail = fault
            found[(kind, name)] = (r.sensor_fault, detail)
            since = self._since(kind, name, now)
            started[(kind, name)] = since
            if now - since > self.config.sensor_lost_s:
                found[("sensor_lost", name)] = (r.sensor_lost, f"{kind} since {since:.1f} s")
        self._check_vehicle(found, now)
        self._check_limits(found, now)
        for (kind, source), held in self.active.items():
            reversible = held.rule.reaction in (Reaction.PAUSE_HOLD, Reaction.NEUTRAL)
            if reversible and (kind, source) in found and now - held.since > c.hold_max_s:
                found[("hold_timeout", source)] = (
                    r.hold_timeout,
                    f"{kind} for {now - held.since:.1f} s",
                )
        self._transition(found, now, started)
        self._apply(now)

    def _since(self, kind: str, name: str, now: float) -> float:
        # A sensor that changes fault kind (stale -> invalid) has been faulty all along.
        starts = [f.since for (k, s), f in self.active.items() if s == name and k != "sensor_lost"]
        return min(starts, default=now)

    def _drain(self) -> None:
        for name, sub in self._subs:
            while (msg := sub.poll()) is not None:
                if name == "telemetry":
                    if msg.name == "SYS_STATUS":
                        self._leak = leak_reported(msg.fields)
                    elif msg.name == "ATTITUDE":
                        boot_ms = msg.fields.get("time_boot_ms")
                        if boot_ms is not None:
                            self._reboot.boot_time(boot_ms, msg.stamp)
                        if self.thrusters is not None:
                            self.thrusters.offer_attitude(msg.fields, msg.stamp)
                    elif self.thrusters is not None and msg.name == "SERVO_OUTPUT_RAW":
                        self.thrusters.offer_servo(msg.fields, msg.stamp)
                    continue
                if name == "health":
                    self._health(msg)
                    continue
                value: object
                if name == "ping1d":
                    value = msg.distance_m
                elif name == "sonar":
                    value = tuple(msg.ranges_m)
                elif name == "heading":
                    value = msg.heading_deg
                    deg = float(msg.heading_deg)
                    if math.isfinite(deg) and self.config.min_wall_distance_m > 0:
                        self.wall.heading(msg.stamp, deg)
                else:
                    value = msg.depth_m
                self.watches[name].offer(value, msg.stamp)

    def _health(self, record: SensorHealth) -> None:
        watch = self.watches.get(_HEALTH_NAMES.get(record.sensor, record.sensor))
        if watch is None:
            return
        before = self._rejected.get(record.sensor)
        self._rejected[record.sensor] = record.rejected
        quiet = watch.config.alive_reject
        if before is not None and record.rejected > before and quiet and quiet in record.detail:
            watch.alive(record.stamp)

    def _we_stopped(self) -> bool:
        finished = self.mission is not None and self.mission.finished
        return finished or (self.output is not None and self.output.latched)

    def _check_vehicle(
        self, found: dict[tuple[str, str], tuple[FaultRule, str]], now: float
    ) -> None:
        r = self.config.reactions
        up = self.link.link_up
        if up:
            self._seen_link = True
        elif self._seen_link:
            found[("link_lost", "autopilot")] = (r.link_lost, "autopilot HEARTBEAT lost")
        state = self.link.autopilot
        if state is None or not up:
            return
        self._reboot.heartbeat(state.stamp)
        wrong_mode = self.flight_mode is not None and state.mode != self.flight_mode
        if state.armed:
            self._seen_armed = True
            if not wrong_mode:
                self._reboot.clear(state.stamp)  # as rovapp left it: earlier signs explained
        if not self._seen_armed or self._we_stopped() or not self.engaged():
            return
        # Without a reboot sign the pilot did it: the lifecycle yields, nothing to judge here.
        if not self._reboot.rebooted:
            return
        if not state.armed:
            found[("autopilot_reset", "autopilot")] = (
                r.autopilot_reset,
                f"disarmed after a reboot ({self._reboot.sign}; mode {state.mode}, "
                f"status {state.system_status})",
            )
        elif wrong_mode:
            found[("autopilot_reset", "autopilot")] = (
                r.autopilot_reset,
                f"mode {state.mode} after a reboot ({self._reboot.sign}), "
                f"expected {self.flight_mode}",
            )

    def _check_limits(
        self, found: dict[tuple[str, str], tuple[FaultRule, str]], now: float
    ) -> None:
        c, r = self.config, self.config.reactions
        if self._leak:
            found[("leak", "autopilot")] = (r.leak, "SYS_STATUS reports a leak")
        dead = self.thrusters.fault() if self.thrusters is not None else None
        if dead is not None:
            found[("thruster_fault", dead[0])] = (r.thruster_fault, dead[1])
        depth = self.bus.last(Topics.DEPTH)
        if depth is not None and depth.depth_m > c.max_depth_m:
            found[("depth_limit", "depth")] = (r.depth_limit, f"{depth.depth_m:.2f} m")
        if c.min_wall_distance_m > 0:
            phase = getattr(self.mission, "phase", None)
            if phase in MISSION_TURNS:
                self.wall.mission_turning(now)
            if phase == CORNER_TURN:
                self.wall.mission_cornering(now)
            close = self.wall.check(now, self.bus.last(Topics.SONAR), self.bus.last(Topics.PING1D))
            if close is not None:
                found[("wall_too_close", "wall")] = (r.wall_too_close, close)

    # -- transitions and reactions ------------------------------------------------------------
    def _transition(
        self,
        found: dict[tuple[str, str], tuple[FaultRule, str]],
        now: float,
        started: dict[tuple[str, str], float],
    ) -> None:
        changed = False
        for key, (rule, detail) in found.items():
            if key not in self.active:
                # A sensor fault that only changed kind (stale -> invalid) keeps its start, so
                # sensor_lost and hold_timeout go on counting from the first fault.
                since = started.get(key, now)
                self.active[key] = ActiveFault(key[0], key[1], rule, since, detail)
                self.counts[key[0]] += 1
                self._event(self.active[key], True, now)
                changed = True
                if (
                    _SEVERITY[rule.reaction] > _SEVERITY[self.latched]
                    and rule.reaction in _LATCHING
                    and self.engaged()
                ):
                    self.latched = rule.reaction
            else:
                self.active[key].detail = detail
        for key in [k for k in self.active if k not in found]:
            fault = self.active.pop(key)
            self._event(fault, False, now)
            changed = True
        if changed or now - self._last_status >= _STATUS_PERIOD_S:
            self._publish_status(now)

    def _event(self, fault: ActiveFault, active: bool, now: float) -> None:
        event = FailsafeEvent(
            now,
            fault.fault,
            fault.source,
            fault.rule.reaction.value,
            active,
            fault.detail,
            self.counts[fault.fault],
        )
        self.events.append(event)
        self.bus.publish(Topics.FAILSAFE, event)
        log = self.log.warning if active else self.log.info
        log(
            "failsafe",
            fault=fault.fault,
            source=fault.source,
            reaction=fault.rule.reaction.value,
            active=active,
            detail=fault.detail,
            count=self.counts[fault.fault],
            max_reaction_s=fault.rule.max_reaction_s,
        )

    def reaction(self) -> Reaction:
        """The reaction in force: the latched one or the most severe active one."""
        current = max(
            (f.rule.reaction for f in self.active.values()),
            key=_SEVERITY.__getitem__,
            default=Reaction.NONE,
        )
        return max(current, self.latched, key=_SEVERITY.__getitem__)

    def new_run(self) -> None:
        """A new START: the dead-thruster check forgets the turns of earlier runs.

        Its window (``yaw_window_s``, 60 s) would otherwise judge a fresh run by the last one's
        samples, and by the idle time's, when the vehicle did not drive at all.
        """
        t = self.config.thrusters
        self.thrusters = ThrusterWatch(t) if t.enabled else None

    def clear_latch(self) -> None:
        """Forget the latched reaction (an operator STOP: the run it ended is over).

        Faults still active stay active, and START refuses while any is.
        """
        self.latched = Reaction.NONE
        if self._disarm == "done":
            self._disarm = ""

    def _apply(self, now: float) -> None:
        if not self.engaged():
            # rovapp sends nothing: reported, not acted on (no disarm under a pilot's hands)
            self.gate.mode = GateMode.PASS
            return
        reaction = self.reaction()
        held = any(f.rule.reaction is Reaction.PAUSE_HOLD for f in self.active.values())
        if reaction is Reaction.DISARM:
            self.gate.mode = GateMode.NEUTRAL
            if not self._disarm and self.output is not None:
                self._disarm = "asked"
                self._disarm_wanted.set()
        elif reaction is Reaction.SURFACE:
            self.gate.mode = GateMode.SURFACE
        elif reaction in (Reaction.PAUSE_HOLD, Reaction.NEUTRAL):
            self.gate.mode = GateMode.NEUTRAL
        else:
            self.gate.mode = GateMode.PASS
        if self.mission is None:
            return
        if _SEVERITY[self.latched] >= _SEVERITY[Reaction.ABORT]:
            causes = [f"{f.fault}:{f.source}" for f in self.active.values()]
            self.mission.abort(now, "failsafe " + (", ".join(causes) or self.latched.value))
        elif held:
            self.mission.hold(now)
        else:
            self.mission.resume(now)

    def status(self, now: float) -> SafetyStatus:
        """The supervisor's state now."""
        held = bool(getattr(self.mission, "held", False))
        aborted = bool(getattr(self.mission, "aborted", False))
        output = "disarmed" if self._disarm else self.gate.mode.value
        active = tuple(sorted(f"{k}:{s}" for k, s in self.active))
        check = None if self.thrusters is None else self.thrusters.check()
        return SafetyStatus(now, output, held, aborted, active, dict(self.counts), check)

    def _publish_status(self, now: float) -> None:
        self._last_status = now
        self.bus.publish(Topics.SAFETY, self.status(now))
