"""What the behaviours did in a demo run: activity shares and the rules that fired most.

:class:`BehaviourStats` is fed every :class:`~rovapp.messages.ArbiterDebug` the control loop
publishes and keeps running sums only (a full demo is thousands of cycles), so it runs in
constant memory. Figures are weighted by time, not counted per cycle: a cycle starts on every
sensor reading, so cycles come in irregular bursts, and what a cycle decided holds until the
next one. Each record therefore weighs the virtual time until the next record; the last one,
whose end nobody knows, weighs nothing.

Definitions (the ``behaviours`` and ``rules`` keys of the ``rovapp demo --json`` summary):

* a behaviour's **active share**: the share of the time its activation was at least
  ``[arbiter] min_activation``, the floor the control loop activates behaviours by; a behaviour
  missing from a record (not yet running) counts as inactive for that record's time;
* its **mean activation**: the time-weighted mean of its activation (0 where missing);
* a rule's **strongest share**: the share of the time it had the highest firing strength of the
  cycle's rules (equal highest strengths share that time; a cycle where no rule fires credits
  none); rules are named as the arbiter names them (``ArbiterRule.label``: the ``name``, else
  the ``if`` terms, e.g. ``contour=wall & depth=small & yaw=small``);
* its **mean strength**: the time-weighted mean of its firing strength (0 where missing).
"""

from __future__ import annotations

import math
from typing import Any

from rovapp.arbiter import ArbiterConfig
from rovapp.messages import ArbiterDebug

__all__ = ["BehaviourStats", "format_behaviours"]

_DEFAULT_FLOOR: float = ArbiterConfig.model_fields["min_activation"].default
#: Strengths this close count as equal for "strongest" (the same product computed twice).
_TIE = 1e-12


class BehaviourStats:
    """Time-weighted running sums over a run's ``ArbiterDebug`` records.

    Args:
        min_activation: the activation from which a behaviour counts as active
            (``[arbiter] min_activation``; default: its default).
    """

    def __init__(self, min_activation: float = _DEFAULT_FLOOR) -> None:
        self.min_activation = min_activation
        self.cycles = 0
        self.time_s = 0.0
        self._last: ArbiterDebug | None = None
        # name -> [active time, activation·time]; insertion order is first appearance
        self._behaviours: dict[str, list[float]] = {}
        # label -> [strongest time, strength·time]
        self._rules: dict[str, list[float]] = {}

    def add(self, debug: ArbiterDebug) -> None:
        """Count one record; the previous one is weighted by the time up to this one."""
        self.cycles += 1
        for name in debug.activations:
            self._behaviours.setdefault(name, [0.0, 0.0])
        for label in debug.rule_strengths:
            self._rules.setdefault(label, [0.0, 0.0])
        last = self._last
        self._last = debug
        if last is None:
            return
        dt = debug.stamp - last.stamp
        if not dt > 0.0:
            return  # same instant (or a clock that went back): the newer record holds
        self.time_s += dt
        for name, a in last.activations.items():
            sums = self._behaviours[name]
            if a >= self.min_activation:
                sums[0] += dt
            sums[1] += a * dt
        strengths = last.rule_strengths
        peak = max(strengths.values(), default=0.0)
        if peak > 0.0:
            top = [label for label, w in strengths.items() if peak - w <= _TIE]
            for label in top:
                self._rules[label][0] += dt / len(top)
        for label, w in strengths.items():
            self._rules[label][1] += w * dt

    def summary(self) -> dict[str, Any]:
        """The summary keys: ``arbiter`` (cycles, time), ``behaviours``, ``rules``.

        Behaviours in the order they first appeared (the control loop's order), rules by mean
        strength, strongest first (ties by label). Shares and means are ``None`` before any
        time was weighted.
        """
        t = self.time_s

        def share(x: float, digits: int = 4) -> float | None:
            return round(x / t, digits) if t > 0.0 else None

        behaviours = {
            name: {"active_share": share(active), "mean_activation": share(total)}
            for name, (active, total) in self._behaviours.items()
        }
        ranked = sorted(self._rules.items(), key=lambda item: (-item[1][1], item[0]))
        rules = {
            label: {"strongest_share": share(strongest), "mean_strength": share(total)}
            for label, (strongest, total) in ranked
        }
        return {
            "arbiter": {
                "cycles": self.cycles,
                "time_s": round(t, 2),
                "min_activation": self.min_activation,
            },
            "behaviours": behaviours,
            "rules": rules,
        }


def _pct(x: float | None) -> str:
    return "   n/a" if x is None or not math.isfinite(x) else f"{100.0 * x:5.1f}%"


def _num(x: float | None) -> str:
    return " n/a" if x is None or not math.isfinite(x) else f"{x:4.2f}"


def format_behaviours(summary: dict[str, Any], top: int = 5) -> list[str]:
    """The human summary's lines for the keys of :meth:`BehaviourStats.summary`.

    A ``behaviours`` table (active share, mean activation) and the ``top`` rules that fired
    most (mean strength, share of the time strongest); nothing when the run had no cycles.
    """
    arbiter = summary.get("arbiter") or {}
    behaviours = summary.get("behaviours") or {}
    rules = summary.get("rules") or {}
    if not behaviours and not rules:
        return []
    lines = [
        f"behaviours        active  mean activation (active: >= {arbiter.get('min_activation')};"
        f" {arbiter.get('time_s')} s, {arbiter.get('cycles')} arbiter cycles)",
    ]
    lines += [
        f"  {name:<15} {_pct(b['active_share'])}  {_num(b['mean_activation'])}"
        for name, b in behaviours.items()
    ]
    shown = list(rules.items())[:top]
    lines.append(
        f"rules fired most  mean strength, share of time strongest ({len(shown)} of {len(rules)})"
    )
    lines += [
        f"  {_num(r['mean_strength'])} {_pct(r['strongest_share'])}  {label}" for label, r in shown
    ]
    return lines
