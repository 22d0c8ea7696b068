from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rovapp import __version__
from rovapp.cli import COMMANDS, build_parser, main

ROOT = Path(__file__).resolve().parents[2]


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


def test_a_missing_desk_dependency_is_named_with_the_extra_that_installs_it() -> None:
    # A fresh interpreter in which scikit-learn cannot be imported (as on the vehicle's install).
    code = (
        "import sys; sys.modules['sklearn'] = None\n"
        "from rovapp.cli import main\n"
        "args = ['train', '--data', 'data/sonar_788.csv', '--model', 'elm', '--out', 'x.json']\n"
        "sys.exit(main(args))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        check=False,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert "pip install 'rovapp[train]'" in done.stderr and "sklearn" in done.stderr
