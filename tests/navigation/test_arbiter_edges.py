"""Arbiter edges the main tests leave out: every config switch, every boundary, both signs.

Found by mutation testing (docs/testing.md, room ``arbiter``): each test pins a behaviour an
operator sees in the fused command or the debug record (rule strengths, activations).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from rovapp.arbiter import Arbiter, ArbiterConfig, ArbiterInput
from rovapp.messages import BehaviourCommand, Dof

CONFIG = Path(__file__).resolve().parents[2] / "config.toml"


def cmd(stamp: float, name: str, **dofs: float) -> BehaviourCommand:
    return BehaviourCommand(stamp, name, {Dof(k): v for k, v in dofs.items()})


def one_input(rules: list[dict], **extra: object) -> ArbiterConfig:
    """A rule base over the yaw error alone: "large" from 10° (0) to 20° (1)."""
    return ArbiterConfig.model_validate(
        {"inputs": {"yaw": {"source": "heading", "start": 10, "full": 20}}, "rules": rules} | extra
    )


def test_config_toml_arbiter_section_is_the_code_default() -> None:
    """config.toml documents the defaults: the memberships an operator reads there are used."""
    section = tomllib.loads(CONFIG.read_text(encoding="utf-8"))["arbiter"]
    assert ArbiterConfig.model_validate(section) == ArbiterConfig()
    inputs = ArbiterConfig().inputs
    assert inputs["depth"].memberships(0.25)["large"] == 1.0
    assert inputs["depth"].memberships(-0.15)["large"] == pytest.approx(0.5)
    assert inputs["contour"].memberships(0.7)["corner"] == 1.0
    assert inputs["contour"].memberships(0.5)["corner"] == pytest.approx(0.5)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_signed_input_is_not_taken_by_magnitude(sign: float) -> None:
    """``absolute = false``: -x is below the ramp (low term), +x on it."""
    spec = ArbiterInput(source="heading", start=0.0, full=1.0, absolute=False)
    assert spec.memberships(sign * 0.5) == (
        {"small": 0.5, "large": 0.5} if sign > 0 else {"small": 1.0, "large": 0.0}
    )
    magnitude = ArbiterInput(source="heading", start=0.0, full=1.0)
    assert magnitude.memberships(sign * 0.5) == {"small": 0.5, "large": 0.5}


def test_missing_combinations_name_the_uncovered_antecedents() -> None:
    inputs = {
        "yaw": {"source": "heading", "start": 3, "full": 7},
        "depth": {"source": "depth", "start": 0.05, "full": 0.25},
    }
    rules = [
        {"if": {"yaw": "small", "depth": "small"}, "then": {}},
        {"if": {"yaw": "large", "depth": "small"}, "then": {}},
    ]
    cfg = ArbiterConfig.model_validate({"inputs": inputs, "rules": rules})
    assert cfg.missing_combinations() == [
        {"depth": "large", "yaw": "small"},
        {"depth": "large", "yaw": "large"},
    ]
    # A partial rule matches every combination with its terms: it closes one of the gaps.
    partial = [*rules, {"if": {"yaw": "large"}, "then": {}}]
    cfg = ArbiterConfig.model_validate({"inputs": inputs, "rules": partial})
    assert cfg.missing_combinations() == [{"depth": "large", "yaw": "small"}]


def test_a_rule_that_does_not_name_a_behaviour_gives_it_zero() -> None:
    arbiter = Arbiter(
        one_input(
            [
                {"if": {"yaw": "small"}, "then": {"cruise": 1.0}},
                {"if": {"yaw": "large"}, "then": {"edge": 1.0}},
            ]
        )
    )
    result = arbiter.evaluate({"heading": 15.0})
    assert result.activations == {"cruise": pytest.approx(0.5), "edge": pytest.approx(0.5)}
    # Fully large: cruise gets nothing from the only rule firing.
    assert arbiter.evaluate({"heading": 25.0}).activations == {"cruise": 0.0, "edge": 1.0}


def test_the_min_t_norm_takes_the_weakest_antecedent() -> None:
    rules = [
        {"name": "both", "if": {"yaw": "large", "depth": "large"}, "then": {"cruise": 1.0}},
        {"name": "yaw", "if": {"yaw": "small"}, "then": {"cruise": 0.0}},
    ]
    inputs = {
        "yaw": {"source": "heading", "start": 0, "full": 10},
        "depth": {"source": "depth", "start": 0, "full": 1},
    }
    errors = {"heading": 8.0, "depth": 0.5}  # yaw large 0.8, depth large 0.5
    by_min = Arbiter(
        ArbiterConfig.model_validate({"inputs": inputs, "rules": rules, "t_norm": "min"})
    )
    by_prod = Arbiter(ArbiterConfig.model_validate({"inputs": inputs, "rules": rules}))
    assert by_min.evaluate(errors).rule_strengths == {"both": 0.5, "yaw": pytest.approx(0.2)}
    assert by_prod.evaluate(errors).rule_strengths == {
        "both": pytest.approx(0.4),
        "yaw": pytest.approx(0.2),
    }


@pytest.mark.parametrize("t_norm", ["product", "min"])
def test_a_rule_without_condition_always_fires_fully(t_norm: str) -> None:
    arbiter = Arbiter(
        one_input(
            [
                {"name": "always", "if": {}, "then": {"cruise": 1.0}},
                {"name": "turning", "if": {"yaw": "large"}, "then": {"cruise": 0.0}},
            ],
            t_norm=t_norm,
        )
    )
    result = arbiter.evaluate({"heading": 25.0})
    assert result.rule_strengths == {"always": 1.0, "turning": 1.0}
    assert result.activations == {"cruise": 0.5}


def test_a_partial_rule_base_is_normalised_by_the_firing_strength() -> None:
    arbiter = Arbiter(one_input([{"if": {"yaw": "large"}, "then": {"cruise": 0.8}}]))
    half = arbiter.evaluate({"heading": 15.0})
    assert half.rule_strengths == {"yaw=large": 0.5}
    assert half.activations == {"cruise": pytest.approx(0.8)}  # 0.5·0.8 / 0.5


def test_no_rule_firing_switches_the_ruled_behaviours_off() -> None:
    arbiter = Arbiter(one_input([{"if": {"yaw": "large"}, "then": {"cruise": 1.0}}]))
    result = arbiter.evaluate({"heading": 2.0})
    assert result.rule_strengths == {"yaw=large": 0.0}
    assert result.activations == {"cruise": 0.0}
    assert arbiter.activation(result, "cruise") == 0.0  # ruled: not unruled_activation
    assert arbiter.activation(result, "edge") == 1.0  # unruled


def test_the_result_records_the_inputs_it_used() -> None:
    result = Arbiter().evaluate({"heading": 4.0, "depth": None, "contour": 0.2, "edge": 9.0})
    assert result.inputs == {"yaw": 4.0, "depth": None, "contour": 0.2}


def test_activation_reads_the_behaviours_own_value() -> None:
    arbiter = Arbiter()
    result = arbiter.evaluate({"heading": 20.0, "depth": 0.0, "contour": 0.0})
    assert arbiter.activation(result, "cruise") == 0.0
    assert arbiter.activation(result, "edge") == pytest.approx(0.4)


def test_a_command_exactly_max_age_old_is_fused_just_older_is_not() -> None:
    arbiter = Arbiter(ArbiterConfig(stick_deadband={}, max_command_age_s=2.5))
    assert arbiter.fuse(10.0, [cmd(7.5, "h", yaw=0.5)], {}).yaw == 0.5
    assert arbiter.fuse(10.0, [cmd(7.49, "h", yaw=0.5)], {}).yaw == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_surge_dead_band_lifts_the_sway_compensation(sign: float) -> None:
    """A configured surge dead band maps surge too, and that mapped surge is what spares sway."""
    arbiter = Arbiter(ArbiterConfig(stick_deadband={Dof.SURGE: 0.1, Dof.SWAY: 0.075}))
    fused = arbiter.fuse(0.0, [cmd(0.0, "c", surge=sign * 0.01), cmd(0.0, "e", sway=0.02)], {})
    assert fused.surge == pytest.approx(sign * (0.1 + 0.9 * 0.01))
    assert fused.sway == pytest.approx(0.02)  # surge 0.109 > 0.075: no compensation


@pytest.mark.parametrize("dof", list(Dof))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_without_a_dead_band_tiny_commands_pass_unchanged(dof: Dof, sign: float) -> None:
    arbiter = Arbiter(ArbiterConfig(stick_deadband={}))
    fused = arbiter.fuse(0.0, [cmd(0.0, "a", **{dof.value: sign * 0.0005})], {})
    assert getattr(fused, dof.value) == sign * 0.0005


@pytest.mark.parametrize("dof", [Dof.SWAY, Dof.HEAVE, Dof.YAW])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_zero_threshold_of_the_dead_band_mapping(dof: Dof, sign: float) -> None:
    """1e-3 is already a command (mapped past the dead band); just below it is zero thrust."""
    arbiter = Arbiter()
    db = ArbiterConfig().stick_deadband[dof]
    at = arbiter.fuse(0.0, [cmd(0.0, "a", **{dof.value: sign * 1e-3})], {})
    assert getattr(at, dof.value) == pytest.approx(sign * (db + (1 - db) * 1e-3))
    below = arbiter.fuse(0.0, [cmd(0.0, "a", **{dof.value: sign * 0.999e-3})], {})
    assert getattr(below, dof.value) == 0.0


def _abc(rules: list[dict]) -> ArbiterConfig:
    spec = {"source": "x", "start": 0.0, "full": 1.0}
    return ArbiterConfig.model_validate(
        {"inputs": {"a": spec, "b": spec, "c": spec}, "rules": rules}
    )


def test_the_coverage_advice_names_one_rule_per_gap_cube() -> None:
    """Gaps 001, 011 (a small and c large, any b) and 100: two suggested rules, in order."""
    covered = ("000", "010", "101", "110", "111")
    terms = {"0": "small", "1": "large"}
    rules = [
        {"if": dict(zip("abc", (terms[t] for t in p), strict=True)), "then": {}} for p in covered
    ]
    cfg = _abc(rules)
    assert len(cfg.missing_combinations()) == 3
    assert cfg.coverage_warning() == (
        "no arbiter rule matches 3 of the 8 input combinations, so every ruled behaviour would "
        'be off there; add [[arbiter.rules]] with if = { a = "small", c = "large" }; '
        'if = { a = "large", b = "small", c = "small" } (and the activations you want in then)'
    )
    assert ArbiterConfig().coverage_warning() is None


def _overrides(t_norm: str) -> Arbiter:
    return Arbiter(
        ArbiterConfig.model_validate(
            {
                "inputs": {
                    "yaw": {"source": "heading", "start": 0, "full": 10},
                    "depth": {"source": "depth", "start": 0, "full": 1},
                },
                "rules": [
                    {"name": "table", "if": {}, "then": {"cruise": 0.2}},
                    {
                        "name": "both",
                        "if": {"yaw": "large", "depth": "large"},
                        "then": {"cruise": 1.0},
                        "priority": 1,
                    },
                    {"name": "always", "if": {}, "then": {"edge": 0.3}, "priority": 2},
                ],
                "t_norm": t_norm,
            }
        )
    )


@pytest.mark.parametrize(
    ("t_norm", "strength"), [("product", 0.4), ("min", 0.5)], ids=["product", "min"]
)
def test_an_override_fires_by_the_configured_t_norm(t_norm: str, strength: float) -> None:
    """yaw large 0.8, depth large 0.5: the override's strength, and its blend over the table."""
    result = _overrides(t_norm).evaluate({"heading": 8.0, "depth": 0.5})
    assert result.rule_strengths == {
        "table": 1.0,
        "both": pytest.approx(strength),
        "always": 1.0,  # no condition: fires fully under either t-norm
    }
    assert result.activations["cruise"] == pytest.approx(strength + (1 - strength) * 0.2)
    assert result.activations["edge"] == pytest.approx(0.3)


def test_overrides_of_one_level_average_by_strength() -> None:
    arbiter = Arbiter(
        ArbiterConfig.model_validate(
            {
                "inputs": {"yaw": {"source": "heading", "start": 0, "full": 10}},
                "rules": [
                    {"if": {}, "then": {"cruise": 0.2}},
                    {"name": "go", "if": {}, "then": {"cruise": 1.0}, "priority": 1},
                    {
                        "name": "stop",
                        "if": {"yaw": "large"},
                        "then": {"cruise": 0.0},
                        "priority": 1,
                    },
                ],
            }
        )
    )
    assert arbiter.evaluate({"heading": 10.0}).activations["cruise"] == pytest.approx(0.5)
    assert arbiter.evaluate({"heading": 0.0}).activations["cruise"] == pytest.approx(1.0)
