"""``[sim.sitl]``: the real ArduSub firmware (SITL) as the simulator's autopilot."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict, Field

from rovapp.errors import ConfigError

__all__ = ["BUILD_HINT", "LAUNCHER_ENV", "SitlConfig", "resolve_launcher"]

#: Environment variable naming the launcher when ``[sim.sitl] launcher`` is empty.
LAUNCHER_ENV = "ROVAPP_SITL"
#: How a user gets the firmware (said by every error about a missing one).
BUILD_HINT = (
    "build ArduSub SITL from ArduPilot's sources (git clone --recursive "
    "https://github.com/ArduPilot/ardupilot; cd ardupilot; ./waf configure --board sitl && "
    "./waf sub; the binary is build/sitl/bin/ardusub) and set [sim.sitl] launcher to it or "
    "to a launcher script, or set ROVAPP_SITL"
)


#: Parameters the firmware boots with unless ``[sim.sitl] params`` says otherwise. SITL's
#: second barometer (the Bar30, SCALED_PRESSURE2) defaults to SIM_BAR2_RND 0.2: 11 hPa (11 cm
#: of water) standard deviation, measured; 0.002 gives 11 Pa, close to a Bar30 (the simulator's
#: own model: 8 Pa noise, 20 Pa steps).
DEFAULT_PARAMS: dict[str, float] = {"SIM_BAR2_RND": 0.002}


class SitlConfig(BaseModel):
    """How ``rovapp sim --autopilot sitl`` and ``rovapp demo --autopilot sitl`` run the firmware.

    Attributes:
        launcher: the ``ardusub`` SITL binary, or a launcher script that takes ArduPilot's
            options and the ``SITL_INSTANCE``/``SITL_SPEEDUP``/``SITL_WORKDIR`` environment
            (as ``run-sitl`` does); empty: ``$ROVAPP_SITL``.
        defaults: parameter defaults file the firmware boots with (ArduPilot's
            ``Tools/autotest/default_params/sub.parm``); empty: ``sub.parm`` beside the launcher.
        instance: SITL instance (every port + 10·N); None: the first free one.
        speedup: the firmware's ``--speedup`` in lockstep runs (``rovapp demo``): the most it
            may run ahead of real time; the physics keeps it in step either way. ``rovapp sim``
            always runs it at 1 (real time).
        frame_rate_hz: physics frames per simulated second (``SIM_RATE_HZ``), and the physics'
            native rate: at least ArduSub's 400 Hz main loop, as ArduPilot asks.
        params: parameters in effect from boot, layered over ``defaults``.
        boot_at_surface: start the vehicle at the surface (the start pose's depth ignored):
            ArduSub zeroes its depth sensor at boot, so a vehicle booted at depth takes that
            depth for the surface, as on a real BlueROV2 powered on under water.
        boot_timeout_s: bound on the wait for the firmware's first servo frame (wall clock).
        stall_timeout_s: no servo frame for this long (wall clock) ends the run as stalled.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    launcher: str = Field("", description="ardusub SITL binary or launcher; empty: $ROVAPP_SITL")
    defaults: str = Field("", description="parameter defaults file; empty: sub.parm beside it")
    instance: int | None = Field(None, ge=0, le=200, description="SITL instance; None: a free one")
    speedup: float = Field(100.0, gt=0.0, le=10_000.0, description="--speedup in lockstep runs")
    frame_rate_hz: int = Field(400, ge=400, le=2000, description="SIM_RATE_HZ and physics rate")
    params: dict[str, float] = Field(
        default_factory=lambda: dict(DEFAULT_PARAMS),
        description="parameters set from boot, e.g. RC_OVERRIDE_TIME",
    )
    boot_at_surface: bool = Field(True, description="start at the surface: ArduSub zeroes depth")
    boot_timeout_s: float = Field(30.0, gt=0.0, description="wait for the first servo frame, s")
    stall_timeout_s: float = Field(10.0, gt=0.0, description="no servo frame this long: stalled")


_Sim = TypeVar("_Sim", bound=BaseModel)


def firmware_physics(sim: _Sim, config: SitlConfig) -> _Sim:
    """``[sim]`` as the firmware's physics (one place for lockstep and ``rovapp sim``).

    The firmware's frame rate becomes the native step, and with ``boot_at_surface`` the start
    pose moves to the surface (ArduSub zeroes its depth at boot).
    """
    update: dict[str, object] = {"physics_rate_hz": float(config.frame_rate_hz)}
    start = getattr(sim, "start", None)
    if config.boot_at_surface and isinstance(start, BaseModel):
        update["start"] = start.model_copy(update={"depth_m": 0.0})
    return sim.model_copy(update=update)


def resolve_launcher(config: SitlConfig, file: str = "[sim.sitl]") -> Path:
    """The launcher or binary to start: ``launcher``, else ``$ROVAPP_SITL``.

    Raises:
        ConfigError: neither names an existing file (the message says how to build SITL).
    """
    value = config.launcher.strip() or os.environ.get(LAUNCHER_ENV, "").strip()
    if not value:
        raise ConfigError(
            file, f"sim.sitl.launcher is empty and ${LAUNCHER_ENV} is not set: {BUILD_HINT}"
        )
    path = Path(value).expanduser()
    if not path.is_file():
        key = "sim.sitl.launcher" if config.launcher.strip() else f"${LAUNCHER_ENV}"
        raise ConfigError(file, f"{key} = {value!r}: no such file: {BUILD_HINT}")
    return path.resolve()
