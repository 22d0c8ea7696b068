"""The unit passes the CI check; messages encode to JSON matching their derived schemas."""

from __future__ import annotations

import configparser
import shutil
import subprocess
from pathlib import Path

import pytest

from rovapp.messages import ArbiterDebug, FusedCommand, SensorHealth, SensorState
from rovapp.ops.encoding import builtin_topics, json_schema, select_topics, to_jsonable
from rovapp.ops.runtime import summary_line
from rovapp.ops.status import format_status

REPO = Path(__file__).resolve().parents[2]
UNIT = REPO / "systemd" / "rovapp.service"


def _unit() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read(UNIT)
    return parser


def test_unit_declares_the_contract() -> None:
    svc = _unit()["Service"]
    assert svc["Type"] == "notify" and svc["Restart"] == "on-failure"
    assert svc["ExecStart"] == (
        "/opt/rovapp/venv/bin/rovapp run --config /etc/rovapp/config.toml"
        " --config-dir /etc/rovapp/config.d"
    )
    assert svc["RestartPreventExitStatus"] == "2"  # a config error is not restarted
    assert svc["DevicePolicy"] == "closed" and "PrivateDevices" not in svc
    assert svc["SupplementaryGroups"] == "dialout i2c"
    for key in ("StateDirectory", "LogsDirectory", "ConfigurationDirectory", "RuntimeDirectory"):
        assert svc[key] == "rovapp"
    assert _unit()["Unit"]["StartLimitBurst"]


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="needs systemd-analyze")
def test_check_script_passes_and_rejects_a_weak_unit(tmp_path: Path) -> None:
    script = REPO / "scripts" / "check-systemd.sh"
    ok = subprocess.run(["bash", str(script)], capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr
    assert "verify: clean" in ok.stdout and "Overall exposure level" in ok.stdout
    weak = tmp_path / "rovapp.service"
    keep = ("[", "Description", "Type", "ExecStart", "WantedBy")
    weak.write_text("\n".join(x for x in UNIT.read_text().splitlines() if x.startswith(keep)))
    bad = subprocess.run(["bash", str(script), str(weak)], capture_output=True, check=False)
    assert bad.returncode != 0


def test_messages_encode_as_their_schema_says() -> None:
    debug = ArbiterDebug(1.0, {"r": 0.5}, {"depth": float("inf")}, FusedCommand(1.0, yaw=-0.2))
    data = to_jsonable(debug)
    schema = json_schema(ArbiterDebug)
    assert set(schema["required"]) == set(data)
    assert data["activations"] == {"depth": None} and data["fused"]["yaw"] == -0.2
    health = json_schema(SensorHealth)["properties"]
    assert health["state"]["enum"] == [s.value for s in SensorState]
    assert {"anyOf"} <= set(health["last_age_s"])
    for topic in builtin_topics():
        assert json_schema(topic.type)["title"] == topic.type.__name__


def test_topic_selection() -> None:
    names = [t.name for t in select_topics(["sensors.*", "arbiter.fused"], builtin_topics())]
    assert "sensors.sonar" in names and "arbiter.fused" in names and "arbiter.debug" not in names
    assert select_topics(["nothing.*"], builtin_topics()) == []  # a pattern may match nothing
    lifecycle = {t.name for t in select_topics(["mission.*"], builtin_topics())}
    assert lifecycle == {"mission.lifecycle", "mission.commands"}


def test_status_text_and_summary() -> None:
    answer = {
        "mode": "GUIDED",
        "armed": False,
        "vehicle": {"link_up": True, "age_s": 0.4},
        "behaviours": {"active": ["edge"], "activations": {"edge": 0.8, "depth": 0.0}},
        "mission": {"wall": 2},
        "sensors": {
            "ping": {"state": "degraded", "rate_hz": 9.5, "last_age_s": 0.1, "timeouts": 3}
        },
    }
    text = format_status(answer)
    assert "mode: GUIDED   armed: no   link: up" in text
    assert "behaviours: edge" in text and "timeouts 3" in text and '"wall": 2' in text
    assert summary_line(answer) == ("running: mode GUIDED, disarmed, sensors ok 0/1, active edge")


def test_docs_ops_config_spells_out_every_default() -> None:
    import tomllib

    from rovapp.ops.config import OpsConfig

    data = tomllib.loads((REPO / "docs" / "ops-config.toml").read_text(encoding="utf-8"))
    written = OpsConfig.model_validate(data["ops"])
    assert written == OpsConfig()
    for section, values in OpsConfig().model_dump().items():
        assert set(data["ops"][section]) == set(values), section


def test_the_docs_read_the_recordings_with_sudo() -> None:
    """The recorder creates its directory under the unit's ``UMask=0077``, so it is 0700 and
    the service user's: a command that reads it without sudo fails (issue 20's runbook)."""
    assert _unit()["Service"]["UMask"] == "0077"
    reading = []
    for doc in [*sorted((REPO / "docs").glob("*.md")), REPO / "README.md"]:
        block = False
        for number, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1):
            if line.startswith("```"):
                block = not block
            elif block and "/var/lib/rovapp/recordings" in line and not line.startswith("#"):
                reading.append((f"{doc.name}:{number}", line))
    assert reading  # the runbook shows how to list and copy them
    assert [(where, line) for where, line in reading if "sudo " not in line] == []
