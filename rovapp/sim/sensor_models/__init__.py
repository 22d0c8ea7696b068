"""Seeded sensor models of the simulator: Ping1D, Ping360 echo profiles, compass, Bar30."""

from __future__ import annotations

from rovapp.sim.sensor_models.beams import beam_directions, sensor_origin
from rovapp.sim.sensor_models.nav import Bar30Model, CompassModel
from rovapp.sim.sensor_models.ping1d import Ping1DModel
from rovapp.sim.sensor_models.ping360 import (
    Ping360Model,
    ping360_range_m,
    ping360_reply_time_s,
    ping360_transmit_duration_us,
)

__all__ = [
    "Bar30Model",
    "CompassModel",
    "Ping1DModel",
    "Ping360Model",
    "beam_directions",
    "ping360_range_m",
    "ping360_reply_time_s",
    "ping360_transmit_duration_us",
    "sensor_origin",
]
