"""The example third-party plugin (plugins/rovapp-obstacle-avoidance) as installed.

The plugin must be installed (scripts/setup.sh installs every plugins/*/): these tests fail,
not skip, when it is not. Discovery goes through the real CLI and the distribution's entry
point; the behaviour's effect is measured on the simulator's ground truth in a short lockstep
scenario: one wall of the obstacle variant at 2 m, starting in front of the box, with the
plugin and with the unchanged navigation (``obstacle_overrides(avoid=False)``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from rovapp.config import parse_config
from rovapp.config_layers import ConfigSpec, load_layered
from rovapp.demo import variants
from rovapp.demo.lockstep import run_lockstep
from rovapp.sim.runner import SimRunner


def test_rovapp_plugins_lists_the_installed_distribution() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "rovapp", "plugins", "--json"],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    rows = {(r["kind"], r["name"]): r for r in json.loads(out.stdout)}
    row = rows[("behaviour", "obstacle_avoidance")]
    assert row["distribution"] == "rovapp-obstacle-avoidance"
    assert row["entry_point"] == "rovapp_obstacle_avoidance.behaviour:ObstacleAvoidance"
    assert row["config_model"].endswith("ObstacleAvoidanceConfig")


def _scenario(data: dict[str, Any], *, plugin: bool) -> tuple[Any, list[float]]:
    overrides = variants.obstacle_overrides(data, avoid=plugin)
    box = overrides["sim.tank.obstacles"][0]
    overrides |= {
        "mission.depths_m": [2.0],
        "mission.circuits_per_depth": 1,
        "mission.acquire": False,
        # On wall 1's path, 1.5 m before the box, already at 2 m: straight into it.
        "sim.start": {"x_m": box["center_m"][0], "y_m": 0.9, "depth_m": 2.0, "yaw_deg": 90.0},
    }
    return parse_config(variants.apply(data, overrides), "config.toml"), box["center_m"]


@pytest.mark.parametrize("plugin", [True, False], ids=["with-plugin", "without"])
async def test_climbs_over_the_box_only_with_the_plugin(
    shipped_config: dict[str, Any], plugin: bool
) -> None:
    loaded, (_, box_y, _) = _scenario(shipped_config, plugin=plugin)
    depths_near_box: list[float] = []

    def on_step(now: float, runner: SimRunner, app: object) -> None:
        _, y, z = runner.sim.truth().position
        if abs(y - box_y) < 0.4:
            depths_near_box.append(z)

    result = await run_lockstep(loaded, max_sim_s=32.0, on_step=on_step)
    y_end = result.runner.sim.truth().position[1]
    behaviours, rules = result.summary["behaviours"], result.summary["rules"]
    if plugin:
        assert result.summary["collisions"] == 0
        assert y_end > box_y + 0.45  # the whole hull is past the box
        assert min(depths_near_box) < variants.OBSTACLE_TOP_M - 0.2  # by going over it
        # The demo summary shows it: the plugin's behaviour (unruled: always on), its override
        # firing for part of the run, and the depth behaviour off meanwhile.
        assert behaviours["obstacle"]["active_share"] > 0.0
        override = rules["obstacle=near [priority 1]"]
        assert 0.0 < override["mean_strength"] < 1.0
        assert 0.0 < override["strongest_share"] < 1.0
        assert behaviours["depth"]["active_share"] < 0.95
    else:
        assert result.summary["collisions"] > 0  # it runs into the box ...
        # ... and never over it: near the box it stays below the box's top (the mission may
        # then take the box's face for a corner and turn along it, which is no avoidance).
        assert min(depths_near_box) > variants.OBSTACLE_TOP_M
        assert "obstacle" not in behaviours
        assert not any("obstacle" in label for label in rules)
        assert behaviours["depth"]["active_share"] == 1.0


def test_the_plugins_overlay_file_enables_what_the_demo_variant_runs(
    shipped_config: dict[str, Any],
) -> None:
    repo = Path(__file__).resolve().parents[2]
    overlay = repo / "plugins" / "rovapp-obstacle-avoidance" / "obstacle.toml"
    layered = load_layered(ConfigSpec((repo / "config.toml", overlay)))
    variant = parse_config(
        variants.apply(shipped_config, variants.obstacle_overrides(shipped_config)), "config.toml"
    )
    assert layered.loaded.root.arbiter == variant.root.arbiter
    assert layered.layered.set_by(["arbiter", "extra_rules", "obstacle"]) == str(overlay)
    assert layered.layered.set_by(["arbiter", "rules"]) == str(repo / "config.toml")
    mine = {i.name: i for i in layered.loaded.behaviours}["obstacle"]
    theirs = {i.name: i for i in variant.behaviours}["obstacle"]
    assert (mine.info.name, mine.config) == (theirs.info.name, theirs.config)
    fwd = {i.name: i for i in layered.loaded.sensors}["ping1d_forward"].config
    want = {i.name: i for i in variant.sensors}["ping1d_forward"].config
    for key in ("connect", "topic"):
        assert getattr(fwd, key) == getattr(want, key)
