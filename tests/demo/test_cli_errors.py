from __future__ import annotations

from pathlib import Path

import pytest

from rovapp.cli import main


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("version = 1\n[sim.tank]\nlength_x_m = -2\n", "sim.tank.length_x_m = -2"),
        ('version = 1\n[mission]\ndirection = "sideways"\n', "mission.direction = 'sideways'"),
        ("[app\n", "invalid TOML"),
    ],
)
def test_bad_demo_config_is_one_message_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, fragment: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["demo", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert fragment in err
    assert "Traceback" not in err


def test_missing_demo_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--config", str(tmp_path / "none.toml")]) == 2
    assert "file not found" in capsys.readouterr().err
