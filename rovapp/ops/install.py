"""Install or upgrade rovapp as a systemd service on the vehicle, idempotently.

One run brings the machine to the wanted state and does only what is missing or out of date:

1. the groups (``rovapp``, ``dialout``, ``i2c``) and a system user ``rovapp`` without a login;
2. a venv under ``/opt/rovapp`` with rovapp installed from the source (a checkout or a wheel);
   reinstalled only when the source's fingerprint changed (that is the upgrade path);
3. ``/etc/rovapp/config.toml`` from the source's ``config.toml`` **only if absent**: an existing
   config is never touched; when the shipped default differs from it, the default is written next
   to it as ``config.toml.dist`` for comparison; and the drop-in directory
   ``/etc/rovapp/config.d`` (overlays the unit's ``--config-dir`` reads in name order), if absent;
4. the unit ``/etc/systemd/system/rovapp.service`` (replaced when it differs), enabled, and on an
   upgrade the running service restarted (``systemctl try-restart``), unless told not to;
5. ``/usr/local/bin/rovapp`` linked to the venv's CLI (for ``rovapp status``), and the docs the
   unit's ``Documentation=`` names.

With ``root`` set to a directory other than ``/`` every file goes into that tree and the commands
(``useradd``, ``systemctl``, ``pip``…) are recorded instead of run; their effect on the tree is
emulated the way ``useradd --prefix`` and ``systemctl --root`` would apply it (account files,
the ``.wants`` link), so a second run sees the first one's result and changes nothing.

Standard library only, so ``python3 -m rovapp install-service`` works from a fresh checkout.
"""

from __future__ import annotations

import json
import os
import shlex
import tomllib
from collections.abc import Sequence
from pathlib import Path, PurePosixPath

from rovapp.errors import RovappError, UsageError
from rovapp.ops.install_types import (
    Change,
    CommandRunner,
    InstallLayout,
    InstallReport,
    InstallSource,
    RecordingRunner,
    SystemRunner,
)

__all__ = [
    "Change",
    "CommandRunner",
    "InstallLayout",
    "InstallReport",
    "InstallSource",
    "Installer",
    "RecordingRunner",
    "SystemRunner",
]


class Installer:
    """Brings a target root to the installed state.

    Args:
        source: what to install.
        root: the target tree; ``/`` for the real machine.
        layout: paths, user and group names.
        dry_run: only report what would change; touch nothing.
        restart: ``systemctl try-restart`` the service after an upgrade.
        runner: overrides the command runner (default: run for real when ``root`` is ``/``,
            record otherwise).
        wheelhouse: install offline from this directory of wheels (``pip --no-index
            --find-links``: rovapp's and every dependency's, built where there is internet).
        force: reinstall even when the same version is installed with other contents.
    """

    def __init__(
        self,
        source: InstallSource,
        root: Path = Path("/"),
        layout: InstallLayout | None = None,
        *,
        dry_run: bool = False,
        restart: bool = True,
        runner: CommandRunner | None = None,
        wheelhouse: Path | None = None,
        force: bool = False,
    ) -> None:
        self.source = source
        self.wheelhouse = wheelhouse
        self.force = force
        self.root = root
        self.layout = layout or InstallLayout()
        self.dry_run = dry_run
        self.restart = restart
        self.live = root.resolve() == Path("/") and not dry_run
        self.recorder = RecordingRunner()
        self.runner: CommandRunner = runner or (SystemRunner() if self.live else self.recorder)
        self.report = InstallReport()

    # -- helpers ---------------------------------------------------------------------------------
    def _path(self, target: PurePosixPath) -> Path:
        return self.root / str(target).lstrip("/")

    def _command(self, argv: list[str], why: str) -> None:
        self.report.changes.append(Change("run", shlex.join(argv), why))
        self.report.commands.append(argv)
        if not self.dry_run:
            self.runner.run(argv)

    def _write(self, target: PurePosixPath, data: bytes, mode: int, why: str = "") -> bool:
        """Write ``data`` unless the file already holds exactly that; True if it changed."""
        path = self._path(target)
        if (
            path.is_file()
            and not path.is_symlink()
            and path.read_bytes() == data
            and (path.stat().st_mode & 0o7777) == mode
        ):
            self.report.changes.append(Change("keep", str(target)))
            return False
        action = "replace" if path.exists() else "create"
        self.report.changes.append(Change(action, str(target), why))
        if not self.dry_run:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_bytes(data)
            tmp.chmod(mode)
            os.replace(tmp, path)  # atomic: a half-written unit or config never exists
        return True

    def _directory(self, target: PurePosixPath, mode: int, why: str) -> bool:
        """Create the directory ``target`` unless it exists (its contents are never touched)."""
        path = self._path(target)
        if path.is_dir():
            self.report.changes.append(Change("keep", str(target)))
            return False
        self.report.changes.append(Change("create", str(target), why))
        if not self.dry_run:
            path.mkdir(parents=True)
            path.chmod(mode)
        return True

    def _symlink(self, target: PurePosixPath, points_to: PurePosixPath, why: str = "") -> bool:
        path = self._path(target)
        if path.is_symlink() and os.readlink(path) == str(points_to):
            self.report.changes.append(Change("keep", str(target)))
            return False
        if path.exists() and not path.is_symlink():
            msg = f"{target} exists and is not a link; remove it or pick another --cli-link"
            raise UsageError(msg)
        self.report.changes.append(
            Change("replace" if path.is_symlink() else "create", str(target), why)
        )
        if not self.dry_run:
            path.parent.mkdir(parents=True, exist_ok=True)
            if path.is_symlink():
                path.unlink()
            path.symlink_to(str(points_to))
        return True

    # -- accounts (read from the target's files, so --root trees work the same) -------------------
    def _db(self, name: str) -> list[list[str]]:
        path = self._path(PurePosixPath("/etc") / name)
        if not path.is_file():
            return []
        lines = path.read_text(encoding="utf-8").splitlines()
        return [line.split(":") for line in lines if line and not line.startswith("#")]

    def _group_members(self, group: str) -> list[str] | None:
        for row in self._db("group"):
            if row[0] == group:
                return [m for m in (row[3] if len(row) > 3 else "").split(",") if m]
        return None

    def _user_exists(self, user: str) -> bool:
        return any(row[0] == user for row in self._db("passwd"))

    def _emulate_group(self, group: str, members: Sequence[str] = ()) -> None:
        """What ``groupadd``/``usermod -aG`` do to /etc/group, applied to a ``--root`` tree."""
        if self.live or self.dry_run:
            return
        path = self._path(PurePosixPath("/etc/group"))
        rows = self._db("group")
        gids = {int(r[2]) for r in rows if len(r) > 2 and r[2].isdigit()}
        found = False
        for row in rows:
            if row[0] == group:
                found = True
                while len(row) < 4:
                    row.append("")
                have = [m for m in row[3].split(",") if m]
                row[3] = ",".join([*have, *(m for m in members if m not in have)])
        if not found:
            gid = next(g for g in range(999, 100, -1) if g not in gids)
            rows.append([group, "x", str(gid), ",".join(members)])
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("".join(":".join(r) + "\n" for r in rows), encoding="utf-8")

    def _emulate_user(self) -> None:
        if self.live or self.dry_run:
            return
        lay = self.layout
        gid = next(r[2] for r in self._db("group") if r[0] == lay.group)
        uids = {int(r[2]) for r in self._db("passwd") if len(r) > 2 and r[2].isdigit()}
        uid = next(u for u in range(999, 100, -1) if u not in uids)
        path = self._path(PurePosixPath("/etc/passwd"))
        line = f"{lay.user}:x:{uid}:{gid}:rovapp service:{lay.state_dir}:/usr/sbin/nologin\n"
        with path.open("a", encoding="utf-8") as fh:
            fh.write(line)
        for group in lay.device_groups:
            self._emulate_group(group, [lay.user])

    # -- steps ------------------------------------------------------------------------------------
    def _accounts(self) -> None:
        lay = self.layout
        for group in (lay.group, *lay.device_groups):
            if self._group_members(group) is None:
                self._command(["groupadd", "--system", group], "group missing")
                self._emulate_group(group)
        if not self._user_exists(lay.user):
            self._command(
                [
                    "useradd", "--system", "--gid", lay.group,
                    "--groups", ",".join(lay.device_groups),
                    "--home-dir", str(lay.state_dir), "--no-create-home",
                    "--shell", "/usr/sbin/nologin", "--comment", "rovapp service", lay.user,
                ],
                "service user missing",
            )  # fmt: skip
            self._emulate_user()
            return
        missing = [g for g in lay.device_groups if lay.user not in (self._group_members(g) or [])]
        if missing:
            self._command(
                ["usermod", "--append", "--groups", ",".join(missing), lay.user],
                "so `rovapp probe` run as the service user can open the devices",
            )
            for group in missing:
                self._emulate_group(group, [lay.user])

    def _package(self) -> bool:
        lay = self.layout
        cfg = self._path(lay.venv / "pyvenv.cfg")
        if not cfg.is_file():
            self._command([lay.python, "-m", "venv", str(lay.venv)], "no venv yet")
            if not self.live and not self.dry_run:
                cfg.parent.mkdir(parents=True, exist_ok=True)
                cfg.write_text("# emulated by rovapp install-service --root\n", encoding="utf-8")
        stamp_path = self._path(lay.stamp)
        try:
            stamp = json.loads(stamp_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            stamp = {}
        wanted = {
            "package": str(self.source.package),
            "version": self.source.version,
            "fingerprint": self.source.fingerprint,
        }
        if stamp == wanted:
            self.report.changes.append(Change("keep", str(lay.venv), f"rovapp {stamp['version']}"))
            return False
        same_version = stamp and stamp.get("version") == wanted["version"] != "unknown"
        if same_version and not self.force:
            # pip would keep the installed files ("already satisfied") and the old code would
            # go on running while this reported an upgrade: refuse, say what to do
            raise UsageError(
                f"rovapp {wanted['version']} is already installed from other contents (a rebuilt"
                " wheel or a changed, uncommitted checkout): commit to get a new version, or pass"
                " --force to reinstall this one"
            )
        why = (
            "first install"
            if not stamp
            else f"reinstall {wanted['version']} (--force)"
            if same_version
            else f"upgrade {stamp.get('version')} -> {wanted['version']}"
        )
        pip = [str(lay.venv / "bin" / "pip"), "install", "--upgrade"]
        if same_version:
            pip += ["--force-reinstall", "--no-deps"]
        if self.wheelhouse is not None:  # offline: only what the wheelhouse holds
            pip += ["--no-index", "--find-links", str(self.wheelhouse)]
        self._command([*pip, str(self.source.package)], why)
        wanted["version"] = self._verify(wanted["version"])
        self._write(lay.stamp, (json.dumps(wanted, indent=2) + "\n").encode(), 0o644, why)
        return True

    def _verify(self, expected: str) -> str:
        """Read the installed version back from the venv (live runs); returns it.

        Raises:
            RovappError: the venv holds another version than the one just installed.
        """
        runner = self.runner
        if not isinstance(runner, SystemRunner):
            return expected  # commands recorded, not run: nothing installed to read back
        python = str(self.layout.venv / "bin" / "python")
        code = "import importlib.metadata as m; print(m.version('rovapp'))"
        installed = runner.output([python, "-c", code])
        if expected not in ("unknown", installed):
            raise RovappError(
                f"installed rovapp {installed}, expected {expected}: pip kept old files"
            )
        self.report.changes.append(
            Change("check", str(self.layout.venv), f"rovapp {installed} installed")
        )
        return installed

    def _config(self) -> None:
        lay = self.layout
        shipped = self.source.config.read_bytes()
        path = self._path(lay.config)
        if self._directory(lay.drop_in_dir, 0o750, "drop-in overlays (*.toml, read by name)"):
            self._command(["chown", f"root:{lay.group}", str(lay.drop_in_dir)], "service reads it")
        if not path.exists():
            self._write(lay.config, shipped, 0o640, "no config yet")
            self._command(["chown", f"root:{lay.group}", str(lay.config)], "service reads it")
            return
        self.report.changes.append(
            Change("keep", str(lay.config), "existing config never replaced")
        )
        if path.read_bytes() != shipped:
            dist = PurePosixPath(lay.config_dir) / "config.toml.dist"
            if self._write(dist, shipped, 0o644, "the shipped default, for comparison"):
                self.report.notes.append(
                    f"{lay.config} differs from the shipped default; compare with {dist}"
                )

    def _unit(self, upgraded: bool) -> None:
        lay = self.layout
        existed = self._path(lay.unit).is_file()
        unit_changed = self._write(lay.unit, self.source.unit.read_bytes(), 0o644)
        if unit_changed:
            self._command(["systemctl", "daemon-reload"], "unit file changed")
        if not self._path(lay.wants_link).is_symlink():
            self._command(["systemctl", "enable", lay.unit_name], "start at boot")
            if not self.live and not self.dry_run:
                link = self._path(lay.wants_link)
                link.parent.mkdir(parents=True, exist_ok=True)
                link.symlink_to(str(lay.unit))
        if existed and (upgraded or unit_changed) and self.restart:
            self._command(["systemctl", "try-restart", lay.unit_name], "run the new version")

    def run(self) -> InstallReport:
        """Apply (or, in a dry run, plan) every step; returns what changed.

        Raises:
            UsageError: installing onto ``/`` without root privileges.
            RovappError: a command failed.
        """
        if self.live and os.geteuid() != 0:
            msg = "installing the service needs root: run it with sudo (or use --root DIR)"
            raise UsageError(msg)
        lay = self.layout
        # before anything changes: the config the service will run with starts for an operator
        installed = self._path(lay.config)
        drop_ins = self._path(lay.drop_in_dir)
        note = _check_start(
            installed if installed.exists() else self.source.config,
            sorted(drop_ins.glob("*.toml")) if drop_ins.is_dir() else [],
        )
        if note is not None:
            self.report.notes.append(note)
        self._accounts()
        fresh = not self._path(lay.stamp).exists()
        upgraded = self._package() and not fresh
        self._symlink(
            PurePosixPath(lay.cli_link), lay.venv / "bin" / "rovapp", "`rovapp status` on the PATH"
        )
        for doc in self.source.docs:
            self._write(lay.prefix / "docs" / doc.name, doc.read_bytes(), 0o644)
        self._config()
        self._unit(upgraded)
        return self.report


def _check_start(config: Path, drop_ins: Sequence[Path] = ()) -> str | None:
    """The installed service starts only with ``[app] start = "operator"``.

    The config and its drop-ins are read in the service's order; the last ``start`` wins.

    Returns:
        A note when a file cannot be read as TOML (the service's own config check will say
        what is wrong with it; the installer never touches an existing config).

    Raises:
        UsageError: the config asks for ``"immediate"``.
    """
    start, where = "operator", config
    for path in (config, *sorted(drop_ins, key=lambda p: p.name)):
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            return f"{path}: not checked for [app] start (not readable as TOML: {exc})"
        app = data.get("app", {})
        if isinstance(app, dict) and "start" in app:
            start, where = app["start"], path
    if start != "operator":
        msg = (
            f"{where}: app.start = {start!r}: the installed service arms only on an operator "
            'START; set start = "operator" (immediate is for the simulator and tests)'
        )
        raise UsageError(msg)
    return None
