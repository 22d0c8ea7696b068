from pathlib import Path

from rovapp.testing import run_closed_loop

OVERLAY = Path(__file__).parents[1] / "low-battery.toml"


async def test_the_vehicle_surfaces_when_the_battery_runs_low() -> None:
    # The simulator's battery drops from 16 V to 13.5 V over the first 20 s of the mission.
    result = await run_closed_loop(
        OVERLAY,
        sets=["sim.battery.model=profile", "sim.battery.profile=[[0, 16.0], [20, 13.5]]"],
        max_sim_s=90.0,
    )
    assert result.summary["collisions"] == 0
    depth = result.runner.sim.truth().position[2]
    assert 0.15 < depth < 0.45  # held just below the surface (0.3 m)
    # the override held for the rest of the run: ~70 of its 90 s (the summary's rule table)
    override = result.summary["rules"]["battery=low [priority 1]"]
    assert override["strongest_share"] > 0.6
