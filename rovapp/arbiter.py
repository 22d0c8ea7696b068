"""The HNS high level: a fuzzy rule base that sets behaviour activations, and per-DOF fusion.

Inputs are the behaviours' own errors (the yaw error of ``heading`` in degrees, the depth
error of ``depth`` in metres, the smoothed corner probability of ``contour``). Each input has
two soft terms, a low one and a high one (``small``/``large``, ``wall``/``corner``): the high
term's membership ramps linearly from 0 at ``start`` to 1 at ``full`` (on ``|x|`` when
``absolute``) and the low term is its complement. "Yaw error is large" therefore starts
rising at 3° and is 0.5 at the paper's 5°.

The rules are data (``[[arbiter.rules]]`` in config.toml), e.g. the paper's
``IF yaw is large AND depth is small THEN depth and heading behaviour``::

    [[arbiter.rules]]
    if = { yaw = "large", depth = "small", contour = "wall" }
    then = { heading = 1.0, depth = 1.0, edge = 0.3, cruise = 0.2 }

A rule's strength is the product (or min) of its antecedent memberships. An input a rule does
not name matches any value (it is left out of the product): a *partial* rule
``if = { yaw = "large" }`` stands for every combination with a large yaw error, so a table needs
no row per combination. A behaviour's activation is the strength-weighted mean of the
activations the ordinary rules give it (0 where a rule does not name it). A behaviour no rule
names gets ``unruled_activation``. An input whose source has no value this cycle (inactive or
starved) has membership ½ in both terms: unknown.

An *override* rule (``priority`` ≥ 1) lets a behaviour take precedence over the table without
rewriting it: it sets only the behaviours its ``then`` names, to the degree it fires. With ``w``
the strongest firing of the level's rules naming behaviour ``b`` (several: their
strength-weighted mean ``a_o``), ``a_b = w·a_o + (1 − w)·a_below``: fully firing, the override's
value; not firing, the table's; between, a blend, so the hand-over is as soft as the terms.
Levels apply in increasing priority, so the highest wins.

The coverage check (:meth:`ArbiterConfig.missing_combinations`) reports only real gaps: input
combinations no rule matches at all, where every ruled behaviour would be off.

Fusion adds the activation-weighted commands of the behaviours per degree of freedom and clips
to [-1, 1]; commands older than ``max_command_age_s`` are dropped, never fused. Non-zero results
are then mapped past ArduSub's stick dead zone (``stick_deadband``), because a command inside
it moves nothing and a controller's fine corrections would be lost.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from pydantic import ConfigDict, Field, field_validator, model_validator

from rovapp.messages import BehaviourCommand, Dof, FusedCommand
from rovapp.models import StrictModel

__all__ = [
    "Arbiter",
    "ArbiterConfig",
    "ArbiterInput",
    "ArbiterResult",
    "ArbiterRule",
    "default_rules",
]


#: Fused values smaller than this are exactly zero (no thrust), not "just past the dead zone".
_ZERO = 1e-3


class ArbiterInput(StrictModel):
    """One input variable of the rule base and its two soft terms."""

    source: str = Field(min_length=1, description="behaviour whose error is this input")
    terms: tuple[str, str] = Field(("small", "large"), description="(low term, high term)")
    start: float = Field(description="value where the high term starts rising from 0")
    full: float = Field(description="value where the high term reaches 1")
    absolute: bool = Field(True, description="use |x| (errors) rather than x (probabilities)")

    @model_validator(mode="after")
    def _ordered(self) -> ArbiterInput:
        if not self.full > self.start:
            raise ValueError("full must be greater than start")
        if self.terms[0] == self.terms[1]:
            raise ValueError("the two terms need different names")
        return self

    def memberships(self, value: float | None) -> dict[str, float]:
        """Membership of ``value`` in the (low, high) terms; ½ each when unknown."""
        low, high = self.terms
        if value is None or not math.isfinite(value):
            return {low: 0.5, high: 0.5}
        x = abs(value) if self.absolute else value
        mu = min(1.0, max(0.0, (x - self.start) / (self.full - self.start)))
        return {low: 1.0 - mu, high: mu}


class ArbiterRule(StrictModel):
    """IF <input is term AND ...> THEN <behaviour: activation, ...>."""

    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)

    name: str | None = Field(None, description="label in the debug record (default: the IF part)")
    if_: dict[str, str] = Field(
        alias="if", description="input name → term; an input not named matches any value"
    )
    then: dict[str, float] = Field(description="behaviour name → activation in [0, 1]")
    priority: int = Field(
        0,
        ge=0,
        le=9,
        description="0: an ordinary rule of the table; >= 1: an override, which sets only the "
        "behaviours it names, blended over the lower levels by its strength",
    )

    @model_validator(mode="after")
    def _activations_in_range(self) -> ArbiterRule:
        for behaviour, a in self.then.items():
            if not 0.0 <= a <= 1.0:
                raise ValueError(f"activation of {behaviour!r} must be in [0, 1], got {a}")
        if self.priority and not self.then:
            raise ValueError("an override rule (priority >= 1) must name a behaviour in then")
        return self

    @property
    def label(self) -> str:
        """The rule's name, or its antecedent written out (and its priority, if an override)."""
        if self.name:
            return self.name
        text = " & ".join(f"{k}={v}" for k, v in sorted(self.if_.items())) or "always"
        return f"{text} [priority {self.priority}]" if self.priority else text


#: The default 2³ table: (yaw, depth, contour) → activations of (heading, depth, edge, cruise).
_DEFAULT_TABLE: tuple[tuple[tuple[str, str, str], tuple[float, float, float, float]], ...] = (
    (("small", "small", "wall"), (1.0, 1.0, 1.0, 1.0)),
    (("small", "small", "corner"), (1.0, 1.0, 0.6, 1.0)),
    (("small", "large", "wall"), (1.0, 1.0, 1.0, 0.0)),
    (("small", "large", "corner"), (1.0, 1.0, 0.6, 0.0)),
    (("large", "small", "wall"), (1.0, 1.0, 0.4, 0.0)),
    (("large", "small", "corner"), (1.0, 1.0, 0.4, 0.0)),
    (("large", "large", "wall"), (1.0, 1.0, 0.4, 0.0)),
    (("large", "large", "corner"), (1.0, 1.0, 0.4, 0.0)),
)


def default_rules() -> tuple[ArbiterRule, ...]:
    """The default 2³ rule base (see docs/navigation.md for the reasoning behind each row).

    Heading and depth are always on; the edge and cruise behaviours are throttled while the
    yaw error is large (the paper's rule: large yaw error → depth and heading first), while the
    depth is off and near a corner.
    """
    return tuple(
        ArbiterRule.model_validate(
            {
                "if": dict(zip(("yaw", "depth", "contour"), terms, strict=True)),
                "then": dict(zip(("heading", "depth", "edge", "cruise"), acts, strict=True)),
            }
        )
        for terms, acts in _DEFAULT_TABLE
    )


def _default_inputs() -> dict[str, ArbiterInput]:
    return {
        "yaw": ArbiterInput(source="heading", start=3.0, full=7.0),
        "depth": ArbiterInput(source="depth", start=0.05, full=0.25),
        "contour": ArbiterInput(
            source="contour", terms=("wall", "corner"), start=0.3, full=0.7, absolute=False
        ),
    }


class ArbiterConfig(StrictModel):
    """``[arbiter]``: inputs, the rule base and fusion limits."""

    inputs: dict[str, ArbiterInput] = Field(default_factory=_default_inputs)
    rules: tuple[ArbiterRule, ...] = Field(
        default_factory=default_rules,
        min_length=1,
        description="the rule table ([[arbiter.rules]]); an overlay setting it replaces it whole",
    )
    extra_rules: dict[str, tuple[ArbiterRule, ...]] = Field(
        default_factory=dict,
        description="named groups of rules added to the table ([[arbiter.extra_rules.NAME]]): "
        "a plugin's overlay adds its own group without repeating the table",
    )
    t_norm: Literal["product", "min"] = Field("product", description="AND of the antecedents")
    unruled_activation: float = Field(
        1.0, ge=0, le=1, description="activation of behaviours no rule names"
    )
    min_activation: float = Field(
        0.05, ge=0, le=1, description="below this a behaviour is deactivated (controller reset)"
    )
    max_command_age_s: float = Field(
        2.5, gt=0, le=30, description="older behaviour commands are never fused"
    )
    stick_deadband: dict[Dof, float] = Field(
        default_factory=lambda: {Dof.SWAY: 0.075, Dof.HEAVE: 0.075, Dof.YAW: 0.05},
        description="per DOF: ArduSub's stick dead zone (30 of 400 µs; yaw 20, measured on "
        "ArduSub 4.7 SITL, docs/simulator.md §10); non-zero fused commands "
        "of a feedback DOF are mapped past it. Surge is open loop (cruise) and left alone, so "
        "a throttled cruise activation really stops. Empty if the output stage compensates",
    )

    @field_validator("stick_deadband")
    @classmethod
    def _deadband_range(cls, v: dict[Dof, float]) -> dict[Dof, float]:
        if any(not 0.0 <= d < 0.5 for d in v.values()):
            raise ValueError("dead bands must be within [0, 0.5)")
        return v

    @property
    def all_rules(self) -> tuple[ArbiterRule, ...]:
        """The table's rules, then each ``extra_rules`` group's, groups in name order."""
        return self.rules + tuple(
            r for name in sorted(self.extra_rules) for r in self.extra_rules[name]
        )

    def _numbered_rules(self) -> list[tuple[str, ArbiterRule]]:
        out = [(f"rules[{i}]", r) for i, r in enumerate(self.rules)]
        for name in sorted(self.extra_rules):
            out += [(f"extra_rules.{name}[{i}]", r) for i, r in enumerate(self.extra_rules[name])]
        return out

    @model_validator(mode="after")
    def _rules_match_inputs(self) -> ArbiterConfig:
        seen: set[tuple[object, ...]] = set()
        for where, rule in self._numbered_rules():
            for var, term in rule.if_.items():
                spec = self.inputs.get(var)
                if spec is None:
                    raise ValueError(
                        f"{where}: unknown input {var!r} (inputs: {sorted(self.inputs)}; add it "
                        f"as [arbiter.inputs.{var}])"
                    )
                if term not in spec.terms:
                    raise ValueError(f"{where}: {var} has terms {spec.terms}, not {term!r}")
            key = (rule.priority, *sorted(rule.if_.items()))
            if key in seen:
                raise ValueError(f"{where}: duplicate antecedent {rule.label}")
            seen.add(key)
        return self

    def missing_combinations(self) -> list[dict[str, str]]:
        """Input combinations no rule matches at all (an unnamed input matches any term).

        There every ruled behaviour is off (no rule fires), which is seldom meant.
        """
        names = sorted(self.inputs)
        rules = [r.if_ for r in self.all_rules]
        out = []
        for combo in itertools.product(*(self.inputs[n].terms for n in names)):
            point = dict(zip(names, combo, strict=True))
            if not any(all(point.get(k) == v for k, v in a.items()) for a in rules):
                out.append(point)
        return out

    def coverage_warning(self) -> str | None:
        """What to tell the user about :meth:`missing_combinations`, with the rules to add."""
        gaps = self.missing_combinations()
        if not gaps:
            return None
        total = math.prod(len(spec.terms) for spec in self.inputs.values())
        fixes = _gap_cubes(gaps, {n: spec.terms for n, spec in self.inputs.items()})
        listed = "; ".join(
            "if = { " + ", ".join(f'{k} = "{v}"' for k, v in cube.items()) + " }" for cube in fixes
        )
        return (
            f"no arbiter rule matches {len(gaps)} of the {total} input combinations, so every "
            f"ruled behaviour would be off there; add [[arbiter.rules]] with {listed} "
            "(and the activations you want in then)"
        )


def _gap_cubes(
    gaps: Sequence[Mapping[str, str]], terms: Mapping[str, Sequence[str]]
) -> list[dict[str, str]]:
    """Few partial antecedents that together match exactly the uncovered combinations.

    Greedy: each gap drops every input whose other terms are gaps too, so a whole missing
    half (``battery = "low"`` and anything else) becomes one suggested rule, not eight.
    """
    missing = {tuple(sorted(g.items())) for g in gaps}

    def all_missing(cube: Mapping[str, str]) -> bool:
        free = [n for n in sorted(terms) if n not in cube]
        for combo in itertools.product(*(terms[n] for n in free)):
            point = {**cube, **dict(zip(free, combo, strict=True))}
            if tuple(sorted(point.items())) not in missing:
                return False
        return True

    cubes: list[dict[str, str]] = []
    for gap in gaps:
        if any(all(gap.get(k) == v for k, v in c.items()) for c in cubes):
            continue
        cube = dict(gap)
        for name in sorted(terms):
            trial = {k: v for k, v in cube.items() if k != name}
            if trial and all_missing(trial):
                cube = trial
        cubes.append(cube)
    return cubes


@dataclass(frozen=True)
class ArbiterResult:
    """One evaluation of the rule base."""

    inputs: dict[str, float | None]
    rule_strengths: dict[str, float]
    activations: dict[str, float]


class Arbiter:
    """Evaluates the rule base and fuses behaviour commands.

    Args:
        config: inputs, rules and limits.
    """

    def __init__(self, config: ArbiterConfig | None = None) -> None:
        self.config = config if config is not None else ArbiterConfig()
        rules = self.config.all_rules
        self._ruled = sorted({b for r in rules for b in r.then})
        # Evaluated every control cycle (on each sensor reading): flatten the validated rule
        # base once into tuples, so a cycle does no label formatting or model attribute access.
        self._inputs = tuple((var, spec.source, spec) for var, spec in self.config.inputs.items())
        self._rules = tuple(
            (r.label, tuple(r.if_.items()), tuple(r.then.get(b, 0.0) for b in self._ruled))
            for r in rules
            if r.priority == 0
        )
        index = {b: i for i, b in enumerate(self._ruled)}
        levels = sorted({r.priority for r in rules if r.priority > 0})
        # per override level: (label, antecedent, ((behaviour index, activation), ...))
        self._overrides = tuple(
            tuple(
                (r.label, tuple(r.if_.items()), tuple((index[b], a) for b, a in r.then.items()))
                for r in rules
                if r.priority == level
            )
            for level in levels
        )
        self._product = self.config.t_norm == "product"

    @property
    def ruled_behaviours(self) -> list[str]:
        """Behaviours some rule sets the activation of."""
        return list(self._ruled)

    def evaluate(self, errors: Mapping[str, float | None]) -> ArbiterResult:
        """Rule strengths and activations for this cycle.

        Args:
            errors: each behaviour's current error by behaviour name (``None``: unknown).

        Returns:
            The inputs used, each rule's strength and each ruled behaviour's activation.
        """
        inputs = {var: errors.get(source) for var, source, _ in self._inputs}
        grades = {var: spec.memberships(inputs[var]) for var, _, spec in self._inputs}
        strengths: dict[str, float] = {}
        sums = [0.0] * len(self._ruled)
        total = 0.0
        for label, antecedent, then in self._rules:
            mus = [grades[var][term] for var, term in antecedent]
            w = math.prod(mus) if self._product else min(mus, default=1.0)
            strengths[label] = w
            total += w
            for i, a in enumerate(then):
                sums[i] += w * a
        # With complementary terms and full coverage the strengths sum to 1; the division
        # keeps partial rule bases meaningful. No rule firing at all: everything off.
        values = [s / total if total > 0 else 0.0 for s in sums]
        for level in self._overrides:
            # w = the strongest firing naming a behaviour; a_o = their weighted mean
            peak = [0.0] * len(values)
            num = [0.0] * len(values)
            den = [0.0] * len(values)
            for label, antecedent, sets in level:
                w = self._strength(grades, antecedent)
                strengths[label] = w
                for i, a in sets:
                    peak[i] = max(peak[i], w)
                    num[i] += w * a
                    den[i] += w
            for i, d in enumerate(den):
                if d > 0:
                    values[i] = peak[i] * (num[i] / d) + (1.0 - peak[i]) * values[i]
        activations = dict(zip(self._ruled, values, strict=True))
        return ArbiterResult(inputs, strengths, activations)

    def _strength(
        self, grades: Mapping[str, Mapping[str, float]], antecedent: Sequence[tuple[str, str]]
    ) -> float:
        # AND of the named inputs only: an input the rule does not name matches any value
        mus = [grades[var][term] for var, term in antecedent]
        return math.prod(mus) if self._product else min(mus, default=1.0)

    def activation(self, result: ArbiterResult, behaviour: str) -> float:
        """The activation of ``behaviour`` in ``result`` (``unruled_activation`` if unnamed)."""
        return result.activations.get(behaviour, self.config.unruled_activation)

    def fuse(
        self,
        now: float,
        commands: Sequence[BehaviourCommand],
        activations: Mapping[str, float],
    ) -> FusedCommand:
        """Activation-weighted sum of the fresh commands per DOF, clipped to [-1, 1].

        Args:
            now: the current clock time.
            commands: this cycle's behaviour commands.
            activations: activation by behaviour name (missing: ``unruled_activation``).

        Returns:
            The fused command, stamped ``now``; a DOF no fresh command touches is 0.
        """
        totals = dict.fromkeys(Dof, 0.0)
        for command in commands:
            if now - command.stamp > self.config.max_command_age_s:
                continue  # stale: never fused
            a = activations.get(command.behaviour, self.config.unruled_activation)
            for dof, value in command.command.items():
                if math.isfinite(value):
                    totals[dof] += a * value
        clipped = {d: min(1.0, max(-1.0, v)) for d, v in totals.items()}
        surge = self._past_deadband(Dof.SURGE, clipped[Dof.SURGE], 0.0)
        out = {d: self._past_deadband(d, v, abs(surge)) for d, v in clipped.items()}
        return FusedCommand(now, out[Dof.SURGE], out[Dof.SWAY], out[Dof.HEAVE], out[Dof.YAW])

    def _past_deadband(self, dof: Dof, v: float, surge: float) -> float:
        # ArduSub ignores sticks within its dead zone and the T200s do not turn there, so a
        # small correction would do nothing; [-1, 1] is mapped onto the part outside it.
        db = self.config.stick_deadband.get(dof, 0.0)
        if dof is Dof.SWAY:
            # Lateral sticks reach the thrusters unfiltered: their dead band is the ESCs',
            # and the four horizontal thrusters already run past it when surging.
            db = max(0.0, db - surge)
        if db <= 0.0:
            return v
        if abs(v) < _ZERO:
            return 0.0
        return math.copysign(db + (1.0 - db) * abs(v), v)
