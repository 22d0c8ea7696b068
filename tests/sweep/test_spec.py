"""Sweep specs: bad values are one error (file, key, value, rule; exit 2); cell expansion."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from rovapp.cli import main
from rovapp.config import parse_config
from rovapp.sweep.cells import expand, load_base
from rovapp.sweep.spec import Distribution, load_spec
from rovapp.sweep.sweeper import plan
from tests.sweep.conftest import ROOT, SpecWriter


@pytest.mark.parametrize(
    ("body", "fragments"),
    [
        ("[axes]\nnoise = [1.0, -3.0]\n", ["axes.noise = [1.0, -3.0]", "> 0"]),
        ('[axes]\ncontroller = ["lqr"]\n', ["axes.controller.0 = 'lqr'", "'it2'"]),
        ('[axes]\ndirection = ["up"]\n', ["axes.direction.0 = 'up'", "'1-2-3-4'"]),
        (
            "[axes]\nseed = { start = 1, count = 0 }\n",
            ["axes.seed.table.count = 0", "greater than or equal to 1"],
        ),
        ("[axes]\nbogus = [1]\n", ["axes.bogus", "unknown key", "allowed keys"]),
        (
            '[axes.keys]\n"x.y" = { uniform = [2.0, 1.0], count = 3, seed = 1 }\n',
            ["axes.keys.x.y.table", "lo < hi"],
        ),
        ("[axes.keys]\nnodot = [1]\n", ["axes.keys", "dotted config path"]),
    ],
)
def test_bad_spec_is_one_message_and_exit_2(
    write_spec: SpecWriter, capsys: pytest.CaptureFixture[str], body: str, fragments: list[str]
) -> None:
    spec = write_spec(body)
    assert main(["sweep", str(spec), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("rovapp: error:") == 1
    assert str(spec) in err
    for fragment in fragments:
        assert fragment in err
    assert "Traceback" not in err


def test_bad_sweep_section_values(
    write_spec: SpecWriter, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = write_spec("", max_sim_s=0)
    assert main(["sweep", str(spec), "-j", "1"]) == 2
    assert "sweep.max_sim_s = 0: allowed: greater than 0" in capsys.readouterr().err
    spec = write_spec("", extra='metrics = ["speed"]')
    assert main(["sweep", str(spec), "-j", "1"]) == 2
    err = capsys.readouterr().err
    assert "sweep.metrics = ['speed']" in err and "unknown metric 'speed'" in err
    assert "wall_distance_rmse_m" in err  # the allowed names are listed


def test_a_cell_with_an_invalid_config_names_the_spec_and_the_cell(
    write_spec: SpecWriter, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = write_spec('[axes.keys]\n"sim.tank.length_x_m" = [2.5, -1.0]\n')
    assert main(["sweep", str(spec), "-j", "1"]) == 2
    err = capsys.readouterr().err
    assert str(spec) in err
    assert "sim.tank.length_x_m=-1.0" in err  # the cell
    assert "sim.tank.length_x_m = -1.0" in err  # the config's complaint
    assert not (spec.parent / "out").exists()  # nothing ran


def test_spec_set_overrides_the_file_and_is_named_in_errors(
    write_spec: SpecWriter, capsys: pytest.CaptureFixture[str]
) -> None:
    spec_path = write_spec("[axes]\nseed = [1, 2]\n")
    spec = load_spec(spec_path, ["axes.seed=[5, 6, 7]", "sweep.max_sim_s=60"])
    assert spec.axes.seeds() == [5, 6, 7] and spec.sweep.max_sim_s == 60
    assert main(["sweep", str(spec_path), "-j", "1", "--spec-set", "axes.noise=[0]"]) == 2
    err = capsys.readouterr().err
    assert "--spec-set axes.noise=[0]: axes.noise = [0]" in err


def test_spec_set_takes_a_quoted_config_key_as_an_axis_and_names_itself_in_errors(
    write_spec: SpecWriter, capsys: pytest.CaptureFixture[str]
) -> None:
    spec_path = write_spec("[axes]\nseed = [1]\n")
    spec = load_spec(spec_path, ['axes.keys."safety.wall_corner_m"=[0.30, 0.32]'])
    assert spec.axes.keys["safety.wall_corner_m"] == [0.30, 0.32]
    assert main(["sweep", str(spec_path), "-j", "1", "--spec-set", "axes seed"]) == 2
    err = capsys.readouterr().err
    assert "--spec-set axes seed: expected KEY=VALUE" in err
    assert "(e.g. --spec-set app.log_level=debug)" in err  # not the config flag's --set


def test_cell_ids_do_not_depend_on_the_directory_the_spec_is_run_from(
    write_spec: SpecWriter, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Resuming needs the same ids: an arm overlay is digested as the spec names it."""
    spec_path = write_spec('[axes]\nseed = [1, 2]\n[[arms]]\nname = "a"\nconfig = ["gains.toml"]\n')
    (spec_path.parent / "gains.toml").write_text(
        "[behaviours.edge.controller]\ngu = 0.5\n", encoding="utf-8"
    )

    def ids(path: Path) -> list[str]:
        spec = load_spec(path)
        return [c.cell_id for c in expand(spec, load_base(path, spec))]

    absolute = ids(spec_path)
    monkeypatch.chdir(spec_path.parent)
    assert ids(Path(spec_path.name)) == absolute
    monkeypatch.chdir(spec_path.parent.parent)
    assert ids(Path(spec_path.parent.name) / spec_path.name) == absolute
    # ... while the overlay's values are part of the id
    (spec_path.parent / "gains.toml").write_text(
        "[behaviours.edge.controller]\ngu = 0.6\n", encoding="utf-8"
    )
    assert ids(spec_path) != absolute


def test_a_missing_base_config_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "s.toml"
    spec.write_text('[sweep]\nbase = ["nowhere.toml"]\nout = "o"\n', encoding="utf-8")
    assert main(["sweep", str(spec), "-j", "1"]) == 2
    assert f"{tmp_path / 'nowhere.toml'}: file not found" in capsys.readouterr().err


def test_cells_are_the_product_of_the_axes_per_arm(write_spec: SpecWriter) -> None:
    spec_path = write_spec(
        "[axes]\nseed = { start = 4, count = 3 }\nnoise = [1.0, 3.0]\n"
        'direction = ["1-2-3-4", "4-3-2-1"]\n'
        '[axes.keys]\n"behaviours.edge.controller.gu" = [0.5, 0.62]\n'
        '[[arms]]\nname = "a"\n[[arms]]\nname = "b"\ncontroller = "pid"\n'
    )
    spec = load_spec(spec_path)
    cells = expand(spec, load_base(spec_path, spec))
    assert len(cells) == 2 * 3 * 2 * 2 * 2
    assert len({c.cell_id for c in cells}) == len(cells)
    assert list(cells[0].params) == [
        "arm",
        "controller",
        "noise",
        "direction",
        "obstacle",
        "behaviours.edge.controller.gu",
        "seed",
    ]
    assert [c.params["seed"] for c in cells[:3]] == [4, 5, 6]  # seed varies fastest
    pid = [c for c in cells if c.params["arm"] == "b"]
    assert all(c.data["behaviours"]["heading"]["controller"]["kind"] == "pid" for c in pid)
    assert {
        c.data["behaviours"]["edge"]["controller"]["gu"] for c in cells if c.params["arm"] == "a"
    } == {0.5, 0.62}
    # same spec, same ids; another base config, other ids (old results are not reused)
    again = expand(spec, load_base(spec_path, spec))
    assert [c.cell_id for c in again] == [c.cell_id for c in cells]
    spec2 = spec.model_copy(
        update={"sweep": spec.sweep.model_copy(update={"set": ["app.control_rate_hz=10"]})}
    )
    other = expand(spec2, load_base(spec_path, spec2))
    assert not {c.cell_id for c in other} & {c.cell_id for c in cells}


def test_the_base_can_be_the_packaged_config(tmp_path: Path) -> None:
    spec_path = tmp_path / "s.toml"
    spec_path.write_text('[sweep]\nbase = ["package:config.toml"]\nout = "o"\n', encoding="utf-8")
    _, cells, out = plan(spec_path)
    assert out == tmp_path / "o" and len(cells) == 1
    assert cells[0].data["mission"] == tomllib.loads((ROOT / "config.toml").read_text())["mission"]


def test_distribution_values_are_reproducible_and_in_range() -> None:
    d = Distribution(uniform=(0.2, 0.4), count=5, seed=3)
    assert d.values() == Distribution(uniform=(0.2, 0.4), count=5, seed=3).values()
    assert all(0.2 <= v < 0.4 for v in d.values())
    assert d.values() != Distribution(uniform=(0.2, 0.4), count=5, seed=4).values()
    log = Distribution(log_uniform=(0.01, 1.0), count=50, seed=1).values()
    assert min(log) >= 0.01 and max(log) < 1.0 and sum(v < 0.1 for v in log) > 10


def test_a_base_cell_is_the_demo_run_of_the_same_seed(write_spec: SpecWriter) -> None:
    """Cell configs are the demo's: --seed, --direction, --obstacle, --compare's variants."""
    import tomllib

    from rovapp.commands.demo import _variant
    from rovapp.config_layers import ConfigSpec, load_layered
    from rovapp.demo import variants

    spec_path = write_spec(
        '[axes]\nseed = [7]\ndirection = ["4-3-2-1"]\ncontroller = ["base", "t1"]\n'
        "noise = [1.0, 6.0]\nobstacle = [false, true]\n"
    )
    _, cells, _ = plan(spec_path)
    layered = load_layered(ConfigSpec((ROOT / "config.toml",))).layered
    data = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    for cell in cells:  # built by the demo's own variant builder, not a copy of it
        extra: dict[str, object] = {}
        if cell.params["controller"] == "t1":
            extra |= variants.controller_overrides("t1", data)
        if cell.params["noise"] != 1.0:
            extra |= variants.noise_overrides(6.0, data)
        demo = _variant(data, layered, 7, "4-3-2-1", extra, obstacle=cell.params["obstacle"])
        ours = parse_config(dict(cell.data), "<cell>")
        assert ours.root == demo.root, cell.params
        assert [b.name for b in ours.behaviours] == [b.name for b in demo.behaviours]
    assert len(cells) == 8 and any("obstacle" in c.data["behaviours"] for c in cells)
