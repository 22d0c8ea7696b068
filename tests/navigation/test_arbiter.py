"""Arbiter: soft memberships, the 2³ rule table as data, activations, fusion."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from rovapp.arbiter import Arbiter, ArbiterConfig, ArbiterInput
from rovapp.messages import BehaviourCommand, Dof


def errors(yaw: float | None, depth: float | None, corner: float | None) -> dict:
    return {"heading": yaw, "depth": depth, "contour": corner}


def test_yaw_large_is_one_half_at_five_degrees() -> None:
    spec = ArbiterConfig().inputs["yaw"]
    assert spec.memberships(5.0) == {"small": 0.5, "large": 0.5}
    assert spec.memberships(-5.0)["large"] == 0.5  # errors count by magnitude
    assert spec.memberships(1.0)["large"] == 0.0
    assert spec.memberships(12.0)["large"] == 1.0
    assert spec.memberships(None) == {"small": 0.5, "large": 0.5}  # unknown


def test_default_rule_base_is_complete_and_sums_to_one() -> None:
    cfg = ArbiterConfig()
    assert len(cfg.rules) == 8
    assert cfg.missing_combinations() == []
    result = Arbiter(cfg).evaluate(errors(4.0, 0.1, 0.45))
    assert sum(result.rule_strengths.values()) == pytest.approx(1.0)


def test_follow_the_wall_when_all_is_small() -> None:
    result = Arbiter().evaluate(errors(0.5, 0.01, 0.05))
    assert result.activations == {"cruise": 1.0, "depth": 1.0, "edge": 1.0, "heading": 1.0}
    assert result.rule_strengths["contour=wall & depth=small & yaw=small"] == 1.0


def test_large_yaw_error_means_heading_and_depth_first() -> None:
    # The paper's rule: yaw large AND depth small -> depth and heading behaviour.
    result = Arbiter().evaluate(errors(20.0, 0.0, 0.0))
    assert result.activations["heading"] == 1.0
    assert result.activations["depth"] == 1.0
    assert result.activations["cruise"] == 0.0
    assert result.activations["edge"] == pytest.approx(0.4)


def test_activations_blend_between_rules() -> None:
    # Yaw error 5°: half "large"; cruise is then half on.
    result = Arbiter().evaluate(errors(5.0, 0.0, 0.0))
    assert result.activations["cruise"] == pytest.approx(0.5)
    assert result.activations["edge"] == pytest.approx(0.7)


def test_rules_are_data_loaded_from_config() -> None:
    cfg = ArbiterConfig.model_validate(
        {
            "inputs": {"yaw": {"source": "heading", "start": 10, "full": 20}},
            "rules": [
                {"if": {"yaw": "small"}, "then": {"cruise": 1.0}},
                {"name": "turning", "if": {"yaw": "large"}, "then": {"cruise": 0.0}},
            ],
        }
    )
    arbiter = Arbiter(cfg)
    result = arbiter.evaluate({"heading": 15.0})
    assert result.rule_strengths == {"yaw=small": 0.5, "turning": 0.5}
    assert result.activations == {"cruise": 0.5}
    assert arbiter.activation(result, "edge") == cfg.unruled_activation
    assert cfg.missing_combinations() == []


@pytest.mark.parametrize(
    ("rules", "message"),
    [
        ([{"if": {"speed": "large"}, "then": {"cruise": 1}}], "unknown input"),
        ([{"if": {"yaw": "huge"}, "then": {"cruise": 1}}], "terms"),
        ([{"if": {"yaw": "large"}, "then": {"cruise": 2}}], "activation"),
        (
            [
                {"if": {"yaw": "large"}, "then": {"cruise": 1}},
                {"if": {"yaw": "large"}, "then": {"cruise": 0}},
            ],
            "duplicate",
        ),
        ([{"if": {"yaw": "large"}, "then": {"cruise": 1}, "else": {}}], "Extra inputs"),
    ],
)
def test_bad_rule_tables_are_config_errors(rules: list, message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        ArbiterConfig.model_validate({"rules": rules})


def test_bad_membership_is_rejected() -> None:
    with pytest.raises(ValidationError, match="greater"):
        ArbiterInput(source="heading", start=5.0, full=5.0)


def test_partial_rule_base_reports_missing_combinations() -> None:
    cfg = ArbiterConfig.model_validate(
        {"rules": [{"if": {"yaw": "small", "depth": "small", "contour": "wall"}, "then": {}}]}
    )
    assert len(cfg.missing_combinations()) == 7


def cmd(stamp: float, name: str, **dofs: float) -> BehaviourCommand:
    return BehaviourCommand(stamp, name, {Dof(k): v for k, v in dofs.items()})


def test_fusion_is_activation_weighted_per_dof() -> None:
    arbiter = Arbiter(ArbiterConfig(stick_deadband={}))
    fused = arbiter.fuse(
        10.0,
        [cmd(10.0, "heading", yaw=0.5), cmd(10.0, "edge", sway=0.4), cmd(10.0, "x", sway=0.2)],
        {"heading": 1.0, "edge": 0.5, "x": 1.0},
    )
    assert fused.yaw == pytest.approx(0.5)
    assert fused.sway == pytest.approx(0.4)  # 0.5·0.4 + 1.0·0.2
    assert fused.surge == 0.0 and fused.heave == 0.0
    assert fused.stamp == 10.0


def test_fusion_never_uses_stale_commands_and_clips() -> None:
    arbiter = Arbiter(ArbiterConfig(stick_deadband={}, max_command_age_s=0.5))
    fused = arbiter.fuse(
        10.0,
        [cmd(9.0, "heading", yaw=0.5), cmd(10.0, "a", heave=0.8), cmd(10.0, "b", heave=0.8)],
        {},
    )
    assert fused.yaw == 0.0  # a second old: dropped
    assert fused.heave == 1.0  # clipped


@pytest.mark.parametrize("dof", list(Dof))
@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("deadband", [{}, None], ids=["no-deadband", "default-deadband"])
def test_fusion_clips_at_both_signs_on_every_dof(
    dof: Dof, sign: float, deadband: dict | None
) -> None:
    """Two behaviours at 0.8 each sum to 1.6: the published command is ±1, never beyond."""
    cfg = ArbiterConfig() if deadband is None else ArbiterConfig(stick_deadband=deadband)
    arbiter = Arbiter(cfg)
    commands = [cmd(0.0, "a", **{dof.value: sign * 0.8}), cmd(0.0, "b", **{dof.value: sign * 0.8})]
    fused = arbiter.fuse(0.0, commands, {})
    assert getattr(fused, dof.value) == sign * 1.0
    # Exactly at the limit stays there; just inside it is not rounded up to it.
    at_limit = arbiter.fuse(0.0, [cmd(0.0, "a", **{dof.value: sign * 1.0})], {})
    assert getattr(at_limit, dof.value) == sign * 1.0
    inside = arbiter.fuse(0.0, [cmd(0.0, "a", **{dof.value: sign * 0.5})], {})
    assert abs(getattr(inside, dof.value)) < 1.0


def test_dead_band_is_skipped_past_but_zero_stays_zero() -> None:
    arbiter = Arbiter()  # default: 0.075 on sway and heave, 0.05 on yaw, none on surge
    fused = arbiter.fuse(0.0, [cmd(0.0, "h", yaw=0.01, heave=-0.5), cmd(0.0, "c", surge=0.05)], {})
    assert fused.yaw == pytest.approx(0.05 + 0.95 * 0.01)
    assert fused.heave == pytest.approx(-(0.075 + 0.925 * 0.5))
    assert fused.surge == pytest.approx(0.05)
    assert arbiter.fuse(0.0, [cmd(0.0, "h", yaw=0.0)], {}).yaw == 0.0
    # While surging past the thrusters' dead band, lateral needs no compensation.
    moving = arbiter.fuse(0.0, [cmd(0.0, "c", surge=0.08), cmd(0.0, "e", sway=0.02)], {})
    assert moving.sway == pytest.approx(0.02)
