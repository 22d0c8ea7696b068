"""Plugin protocols and the entry-point registry.

Behaviours and sensor drivers are plugins. Each is a class published under an entry point in the
group ``rovapp.behaviours`` or ``rovapp.sensors``; the entry point's name is the plugin's name.
Built-in plugins are registered through the same entry points in rovapp's own ``pyproject.toml``,
so there is no special path for them. A plugin class must have:

* a class attribute ``Config``: a pydantic model (``extra="forbid"``) for its config section;
* a constructor ``Plugin(config: Config, ctx: PluginContext)`` that does no I/O;
* the methods of :class:`Behaviour` or :class:`SensorDriver`.

The registry validates all of this when it loads a plugin, not when the plugin first runs:
duplicate names (naming both distributions), a missing or wrong ``Config``, or missing methods are
:class:`~rovapp.errors.PluginError` at start-up.
"""

from __future__ import annotations

import asyncio
import inspect
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Protocol, runtime_checkable

import structlog
from pydantic import BaseModel

from rovapp.bus import Bus
from rovapp.clock import Clock
from rovapp.errors import PluginError
from rovapp.messages import BehaviourCommand, Dof, SensorHealth

__all__ = [
    "BEHAVIOURS_GROUP",
    "SENSORS_GROUP",
    "Behaviour",
    "Lifecycle",
    "PluginContext",
    "PluginInfo",
    "PluginKind",
    "PluginRegistry",
    "SensorDriver",
]

BEHAVIOURS_GROUP = "rovapp.behaviours"
SENSORS_GROUP = "rovapp.sensors"


class PluginKind(StrEnum):
    """The two kinds of plugin, each with its entry-point group."""

    BEHAVIOUR = "behaviour"
    SENSOR = "sensor"

    @property
    def group(self) -> str:
        """The entry-point group of this kind."""
        return BEHAVIOURS_GROUP if self is PluginKind.BEHAVIOUR else SENSORS_GROUP


class Lifecycle(StrEnum):
    """Behaviour lifecycle: configured once, then active ⇄ inactive."""

    CONFIGURED = "configured"
    ACTIVE = "active"
    INACTIVE = "inactive"


@dataclass(frozen=True)
class PluginContext:
    """What the app hands every plugin instance at construction.

    Attributes:
        name: the instance's name, i.e. its config key (``sensors.<name>``).
        bus: the event bus to subscribe and publish on.
        clock: the clock every loop must use (never ``asyncio.sleep`` on wall time).
        log: a logger bound with the plugin's kind and name.
        services: named shared objects (e.g. the transport factory, the mission plan).
    """

    name: str
    bus: Bus
    clock: Clock
    log: Any = field(default_factory=structlog.get_logger)
    services: Mapping[str, object] = field(default_factory=dict)


@runtime_checkable
class Behaviour(Protocol):
    """A low-level behaviour: turns bus inputs into a command for some degrees of freedom.

    The control loop calls :meth:`step` once per cycle. An inactive behaviour, or one whose inputs
    are stale or invalid, returns ``None`` — it never emits a command computed from old data.
    """

    name: str
    dofs: frozenset[Dof]

    @property
    def state(self) -> Lifecycle:
        """Current lifecycle state."""
        ...

    def activate(self) -> None:
        """Enter the active state (idempotent)."""
        ...

    def deactivate(self) -> None:
        """Enter the inactive state (idempotent); internal controller state is reset."""
        ...

    def step(self, now: float) -> BehaviourCommand | None:
        """Compute this cycle's command, or ``None`` when inactive or input-starved."""
        ...


@runtime_checkable
class SensorDriver(Protocol):
    """An async sensor driver: reads its device and publishes readings and health on the bus."""

    name: str

    async def run(self, ready: asyncio.Event) -> None:
        """Run until cancelled; set ``ready`` once the device delivered its first valid reading.

        Device loss is handled inside (reconnect with backoff); only a programming error or
        cancellation ends this coroutine.
        """
        ...

    def health(self) -> SensorHealth:
        """The driver's current health record."""
        ...


_REQUIRED: dict[PluginKind, tuple[tuple[str, bool], ...]] = {
    # (attribute, must be a coroutine function)
    PluginKind.BEHAVIOUR: (("activate", False), ("deactivate", False), ("step", False)),
    PluginKind.SENSOR: (("run", True), ("health", False)),
}


@dataclass(frozen=True)
class PluginInfo:
    """A loaded, validated plugin class and where it came from."""

    kind: PluginKind
    name: str
    distribution: str
    version: str
    entry_point: str
    factory: type[Any]

    @property
    def config_model(self) -> type[BaseModel]:
        """The plugin's config model."""
        model: type[BaseModel] = self.factory.Config
        return model

    def as_dict(self) -> dict[str, str]:
        """A JSON-friendly description (used by ``rovapp plugins --json``)."""
        return {
            "kind": self.kind.value,
            "name": self.name,
            "distribution": self.distribution,
            "version": self.version,
            "entry_point": self.entry_point,
            "config_model": f"{self.config_model.__module__}.{self.config_model.__qualname__}",
        }


def _validate_class(kind: PluginKind, name: str, obj: object) -> type[Any]:
    if not inspect.isclass(obj):
        raise PluginError(name, f"entry point must name a class, got {type(obj).__name__}")
    config = getattr(obj, "Config", None)
    if not (inspect.isclass(config) and issubclass(config, BaseModel)):
        raise PluginError(name, "class has no `Config` attribute that is a pydantic BaseModel")
    if config.model_config.get("extra") != "forbid":
        raise PluginError(
            name, f'{config.__qualname__} must set model_config extra="forbid" (typos must fail)'
        )
    for attr, coroutine in _REQUIRED[kind]:
        member = getattr(obj, attr, None)
        if member is None or not callable(member):
            raise PluginError(name, f"{kind.value} plugins must define `{attr}()`")
        if coroutine and not inspect.iscoroutinefunction(member):
            raise PluginError(name, f"`{attr}()` must be `async def`")
    params = list(inspect.signature(obj).parameters)
    if len(params) < 2:
        raise PluginError(name, "constructor must take (config, ctx)")
    return obj


class PluginRegistry:
    """Behaviour and sensor plugins discovered from entry points, validated at load time."""

    def __init__(self) -> None:
        self._plugins: dict[tuple[PluginKind, str], PluginInfo] = {}

    @classmethod
    def discover(cls, eps: Iterable[EntryPoint] | None = None) -> PluginRegistry:
        """Load every plugin of both groups.

        Args:
            eps: entry points to load instead of the installed ones (tests).

        Raises:
            PluginError: a duplicate name, an import failure or an invalid plugin class.
        """
        registry = cls()
        if eps is None:
            found = entry_points()
            eps = [*found.select(group=BEHAVIOURS_GROUP), *found.select(group=SENSORS_GROUP)]
        seen: set[tuple[str, str, str, str]] = set()
        for ep in eps:
            dist = ep.dist.name if ep.dist is not None else "<unknown>"
            key = (ep.group, ep.name, ep.value, dist)
            if key in seen:
                continue  # the same distribution visible twice on sys.path
            seen.add(key)
            registry.register_entry_point(ep)
        return registry

    def register_entry_point(self, ep: EntryPoint) -> PluginInfo:
        """Load and validate one entry point and add it."""
        kinds = {k.group: k for k in PluginKind}
        if ep.group not in kinds:
            raise PluginError(ep.name, f"unknown entry-point group {ep.group!r}")
        dist = ep.dist.name if ep.dist is not None else "<unknown>"
        version = ep.dist.version if ep.dist is not None else "0"
        try:
            obj = ep.load()
        except Exception as exc:  # a plugin's import can fail in any way; report, don't crash
            raise PluginError(ep.name, f"cannot load {ep.value} from {dist}: {exc!r}") from exc
        info = PluginInfo(
            kinds[ep.group],
            ep.name,
            dist,
            version,
            ep.value,
            _validate_class(kinds[ep.group], ep.name, obj),
        )
        return self.add(info)

    def add(self, info: PluginInfo) -> PluginInfo:
        """Add an already validated plugin; duplicate names are refused."""
        key = (info.kind, info.name)
        other = self._plugins.get(key)
        if other is not None:
            raise PluginError(
                info.name,
                f"{info.kind.value} name provided twice: by {other.distribution} "
                f"({other.entry_point}) and by {info.distribution} ({info.entry_point})",
            )
        _validate_class(info.kind, info.name, info.factory)
        self._plugins[key] = info
        return info

    def get(self, kind: PluginKind, name: str) -> PluginInfo:
        """The plugin ``name`` of ``kind``.

        Raises:
            PluginError: no such plugin is installed (the message lists those that are).
        """
        try:
            return self._plugins[(kind, name)]
        except KeyError:
            known = ", ".join(sorted(n for k, n in self._plugins if k is kind)) or "none"
            raise PluginError(
                name, f"no {kind.value} plugin of that name (installed: {known})"
            ) from None

    def names(self, kind: PluginKind) -> list[str]:
        """Sorted names of the installed plugins of ``kind``."""
        return sorted(n for k, n in self._plugins if k is kind)

    def __iter__(self) -> Any:
        return iter(sorted(self._plugins.values(), key=lambda i: (i.kind.value, i.name)))

    def __len__(self) -> int:
        return len(self._plugins)
