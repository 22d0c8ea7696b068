"""Controller edges the main tests leave out, found by mutation testing (room ``fuzzy``).

The PID's exact arithmetic (gains, derivative filter, reset), its clamping at both signs and
exactly at the limit, the fuzzy PD's first incremental step and rule-output record, and that
``build_controller`` keeps the configuration it is given.
"""

from __future__ import annotations

import pytest

from rovapp.fuzzy.controllers import (
    PID,
    IT2FuzzyPD,
    IT2FuzzyPDConfig,
    PIDConfig,
    T1FuzzyPD,
    T1FuzzyPDConfig,
    build_controller,
)

DT = 0.05


def test_pid_follows_its_equation_step_by_step() -> None:
    """u = kp·e + ki·Σe·dt + kd·d, d filtered by α = dt/(τ + dt); no derivative on step one."""
    cfg = PIDConfig(kp=0.5, ki=0.2, kd=0.1, derivative_tau_s=0.1)
    pid = PID(cfg)
    alpha = DT / (0.1 + DT)  # 1/3
    errors = (0.2, 0.5, 0.4)
    integral = d = 0.0
    prev = None
    expected = []
    for e in errors:
        raw = 0.0 if prev is None else (e - prev) / DT
        d += alpha * (raw - d)
        integral += 0.2 * e * DT
        expected.append(0.5 * e + integral + 0.1 * d)
        prev = e
    assert expected == pytest.approx([0.102, 0.457, 0.2 + 0.011 + 0.1 * (2 - 4 / 3)])
    assert [pid.update(e, DT) for e in errors] == pytest.approx(expected)
    assert pid.integral == pytest.approx(0.011)
    # reset forgets the integral, the previous error and the filtered derivative
    pid.reset()
    assert pid.integral == 0.0
    assert [pid.update(e, DT) for e in errors] == pytest.approx(expected)


def test_pid_defaults_are_a_unit_proportional_gain() -> None:
    assert PID().update(0.3, DT) == pytest.approx(0.3)
    assert PID(PIDConfig(kp=2.0)).update(0.3, DT) == pytest.approx(0.6)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_pid_integral_stops_where_the_output_would_leave_the_limit(sign: float) -> None:
    """e = 0.9, kp = ki = 1: the integral grows to 0.09 (u 0.99), one more step would pass 1."""
    pid = PID(PIDConfig(kp=1.0, ki=1.0, derivative_tau_s=0.0))
    outputs = [pid.update(sign * 0.9, DT) for _ in range(5)]
    assert outputs == pytest.approx(
        [sign * 0.945, sign * 0.99, sign * 0.99, sign * 0.99, sign * 0.99]
    )
    assert pid.integral == pytest.approx(sign * 0.09)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_pid_integrates_exactly_at_the_limit(sign: float) -> None:
    """u = kp·e + integral lands on ±1 exactly: still inside, so the step integrates."""
    pid = PID(PIDConfig(kp=1.0, ki=10.0, derivative_tau_s=0.0))
    assert pid.update(sign * 0.5, 0.1) == sign * 1.0
    assert pid.integral == sign * 0.5


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_pid_saturated_by_a_small_error_does_not_wind_up(sign: float) -> None:
    """|e| < 1 but kp·e past the limit: the integral stays 0, and unwinds at once on a flip."""
    pid = PID(PIDConfig(kp=3.0, ki=1.0, derivative_tau_s=0.0))
    for _ in range(20):
        assert pid.update(sign * 0.5, DT) == sign * 1.0
    assert pid.integral == 0.0
    assert pid.update(-sign * 0.1, DT) == pytest.approx(-sign * (0.3 + 0.005))


@pytest.mark.parametrize("cls", [IT2FuzzyPD, T1FuzzyPD])
def test_a_fresh_incremental_fuzzy_pd_starts_from_zero(cls: type) -> None:
    controller = cls()
    u = controller.update(0.4, DT)
    rule_out = controller.last_rule_output
    assert 0.0 < rule_out < 1.0
    assert u == pytest.approx(controller.config.gu * rule_out)  # u(0) = 0 + G_U·U
    assert controller.update(0.4, DT) == pytest.approx(u + controller.config.gu * rule_out)


@pytest.mark.parametrize("cls", [IT2FuzzyPD, T1FuzzyPD])
def test_the_rule_output_is_recorded_and_reset(cls: type) -> None:
    controller = cls()
    assert controller.last_rule_output == 0.0
    controller.update(-0.6, DT)
    recorded = controller.last_rule_output
    assert recorded < 0.0
    assert controller.output == pytest.approx(controller.config.gu * recorded)
    controller.reset()
    assert controller.last_rule_output == 0.0 and controller.output == 0.0


def test_build_controller_keeps_the_configuration() -> None:
    pid = build_controller(PIDConfig(kp=2.0))
    assert isinstance(pid, PID) and pid.update(0.1, DT) == pytest.approx(0.2)
    for config, cls in (
        (IT2FuzzyPDConfig(gu=0.2, output_mode="positional"), IT2FuzzyPD),
        (T1FuzzyPDConfig(gu=0.2, output_mode="positional"), T1FuzzyPD),
    ):
        built = build_controller(config)
        direct = cls(config)
        assert isinstance(built, cls)
        assert built.update(0.5, DT) == direct.update(0.5, DT)
        assert built.update(0.5, DT) != cls().update(0.5, DT)  # not the default gains
