"""Feedback controllers of the behaviours: IT2 fuzzy PD (the paper's IT2-FPDC), T1 fuzzy PD, PID.

All three share one :class:`Controller` protocol — ``update(error, dt) -> u`` and ``reset()`` —
and are built from config by :func:`build_controller`, so a behaviour's controller is one
``kind = "it2_fpd" | "t1_fpd" | "pid"`` key.

The fuzzy PD controllers follow the paper's Eqs. 13–14::

    E(k)  = G_e · e(k)                     ΔE(k) = G_Δe · (e(k) − e(k−1))
    U(k)  = FIS(E, ΔE)                     u(k)  = sat(u(k−1) + G_U · U(k))

with three triangular (IT2) sets N, Z, P per input, a 3 × 3 rule table of singleton
consequents and, for the IT2 controller, the Wu–Mendel uncertainty-bound type reducer
(:func:`rovapp.fuzzy.reducers.wu_mendel`). Two remarks that matter for tuning:

* The incremental output makes the controller *PI-like* in u: with a near-linear rule table
  U ≈ E + ΔE, u(k) ≈ G_U·G_Δe·e(k) + G_U·G_e·Σe. G_U·G_Δe is the proportional gain and
  G_U·G_e the integral gain per step. The paper calls it "PD" after its inputs.
* Saturating u itself (not an internal integrator) is the anti-windup: the output never winds
  past the limit, so it leaves saturation on the first step whose increment points back.
* Because of that PI character, ``output_mode = "positional"`` (u(k) = G_U·U(k), a true PD) is
  offered for plants that need damping rather than integral action (a thrust-driven position
  is a double integrator); the paper's incremental form is the default.

Gains are defined per *nominal* step ``nominal_dt_s``; when the loop runs at another period the
difference is scaled to a rate and the increment to a step, so the closed loop does not change
with the control rate. At ``dt == nominal_dt_s`` the update is exactly Eqs. 13–14.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Protocol, runtime_checkable

import numpy as np
from pydantic import Field, field_validator

from rovapp.fuzzy._scalar import ScalarIT2PD
from rovapp.fuzzy.reducers import km, nie_tan, wu_mendel
from rovapp.fuzzy.sets import IT2Triangular
from rovapp.models import StrictModel

__all__ = [
    "PID",
    "Controller",
    "ControllerConfig",
    "IT2FuzzyPD",
    "IT2FuzzyPDConfig",
    "PIDConfig",
    "T1FuzzyPD",
    "T1FuzzyPDConfig",
    "build_controller",
]

#: Default rule table: rows E = N, Z, P; columns ΔE = N, Z, P. The classic diagonal PD table
#: (MacVicar-Whelan), U ≈ (E + ΔE)/2 clipped: symmetric, monotone, zero at the origin.
DEFAULT_RULES: tuple[tuple[float, float, float], ...] = (
    (-1.0, -0.5, 0.0),
    (-0.5, 0.0, 0.5),
    (0.0, 0.5, 1.0),
)


@runtime_checkable
class Controller(Protocol):
    """A discrete single-input controller: error in, actuator command out."""

    def update(self, error: float, dt: float) -> float:
        """Advance one step with the current error and the time since the last step (s)."""
        ...

    def reset(self) -> None:
        """Forget all internal state (previous error, output, integral)."""
        ...


class _FuzzyPDConfigBase(StrictModel):
    ge: float = Field(1.0, gt=0, le=1e4, description="G_e: error scaling to the E universe")
    gde: float = Field(5.0, gt=0, le=1e5, description="G_Δe: error-change scaling to ΔE")
    gu: float = Field(0.05, gt=0, le=10, description="G_U: increment scaling of u per step")
    output_limit: float = Field(1.0, gt=0, le=1, description="|u| saturation (command units)")
    nominal_dt_s: float = Field(0.05, gt=0, le=2, description="step the gains are defined for")
    rules: tuple[tuple[float, float, float], ...] = Field(
        DEFAULT_RULES, description="consequent U per rule: rows E=N,Z,P, columns ΔE=N,Z,P"
    )
    output_mode: Literal["incremental", "positional"] = Field(
        "incremental",
        description="incremental: u(k) = u(k-1) + G_U·U(k) (paper, PI-like); "
        "positional: u(k) = G_U·U(k) (a true PD, for plants without integral action)",
    )

    @field_validator("rules")
    @classmethod
    def _three_by_three(
        cls, v: tuple[tuple[float, float, float], ...]
    ) -> tuple[tuple[float, float, float], ...]:
        if len(v) != 3 or any(len(row) != 3 for row in v):
            raise ValueError("rules must be a 3 x 3 table")
        if any(not math.isfinite(x) or abs(x) > 1 for row in v for x in row):
            raise ValueError("rule consequents must be finite and within [-1, 1]")
        return v


class IT2FuzzyPDConfig(_FuzzyPDConfigBase):
    """Interval type-2 fuzzy PD controller (the paper's IT2-FPDC)."""

    kind: Literal["it2_fpd"] = "it2_fpd"
    fou: float = Field(0.3, ge=0, lt=0.5, description="relative FOU width of each triangle")
    reducer: Literal["wu_mendel", "km", "nie_tan"] = Field(
        "wu_mendel", description="type reducer (paper: Wu-Mendel)"
    )


class T1FuzzyPDConfig(_FuzzyPDConfigBase):
    """Type-1 fuzzy PD controller with the same sets (no FOU), for comparison."""

    kind: Literal["t1_fpd"] = "t1_fpd"


class PIDConfig(StrictModel):
    """Positional PID with clamping anti-windup, for comparison."""

    kind: Literal["pid"] = "pid"
    kp: float = Field(1.0, ge=0, le=1e4, description="proportional gain (command per unit error)")
    ki: float = Field(0.0, ge=0, le=1e4, description="integral gain (command per unit error·s)")
    kd: float = Field(0.0, ge=0, le=1e4, description="derivative gain (command per unit error/s)")
    derivative_tau_s: float = Field(
        0.1, ge=0, le=10, description="first-order filter of the derivative term (0: none)"
    )
    output_limit: float = Field(1.0, gt=0, le=1, description="|u| saturation (command units)")


ControllerConfig = Annotated[
    IT2FuzzyPDConfig | T1FuzzyPDConfig | PIDConfig, Field(discriminator="kind")
]


def _check_dt(dt: float) -> None:
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt}")


def _check_error(error: float) -> None:
    if not math.isfinite(error):
        raise ValueError(f"error must be finite, got {error}")


class _FuzzyPD:
    """Shared incremental structure of the two fuzzy PD controllers (Eqs. 13–14)."""

    def __init__(self, config: _FuzzyPDConfigBase) -> None:
        self.config = config
        self._consequents = np.asarray(config.rules, dtype=np.float64).reshape(1, 9)
        self._prev_error: float | None = None
        self._u = 0.0
        #: U(k) of the last step, for debugging and tests.
        self.last_rule_output = 0.0

    @property
    def output(self) -> float:
        """The current (saturated) output u(k)."""
        return self._u

    def reset(self) -> None:
        """Forget e(k−1) and u(k−1)."""
        self._prev_error = None
        self._u = 0.0
        self.last_rule_output = 0.0

    def _infer(self, e_scaled: float, de_scaled: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def update(self, error: float, dt: float) -> float:
        """One step: u(k) = sat(u(k−1) + G_U·U(G_e·e, G_Δe·Δe)).

        The first step after a reset uses Δe = 0 (no derivative kick from an unknown e(k−1)).

        Raises:
            ValueError: ``dt`` is not positive or ``error`` is not finite.
        """
        _check_dt(dt)
        _check_error(error)
        cfg = self.config
        prev = error if self._prev_error is None else self._prev_error
        ratio = cfg.nominal_dt_s / dt
        e_scaled = cfg.ge * error
        de_scaled = cfg.gde * (error - prev) * ratio
        rule_out = self._infer(e_scaled, de_scaled)
        self.last_rule_output = rule_out
        limit = cfg.output_limit
        if cfg.output_mode == "positional":
            target = cfg.gu * rule_out
        else:
            target = self._u + cfg.gu * rule_out / ratio
        self._u = min(limit, max(-limit, target))
        self._prev_error = error
        return self._u


def _partition(fou: float) -> IT2Triangular:
    # N, Z, P on the normalised universe [-1, 1]; the outer sets are shoulders, so inputs
    # beyond ±1 saturate in N or P instead of firing nothing.
    return IT2Triangular.from_fou(
        [-math.inf, -1.0, 0.0], [-1.0, 0.0, 1.0], [0.0, 1.0, math.inf], fou=fou
    )


class IT2FuzzyPD(_FuzzyPD):
    """Interval type-2 fuzzy PD controller with a Wu–Mendel type reducer.

    Three triangular IT2 sets per input (upper triangles N, Z, P with feet at the neighbouring
    apexes; lower triangles narrowed by ``fou``), nine product-t-norm rules with singleton
    consequents, type reduction by Wu–Mendel bounds (or KM / Nie–Tan for comparison) and the
    incremental, saturated output of Eq. 14.

    Args:
        config: gains, FOU, rule table and reducer.
    """

    def __init__(self, config: IT2FuzzyPDConfig | None = None) -> None:
        cfg = config if config is not None else IT2FuzzyPDConfig()
        super().__init__(cfg)
        self._sets = _partition(cfg.fou)
        self._reducer = {"wu_mendel": _wu_mendel_crisp, "km": km, "nie_tan": nie_tan}[cfg.reducer]
        # The paper's reducer runs three times per control cycle: a float implementation of the
        # same arithmetic (bit-identical, ~10x faster than numpy on nine numbers) serves it.
        self._scalar = (
            ScalarIT2PD(self._sets, self._consequents, self._infer_vectorised)
            if cfg.reducer == "wu_mendel"
            else None
        )

    def firing(self, e_scaled: float, de_scaled: float) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper firing of the nine rules, each of shape (1, 9), row-major (E, ΔE)."""
        lo_e, up_e = self._sets.membership(e_scaled)
        lo_d, up_d = self._sets.membership(de_scaled)
        return np.outer(lo_e, lo_d).reshape(1, 9), np.outer(up_e, up_d).reshape(1, 9)

    def _infer(self, e_scaled: float, de_scaled: float) -> float:
        if self._scalar is not None:
            return self._scalar.infer(e_scaled, de_scaled)
        return self._infer_vectorised(e_scaled, de_scaled)

    def _infer_vectorised(self, e_scaled: float, de_scaled: float) -> float:
        f_lower, f_upper = self.firing(e_scaled, de_scaled)
        y_l, y_r = self._reducer(self._consequents, f_lower, f_upper)
        return float(0.5 * (y_l[0] + y_r[0]))


def _wu_mendel_crisp(
    y: np.ndarray, f_lower: np.ndarray, f_upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    y_l, y_r, _ = wu_mendel(y, f_lower, f_upper)
    return y_l, y_r


class T1FuzzyPD(_FuzzyPD):
    """Type-1 fuzzy PD controller: the same sets without FOU, weighted-average defuzzifier.

    Args:
        config: gains and rule table.
    """

    def __init__(self, config: T1FuzzyPDConfig | None = None) -> None:
        cfg = config if config is not None else T1FuzzyPDConfig()
        super().__init__(cfg)
        self._sets = _partition(0.0)

    def _infer(self, e_scaled: float, de_scaled: float) -> float:
        _, mu_e = self._sets.membership(e_scaled)
        _, mu_d = self._sets.membership(de_scaled)
        w = np.outer(mu_e, mu_d).reshape(9)
        total = float(w.sum())
        # The shouldered partition always fires some rule; the guard is for a future table.
        return float(w @ self._consequents[0]) / total if total > 0 else 0.0


class PID:
    """Positional PID with a filtered derivative and clamping (conditional) anti-windup.

    The integral stops accumulating while the output is saturated and the error would push it
    further into saturation, so it never winds up past what the limit allows.

    Args:
        config: gains, derivative filter and output limit.
    """

    def __init__(self, config: PIDConfig | None = None) -> None:
        self.config = config if config is not None else PIDConfig()
        self._integral = 0.0
        self._prev_error: float | None = None
        self._derivative = 0.0

    @property
    def integral(self) -> float:
        """The integral term's current contribution to u."""
        return self._integral

    def reset(self) -> None:
        """Forget the integral, the previous error and the filtered derivative."""
        self._integral = 0.0
        self._prev_error = None
        self._derivative = 0.0

    def update(self, error: float, dt: float) -> float:
        """One step of u = kp·e + ki·∫e + kd·de/dt, saturated.

        Raises:
            ValueError: ``dt`` is not positive or ``error`` is not finite.
        """
        _check_dt(dt)
        _check_error(error)
        cfg = self.config
        raw_d = 0.0 if self._prev_error is None else (error - self._prev_error) / dt
        alpha = dt / (cfg.derivative_tau_s + dt)
        self._derivative += alpha * (raw_d - self._derivative)
        self._prev_error = error
        unsat_wo_i = cfg.kp * error + cfg.kd * self._derivative
        candidate = self._integral + cfg.ki * error * dt
        limit = cfg.output_limit
        u = unsat_wo_i + candidate
        # Integrate only when that does not drive a saturated output further out.
        if abs(u) <= limit or (u > limit) != (error > 0):
            self._integral = candidate
        u = unsat_wo_i + self._integral
        return min(limit, max(-limit, u))


def build_controller(config: IT2FuzzyPDConfig | T1FuzzyPDConfig | PIDConfig) -> Controller:
    """The controller a config section asks for.

    Args:
        config: one of the three controller configs (discriminated by ``kind``).

    Returns:
        A fresh controller with zero state.
    """
    if isinstance(config, IT2FuzzyPDConfig):
        return IT2FuzzyPD(config)
    if isinstance(config, T1FuzzyPDConfig):
        return T1FuzzyPD(config)
    return PID(config)
