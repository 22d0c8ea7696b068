"""install-service against a temporary root: idempotent, upgrades, never replaces a config."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pytest

from rovapp.commands import install_service
from rovapp.errors import UsageError
from rovapp.ops.install import Installer, InstallSource

REPO = Path(__file__).resolve().parents[2]


def _snapshot(root: Path) -> dict[str, tuple[str, int, str]]:
    out = {}
    for path in sorted(root.rglob("*")):
        rel = str(path.relative_to(root))
        if path.is_symlink():
            out[rel] = ("link", 0, str(path.readlink()))
        elif path.is_file():
            out[rel] = ("file", path.stat().st_mode & 0o7777, path.read_text(encoding="utf-8"))
        else:
            out[rel] = ("dir", 0, "")
    return out


@pytest.fixture
def source(tmp_path: Path) -> Path:
    """A minimal rovapp checkout: pyproject, package, unit, config, docs."""
    src = tmp_path / "src"
    (src / "rovapp").mkdir(parents=True)
    (src / "systemd").mkdir()
    (src / "docs").mkdir()
    (src / "pyproject.toml").write_text('[project]\nname = "rovapp"\nversion = "1.0.0"\n')
    (src / "rovapp" / "__init__.py").write_text('"""rovapp."""\n')
    shutil.copy(REPO / "systemd" / "rovapp.service", src / "systemd" / "rovapp.service")
    shutil.copy(REPO / "config.toml", src / "config.toml")
    (src / "docs" / "deploy.md").write_text("# Deploy\n")
    (src / "docs" / "runbook.md").write_text("# Runbook\n")
    return src


@pytest.fixture
def root(tmp_path: Path) -> Path:
    """A target root with a Pi-like /etc/group (dialout exists, i2c does not)."""
    r = tmp_path / "root"
    (r / "etc").mkdir(parents=True)
    (r / "etc" / "group").write_text("root:x:0:\ndialout:x:20:pi\n")
    (r / "etc" / "passwd").write_text("root:x:0:0:root:/root:/bin/bash\n")
    return r


def _install(src: Path, root: Path) -> Installer:
    installer = Installer(InstallSource.from_checkout(src), root)
    installer.run()
    return installer


def test_first_install_lays_out_the_tree_and_records_commands(source: Path, root: Path) -> None:
    report = _install(source, root).report
    commands = [" ".join(c) for c in report.commands]
    assert "groupadd --system rovapp" in commands
    assert "groupadd --system i2c" in commands
    assert "groupadd --system dialout" not in commands  # it exists already
    assert any(c.startswith("useradd --system --gid rovapp --groups dialout,i2c") for c in commands)
    assert "python3 -m venv /opt/rovapp/venv" in commands
    assert f"/opt/rovapp/venv/bin/pip install --upgrade {source.resolve()}" in commands
    assert commands[-2:] == ["systemctl daemon-reload", "systemctl enable rovapp.service"]
    assert "systemctl try-restart rovapp.service" not in commands  # nothing runs yet
    unit = root / "etc/systemd/system/rovapp.service"
    assert unit.read_bytes() == (source / "systemd/rovapp.service").read_bytes()
    assert (root / "etc/systemd/system/multi-user.target.wants/rovapp.service").is_symlink()
    config = root / "etc/rovapp/config.toml"
    assert config.read_bytes() == (source / "config.toml").read_bytes()
    assert config.stat().st_mode & 0o777 == 0o640
    assert (root / "usr/local/bin/rovapp").readlink() == Path("/opt/rovapp/venv/bin/rovapp")
    assert (root / "opt/rovapp/docs/runbook.md").read_text() == "# Runbook\n"
    passwd = (root / "etc/passwd").read_text()
    assert "rovapp:x:" in passwd and ":/var/lib/rovapp:/usr/sbin/nologin" in passwd
    group = (root / "etc/group").read_text()
    assert "dialout:x:20:pi,rovapp" in group and "i2c:x:" in group


def test_second_run_changes_nothing(source: Path, root: Path) -> None:
    _install(source, root)
    before = _snapshot(root)
    second = _install(source, root).report
    assert second.commands == []
    assert not second.changed, [str(c) for c in second.changes if c.action != "keep"]
    assert _snapshot(root) == before


def test_upgrade_replaces_unit_and_package_but_never_an_edited_config(
    source: Path, root: Path
) -> None:
    _install(source, root)
    config = root / "etc/rovapp/config.toml"
    edited = config.read_text() + '\n# tuned on the vehicle\n[sensors.ping1d]\nplugin = "x"\n'
    config.write_text(edited)
    unit_src = source / "systemd/rovapp.service"
    unit_src.write_text(unit_src.read_text().replace("WatchdogSec=5s", "WatchdogSec=4s"))
    (source / "pyproject.toml").write_text('[project]\nname = "rovapp"\nversion = "1.1.0"\n')
    (source / "config.toml").write_text((source / "config.toml").read_text() + "# new default\n")

    report = _install(source, root).report
    commands = [" ".join(c) for c in report.commands]
    assert f"/opt/rovapp/venv/bin/pip install --upgrade {source.resolve()}" in commands
    assert "systemctl daemon-reload" in commands
    assert commands[-1] == "systemctl try-restart rovapp.service"
    assert not any(c.startswith(("useradd", "groupadd", "python3 -m venv")) for c in commands)
    assert "WatchdogSec=4s" in (root / "etc/systemd/system/rovapp.service").read_text()
    assert config.read_text() == edited
    dist = root / "etc/rovapp/config.toml.dist"
    assert dist.read_text().endswith("# new default\n")
    assert any("config.toml.dist" in n for n in report.notes)
    assert '"version": "1.1.0"' in (root / "opt/rovapp/install.json").read_text()
    # ... and the upgraded tree is stable again.
    assert _install(source, root).report.commands == []


def test_dry_run_touches_nothing(source: Path, root: Path) -> None:
    before = _snapshot(root)
    installer = Installer(InstallSource.from_checkout(source), root, dry_run=True)
    report = installer.run()
    assert report.changed and report.commands
    assert _snapshot(root) == before


def test_not_a_checkout_is_a_usage_error(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="not a rovapp checkout"):
        InstallSource.from_checkout(tmp_path)


def _handler_args(source: Path, root: Path, *, dry_run: bool) -> argparse.Namespace:
    """``rovapp install-service --source SOURCE --root ROOT [--dry-run]``, parsed."""
    return argparse.Namespace(
        source=source,
        wheel=None,
        root=root,
        dry_run=dry_run,
        restart=True,
        python="python3",
        wheelhouse=None,
        force=False,
    )


def test_command_handler_prints_recorded_commands(
    source: Path, root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = _handler_args(source, root, dry_run=False)
    assert install_service.run(args) == 0
    out = capsys.readouterr().out
    assert "commands recorded (not run):" in out and "systemctl enable rovapp.service" in out
    assert install_service.run(args) == 0
    assert "nothing to do: already installed" in capsys.readouterr().out


def test_the_last_line_says_what_happened_and_a_dry_run_never_says_done(
    source: Path, root: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 20: ``--dry-run`` ended with "done" although nothing had been changed."""
    args = _handler_args(source, root, dry_run=True)
    before = _snapshot(root)
    assert install_service.run(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == "dry run: nothing was changed" and _snapshot(root) == before
    assert not [line for line in lines if line.strip() in ("done", "installed")]
    args.dry_run = False
    assert install_service.run(args) == 0
    version = InstallSource.from_checkout(source).version
    assert capsys.readouterr().out.splitlines()[-1] == f"installed rovapp {version}"
    args.dry_run = True  # installed already: the dry run has nothing to plan either
    assert install_service.run(args) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "nothing to do: already installed"


@pytest.mark.parametrize("where", ["shipped", "installed"])
def test_a_config_that_starts_immediately_is_refused_before_anything_changes(
    source: Path, root: Path, where: str
) -> None:
    if where == "installed":
        _install(source, root)
        target = root / "etc/rovapp/config.toml"
    else:
        target = source / "config.toml"
    target.write_text(target.read_text().replace('start = "operator"', 'start = "immediate"'))
    before = _snapshot(root)
    with pytest.raises(UsageError, match=r"app.start = .immediate.: the installed service"):
        _install(source, root)
    assert _snapshot(root) == before


def test_rovapp_run_under_systemd_refuses_immediate() -> None:
    from rovapp.commands.run import check_service_start
    from rovapp.errors import ConfigError

    check_service_start("c.toml", "immediate", {})  # a simulator run by hand: fine
    check_service_start("c.toml", "operator", {"INVOCATION_ID": "abc"})
    with pytest.raises(ConfigError, match="refused under systemd"):
        check_service_start("c.toml", "immediate", {"INVOCATION_ID": "abc"})


def test_the_unit_reads_the_config_and_the_drop_ins_the_installer_lays_out(
    source: Path, root: Path
) -> None:
    from rovapp.ops.install import InstallLayout

    layout = InstallLayout()
    unit = (REPO / "systemd" / "rovapp.service").read_text(encoding="utf-8")
    exec_start = next(line for line in unit.splitlines() if line.startswith("ExecStart="))
    argv = exec_start.removeprefix("ExecStart=").split()
    assert argv[argv.index("--config") + 1] == str(layout.config)
    assert argv[argv.index("--config-dir") + 1] == str(layout.drop_in_dir)
    assert f"Environment=ROVAPP_CONFIG_DIR={layout.drop_in_dir}" in unit
    report = _install(source, root).report
    drop_ins = root / str(layout.drop_in_dir).lstrip("/")
    assert drop_ins.is_dir() and drop_ins.stat().st_mode & 0o777 == 0o750
    assert ["chown", "root:rovapp", str(layout.drop_in_dir)] in report.commands
    # an operator's overlay stays; a second run changes nothing
    (drop_ins / "50-tuning.toml").write_text('[app]\nlog_level = "debug"\n')
    again = _install(source, root).report
    assert not again.changed and again.commands == []
    assert (drop_ins / "50-tuning.toml").read_text() == '[app]\nlog_level = "debug"\n'


def test_a_drop_in_that_starts_immediately_is_refused(source: Path, root: Path) -> None:
    _install(source, root)
    drop_ins = root / "etc/rovapp/config.d"
    (drop_ins / "10-sim.toml").write_text('[app]\nstart = "immediate"\n')
    with pytest.raises(UsageError, match=r"10-sim\.toml: app\.start = 'immediate'"):
        _install(source, root)
    # a later drop-in setting it back is what the service runs with: accepted
    (drop_ins / "20-back.toml").write_text('[app]\nstart = "operator"\n')
    _install(source, root)


def _pip(installer: Installer) -> list[str]:
    [argv] = [c for c in installer.report.commands if c[0].endswith("/bin/pip")]
    return argv


def test_same_version_other_contents_is_refused_unless_forced(source: Path, root: Path) -> None:
    # pip keeps an installed version's files: an "upgrade" to the same version would leave the
    # old code running while the installer reported an upgrade. Refused, or forced explicitly.
    _install(source, root)
    (source / "rovapp" / "__init__.py").write_text('"""rovapp, changed but not re-versioned."""\n')
    with pytest.raises(
        UsageError, match=r"1\.0\.0 is already installed from other contents.*--force"
    ):
        _install(source, root)
    forced = Installer(InstallSource.from_checkout(source), root, force=True)
    forced.run()
    assert _pip(forced)[:5] == [
        "/opt/rovapp/venv/bin/pip",
        "install",
        "--upgrade",
        "--force-reinstall",
        "--no-deps",
    ]
    assert "reinstall 1.0.0 (--force)" in {c.detail for c in forced.report.changes}


def test_a_new_version_upgrades_and_a_wheelhouse_installs_offline(
    source: Path, root: Path, tmp_path: Path
) -> None:
    _install(source, root)
    pyproject = source / "pyproject.toml"
    pyproject.write_text(pyproject.read_text().replace("1.0.0", "1.0.1"))
    wheels = tmp_path / "wheels"
    upgrade = Installer(InstallSource.from_checkout(source), root, wheelhouse=wheels)
    upgrade.run()
    argv = _pip(upgrade)
    assert (
        argv[3:6] == ["--no-index", "--find-links", str(wheels)] and "--force-reinstall" not in argv
    )
    assert "upgrade 1.0.0 -> 1.0.1" in {c.detail for c in upgrade.report.changes}


def test_versions_of_a_wheel_and_of_this_checkout(source: Path, tmp_path: Path) -> None:
    wheel = tmp_path / "rovapp-0.1.dev148+g1234abc-py3-none-any.whl"
    wheel.write_bytes(b"not a real wheel")
    assert InstallSource.from_checkout(source, wheel).version == "0.1.dev148+g1234abc"
    # rovapp's own version is dynamic (setuptools-scm): a checkout's comes from git
    version = InstallSource.from_checkout(REPO).version
    assert (version.startswith("0.1") and "+g" in version) or version == "0.1.0", version
