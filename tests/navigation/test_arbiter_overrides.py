"""Partial rules, override rules and extra rule groups; the coverage check names real gaps."""

from __future__ import annotations

import itertools
from typing import Any

import pytest
from pydantic import ValidationError

from rovapp.arbiter import Arbiter, ArbiterConfig, default_rules
from rovapp.demo import variants

OBSTACLE = {"source": "obstacle", "terms": ["clear", "near"], "start": 0.3, "full": 0.7}


def _inputs(**more: dict[str, Any]) -> dict[str, Any]:
    base = ArbiterConfig().inputs
    return {k: v.model_dump(mode="json") for k, v in base.items()} | more


def _table() -> list[dict[str, Any]]:
    return [r.model_dump(mode="json", by_alias=True) for r in default_rules()]


def test_an_input_a_rule_does_not_name_matches_any_value() -> None:
    cfg = ArbiterConfig.model_validate(
        {
            "rules": [
                {"if": {"yaw": "large"}, "then": {"cruise": 0.0}},
                {"if": {"yaw": "small"}, "then": {"cruise": 1.0}},
            ]
        }
    )
    assert cfg.missing_combinations() == []  # two partial rules cover all 8
    assert cfg.coverage_warning() is None
    arbiter = Arbiter(cfg)
    for depth, corner in itertools.product((0.0, 0.1, 0.3, None), (0.0, 0.5, 1.0, None)):
        errors = {"heading": 20.0, "depth": depth, "contour": corner}
        result = arbiter.evaluate(errors)
        assert result.rule_strengths == {"yaw=large": 1.0, "yaw=small": 0.0}
        assert result.activations == {"cruise": 0.0}


def test_the_coverage_check_warns_only_about_real_gaps_and_says_what_to_add() -> None:
    cfg = ArbiterConfig.model_validate(
        {
            "rules": [
                {"if": {"yaw": "large"}, "then": {"cruise": 0.0}},
                {"if": {"yaw": "small", "depth": "small"}, "then": {"cruise": 1.0}},
            ]
        }
    )
    gaps = cfg.missing_combinations()
    assert sorted(g["contour"] for g in gaps) == ["corner", "wall"]
    assert all(g["yaw"] == "small" and g["depth"] == "large" for g in gaps)
    advice = cfg.coverage_warning()
    assert advice is not None
    assert "no arbiter rule matches 2 of the 8 input combinations" in advice
    # one partial rule closes both: contour is free in the gap
    assert 'add [[arbiter.rules]] with if = { depth = "large", yaw = "small" }' in advice
    fixed = ArbiterConfig.model_validate(
        {
            "rules": [
                *cfg.model_dump(mode="json", by_alias=True)["rules"],
                {"if": {"depth": "large", "yaw": "small"}, "then": {"cruise": 0.0}},
            ]
        }
    )
    assert fixed.coverage_warning() is None


def test_scattered_gaps_are_listed_one_rule_each() -> None:
    rules = _table()
    del rules[7], rules[0]  # small/small/wall and large/large/corner: no common free input
    advice = ArbiterConfig.model_validate({"rules": rules}).coverage_warning()
    assert advice is not None and "2 of the 8" in advice
    assert 'if = { contour = "wall", depth = "small", yaw = "small" }' in advice
    assert 'if = { contour = "corner", depth = "large", yaw = "large" }' in advice


def test_a_new_input_no_rule_names_leaves_the_table_complete() -> None:
    cfg = ArbiterConfig.model_validate({"inputs": _inputs(battery=OBSTACLE), "rules": _table()})
    assert cfg.missing_combinations() == []  # each table rule holds for either battery term


def _override_config(**extra: Any) -> ArbiterConfig:
    return ArbiterConfig.model_validate(
        {
            "inputs": _inputs(obstacle=OBSTACLE),
            "rules": _table(),
            "extra_rules": {
                "obstacle": [
                    {
                        "if": {"obstacle": "near"},
                        "then": {"depth": 0.0, "cruise": 0.0},
                        "priority": 1,
                    }
                ]
            },
            **extra,
        }
    )


def _full_table() -> ArbiterConfig:
    # the 2⁴ table the obstacle variant used to build: every rule twice
    rules = []
    for rule in default_rules():
        clear = {**rule.then, "obstacle": 1.0}
        near = {**rule.then, "obstacle": 1.0, "depth": 0.0, "cruise": 0.0}
        rules.append({"if": {**rule.if_, "obstacle": "clear"}, "then": clear})
        rules.append({"if": {**rule.if_, "obstacle": "near"}, "then": near})
    return ArbiterConfig.model_validate({"inputs": _inputs(obstacle=OBSTACLE), "rules": rules})


def test_one_override_rule_equals_the_doubled_table() -> None:
    new = Arbiter(_override_config())
    old = Arbiter(_full_table())
    grid = itertools.product(
        (0.0, 4.0, 5.0, 9.0, None), (0.0, 0.12, 0.4), (0.1, 0.5, 0.9), (0.0, 0.4, 0.65, 1.0, None)
    )
    for yaw, depth, corner, obstacle in grid:
        errors = {"heading": yaw, "depth": depth, "contour": corner, "obstacle": obstacle}
        got, want = new.evaluate(errors), old.evaluate(errors)
        for name in ("heading", "depth", "edge", "cruise", "obstacle"):
            assert new.activation(got, name) == pytest.approx(
                old.activation(want, name), abs=1e-12
            ), (errors, name)
    assert "obstacle" not in new.ruled_behaviours  # unruled: it keeps watching


def test_the_override_blends_by_its_strength() -> None:
    arbiter = Arbiter(_override_config())
    base = Arbiter(ArbiterConfig())
    for near in (0.0, 0.25, 0.5, 1.0):  # membership of "near": (x - 0.3) / 0.4
        errors = {"heading": 4.0, "depth": 0.0, "contour": 0.1, "obstacle": 0.3 + 0.4 * near}
        result = arbiter.evaluate(errors)
        below = base.evaluate(errors).activations
        assert result.rule_strengths["obstacle=near [priority 1]"] == pytest.approx(near)
        assert result.activations["cruise"] == pytest.approx((1 - near) * below["cruise"])
        assert result.activations["edge"] == pytest.approx(below["edge"])  # not named: as is


def test_the_highest_priority_wins_and_levels_stack() -> None:
    cfg = ArbiterConfig.model_validate(
        {
            "inputs": _inputs(obstacle=OBSTACLE, battery=OBSTACLE | {"source": "battery"}),
            "rules": _table(),
            "extra_rules": {
                "a": [{"if": {"obstacle": "near"}, "then": {"cruise": 0.2}, "priority": 1}],
                "b": [{"if": {"battery": "near"}, "then": {"cruise": 0.9}, "priority": 2}],
            },
        }
    )
    arbiter = Arbiter(cfg)
    calm = {"heading": 0.0, "depth": 0.0, "contour": 0.0}
    both = arbiter.evaluate(calm | {"obstacle": 1.0, "battery": 1.0})
    assert both.activations["cruise"] == pytest.approx(0.9)
    only_low = arbiter.evaluate(calm | {"obstacle": 1.0, "battery": 0.0})
    assert only_low.activations["cruise"] == pytest.approx(0.2)
    half = arbiter.evaluate(calm | {"obstacle": 1.0, "battery": 0.5})  # battery near = 0.5
    assert half.activations["cruise"] == pytest.approx(0.5 * 0.9 + 0.5 * 0.2)


def test_several_overrides_of_a_level_mix_by_strength_and_take_the_strongest() -> None:
    cfg = ArbiterConfig.model_validate(
        {
            "inputs": _inputs(obstacle=OBSTACLE),
            "rules": _table(),
            "extra_rules": {
                "x": [
                    {"if": {"obstacle": "near"}, "then": {"cruise": 0.0}, "priority": 1},
                    {"if": {"yaw": "large"}, "then": {"cruise": 0.5}, "priority": 1},
                ]
            },
        }
    )
    # yaw large 0.5 (5°), obstacle near 1: w = max(1, 0.5) = 1, a_o = (1·0 + 0.5·0.5) / 1.5
    result = Arbiter(cfg).evaluate({"heading": 5.0, "depth": 0.0, "contour": 0.0, "obstacle": 1})
    assert result.activations["cruise"] == pytest.approx(0.25 / 1.5)


def test_a_behaviour_only_an_override_names_is_off_until_it_fires() -> None:
    cfg = _override_config(
        extra_rules={
            "surface": [{"if": {"obstacle": "near"}, "then": {"surface": 1.0}, "priority": 1}]
        }
    )
    arbiter = Arbiter(cfg)
    calm = {"heading": 0.0, "depth": 0.0, "contour": 0.0}
    assert arbiter.evaluate(calm | {"obstacle": 0.0}).activations["surface"] == 0.0
    assert arbiter.evaluate(calm | {"obstacle": 1.0}).activations["surface"] == 1.0


def test_extra_rule_groups_are_checked_and_named() -> None:
    with pytest.raises(ValidationError, match=r"extra_rules\.mine\[0\]: unknown input 'battery'"):
        ArbiterConfig.model_validate(
            {"extra_rules": {"mine": [{"if": {"battery": "low"}, "then": {"cruise": 0.0}}]}}
        )
    with pytest.raises(ValidationError, match=r"add it as \[arbiter\.inputs\.battery\]"):
        ArbiterConfig.model_validate(
            {"extra_rules": {"mine": [{"if": {"battery": "low"}, "then": {"cruise": 0.0}}]}}
        )
    with pytest.raises(ValidationError, match=r"extra_rules\.mine\[0\]: duplicate antecedent"):
        ArbiterConfig.model_validate(
            {
                "extra_rules": {
                    "mine": [
                        {"if": {"yaw": "small", "depth": "small", "contour": "wall"}, "then": {}}
                    ]
                }
            }
        )
    # the same antecedent at another priority is an override, not a duplicate
    ok = ArbiterConfig.model_validate(
        {
            "extra_rules": {
                "mine": [
                    {
                        "if": {"yaw": "small", "depth": "small", "contour": "wall"},
                        "then": {"cruise": 0.5},
                        "priority": 1,
                    }
                ]
            }
        }
    )
    assert len(ok.all_rules) == 9


@pytest.mark.parametrize(
    ("rule", "message"),
    [
        ({"if": {"yaw": "large"}, "then": {}, "priority": 1}, "must name a behaviour"),
        ({"if": {"yaw": "large"}, "then": {"cruise": 0}, "priority": 10}, "less than or equal"),
        ({"if": {"yaw": "large"}, "then": {"cruise": 0}, "priority": -1}, "greater than"),
    ],
)
def test_bad_override_rules_are_refused(rule: dict[str, Any], message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        ArbiterConfig.model_validate({"extra_rules": {"x": [rule]}})


def test_the_obstacle_variant_uses_one_override_rule_and_keeps_the_table() -> None:
    data: dict[str, Any] = {}
    overrides = variants.obstacle_overrides(data)
    assert "arbiter.rules" not in overrides
    merged = variants.apply(data, overrides)
    cfg = ArbiterConfig.model_validate(merged["arbiter"])
    assert cfg.rules == ArbiterConfig().rules
    (override,) = cfg.extra_rules["obstacle"]
    assert override.priority == 1 and override.if_ == {"obstacle": "near"}
    assert cfg.missing_combinations() == []
