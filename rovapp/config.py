"""Configuration: ``config.toml`` → frozen pydantic models, validated once at start.

The file has fixed sections (``[app]``, ``[vehicle]``, ``[sim]``, …) validated by the models here,
and two plugin tables, ``[sensors.<name>]`` and ``[behaviours.<name>]``. Each plugin table names
its plugin (``plugin = "ping1d"``; default: the table's own name) and is validated by *that
plugin's* ``Config`` model, so third-party plugins get the same strict checking as built-ins.

Every problem becomes one :class:`~rovapp.errors.ConfigError` naming the file, the key path
(``behaviours.depth.gains.ge``), the bad value and what is allowed; the CLI prints it and exits 2.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from rovapp.arbiter import ArbiterConfig
from rovapp.errors import ConfigError, PluginError
from rovapp.lifecycle.config import TakeoverConfig
from rovapp.mission import MissionConfig
from rovapp.models import StrictModel
from rovapp.ops.config import OpsConfig
from rovapp.plugins import PluginInfo, PluginKind, PluginRegistry
from rovapp.safety.config import SafetyConfig
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import EndpointsConfig
from rovapp.sim.sitl.config import SitlConfig
from rovapp.vehicle.config import VehicleConfig

__all__ = [
    "CONFIG_VERSION",
    "AppConfig",
    "LoadedConfig",
    "PluginInstance",
    "RovConfig",
    "SimSection",
    "StrictModel",
    "VehicleConfig",
    "format_validation_error",
    "link_is_loopback",
    "load_config",
    "parse_config",
    "read_toml",
]

#: Schema version of config.toml; bump with a migration when a key changes meaning.
CONFIG_VERSION = 1


LogLevel = Literal["debug", "info", "warning", "error"]


class ShutdownConfig(StrictModel):
    """Time allowed to each stage of the staged shutdown."""

    output_s: float = Field(0.5, gt=0, le=10, description="send neutral, then disarm")
    behaviours_s: float = Field(1.0, gt=0, le=30, description="stop the control loop")
    drivers_s: float = Field(2.0, gt=0, le=30, description="close sensor drivers")
    logs_s: float = Field(1.0, gt=0, le=30, description="flush logs and recordings")


#: The sensor topics of the default drivers: a reading on any of them starts a control cycle.
DEFAULT_CONTROL_TRIGGER = ("sensors.ping1d", "sensors.sonar", "sensors.heading", "sensors.depth")


class AppConfig(StrictModel):
    """Application-wide settings."""

    log_level: LogLevel = Field("info", description="overridden by ROVAPP_LOG_LEVEL")
    log_format: Literal["auto", "console", "json"] = Field(
        "auto", description="auto: console on a TTY, JSON lines otherwise (journald)"
    )
    control_rate_hz: float = Field(
        20.0,
        ge=1,
        le=200,
        description="control-loop rate: the minimum rate when control_trigger names topics "
        "(a cycle at the latest every 1/control_rate_hz s), else the fixed rate",
    )
    control_trigger: list[Annotated[str, Field(min_length=1)]] = Field(
        default_factory=lambda: list(DEFAULT_CONTROL_TRIGGER),
        description="topic names or shell patterns whose readings start a control cycle at "
        "once (low latency); [] for a fixed-rate loop",
    )
    ready_timeout_s: float = Field(
        10.0, gt=0, le=120, description="start-up: report what is not ready after this long"
    )
    not_ready: Literal["wait", "exit"] = Field(
        "wait",
        description="a component still not ready after ready_timeout_s: wait (log and report "
        "what is missing, READY=1 with a STATUS= saying so, keep waiting: an autopilot that "
        "boots late or a tether outage needs no shell) or exit (status 1)",
    )
    flight_mode: Literal["MANUAL", "STABILIZE", "ALT_HOLD"] | None = Field(
        "ALT_HOLD",
        description="ArduSub mode set before the mission (ALT_HOLD: yaw and heave are rates, "
        "depth and heading held at neutral sticks); none: leave the mode as it is",
    )
    start: Literal["operator", "immediate"] = Field(
        "operator",
        description="operator: start idle and disarmed, sending nothing, and arm only on an "
        "operator START (the service); immediate: start the mission as soon as everything is "
        "ready (rovapp demo, tests, the simulator; refused unless the vehicle link is loopback)",
    )
    abort: Literal["surface", "disarm"] = Field(
        "surface",
        description="an operator ABORT: surface with the mission's behaviours, then neutral and "
        "disarm; or neutral and disarm at once",
    )
    arm: bool | None = Field(
        None, exclude=True, description="removed: replaced by start (see its description)"
    )
    takeover: TakeoverConfig = TakeoverConfig()
    shutdown: ShutdownConfig = ShutdownConfig()

    @field_validator("arm")
    @classmethod
    def _arm_removed(cls, value: bool | None) -> None:
        if value is not None:
            msg = (
                'replaced by [app] start: "operator" arms on an operator START (the service), '
                '"immediate" arms as soon as the drivers are ready (demo, tests, simulator)'
            )
            raise ValueError(msg)


class PluginSection(BaseModel):
    """The keys every plugin table has; the rest belongs to the plugin's own model."""

    model_config = ConfigDict(frozen=True, extra="allow")

    plugin: str | None = Field(None, min_length=1, description="plugin name; default: table name")
    enabled: bool = True


class SimSection(SimConfig):
    """``[sim]``: the simulator's physics and sensor models, and ``[sim.endpoints]`` its wire.

    ``autopilot`` chooses who flies the simulated vehicle: rovapp's ArduSub emulator, or the
    real ArduSub firmware (SITL, ``[sim.sitl]``) with rovapp's world as its JSON physics.
    """

    autopilot: Literal["emulator", "sitl"] = Field(
        "emulator", description="emulator (built in) or sitl (the real ArduSub firmware)"
    )
    endpoints: EndpointsConfig = Field(default_factory=EndpointsConfig)
    sitl: SitlConfig = Field(default_factory=SitlConfig)


class RovConfig(StrictModel):
    """The whole file, with plugin tables still raw (see :class:`LoadedConfig`)."""

    version: Literal[1] = Field(1, description="config schema version (CONFIG_VERSION)")
    app: AppConfig = AppConfig()
    vehicle: VehicleConfig = VehicleConfig()
    ops: OpsConfig = OpsConfig()  # [ops.status], [ops.recording], [ops.live] (rovapp.ops)
    sim: SimSection = Field(default_factory=SimSection)  # used by `rovapp sim` and `rovapp demo`
    arbiter: ArbiterConfig = Field(default_factory=ArbiterConfig)
    mission: MissionConfig = Field(default_factory=MissionConfig)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)  # [safety] (rovapp.safety)
    sensors: dict[str, PluginSection] = Field(default_factory=dict)
    behaviours: dict[str, PluginSection] = Field(default_factory=dict)


@dataclass(frozen=True)
class PluginInstance:
    """One enabled plugin table: the plugin and its validated config."""

    name: str
    info: PluginInfo
    config: BaseModel


@dataclass(frozen=True)
class LoadedConfig:
    """A validated configuration and the plugin instances it asks for."""

    path: str
    root: RovConfig
    sensors: tuple[PluginInstance, ...]
    behaviours: tuple[PluginInstance, ...]

    def effective(self) -> dict[str, Any]:
        """The effective configuration with every default filled in (``rovapp config show``)."""
        data = self.root.model_dump(mode="json", exclude={"sensors", "behaviours"})
        for table, instances in (("sensors", self.sensors), ("behaviours", self.behaviours)):
            data[table] = {
                inst.name: {
                    "plugin": inst.info.name,
                    "enabled": True,
                    **inst.config.model_dump(mode="json"),
                }
                for inst in instances
            }
        return data


def _describe_allowed(error: Mapping[str, Any], model: type[BaseModel] | None) -> str:
    kind = error["type"]
    ctx = error.get("ctx") or {}
    if kind == "extra_forbidden":
        return "unknown key" + (f"; allowed keys: {', '.join(model.model_fields)}" if model else "")
    if kind == "missing":
        return "required key is missing"
    if kind in {"dict_type", "model_type", "model_attributes_type"}:
        return "must be a table (a [section] or { key = value, ... })"
    msg = str(error["msg"])
    if kind.startswith(("greater", "less")) or kind in {"literal_error", "enum"}:
        return "allowed: " + msg.removeprefix("Input should be ")
    if ctx.get("pattern"):
        return f"must match {ctx['pattern']}"
    return msg[0].lower() + msg[1:] if msg else kind


def _model_at(model: type[BaseModel], loc: Sequence[int | str]) -> type[BaseModel] | None:
    """The model that owns the last key of ``loc`` (for listing allowed keys)."""
    current: Any = model
    for part in loc[:-1]:
        fields = getattr(current, "model_fields", None)
        if fields is None or not isinstance(part, str) or part not in fields:
            return None if not isinstance(part, int) else current
        annotation = fields[part].annotation
        current = annotation if isinstance(annotation, type) else None
        if current is None or not issubclass(current, BaseModel):
            return None
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


#: Which layer (file or ``--set``) a key path came from (see :mod:`rovapp.config_layers`).
SourceOf = Callable[[Sequence[str | int]], str]


def format_validation_error(
    file: str,
    exc: ValidationError,
    prefix: str = "",
    model: type[BaseModel] | None = None,
    source_of: SourceOf | None = None,
) -> ConfigError:
    """Turn a pydantic error into one ConfigError: key path, bad value, what is allowed.

    With ``source_of`` (layered configs) each problem is charged to the layer that set the
    key: the error names the first one's, and lines from another layer start with its name.
    """
    lines = []
    first: str | None = None
    for error in exc.errors():
        loc = [str(p) for p in error["loc"]]
        path = ".".join(filter(None, [prefix, *loc])) or "<top level>"
        owner = _model_at(model, error["loc"]) if model is not None else None
        allowed = _describe_allowed(error, owner)
        section = model is not None and _model_at(model, [*error["loc"], ""]) is not None
        if error["type"] == "missing" or (error["type"] == "value_error" and section):
            # a check across a section's keys: the message names them, the section is no value
            line = f"{path}: {allowed.removeprefix('value error, ')}"
        else:
            line = f"{path} = {error['input']!r}: {allowed}"
        if source_of is not None:
            source = source_of([*filter(None, prefix.split(".")), *error["loc"]])
            first = first or source
            line = line if source == first else f"{source}: {line}"
        lines.append(line)
    return ConfigError(first or file, "\n  ".join(lines))


def read_toml(path: Path) -> dict[str, Any]:
    """One config file's TOML data.

    Raises:
        ConfigError: the file is missing, unreadable, not UTF-8 or not TOML.
    """
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(str(path), "file not found") from None
    except OSError as exc:
        raise ConfigError(str(path), f"cannot read: {exc.strerror}") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), f"not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), f"invalid TOML: {exc}") from None


def _instances(
    file: str,
    kind: PluginKind,
    table: Mapping[str, PluginSection],
    registry: PluginRegistry,
    source_of: SourceOf | None,
) -> tuple[PluginInstance, ...]:
    out = []
    section = "sensors" if kind is PluginKind.SENSOR else "behaviours"
    for name, raw in table.items():
        if not raw.enabled:
            continue
        plugin = raw.plugin or name
        try:
            info = registry.get(kind, plugin)
        except PluginError as exc:
            key = f"{section}.{name}.plugin" if raw.plugin else f"{section}.{name}"
            where = source_of(key.split(".")) if source_of is not None else file
            raise ConfigError(where, f"{key} = {plugin!r}: {str(exc).split(': ', 1)[1]}") from None
        try:
            config = info.config_model.model_validate(raw.model_extra or {})
        except ValidationError as exc:
            raise format_validation_error(
                file, exc, f"{section}.{name}", info.config_model, source_of
            ) from None
        out.append(PluginInstance(name, info, config))
    return tuple(out)


def parse_config(
    data: Mapping[str, Any],
    file: str,
    registry: PluginRegistry | None = None,
    *,
    source_of: SourceOf | None = None,
) -> LoadedConfig:
    """Validate already-parsed TOML data (``file`` is only used in messages).

    ``source_of`` maps a key path to the layer that set it, for the messages of a layered
    config (:func:`rovapp.config_layers.load_layered`); without it every message names ``file``.
    """
    try:
        root = RovConfig.model_validate(data)
    except ValidationError as exc:
        raise format_validation_error(file, exc, model=RovConfig, source_of=source_of) from None
    _check_start_policy(source_of(["app", "start"]) if source_of else file, root)
    registry = registry if registry is not None else PluginRegistry.discover()
    return LoadedConfig(
        file,
        root,
        _instances(file, PluginKind.SENSOR, root.sensors, registry, source_of),
        _instances(file, PluginKind.BEHAVIOUR, root.behaviours, registry, source_of),
    )


def link_is_loopback(connection: str) -> bool:
    """True when ``[vehicle] connection`` can only reach this machine (udp/tcp on loopback)."""
    import ipaddress  # noqa: PLC0415 - only at config check

    kind, _, rest = connection.partition(":")
    if kind == "memory":
        return True
    if kind not in {"udpin", "udpout", "tcp"}:
        return False  # serial: a real autopilot on a wire
    host = rest.rpartition(":")[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _check_start_policy(file: str, root: RovConfig) -> None:
    """``start = "immediate"`` arms without an operator: only against a simulator on loopback."""
    if root.app.start == "immediate" and not link_is_loopback(root.vehicle.connection):
        raise ConfigError(
            file,
            f'app.start = "immediate": refused with vehicle.connection = '
            f"{root.vehicle.connection!r}; immediate arms and drives without an operator, "
            'so it is allowed only on a loopback link (a simulator); use start = "operator"',
        )


def load_config(path: str | Path, registry: PluginRegistry | None = None) -> LoadedConfig:
    """Read and validate a config file.

    Raises:
        ConfigError: the file is missing, not TOML, or any value is invalid.
    """
    path = Path(path)
    return parse_config(read_toml(path), str(path), registry)
