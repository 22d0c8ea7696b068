"""The demo's behaviour summary on hand-made arbiter records (rovapp.demo.behaviour_stats)."""

from __future__ import annotations

import pytest

from rovapp.demo.behaviour_stats import BehaviourStats, format_behaviours
from rovapp.messages import ArbiterDebug, FusedCommand


def _debug(t: float, rules: dict[str, float], acts: dict[str, float]) -> ArbiterDebug:
    return ArbiterDebug(t, rules, acts, FusedCommand(t))


def _stats(*records: ArbiterDebug, floor: float = 0.05) -> BehaviourStats:
    stats = BehaviourStats(floor)
    for r in records:
        stats.add(r)
    return stats


def test_time_weighted_shares_and_means() -> None:
    # Each record holds until the next: 1 s, then 3 s; the last record weighs nothing.
    s = _stats(
        _debug(0.0, {"a": 0.8, "b": 0.2}, {"heading": 1.0, "edge": 0.04}),
        _debug(1.0, {"a": 0.1, "b": 0.9}, {"heading": 1.0, "edge": 0.5}),
        _debug(4.0, {"a": 1.0, "b": 0.0}, {"heading": 0.0, "edge": 0.0}),
    ).summary()
    assert s["arbiter"] == {"cycles": 3, "time_s": 4.0, "min_activation": 0.05}
    assert s["behaviours"]["heading"] == {"active_share": 1.0, "mean_activation": 1.0}
    # 0.04 is below the floor: inactive for the first second, though its activation counts
    assert s["behaviours"]["edge"] == {
        "active_share": 0.75,
        "mean_activation": pytest.approx((0.04 + 1.5) / 4, abs=1e-4),
    }
    assert s["rules"]["a"] == {"strongest_share": 0.25, "mean_strength": pytest.approx(1.1 / 4)}
    assert s["rules"]["b"] == {"strongest_share": 0.75, "mean_strength": pytest.approx(2.9 / 4)}
    assert list(s["rules"]) == ["b", "a"]  # by mean strength


def test_activation_at_the_floor_is_active() -> None:
    # the control loop activates from min_activation on (>=), and so does the summary
    s = _stats(_debug(0.0, {}, {"edge": 0.05}), _debug(2.0, {}, {}), floor=0.05).summary()
    assert s["behaviours"]["edge"]["active_share"] == 1.0


def test_a_rule_that_never_fires_is_listed_with_zeros_last() -> None:
    s = _stats(
        _debug(0.0, {"never": 0.0, "z-fires": 1.0}, {"heading": 1.0}),
        _debug(1.0, {"never": 0.0, "z-fires": 1.0}, {"heading": 1.0}),
        _debug(2.0, {"never": 0.0, "z-fires": 1.0}, {"heading": 1.0}),
    ).summary()
    assert s["rules"]["never"] == {"strongest_share": 0.0, "mean_strength": 0.0}
    assert s["rules"]["z-fires"] == {"strongest_share": 1.0, "mean_strength": 1.0}
    assert list(s["rules"]) == ["z-fires", "never"]


def test_a_behaviour_absent_from_some_cycles_is_inactive_there() -> None:
    # The plugin first shows up at t = 1 and is missing again at t = 3: 1 of 4 s active.
    s = _stats(
        _debug(0.0, {"r": 1.0}, {"heading": 1.0}),
        _debug(1.0, {"r": 1.0}, {"heading": 1.0, "plugin": 0.8}),
        _debug(2.0, {"r": 1.0}, {"heading": 1.0, "plugin": 0.02}),
        _debug(3.0, {"r": 1.0}, {"heading": 1.0}),
        _debug(4.0, {"r": 1.0}, {"heading": 1.0}),
    ).summary()
    assert list(s["behaviours"]) == ["heading", "plugin"]  # first appearance
    assert s["behaviours"]["plugin"] == {
        "active_share": 0.25,
        "mean_activation": pytest.approx(0.82 / 4),
    }


def test_equal_strongest_rules_share_the_time_and_no_firing_credits_none() -> None:
    s = _stats(
        _debug(0.0, {"x": 0.5, "y": 0.5, "z": 0.1}, {}),
        _debug(2.0, {"x": 0.0, "y": 0.0, "z": 0.0}, {}),  # nothing fires for 2 s
        _debug(4.0, {"x": 0.0, "y": 0.0, "z": 0.0}, {}),
    ).summary()
    assert s["rules"]["x"]["strongest_share"] == s["rules"]["y"]["strongest_share"] == 0.25
    assert s["rules"]["z"]["strongest_share"] == 0.0


def test_records_at_the_same_instant_weigh_nothing() -> None:
    s = _stats(
        _debug(0.0, {"r": 0.0}, {"edge": 0.0}),
        _debug(0.0, {"r": 1.0}, {"edge": 1.0}),  # replaces the first: no time between them
        _debug(1.0, {"r": 1.0}, {"edge": 1.0}),
    ).summary()
    assert s["arbiter"]["cycles"] == 3
    assert s["behaviours"]["edge"] == {"active_share": 1.0, "mean_activation": 1.0}
    assert s["rules"]["r"]["mean_strength"] == 1.0


def test_no_time_weighted_gives_none_not_a_division_by_zero() -> None:
    s = _stats(_debug(5.0, {"r": 1.0}, {"heading": 1.0})).summary()
    assert s["behaviours"]["heading"] == {"active_share": None, "mean_activation": None}
    assert s["rules"]["r"] == {"strongest_share": None, "mean_strength": None}
    assert "n/a" in "\n".join(format_behaviours(s))
    assert BehaviourStats().summary()["behaviours"] == {}
    assert format_behaviours(BehaviourStats().summary()) == []


def test_human_lines_list_every_behaviour_and_the_top_rules() -> None:
    records = [
        _debug(float(t), {f"rule{i}": i / 10 for i in range(8)}, {"heading": 1.0, "cruise": 0.0})
        for t in range(3)
    ]
    lines = format_behaviours(_stats(*records).summary(), top=3)
    text = "\n".join(lines)
    assert lines[0].startswith("behaviours") and "2.0 s, 3 arbiter cycles" in lines[0]
    assert "heading         100.0%  1.00" in text
    assert "cruise            0.0%  0.00" in text
    assert "(3 of 8)" in text
    heading = next(i for i, line in enumerate(lines) if line.startswith("rules fired most"))
    assert [line.split()[-1] for line in lines[heading + 1 :]] == ["rule7", "rule6", "rule5"]
