"""Controllers: step responses, saturation and anti-windup, the Wu–Mendel path, config."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from rovapp.fuzzy import km, wu_mendel
from rovapp.fuzzy.controllers import (
    PID,
    ControllerConfig,
    IT2FuzzyPD,
    IT2FuzzyPDConfig,
    PIDConfig,
    T1FuzzyPD,
    T1FuzzyPDConfig,
    build_controller,
)

DT = 0.05


def integrator_step(controller, steps: int = 600, gain: float = 1.0) -> list[float]:
    """Closed loop on y' = gain·u (a rate-commanded heading or depth), setpoint 1."""
    y, out = 0.0, []
    for _ in range(steps):
        u = controller.update(1.0 - y, DT)
        y += gain * u * DT
        out.append(y)
    return out


def mass_damper_step(controller, steps: int = 600) -> list[float]:
    """Closed loop on y'' = 2u − y' (thrust-driven position), setpoint 1."""
    y = v = 0.0
    out = []
    for _ in range(steps):
        u = controller.update(1.0 - y, DT)
        v += (2.0 * u - v) * DT
        y += v * DT
        out.append(y)
    return out


@pytest.mark.parametrize(
    "controller",
    [
        IT2FuzzyPD(IT2FuzzyPDConfig(ge=0.5, gde=20.0, gu=0.1)),
        T1FuzzyPD(T1FuzzyPDConfig(ge=0.5, gde=20.0, gu=0.1)),
    ],
    ids=["it2", "t1"],
)
def test_incremental_fuzzy_pd_settles_on_an_integrator(controller) -> None:
    ys = integrator_step(controller)
    assert abs(ys[-1] - 1.0) < 0.02
    assert max(ys) < 1.2  # bounded overshoot
    assert ys[40] > 0.2  # it actually moves within 2 s


@pytest.mark.parametrize("cls", [IT2FuzzyPD, T1FuzzyPD])
def test_positional_fuzzy_pd_damps_a_mass(cls) -> None:
    cfg_cls = IT2FuzzyPDConfig if cls is IT2FuzzyPD else T1FuzzyPDConfig
    controller = cls(cfg_cls(output_mode="positional", ge=1.0, gde=20.0, gu=1.0))
    ys = mass_damper_step(controller)
    assert max(ys) < 1.05
    assert abs(ys[-1] - 1.0) < 0.02


def test_incremental_form_is_pi_like_and_removes_offset_under_a_constant_disturbance() -> None:
    # A constant disturbance (e.g. net buoyancy) on a rate plant: a pure P would keep an offset.
    controller = IT2FuzzyPD(IT2FuzzyPDConfig(ge=0.5, gde=10.0, gu=0.1))
    y = 0.0
    for _ in range(1500):
        u = controller.update(1.0 - y, DT)
        y += (u - 0.2) * DT
    assert abs(y - 1.0) < 0.01
    assert controller.output == pytest.approx(0.2, abs=0.01)


@pytest.mark.parametrize("cls", [IT2FuzzyPD, T1FuzzyPD])
def test_output_saturates_and_does_not_wind_up(cls) -> None:
    controller = cls()
    for _ in range(500):
        u = controller.update(10.0, DT)
        assert -1.0 <= u <= 1.0
    assert u == 1.0
    # Anti-windup: the first step with a negative error already brings u below the limit.
    assert controller.update(-10.0, DT) < 1.0


def test_output_limit_is_configurable() -> None:
    controller = IT2FuzzyPD(IT2FuzzyPDConfig(output_limit=0.4))
    assert max(controller.update(5.0, DT) for _ in range(200)) == pytest.approx(0.4)


def test_rule_base_is_odd_and_zero_at_the_origin() -> None:
    controller = IT2FuzzyPD()
    assert controller._infer(0.0, 0.0) == pytest.approx(0.0, abs=1e-12)
    for e, de in [(0.3, -0.1), (0.8, 0.6), (-0.2, 0.9), (1.5, 2.0)]:
        assert controller._infer(-e, -de) == pytest.approx(-controller._infer(e, de))
    # Monotone in E along ΔE = 0.
    grid = [controller._infer(x, 0.0) for x in np.linspace(-1.2, 1.2, 49)]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(grid))


def test_it2_rule_output_is_the_wu_mendel_midpoint() -> None:
    controller = IT2FuzzyPD(IT2FuzzyPDConfig(fou=0.4))
    y = np.asarray(controller.config.rules, dtype=float).reshape(1, 9)
    differs_from_km = False
    for e, de in [(0.35, 0.1), (-0.6, 0.45), (0.9, -0.2), (0.15, 0.15)]:
        fl, fu = controller.firing(e, de)
        assert np.all(fl <= fu + 1e-15)
        y_l, y_r, bounds = wu_mendel(y, fl, fu)
        expected = 0.5 * (y_l[0] + y_r[0])
        assert controller._infer(e, de) == pytest.approx(expected)
        k_l, k_r = km(y, fl, fu)
        assert bounds.y_l_lower[0] - 1e-12 <= k_l[0] <= bounds.y_l_upper[0] + 1e-12
        assert bounds.y_r_lower[0] - 1e-12 <= k_r[0] <= bounds.y_r_upper[0] + 1e-12
        differs_from_km |= abs(expected - 0.5 * (k_l[0] + k_r[0])) > 1e-6
    assert differs_from_km  # the Wu–Mendel path is really taken, not KM


def test_it2_without_fou_equals_type1() -> None:
    it2 = IT2FuzzyPD(IT2FuzzyPDConfig(fou=0.0))
    t1 = T1FuzzyPD()
    rng = np.random.default_rng(3)
    for e, de in rng.uniform(-1.5, 1.5, size=(50, 2)):
        assert it2._infer(e, de) == pytest.approx(t1._infer(e, de), abs=1e-12)


def test_fou_changes_the_surface() -> None:
    it2 = IT2FuzzyPD(IT2FuzzyPDConfig(fou=0.4))
    t1 = T1FuzzyPD()
    assert abs(it2._infer(0.5, 0.3) - t1._infer(0.5, 0.3)) > 1e-3


def test_first_step_has_no_derivative_kick_and_reset_forgets() -> None:
    controller = IT2FuzzyPD(IT2FuzzyPDConfig(output_mode="positional", gde=50.0))
    first = controller.update(0.5, DT)
    assert first == pytest.approx(controller.config.gu * controller._infer(0.5, 0.0))
    controller.update(-0.5, DT)
    controller.reset()
    assert controller.output == 0.0
    assert controller.update(0.5, DT) == pytest.approx(first)


def test_gains_are_rate_independent() -> None:
    slow = IT2FuzzyPD(IT2FuzzyPDConfig(ge=0.5, gde=10.0, gu=0.1))
    fast = IT2FuzzyPD(IT2FuzzyPDConfig(ge=0.5, gde=10.0, gu=0.1))
    y_slow = y_fast = 0.0
    for _ in range(100):
        y_slow += slow.update(1.0 - y_slow, DT) * DT
        for _ in range(2):
            y_fast += fast.update(1.0 - y_fast, DT / 2) * DT / 2
    assert y_fast == pytest.approx(y_slow, abs=0.05)


@pytest.mark.parametrize("bad_dt", [0.0, -0.1, math.nan, math.inf])
def test_bad_dt_is_rejected(bad_dt: float) -> None:
    for controller in (IT2FuzzyPD(), T1FuzzyPD(), PID()):
        with pytest.raises(ValueError, match="dt"):
            controller.update(0.1, bad_dt)


def test_nan_error_is_rejected() -> None:
    with pytest.raises(ValueError, match="finite"):
        IT2FuzzyPD().update(math.nan, DT)


def test_pid_step_and_anti_windup() -> None:
    pid = PID(PIDConfig(kp=2.0, ki=0.5, kd=0.5))
    ys = mass_damper_step(pid)
    assert abs(ys[-1] - 1.0) < 0.02
    saturating = PID(PIDConfig(kp=1.0, ki=1.0))
    for _ in range(400):
        assert saturating.update(5.0, DT) == 1.0
    # Clamping kept the integral from growing while saturated (P alone saturates here).
    assert saturating.integral == 0.0
    assert saturating.update(-0.5, DT) < 1.0


def test_controller_config_is_selected_by_kind() -> None:
    adapter = TypeAdapter(ControllerConfig)
    assert isinstance(build_controller(adapter.validate_python({"kind": "pid", "kp": 2})), PID)
    assert isinstance(build_controller(adapter.validate_python({"kind": "t1_fpd"})), T1FuzzyPD)
    it2 = build_controller(adapter.validate_python({"kind": "it2_fpd", "reducer": "km"}))
    assert isinstance(it2, IT2FuzzyPD)
    with pytest.raises(ValidationError):
        adapter.validate_python({"kind": "it2_fpd", "gain": 1})
    with pytest.raises(ValidationError):
        adapter.validate_python({"kind": "it2_fpd", "rules": [[0, 0], [0, 0], [0, 0]]})
    with pytest.raises(ValidationError):
        adapter.validate_python({"kind": "lqr"})
