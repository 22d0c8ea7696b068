"""The vehicle's battery: charge drawn by the thrusters, the voltage they get, what ArduSub reports.

:class:`Battery` is stepped with the physics (:meth:`rovapp.sim.engine.Simulation.step`): each
thruster draws the T200 chart's current at the PWM its ESC is given and the present voltage
(:mod:`rovapp.sim.t200_current_chart`), plus the electronics' ``hotel_current_a``. With
``model = "discharge"`` the voltage is ``cells`` × the open-circuit voltage of a Li-ion cell at
the charge left, minus the current times ``internal_resistance_ohm``: under thrust it sags, and
the thrust curve (:class:`~rovapp.sim.thrusters.ThrusterBank`) follows it. ``profile`` scripts
the voltage instead. The charge left is counted as ArduPilot counts it, from the charge drawn
against the capacity (``BATT_CAPACITY``), not from the voltage.

The cell curve is a typical NMC 18650 discharge at a low rate (4.20 V full, 3.0 V empty); the
Blue Robotics pack is 4S6P of such cells. It is a model, not a datasheet: good enough for a
behaviour that must act on a falling voltage, not for predicting a real pack's endurance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

from rovapp.sim.config import BatteryConfig
from rovapp.sim.t200_chart import at_pwm, at_voltage
from rovapp.sim.t200_current_chart import CURRENT_A_BY_VOLTAGE

__all__ = ["Battery", "BatteryStatus", "cell_open_circuit_v", "t200_current_a"]

#: (charge left, open-circuit volts) of one Li-ion (NMC) cell, linear between the points.
_CELL_OCV: tuple[tuple[float, float], ...] = (
    (0.00, 3.00),
    (0.05, 3.30),
    (0.10, 3.45),
    (0.20, 3.55),
    (0.30, 3.62),
    (0.40, 3.68),
    (0.50, 3.74),
    (0.60, 3.80),
    (0.70, 3.88),
    (0.80, 3.96),
    (0.90, 4.06),
    (1.00, 4.20),
)
_RETABLE_V = 0.05  # rebuild the per-voltage current table when the voltage moved this much


def _interp(points: Sequence[tuple[float, float]], x: float) -> float:
    if x <= points[0][0]:
        return points[0][1]
    for (x0, y0), (x1, y1) in pairwise(points):
        if x <= x1:
            return y0 + (x - x0) / (x1 - x0) * (y1 - y0)
    return points[-1][1]


def cell_open_circuit_v(charge: float) -> float:
    """One cell's open-circuit voltage at ``charge`` (fraction of capacity left, clamped)."""
    return _interp(_CELL_OCV, min(max(charge, 0.0), 1.0))


def t200_current_a(pwm_us: float, voltage_v: float) -> float:
    """One T200's supply current at ``pwm_us`` and ``voltage_v`` (the chart, interpolated)."""
    return at_pwm(at_voltage(CURRENT_A_BY_VOLTAGE, voltage_v), pwm_us)


@dataclass(frozen=True, slots=True)
class BatteryStatus:
    """What a power sense module lets ArduSub report (SYS_STATUS, BATTERY_STATUS).

    ``measured`` is False for the ``constant`` model: a vehicle without a current sensor, as in
    the recorded contract (current -1, consumption unknown).
    """

    voltage_v: float
    current_a: float
    consumed_mah: float
    energy_j: float
    remaining_pct: float
    measured: bool


class Battery:
    """The pack, stepped with the physics.

    Args:
        config: ``[sim.battery]``.
        nominal_v: ``[sim.vehicle] battery_voltage_v``: the ``constant`` model's voltage.
    """

    def __init__(self, config: BatteryConfig, nominal_v: float) -> None:
        self.config = config
        self._nominal_v = nominal_v
        self._t = 0.0
        self._drawn_ah = 0.0
        self._energy_j = 0.0
        self._current_a = config.hotel_current_a
        self._voltage_v = nominal_v
        self._voltage_v = self._voltage(config.hotel_current_a)
        self._table_v = self._voltage_v
        self._table = at_voltage(CURRENT_A_BY_VOLTAGE, self._voltage_v)

    @property
    def voltage_v(self) -> float:
        """The voltage at the thrusters now, V."""
        return self._voltage_v

    @property
    def charge(self) -> float:
        """Charge left, fraction of the capacity (0..1)."""
        left = self.config.initial_charge - self._drawn_ah / self.config.capacity_ah
        return min(max(left, 0.0), 1.0)

    def _voltage(self, current_a: float) -> float:
        cfg = self.config
        if cfg.model == "constant":
            return self._nominal_v
        if cfg.model == "profile":
            return _interp(cfg.profile, self._t)
        open_circuit = cfg.cells * cell_open_circuit_v(self.charge)
        return max(open_circuit - current_a * cfg.internal_resistance_ohm, 0.0)

    def step(self, dt: float, pwm_us: Sequence[float]) -> float:
        """Draw ``dt`` seconds of current at the ESCs' ``pwm_us``; return the new voltage."""
        if abs(self._voltage_v - self._table_v) >= _RETABLE_V:
            self._table_v = self._voltage_v
            self._table = at_voltage(CURRENT_A_BY_VOLTAGE, self._voltage_v)
        table = self._table
        current = self.config.hotel_current_a + sum(at_pwm(table, p) for p in pwm_us)
        self._t += dt
        self._current_a = current
        self._drawn_ah += current * dt / 3600.0
        self._energy_j += current * self._voltage_v * dt
        self._voltage_v = self._voltage(current)
        return self._voltage_v

    def status(self) -> BatteryStatus:
        """The reportable state now."""
        drawn = self._drawn_ah
        return BatteryStatus(
            self._voltage_v,
            self._current_a,
            drawn * 1000.0,
            self._energy_j,
            100.0 * self.charge,
            self.config.model != "constant",
        )
