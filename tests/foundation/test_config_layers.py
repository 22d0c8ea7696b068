"""Config layering: overlay files, --set, the drop-in directory; merged, traced, validated."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from rovapp.cli import build_parser, main
from rovapp.commands._common import config_spec
from rovapp.config_layers import (
    ConfigSpec,
    Layer,
    drop_in_files,
    load_layered,
    merge_layers,
    parse_set,
)
from rovapp.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "config.toml"


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def test_tables_merge_key_by_key_and_arrays_are_replaced() -> None:
    base = Layer("a.toml", {"app": {"log_level": "info", "control_trigger": ["x", "y"]}, "v": 1})
    over = Layer("b.toml", {"app": {"control_trigger": ["z"]}, "sim": {"seed": 3}})
    merged = merge_layers([base, over])
    assert merged.data == {
        "app": {"log_level": "info", "control_trigger": ["z"]},
        "v": 1,
        "sim": {"seed": 3},
    }
    assert merged.set_by(["app", "log_level"]) == "a.toml"
    assert merged.set_by(["app", "control_trigger", 0]) == "b.toml"  # an index: the array's
    assert merged.set_by(["app", "log_format"]) is None  # nobody: a default
    assert merged.origin(["app"]) == "a.toml + b.toml"  # a table: who wrote inside it
    assert base.data["app"]["control_trigger"] == ["x", "y"]  # layers are not mutated


def test_a_value_replacing_a_table_forgets_the_tables_origins() -> None:
    merged = merge_layers(
        [
            Layer("a.toml", {"arbiter": {"stick_deadband": {"sway": 0.1, "yaw": 0.05}}}),
            Layer("b.toml", {"arbiter": {"stick_deadband": 7}}),
        ]
    )
    assert merged.data["arbiter"]["stick_deadband"] == 7
    assert merged.origins == {("arbiter", "stick_deadband"): "b.toml"}


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("app.log_level=debug", "debug"),  # not TOML: a bare string
        ('app.log_level="debug"', "debug"),
        ("app.control_rate_hz=10", 10),
        ("app.control_rate_hz = 12.5", 12.5),
        ("app.control_trigger=[]", []),
        ("x.flag=true", True),
        ("x.text=a=b", "a=b"),  # only the first = splits
        ("x.t={ a = 1 }", {"a": 1}),
    ],
)
def test_set_values_are_toml_with_a_bare_string_fallback(text: str, value: object) -> None:
    layer = parse_set(text)
    key = text.partition("=")[0].strip().split(".")
    assert layer.source == f"--set {text}"
    assert layer.data == {key[0]: {key[1]: value}}


@pytest.mark.parametrize("text", ["app.log_level", "=1", "app..x=1", "app x=1", ".a=1", "a.b c=1"])
def test_bad_set_syntax_is_a_config_error(text: str) -> None:
    with pytest.raises(ConfigError, match=r"expected KEY=VALUE") as info:
        parse_set(text)
    assert info.value.file == f"--set {text}"


@pytest.mark.parametrize(
    ("text", "data"),
    [
        ('axes."safety.x"=1', {"axes": {"safety.x": 1}}),
        ("a.'b c'.d=2", {"a": {"b c": {"d": 2}}}),
        ('"a".b = x', {"a": {"b": "x"}}),
    ],
)
def test_set_keys_may_have_quoted_parts_as_in_toml(text: str, data: object) -> None:
    assert parse_set(text).data == data


@pytest.mark.parametrize("text", ['a."b=1', "a.b\n=1", "a #=1", "[a]=1"])
def test_a_set_key_that_toml_does_not_read_as_one_key_is_refused(text: str) -> None:
    with pytest.raises(ConfigError, match=r"expected KEY=VALUE"):
        parse_set(text, "--spec-set")


def test_drop_ins_are_read_in_name_order_skipping_others(tmp_path: Path) -> None:
    d = tmp_path / "config.d"
    for name in ("20-b.toml", "10-a.toml", "README", ".hidden.toml", "x.toml.bak", "09.toml"):
        write(d, name, "")
    (d / "sub.toml").mkdir()
    assert [p.name for p in drop_in_files(d)] == ["09.toml", "10-a.toml", "20-b.toml"]
    with pytest.raises(ConfigError, match="config directory not found"):
        drop_in_files(tmp_path / "nowhere")
    with pytest.raises(ConfigError, match="not a directory"):
        drop_in_files(d / "README")


def test_later_layers_win_files_then_drop_ins_then_set(tmp_path: Path) -> None:
    over = write(tmp_path, "over.toml", '[app]\nlog_level = "debug"\nready_timeout_s = 5.0\n')
    d = tmp_path / "config.d"
    write(d, "10-a.toml", "[app]\nready_timeout_s = 7.0\ncontrol_rate_hz = 30.0\n")
    write(d, "20-b.toml", "[app]\ncontrol_rate_hz = 40.0\n")
    spec = ConfigSpec((SHIPPED, over), ("app.control_rate_hz=50",), d)
    layers = load_layered(spec)
    app = layers.loaded.root.app
    assert (app.log_level, app.ready_timeout_s, app.control_rate_hz) == ("debug", 7.0, 50.0)
    layered = layers.layered
    assert layered.layers == (
        str(SHIPPED),
        str(over),
        str(d / "10-a.toml"),
        str(d / "20-b.toml"),
        "--set app.control_rate_hz=50",
    )
    assert layered.set_by(["app", "log_level"]) == str(over)
    assert layered.set_by(["app", "ready_timeout_s"]) == str(d / "10-a.toml")
    assert layered.set_by(["mission", "direction"]) == str(SHIPPED)
    assert layers.loaded.path == str(SHIPPED)  # the main file names the whole config


def _error(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(list(argv)) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err  # one message, no traceback
    return lines[0]


@pytest.mark.parametrize(
    ("overlay", "fragments"),
    [
        ("[app\n", ["invalid TOML", "line 1"]),
        (
            '[app]\nlog_levle = "x"\n',
            ["app.log_levle = 'x'", "unknown key", "allowed keys: log_level"],
        ),
        ('[app]\ncontrol_rate_hz = "fast"\n', ["app.control_rate_hz = 'fast'", "valid number"]),
        (
            "[app]\ncontrol_rate_hz = 500\n",
            ["app.control_rate_hz = 500", "less than or equal to 200"],
        ),
        (
            "[behaviours.depth]\nmax_age_s = -1\n",
            ["behaviours.depth.max_age_s = -1", "greater than 0"],
        ),
        (
            '[behaviours.depth]\nplugin = "nope"\n',
            ["behaviours.depth.plugin = 'nope'", "installed:"],
        ),
        (
            '[[arbiter.extra_rules.x]]\nif = { yaw = "small" }\nthen = { cruise = 2.0 }\n',
            ["arbiter.extra_rules.x.0 = {", "activation of 'cruise' must be in [0, 1], got 2.0"],
        ),
    ],
    ids=["bad-toml", "unknown-key", "bad-type", "rule", "plugin-rule", "plugin-name", "arbiter"],
)
def test_a_bad_overlay_file_is_named_with_key_value_and_rule(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], overlay: str, fragments: list[str]
) -> None:
    path = write(tmp_path, "overlay.toml", overlay)
    message = _error(capsys, "config", "check", str(SHIPPED), str(path))
    assert message.startswith(f"rovapp: error: {path}: "), message
    for fragment in fragments:
        assert fragment in message, message


def test_a_bad_drop_in_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "config.d"
    write(d, "10-ok.toml", '[app]\nlog_level = "debug"\n')
    bad = write(d, "20-bad.toml", "[app]\nready_timeout_s = 0\n")
    message = _error(capsys, "config", "check", str(SHIPPED), "--config-dir", str(d))
    assert message == f"rovapp: error: {bad}: app.ready_timeout_s = 0: allowed: greater than 0"
    gone = tmp_path / "gone"
    message = _error(capsys, "config", "check", str(SHIPPED), "--config-dir", str(gone))
    assert message == f"rovapp: error: {gone}: config directory not found"


@pytest.mark.parametrize(
    ("assignment", "fragments"),
    [
        ("app.log_level=loud", ["app.log_level = 'loud'", "'debug', 'info', 'warning' or 'error'"]),
        ("app.nope=1", ["app.nope = 1", "unknown key"]),
        ("sim.seed=[1", ["sim.seed = '[1'", "valid integer"]),  # not TOML: a string, refused
        ("app.log_level", ["expected KEY=VALUE"]),
    ],
)
def test_a_bad_set_is_named(
    capsys: pytest.CaptureFixture[str], assignment: str, fragments: list[str]
) -> None:
    message = _error(capsys, "config", "check", str(SHIPPED), "--set", assignment)
    assert message.startswith(f"rovapp: error: --set {assignment}: "), message
    for fragment in fragments:
        assert fragment in message, message


def test_problems_in_two_layers_name_both(tmp_path: Path) -> None:
    a = write(tmp_path, "a.toml", "[app]\nready_timeout_s = 0\n")
    b = write(tmp_path, "b.toml", "[app]\ncontrol_rate_hz = 0\n")
    with pytest.raises(ConfigError) as info:
        load_layered(ConfigSpec((SHIPPED, a, b)))
    # in the models' field order: control_rate_hz (from b) before ready_timeout_s (from a)
    assert info.value.file == str(b)
    assert info.value.message.startswith("app.control_rate_hz = 0: ")
    assert f"\n  {a}: app.ready_timeout_s = 0: " in info.value.message


def test_a_check_across_keys_of_two_layers_names_both(tmp_path: Path) -> None:
    over = write(tmp_path, "over.toml", "[arbiter.inputs.yaw]\nfull = 1.0\n")  # start is 3.0
    with pytest.raises(ConfigError) as info:
        load_layered(ConfigSpec((SHIPPED, over)))
    assert info.value.file == f"{SHIPPED} + {over}"
    assert "arbiter.inputs.yaw = {" in info.value.message
    assert "full must be greater than start" in info.value.message


def test_the_shipped_config_alone_still_names_itself(tmp_path: Path) -> None:
    text = SHIPPED.read_text(encoding="utf-8").replace(
        "control_rate_hz = 20.0", "control_rate_hz = 0"
    )
    path = write(tmp_path, "config.toml", text)
    with pytest.raises(ConfigError) as info:
        load_layered(ConfigSpec((path,)))
    assert str(info.value).startswith(f"{path}: app.control_rate_hz = 0: allowed: greater than")


@pytest.mark.parametrize(
    "command", ["run", "demo", "sim", "replay", "bench", "config check", "config show"]
)
def test_every_config_command_takes_the_layers(command: str, tmp_path: Path) -> None:
    extra = ["rec.mcap"] if command == "replay" else []
    argv = [
        *command.split(),
        *extra,
        *(
            ["a.toml", "b.toml"]
            if command.startswith("config")
            else ["-c", "a.toml", "--config", "b.toml"]
        ),
        "--config-dir",
        str(tmp_path),
        "--set",
        "app.log_level=debug",
        "--set",
        "sim.seed=2",
    ]
    args = build_parser().parse_args(argv)
    spec = config_spec(args)
    assert spec == ConfigSpec(
        (Path("a.toml"), Path("b.toml")), ("app.log_level=debug", "sim.seed=2"), tmp_path
    )


def test_defaults_come_from_the_environment(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("ROVAPP_CONFIG", "/etc/x/config.toml")
    monkeypatch.setenv("ROVAPP_CONFIG_DIR", str(tmp_path))
    spec = config_spec(build_parser().parse_args(["run"]))
    assert spec == ConfigSpec((Path("/etc/x/config.toml"),), (), tmp_path)
    # rovapp sim reads no file unless given one: the defaults
    monkeypatch.delenv("ROVAPP_CONFIG_DIR")
    assert config_spec(build_parser().parse_args(["sim"])) == ConfigSpec()


def test_demo_and_sim_refuse_a_bad_set_before_running(capsys: pytest.CaptureFixture[str]) -> None:
    message = _error(capsys, "demo", "-c", str(SHIPPED), "--set", "mission.circuits_per_depth=0")
    assert message.startswith("rovapp: error: --set mission.circuits_per_depth=0: mission.")
    message = _error(capsys, "sim", "--set", "sim.endpoints.ping1d_port=70000")
    assert "--set sim.endpoints.ping1d_port=70000: sim.endpoints.ping1d_port = 70000" in message


def test_config_show_names_each_values_source(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    over = write(
        tmp_path, "over.toml", '[app]\nlog_level = "debug"\n[behaviours.depth]\nmax_age_s = 1.5\n'
    )
    assert main(["config", "show", str(SHIPPED), str(over), "--set", "app.control_rate_hz=25"]) == 0
    out = capsys.readouterr().out
    lines = {line.split(" = ")[0]: line for line in out.splitlines() if " = " in line}
    assert lines["log_level"].endswith(f"# {over}")
    assert lines["control_rate_hz"].startswith("control_rate_hz = 25")
    assert lines["control_rate_hz"].endswith("# --set app.control_rate_hz=25")
    assert f"max_age_s = 1.5                          # {over}" in out
    assert lines["log_format"].endswith(f"# {SHIPPED}")  # the main file sets it too
    shown = tomllib.loads(out)  # itself a config: it validates to the same values
    reread = write(tmp_path, "shown.toml", out)
    again = load_layered(ConfigSpec((reread,)))
    assert shown["app"]["control_rate_hz"] == again.loaded.root.app.control_rate_hz == 25.0
    assert (
        again.loaded.effective()
        == load_layered(ConfigSpec((SHIPPED, over), ("app.control_rate_hz=25",))).loaded.effective()
    )


def test_config_show_marks_defaults_and_describes_fields(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    small = write(tmp_path, "small.toml", '[vehicle]\nconnection = "udpin:127.0.0.1:14550"\n')
    assert main(["config", "show", str(small), "--describe"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("control_rate_hz = "))
    assert "# default | control-loop rate" in line and "allowed: >= 1, <= 200" in line
    line = next(x for x in out.splitlines() if x.startswith("log_level = "))
    assert 'allowed: one of "debug", "info", "warning", "error"' in line
    assert f"# {small}" in next(x for x in out.splitlines() if x.startswith("connection = "))


def test_config_show_section_plugins_and_wrong_sections(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["config", "show", str(SHIPPED), "--section", "behaviours"]) == 0
    out = capsys.readouterr().out
    assert "[behaviours.depth]" in out and "[app]" not in out
    assert 'plugin = "depth"' in out
    assert main(["config", "show", str(SHIPPED), "--section", "sim.endpoints"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[2] == "[sim.endpoints]"
    message = _error(capsys, "config", "show", str(SHIPPED), "--section", "behaviour")
    assert "--section behaviour: no such section; sections: app, vehicle, ops, sim" in message
    assert "behaviours" in message


def test_the_service_ends_with_one_failed_line_naming_the_bad_drop_in(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = tmp_path / "config.d"
    bad = write(d, "50-plugin.toml", "[behaviours.depth]\nmax_age_s = 0\n")
    assert main(["run", "-c", str(SHIPPED), "--config-dir", str(d)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (line,) = [x for x in err.splitlines() if "failed" in x]
    assert f"{bad}: behaviours.depth.max_age_s = 0: allowed: greater than 0" in line
