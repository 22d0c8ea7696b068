"""What START (and RESUME after the pilot) checks before rovapp arms or drives.

Each check returns the reasons it fails, one line each, so a refused command says all of them.
Pure reads of the link, the supervisor and the bus.
"""

from __future__ import annotations

from typing import Any, Protocol

from rovapp.bus import Bus, Topic
from rovapp.messages import Topics
from rovapp.safety.config import Reaction
from rovapp.safety.supervisor import SafetySupervisor

__all__ = ["LinkState", "start_problems"]

#: Without a supervisor, a sensor topic older than this is not healthy.
_MAX_SENSOR_AGE_S = 2.0
_SENSOR_TOPICS: tuple[Topic[Any], ...] = (
    Topics.PING1D,
    Topics.SONAR,
    Topics.HEADING,
    Topics.DEPTH,
)


class LinkState(Protocol):
    """What the checks read from the vehicle link."""

    @property
    def link_up(self) -> bool:
        """True while the autopilot HEARTBEAT is fresh."""
        ...


def start_problems(
    now: float, link: LinkState, supervisor: SafetySupervisor | None, bus: Bus
) -> list[str]:
    """Why rovapp must not take the vehicle now (empty: it may).

    * the autopilot link is up;
    * every required sensor is healthy (the supervisor's watches: fresh, valid, not stuck;
      without a supervisor: each sensor topic younger than 2 s);
    * no failsafe is latched (a STOP clears it) and no fault is active.
    """
    problems = []
    if not link.link_up:
        problems.append("autopilot link down (no HEARTBEAT)")
    if supervisor is not None:
        for name, watch in supervisor.watches.items():
            judged = watch.fault(now)
            if judged is not None:
                problems.append(f"sensor {name}: {judged[0]} ({judged[1]})")
        if supervisor.latched is not Reaction.NONE:
            problems.append(f"failsafe latched ({supervisor.latched.value}): STOP clears it")
        sensor_faults = {"sensor_stale", "sensor_invalid", "sensor_stuck", "sensor_lost"}
        for (kind, source), fault in sorted(supervisor.active.items()):
            if kind not in sensor_faults:
                problems.append(f"fault active: {kind}:{source} ({fault.detail})")
    else:
        for topic in _SENSOR_TOPICS:
            age = bus.age(topic)
            if age is None or age > _MAX_SENSOR_AGE_S:
                what = "never heard" if age is None else f"last reading {age:.1f} s ago"
                problems.append(f"sensor {topic.name}: stale ({what})")
    return problems
