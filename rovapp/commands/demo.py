"""``rovapp demo``: the paper's tank experiment, simulator and app in lockstep, evaluated."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rovapp.commands._common import add_config_argument, load_from_args
from rovapp.errors import UsageError

if TYPE_CHECKING:
    from rovapp.config_layers import Layered

__all__ = ["register"]

#: Rules the human summary lists (``--json`` has them all).
_TOP_RULES = 5


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` command."""
    parser = sub.add_parser(
        "demo",
        help="run the paper's tank mission in the simulator (lockstep) and evaluate it",
        description="Run the whole application against the built-in simulator on one virtual "
        "clock, as fast as the CPU allows and deterministic for a seed: from a random start "
        "pose, the mission of the config (default: 2 circuits at 0.0 m, then 2 at 2.0 m, "
        "walls 1-2-3-4, d_w = 0.65 m), with on-board FIT2-FELM contour classification. "
        "Prints a summary (circuits, collisions, corners, RMSEs after settling, on-board "
        "accuracy, confusion matrix, each behaviour's share of active time, the arbiter rules "
        "that fired most). Exit 0 when every planned circuit completed without a "
        "collision, 1 otherwise.",
    )
    add_config_argument(parser)
    parser.add_argument(
        "--seed", type=int, default=1, metavar="N", help="start pose and noise seed (default 1)"
    )
    parser.add_argument(
        "--direction",
        choices=("1-2-3-4", "4-3-2-1"),
        default=None,
        help="circuit direction (default: the config's); sensors are mounted on the wall side",
    )
    parser.add_argument(
        "--obstacle",
        action="store_true",
        help="the obstacle variant (paper Fig. 8b): a box on the 2 m path, a forward Ping1D and "
        "the example obstacle-avoidance plugin (plugins/rovapp-obstacle-avoidance); the tank "
        "is stretched to 5 m so the obstacle can be seen and passed between corners",
    )
    parser.add_argument(
        "--autopilot",
        choices=("emulator", "sitl"),
        default=None,
        help="who flies the vehicle (default: the config's [sim] autopilot): rovapp's ArduSub "
        "emulator, or the real ArduSub firmware (SITL, [sim.sitl] launcher or $ROVAPP_SITL) "
        "with the simulator as its JSON physics",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the summary as JSON (every arbiter rule, not only the most fired)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="write figures like the paper's Figs. 5-7, the behaviours' activations over time "
        "and summary.json",
    )
    parser.add_argument(
        "--compare",
        action="store_true",
        help="run IT2 fuzzy PD, type-1 fuzzy PD and PID at three sensor-noise levels; "
        "print a table",
    )
    parser.add_argument(
        "--seeds", type=int, default=3, metavar="K", help="runs per --compare cell (default 3)"
    )
    parser.add_argument(
        "--max-sim-s",
        type=float,
        default=3600.0,
        metavar="S",
        help="simulated-time limit (default 3600)",
    )
    parser.set_defaults(handler=_run)


def _variant(
    data: dict[str, Any],
    layered: Layered,
    seed: int,
    direction: str | None,
    overrides: dict[str, Any],
    *,
    obstacle: bool = False,
) -> Any:
    from rovapp.config import parse_config
    from rovapp.demo import variants

    if obstacle:
        data = variants.apply(data, variants.obstacle_overrides(data))
    more = dict(variants.start_overrides(seed, data))
    if direction is not None:
        more |= variants.direction_overrides(direction, data)
    more |= overrides
    merged = variants.apply(data, more)
    merged.setdefault("app", {})["log_level"] = merged.get("app", {}).get("log_level", "warning")
    return parse_config(merged, layered.main, source_of=layered.source_of)


def _run(args: argparse.Namespace) -> int:
    from rovapp.logs import configure_logging

    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.autopilot is not None:
        args.sets = [*args.sets, f"sim.autopilot={args.autopilot}"]
    # the layers as written must be valid before any variant of them
    written = load_from_args(args)
    layered = written.layered
    data = layered.data
    configure_logging("warning", written.loaded.root.app.log_format)
    if args.compare:
        return _compare(args, layered)
    loaded = _variant(data, layered, args.seed, args.direction, {}, obstacle=args.obstacle)
    summary, trace = _run_one(loaded, args.max_sim_s)
    if args.out is not None:
        from rovapp.demo.plots import write_plots

        root = loaded.root
        write_plots(
            trace,
            args.out,
            tank=(root.sim.tank.length_x_m, root.sim.tank.width_y_m),
            wall_distance=root.mission.wall_distance_m,
            confusion=summary["confusion_matrix"],
        )
        (args.out / "summary.json").write_text(
            json.dumps(summary, indent=2) + "\n", encoding="utf-8"
        )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary)
    ok = summary["circuits_completed"] >= summary["circuits_planned"] and summary["collisions"] == 0
    return 0 if ok else 1


def _run_one(loaded: Any, max_sim_s: float) -> tuple[dict[str, Any], Any]:
    # On the lockstep event loop: the same run, without an idle selector call per loop pass.
    from rovapp.demo.lockstep import run_in_lockstep_loop

    return run_in_lockstep_loop(_one(loaded, max_sim_s))


async def _one(loaded: Any, max_sim_s: float) -> tuple[dict[str, Any], Any]:
    from rovapp.demo.lockstep import run_lockstep

    result = await run_lockstep(loaded, max_sim_s=max_sim_s)
    return result.summary, result.trace


def _print_summary(s: dict[str, Any]) -> None:
    from rovapp.demo.behaviour_stats import format_behaviours

    c = s["corners"]
    cm = s["confusion_matrix"]

    def fmt(v: Any, unit: str = "") -> str:
        return "n/a" if v is None else f"{v}{unit}"

    lines = [
        f"circuits          {s['circuits_completed']}/{s['circuits_planned']} ({s['direction']}), "
        f"exit: {s['exit_reason']}",
        f"collisions        {s['collisions']}",
        f"corners           detected {c['detected']}, missed {c['missed']}, false {c['false']}"
        f" (recall {fmt(None if s['corner_recall'] is None else round(s['corner_recall'], 3))})",
        f"wall distance     RMSE {fmt(s['wall_distance_rmse_m'], ' m')}",
        f"depth             RMSE {fmt(s['depth_rmse_m'], ' m')}",
        f"heading           RMSE {fmt(s['heading_rmse_deg'], '°')}",
        f"on-board accuracy {fmt(s['onboard_accuracy'])} over {s['classifications']} scans; "
        f"confusion [[{cm[0][0]}, {cm[0][1]}], [{cm[1][0]}, {cm[1][1]}]] (rows true wall/corner)",
        f"time              {s['sim_time_s']} s simulated in {s['wall_time_s']} s "
        f"({s['real_time_factor']}x real time)",
        *format_behaviours(s, top=_TOP_RULES),
    ]
    print("\n".join(lines))


def _compare(args: argparse.Namespace, layered: Layered) -> int:
    from rovapp.demo import variants
    from rovapp.demo.compare import aggregate, format_table

    data = layered.data
    rows = []
    for kind in variants.CONTROLLER_KINDS:
        for label, level in variants.NOISE_LEVELS.items():
            runs = []
            for seed in range(args.seed, args.seed + args.seeds):
                overrides = variants.controller_overrides(kind, data) | variants.noise_overrides(
                    level, data
                )
                loaded = _variant(
                    data, layered, seed, args.direction, overrides, obstacle=args.obstacle
                )
                summary, _ = _run_one(loaded, args.max_sim_s)
                runs.append(summary)
                print(
                    f"  {kind:4} noise {label:7} seed {seed}: {summary['circuits_completed']}/"
                    f"{summary['circuits_planned']} circuits, {summary['collisions']} collisions",
                    file=sys.stderr,
                )
            rows.append(aggregate(kind, label, runs))
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(format_table(rows))
    return 0
