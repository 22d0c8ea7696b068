"""The control loop: mission → behaviours → arbiter → ``FusedCommand``, once per cycle.

A cycle runs as soon as a reading arrives on one of the *trigger* topics (``[app]
control_trigger``: the sensor topics by default), so a reading reaches the thrusters without
waiting for a timer tick, and at the latest one period (``1 / control_rate_hz``) after the
previous cycle, so a silent sensor still starves its behaviour and the mission clock still
ticks. Readings that arrive together (or during a cycle) are handled by one cycle. With no
trigger topics the loop runs on a fixed grid of ``control_rate_hz``.

Every cycle, on the injected clock: the mission steps (phase, references); every active
behaviour steps (a command, or nothing when starved); the arbiter evaluates its rule base on
the behaviours' errors, giving each behaviour an activation; the fresh commands are fused per
DOF, weighted by activation, and published on ``Topics.FUSED`` together with an
``ArbiterDebug`` record; finally each behaviour is activated or deactivated for the next cycle.

When the loop ends — the mission finished, cancellation, or an error — it publishes one neutral
command on the way out so the output stage does not wait for its watchdog.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping, Sequence
from typing import Any

import structlog
from pydantic import Field

from rovapp.arbiter import Arbiter, ArbiterConfig
from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.config import PluginInstance, StrictModel
from rovapp.messages import ArbiterDebug, BehaviourCommand, FusedCommand, Topics
from rovapp.mission import Mission, MissionConfig
from rovapp.ops.watchdog import NULL_HEARTBEAT, Heartbeat
from rovapp.plugins import Behaviour, PluginContext
from rovapp.wakeup import Wakeup

__all__ = ["ControlLoop", "NavigationConfig"]


class NavigationConfig(StrictModel):
    """The ``[arbiter]`` and ``[mission]`` sections of config.toml."""

    arbiter: ArbiterConfig = Field(default_factory=ArbiterConfig)
    mission: MissionConfig = Field(default_factory=MissionConfig)


class ControlLoop:
    """The HNS control loop; one task, ``run(ready)``.

    Args:
        bus: the event bus.
        clock: the clock the loop ticks on.
        mission: the mission (also the behaviours' references).
        behaviours: the behaviour instances, stepped in this order.
        arbiter: rule base and fusion.
        rate_hz: the fixed rate, or with ``trigger`` the minimum rate.
        log: a structlog logger (default: a fresh one bound to ``control``).
        heartbeat: called after every completed cycle (the systemd watchdog pinger).
        trigger: topic names or shell patterns whose publishes start a cycle (empty: fixed rate).
        exit_on_finish: return once the mission finished (``[app] start = "immediate"``: the
            run ends with the mission); False keeps cycling (neutral commands) for the next
            operator START.
    """

    def __init__(
        self,
        *,
        bus: Bus,
        clock: Clock,
        mission: Mission,
        behaviours: Sequence[Behaviour],
        arbiter: Arbiter,
        rate_hz: float = 20.0,
        log: Any = None,
        heartbeat: Heartbeat = NULL_HEARTBEAT,
        trigger: Sequence[str] = (),
        exit_on_finish: bool = True,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        self.bus = bus
        self.clock = clock
        self.mission = mission
        self.behaviours = list(behaviours)
        self.arbiter = arbiter
        self.period = 1.0 / rate_hz
        self.log = log if log is not None else structlog.get_logger("rovapp.control")
        #: Called after every completed cycle: systemd's watchdog follows the loop itself.
        self.heartbeat = heartbeat
        self.trigger = tuple(trigger)
        self.exit_on_finish = exit_on_finish
        self._finish_logged = False
        self._prepared = False
        #: Why :meth:`run` returned on its own (the mission's end reason), else empty.
        self.exit_reason = ""
        self.cycles = 0
        #: Cycles started by a trigger-topic publish (the rest ran on the period).
        self.triggered_cycles = 0
        self.overruns = 0
        #: Exceptions raised by each behaviour's step (its command is dropped that cycle).
        self.faults: dict[str, int] = {b.name: 0 for b in self.behaviours}

    @classmethod
    def from_config(
        cls,
        navigation: NavigationConfig,
        instances: Sequence[PluginInstance],
        *,
        bus: Bus,
        clock: Clock,
        rate_hz: float = 20.0,
        services: Mapping[str, object] | None = None,
        log: Any = None,
        heartbeat: Heartbeat = NULL_HEARTBEAT,
        trigger: Sequence[str] = (),
        exit_on_finish: bool = True,
    ) -> ControlLoop:
        """Build the mission, the behaviour plugins and the arbiter from configuration.

        Args:
            navigation: the ``[arbiter]`` and ``[mission]`` sections.
            instances: the enabled ``[behaviours.*]`` tables (``LoadedConfig.behaviours``).
            bus: the event bus.
            clock: the clock.
            rate_hz: control rate (``[app] control_rate_hz``).
            trigger: topics that start a cycle (``[app] control_trigger``).
            services: extra shared objects for the plugins; ``mission`` is added here.
            log: a structlog logger.
            heartbeat: called after every cycle (the systemd watchdog).
            exit_on_finish: return once the mission finished (see the class).

        Returns:
            The loop, not yet running.
        """
        base_log = log if log is not None else structlog.get_logger("rovapp")
        mission = Mission(navigation.mission, bus)
        shared = {**(services or {}), "mission": mission}
        behaviours = []
        for inst in instances:
            ctx = PluginContext(
                inst.name,
                bus,
                clock,
                base_log.bind(kind="behaviour", plugin=inst.name),
                shared,
            )
            behaviours.append(inst.info.factory(inst.config, ctx))
        return cls(
            bus=bus,
            clock=clock,
            mission=mission,
            behaviours=behaviours,
            arbiter=Arbiter(navigation.arbiter),
            rate_hz=rate_hz,
            log=base_log.bind(kind="control"),
            heartbeat=heartbeat,
            trigger=trigger,
            exit_on_finish=exit_on_finish,
        )

    def restart(self) -> None:
        """A fresh run: the mission from its first phase, every behaviour's controllers reset.

        The behaviours kept cycling while nobody drove (their incremental PD outputs would
        otherwise carry the idle time's windup into the first commands).
        """
        self.mission.restart()
        self.reset_behaviours()

    def reset_behaviours(self) -> None:
        """Reset every behaviour's controllers, keep the mission (a RESUME after the pilot)."""
        for behaviour in self.behaviours:
            behaviour.deactivate()
            behaviour.activate()

    async def prepare(self) -> None:
        """Run each behaviour's ``prepare()`` (model loading: file I/O) in a worker thread.

        Idempotent: a lockstep harness prepares before starting the clock, so that the thread's
        wall-clock duration cannot shift when the loop's first cycle happens in virtual time.
        """
        if self._prepared:
            return
        self._prepared = True
        for behaviour in self.behaviours:
            prepare = getattr(behaviour, "prepare", None)
            if callable(prepare):
                await asyncio.to_thread(prepare)

    def _step_behaviour(self, behaviour: Behaviour, now: float) -> BehaviourCommand | None:
        try:
            return behaviour.step(now)
        except Exception:
            # A faulty behaviour must not stop the loop that keeps the vehicle safe: its
            # command is dropped (as if starved), the fault is counted and logged.
            self.faults[behaviour.name] = self.faults.get(behaviour.name, 0) + 1
            self.log.exception("behaviour step failed", behaviour=behaviour.name)
            return None

    def cycle(self, now: float) -> FusedCommand:
        """One control cycle at time ``now``; publishes and returns the fused command."""
        self.mission.step(now)
        commands = [c for b in self.behaviours if (c := self._step_behaviour(b, now)) is not None]
        errors = {b.name: getattr(b, "error", None) for b in self.behaviours}
        result = self.arbiter.evaluate(errors)
        floor = self.arbiter.config.min_activation
        activations = {b.name: self.arbiter.activation(result, b.name) for b in self.behaviours}
        effective = {name: (a if a >= floor else 0.0) for name, a in activations.items()}
        fused = self.arbiter.fuse(now, commands, effective)
        if self.mission.finished:
            fused = FusedCommand(now)
        self.bus.publish(Topics.FUSED, fused)
        self.bus.publish(
            Topics.ARBITER_DEBUG,
            # evaluate() builds a new strengths dict every cycle: no copy needed.
            ArbiterDebug(now, result.rule_strengths, activations, fused),
        )
        for behaviour in self.behaviours:
            if effective[behaviour.name] > 0.0:
                behaviour.activate()
            else:
                behaviour.deactivate()
        self.cycles += 1
        return fused

    name = "loop"  # the app names its task "control.loop"

    async def run(self, ready: asyncio.Event) -> None:
        """Prepare, activate every behaviour, set ``ready`` and cycle until the mission ends.

        Cancellation ends the loop too; either way one neutral command is published last.
        """
        wake = Wakeup(self.clock)
        watch = self.bus.watch(self.trigger, wake.set) if self.trigger else None
        await self.prepare()
        advice = self.arbiter.config.coverage_warning()
        if advice is not None:
            # Legal (every ruled behaviour is off there), but seldom meant.
            self.log.warning(
                "rule base has gaps",
                advice=advice,
                missing=self.arbiter.config.missing_combinations(),
            )
        for behaviour in self.behaviours:
            behaviour.activate()
        ready.set()
        deadline = self.clock.now()
        try:
            while True:
                now = self.clock.now()
                self.cycle(now)
                self.heartbeat.heartbeat()
                if self.mission.finished and not self._finish_logged:
                    self._finish_logged = True
                    self.log.info("mission finished", **_status_fields(self.mission, now))
                    if self.exit_on_finish:
                        # the app's last line names why: "mission complete", "failsafe leak:…"
                        self.exit_reason = self.mission.status(now).reason or "mission complete"
                        return
                elif not self.mission.finished:
                    self._finish_logged = False
                if watch is not None:
                    # Event-driven: the next reading, or one period of silence, whichever first.
                    if await wake.wait_until(now + self.period):
                        self.triggered_cycles += 1
                    continue
                deadline += self.period
                if deadline < self.clock.now():
                    # Fell behind (a slow cycle): skip the missed ticks instead of bursting.
                    self.overruns += 1
                    deadline = self.clock.now()
                await self.clock.sleep_until(deadline)
        finally:
            if watch is not None:
                watch.close()
            self.bus.publish(Topics.FUSED, FusedCommand(self.clock.now()))
            for behaviour in self.behaviours:
                behaviour.deactivate()


def _status_fields(mission: Mission, now: float) -> dict[str, object]:
    s = mission.status(now)
    return {
        "circuits": s.circuits_completed,
        "planned": s.circuits_planned,
        "aborted": s.aborted,
        "reason": s.reason,
    }
