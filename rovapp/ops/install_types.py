"""The installer's vocabulary: target layout, source, command runners, and the report.

Standard library only (see :mod:`rovapp.ops.install`).
"""

from __future__ import annotations

import hashlib
import subprocess
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Protocol

from rovapp.errors import RovappError, UsageError

__all__ = [
    "Change",
    "CommandRunner",
    "InstallLayout",
    "InstallReport",
    "InstallSource",
    "RecordingRunner",
    "SystemRunner",
]


@dataclass(frozen=True)
class InstallLayout:
    """Where things go on the target (absolute paths as seen on the vehicle)."""

    prefix_dir: str = "/opt/rovapp"
    config_dir: str = "/etc/rovapp"
    unit_dir: str = "/etc/systemd/system"
    state_dir: str = "/var/lib/rovapp"
    cli_link: str = "/usr/local/bin/rovapp"
    unit_name: str = "rovapp.service"
    user: str = "rovapp"
    group: str = "rovapp"
    device_groups: tuple[str, ...] = ("dialout", "i2c")
    python: str = "python3"

    @property
    def prefix(self) -> PurePosixPath:
        """The installation prefix."""
        return PurePosixPath(self.prefix_dir)

    @property
    def venv(self) -> PurePosixPath:
        """The venv directory."""
        return self.prefix / "venv"

    @property
    def config(self) -> PurePosixPath:
        """The service's config file."""
        return PurePosixPath(self.config_dir) / "config.toml"

    @property
    def drop_in_dir(self) -> PurePosixPath:
        """The service's drop-in directory: ``*.toml`` overlays read after the config, by name."""
        return PurePosixPath(self.config_dir) / "config.d"

    @property
    def unit(self) -> PurePosixPath:
        """The installed unit file."""
        return PurePosixPath(self.unit_dir) / self.unit_name

    @property
    def wants_link(self) -> PurePosixPath:
        """The link ``systemctl enable`` creates (the unit is ``WantedBy=multi-user.target``)."""
        return PurePosixPath(self.unit_dir) / "multi-user.target.wants" / self.unit_name

    @property
    def stamp(self) -> PurePosixPath:
        """What was installed into the venv, and from where."""
        return self.prefix / "install.json"


@dataclass(frozen=True)
class InstallSource:
    """What to install: a project checkout (or a wheel plus the checkout's unit and config).

    Attributes:
        package: the argument to ``pip install`` (a directory or a wheel file).
        unit: the unit file to install.
        config: the default config, installed only where none exists.
        docs: documentation files copied to ``<prefix>/docs``.
        version: the version being installed.
        fingerprint: a digest of the package's contents; a change means "upgrade".
    """

    package: Path
    unit: Path
    config: Path
    docs: tuple[Path, ...]
    version: str
    fingerprint: str

    @classmethod
    def from_checkout(cls, project: Path, package: Path | None = None) -> InstallSource:
        """Describe the checkout at ``project`` (``package`` overrides what pip installs).

        Raises:
            UsageError: ``project`` is not a rovapp checkout.
        """
        project = project.resolve()
        pyproject = project / "pyproject.toml"
        unit = project / "systemd" / "rovapp.service"
        config = project / "config.toml"
        for needed in (pyproject, unit, config):
            if not needed.is_file():
                msg = f"{project} is not a rovapp checkout: {needed.name} is missing"
                raise UsageError(msg)
        meta = tomllib.loads(pyproject.read_text(encoding="utf-8")).get("project", {})
        if meta.get("name") != "rovapp":
            msg = f"{pyproject} is not rovapp's (project.name = {meta.get('name')!r})"
            raise UsageError(msg)
        target = (package or project).resolve()
        docs = tuple(
            p for p in (project / "docs" / n for n in ("deploy.md", "runbook.md")) if p.is_file()
        )
        if target.is_file() or "version" not in meta:  # a wheel names its own version
            version = _built_version(project, target)
        else:
            version = str(meta["version"])
        return cls(target, unit, config, docs, version, _fingerprint(target))


def _built_version(project: Path, package: Path) -> str:
    """The version pip will install: a wheel's from its file name, a checkout's from git.

    rovapp's version is dynamic (setuptools-scm: every commit a distinct one). A checkout's is
    asked of setuptools-scm if it is importable here; else it is only known once built
    (``"unknown"``: the installer then reads it back from the venv).
    """
    if package.is_file() and package.suffix == ".whl":
        parts = package.name.split("-")
        return parts[1] if len(parts) >= 5 else "unknown"
    try:
        from setuptools_scm import get_version  # noqa: PLC0415 - optional: stdlib-only installer
    except ImportError:
        return "unknown"
    try:
        return str(get_version(root=str(project), fallback_version="0.1.0"))
    except Exception:  # no git, a broken checkout: the venv says after the install
        return "unknown"


def _fingerprint(package: Path) -> str:
    """Digest of a wheel file, or of a checkout's ``pyproject.toml`` and package sources."""
    digest = hashlib.sha256()
    if package.is_file():
        digest.update(package.read_bytes())
        return digest.hexdigest()
    files = [package / "pyproject.toml", *sorted((package / "rovapp").rglob("*"))]
    for path in files:
        if path.is_file() and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(package)).encode() + b"\0")
            digest.update(path.read_bytes())
    return digest.hexdigest()


class CommandRunner(Protocol):
    """Runs (or records) the commands that change system state."""

    def run(self, argv: Sequence[str]) -> None:
        """Run ``argv``; raise :class:`RovappError` if it fails."""
        ...


class SystemRunner:
    """Runs commands for real (on the vehicle, as root)."""

    def run(self, argv: Sequence[str]) -> None:
        """Run ``argv`` with output passed through; raise on a non-zero exit."""
        result = subprocess.run(list(argv), check=False)  # a fixed argv, never a shell
        if result.returncode != 0:
            msg = f"`{' '.join(argv)}` failed with exit status {result.returncode}"
            raise RovappError(msg)

    def output(self, argv: Sequence[str]) -> str:
        """Run ``argv`` and return its standard output, stripped; raise on a non-zero exit."""
        result = subprocess.run(list(argv), check=False, capture_output=True, text=True)
        if result.returncode != 0:
            msg = f"`{' '.join(argv)}` failed with exit status {result.returncode}: {result.stderr}"
            raise RovappError(msg)
        return result.stdout.strip()


@dataclass
class RecordingRunner:
    """Records commands instead of running them (``--root`` and ``--dry-run``)."""

    commands: list[list[str]] = field(default_factory=list)

    def run(self, argv: Sequence[str]) -> None:
        """Append ``argv``."""
        self.commands.append(list(argv))


@dataclass(frozen=True)
class Change:
    """One thing the installer did (or, in a dry run, would do)."""

    action: str  # "create", "replace", "run", "keep"
    target: str
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.action:8} {self.target}" + (f"  ({self.detail})" if self.detail else "")


@dataclass
class InstallReport:
    """The outcome of one run."""

    changes: list[Change] = field(default_factory=list)
    commands: list[list[str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def changed(self) -> bool:
        """True when anything was (or would be) created, replaced or run."""
        return any(c.action != "keep" for c in self.changes)
