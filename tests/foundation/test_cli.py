from __future__ import annotations

import subprocess
import sys

import pytest

from rovapp import __version__
from rovapp.cli import COMMANDS, build_parser, main


def test_version_via_module() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "rovapp", "--version"], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"rovapp {__version__}"


def test_no_command_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().err


def test_unknown_option_exits_2() -> None:
    with pytest.raises(SystemExit) as info:
        main(["run", "--no-such-flag"])
    assert info.value.code == 2


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_has_help(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args([command, "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert f"rovapp {command}" in out
    assert len(out.splitlines()) >= 3


def test_missing_config_file_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--config", "does-not-exist.toml"]) == 2
    err = capsys.readouterr().err
    assert "does-not-exist.toml: file not found" in err
    assert "Traceback" not in err
