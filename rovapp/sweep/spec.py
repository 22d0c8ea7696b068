"""The sweep spec: a TOML file naming a base config, the axes of the sweep and an output directory.

Paths in a spec (``base``, ``out``, an arm's ``config``) are relative to the spec file, so a
spec and the configs it names travel together. A wrong value is one :class:`ConfigError`
naming the spec file, the key, the value and the rule, as for rovapp's own config.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from rovapp.config import format_validation_error, read_toml
from rovapp.config_layers import Layer, merge_layers, parse_set
from rovapp.errors import ConfigError
from rovapp.models import StrictModel
from rovapp.packaged import PACKAGE_PREFIX
from rovapp.sweep.metrics import METRICS

__all__ = [
    "CONTROLLERS",
    "DIRECTIONS",
    "Arm",
    "Axes",
    "Distribution",
    "SeedRange",
    "SweepSection",
    "SweepSpec",
    "load_spec",
]

CONTROLLERS = ("it2", "t1", "pid")
DIRECTIONS = ("1-2-3-4", "4-3-2-1")

Scalar = bool | int | float | str
#: A controller kind of the sweep: ``base`` is the config's own.
Kind = Literal["base", "it2", "t1", "pid"]
Direction = Literal["config", "1-2-3-4", "4-3-2-1"]


class SeedRange(StrictModel):
    """``{ start = 1, count = 20 }``: the seeds start, start + 1, ..., start + count - 1."""

    start: int = Field(1, ge=0, description="first seed")
    count: int = Field(ge=1, le=100_000, description="how many seeds")

    def values(self) -> list[int]:
        """The seeds, in order."""
        return list(range(self.start, self.start + self.count))


class Distribution(StrictModel):
    """``count`` values of one key drawn from a distribution with its own ``seed``.

    Exactly one of ``uniform = [lo, hi]``, ``log_uniform = [lo, hi]`` (lo > 0) or
    ``normal = [mean, std]``; the same seed gives the same values on every machine (numpy's
    PCG64), so a sweep over drawn values is as reproducible as one over listed values.
    """

    uniform: tuple[float, float] | None = None
    log_uniform: tuple[float, float] | None = None
    normal: tuple[float, float] | None = None
    count: int = Field(ge=1, le=10_000, description="how many values to draw")
    seed: int = Field(ge=0, description="seed of the draw")

    @model_validator(mode="after")
    def _one_kind(self) -> Distribution:
        kinds = [k for k in ("uniform", "log_uniform", "normal") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError("give exactly one of uniform, log_uniform, normal")
        lo, hi = getattr(self, kinds[0])
        if kinds[0] != "normal" and not lo < hi:
            raise ValueError(f"{kinds[0]} = [lo, hi] needs lo < hi, got [{lo}, {hi}]")
        if kinds[0] == "log_uniform" and lo <= 0:
            raise ValueError(f"log_uniform needs lo > 0, got {lo}")
        if kinds[0] == "normal" and hi < 0:
            raise ValueError(f"normal = [mean, std] needs std >= 0, got {hi}")
        return self

    def values(self) -> list[float]:
        """The drawn values, in draw order."""
        import numpy as np

        rng = np.random.default_rng(self.seed)
        if self.uniform is not None:
            drawn = rng.uniform(*self.uniform, size=self.count)
        elif self.log_uniform is not None:
            lo, hi = np.log(self.log_uniform)
            drawn = np.exp(rng.uniform(lo, hi, size=self.count))
        else:
            assert self.normal is not None  # one kind: checked on input
            drawn = rng.normal(*self.normal, size=self.count)
        return [float(v) for v in drawn]


def _table_or_list(value: Any) -> str:
    return "table" if isinstance(value, dict) else "list"


#: A list of seeds, or ``{ start, count }`` (an error names the form it was given in).
Seeds = Annotated[
    Annotated[list[int], Tag("list")] | Annotated[SeedRange, Tag("table")],
    Discriminator(_table_or_list),
]
#: A list of values, or a distribution table.
Values = Annotated[
    Annotated[list[Scalar], Tag("list")] | Annotated[Distribution, Tag("table")],
    Discriminator(_table_or_list),
]


class Axes(StrictModel):
    """The axes of the sweep; every combination of their values is one cell (a product)."""

    seed: Seeds = Field(default_factory=lambda: [1], description="start pose and noise seeds")
    noise: list[float] = Field(
        default_factory=lambda: [1.0], description="sensor-noise multipliers (1 = the config's)"
    )
    controller: list[Kind] = Field(
        default_factory=lambda: list[Kind](["base"]),
        description="controller kinds at the IT2 gains (demo --compare); base: as configured",
    )
    direction: list[Direction] = Field(
        default_factory=lambda: list[Direction](["config"]),
        description="circuit directions; config: as configured",
    )
    obstacle: list[bool] = Field(
        default_factory=lambda: [False], description="the obstacle variant (rovapp demo --obstacle)"
    )
    keys: dict[str, Values] = Field(
        default_factory=dict, description="any config key (dotted) with a list or a distribution"
    )

    @field_validator("seed")
    @classmethod
    def _seeds(cls, v: list[int] | SeedRange) -> list[int] | SeedRange:
        if isinstance(v, list) and (not v or min(v) < 0):
            raise ValueError("seeds must be a non-empty list of integers >= 0")
        return v

    @field_validator("noise")
    @classmethod
    def _noise(cls, v: list[float]) -> list[float]:
        if not v or min(v) <= 0:
            raise ValueError("noise scales must be a non-empty list of numbers > 0")
        return v

    @field_validator("controller", "direction", "obstacle")
    @classmethod
    def _non_empty(cls, v: list[Any]) -> list[Any]:
        if not v or len(set(v)) != len(v):
            raise ValueError("must be a non-empty list without repeats")
        return v

    @field_validator("keys")
    @classmethod
    def _keys(cls, v: dict[str, Any]) -> dict[str, Any]:
        for key, values in v.items():
            parts = key.split(".")
            if len(parts) < 2 or not all(parts):
                raise ValueError(f"{key!r}: a key must be a dotted config path, e.g. sim.seed")
            if isinstance(values, list) and not values:
                raise ValueError(f"{key!r}: give at least one value")
        return v

    def seeds(self) -> list[int]:
        """The seed values, in order."""
        return self.seed.values() if isinstance(self.seed, SeedRange) else list(self.seed)


class Arm(StrictModel):
    """A named variant the axes are crossed with: its own config overlays and values."""

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$", description="the arm's label in the table")
    controller: Kind = "base"
    config: list[str] = Field(
        default_factory=list,
        description="config overlays merged after the controller variant (relative to the spec)",
    )
    set: dict[str, Any] = Field(default_factory=dict, description="dotted key = value, set last")


class SweepSection(StrictModel):
    """The ``[sweep]`` table: what to run and where the results go."""

    base: list[str] = Field(
        default_factory=lambda: ["config.toml"],
        description="config layers (--config files), lowest first, relative to the spec",
    )
    set: list[str] = Field(default_factory=list, description="--set KEY=VALUE over the base")
    out: str = Field(description="output directory, relative to the spec")
    max_sim_s: float = Field(3600.0, gt=0, le=86_400, description="simulated-time limit a run")
    metrics: list[str] = Field(
        default_factory=list, description="summary metrics in the table (default: all)"
    )
    log_level: Literal["debug", "info", "warning", "error", "critical"] = "error"

    @field_validator("metrics")
    @classmethod
    def _metrics(cls, v: list[str]) -> list[str]:
        unknown = [m for m in v if m not in METRICS]
        if unknown:
            raise ValueError(f"unknown metric {unknown[0]!r}; allowed: {', '.join(METRICS)}")
        return v


class SweepSpec(StrictModel):
    """A whole spec file: ``[sweep]``, ``[axes]``, optional ``[[arms]]`` and ``[tune]``."""

    sweep: SweepSection
    axes: Axes = Field(default_factory=Axes)
    arms: list[Arm] = Field(default_factory=list)
    tune: dict[str, Any] | None = Field(None, description="rovapp tune's table (TuneSection)")

    @field_validator("arms")
    @classmethod
    def _arm_names(cls, v: list[Arm]) -> list[Arm]:
        names = [a.name for a in v]
        if len(set(names)) != len(names):
            raise ValueError(f"arm names must be unique, got {names}")
        return v


def load_spec(path: Path, sets: Sequence[str] = ()) -> SweepSpec:
    """Read and validate a spec file, with ``--spec-set KEY=VALUE`` values over it.

    The sets are config layers (:mod:`rovapp.config_layers`): ``tune.trials=2`` or
    ``sweep.max_sim_s=60`` for a pilot of a shipped spec. ``[tune]`` is checked by rovapp tune.

    Raises:
        ConfigError: naming ``path`` (or the ``--spec-set``), the key, the bad value and the
            rule (exit status 2).
    """
    over = [parse_set(s, "--spec-set") for s in sets]
    layered = merge_layers([Layer(str(path), read_toml(path)), *over])
    try:
        return SweepSpec.model_validate(layered.data)
    except ValidationError as exc:
        raise format_validation_error(
            str(path), exc, model=SweepSpec, source_of=layered.source_of
        ) from None


def resolve(spec_path: Path, relative: str) -> Path:
    """A path of the spec, relative to the spec file's directory.

    Absolute paths and ``package:NAME`` (a file shipped in rovapp, :mod:`rovapp.packaged`)
    are left as they are.
    """
    if relative.startswith(PACKAGE_PREFIX):
        return Path(relative)
    p = Path(relative).expanduser()
    return p if p.is_absolute() else spec_path.parent / p


def check_out(spec_path: Path, out: Path) -> Path:
    """The output directory, which must not be a file.

    Raises:
        ConfigError: ``out`` exists and is not a directory.
    """
    if out.exists() and not out.is_dir():
        raise ConfigError(
            str(spec_path), f"sweep.out = {str(out)!r}: exists and is not a directory"
        )
    return out
