"""``rovapp replay FILE...``: feed a recording through the navigation stack again, compare."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path
from typing import Any

from rovapp.commands._common import add_config_argument, load_from_args

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``replay`` command."""
    parser = sub.add_parser(
        "replay",
        help="re-run behaviours, classifier and arbiter on a recording; compare the decisions",
        description="Feed the sensor topics of MCAP recordings (from `[ops.recording]`) through "
        "the behaviours, contour classifier and arbiter under a virtual clock, deterministically, "
        "with the given config (another config or model to compare), and compare the arbiter "
        "decisions with the recorded ones. Exit 0 when done; with --expect-identical, 1 if they "
        "differ.",
    )
    parser.add_argument("recordings", nargs="+", type=Path, metavar="FILE", help="MCAP segments")
    add_config_argument(parser)
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")
    parser.add_argument(
        "--expect-identical",
        action="store_true",
        help="exit 1 unless every replayed decision equals the recorded one",
    )
    parser.set_defaults(handler=run)


def _navigation(root: Any) -> Any:
    from rovapp.arbiter import ArbiterConfig
    from rovapp.control import NavigationConfig
    from rovapp.mission import MissionConfig

    # The [arbiter] and [mission] sections, once config.toml has them; defaults until then.
    return NavigationConfig(
        arbiter=getattr(root, "arbiter", None) or ArbiterConfig(),
        mission=getattr(root, "mission", None) or MissionConfig(),
    )


async def _replay(args: argparse.Namespace) -> dict[str, Any]:
    from rovapp.bus import Bus
    from rovapp.clock import VirtualClock
    from rovapp.control import ControlLoop
    from rovapp.messages import Topics
    from rovapp.ops.replay import compare_decisions, read_recording, replay_decisions

    loaded = load_from_args(args).loaded
    items = await asyncio.to_thread(lambda: list(read_recording(args.recordings)))
    recorded = [i.message for i in items if i.topic is Topics.ARBITER_DEBUG]
    start = recorded[0].stamp if recorded else (items[0].time if items else 0.0)
    clock = VirtualClock(start)
    bus = Bus(clock)
    loop = ControlLoop.from_config(
        _navigation(loaded.root),
        loaded.behaviours,
        bus=bus,
        clock=clock,
        rate_hz=loaded.root.app.control_rate_hz,
        trigger=loaded.root.app.control_trigger,
    )
    replayed = await replay_decisions(items, loop, bus, clock)
    divergence = compare_decisions(recorded, replayed)

    def mean_activations(decisions: list[Any]) -> dict[str, float]:
        names = sorted({k for d in decisions for k in d.activations})
        n = max(1, len(decisions))
        return {k: sum(d.activations.get(k, 0.0) for d in decisions) / n for k in names}

    compared = min(len(recorded), len(replayed))
    return {
        "messages": len(items),
        "recorded_cycles": len(recorded),
        "replayed_cycles": len(replayed),
        "compared": compared,
        "identical": divergence is None,
        "first_divergence": None
        if divergence is None
        else {"index": divergence.index, "stamp": divergence.stamp, "fields": divergence.fields},
        "differing_cycles": sum(1 for a, b in zip(recorded, replayed, strict=False) if a != b),
        "mean_activation_recorded": mean_activations(recorded[:compared]),
        "mean_activation_replayed": mean_activations(replayed[:compared]),
    }


def run(args: argparse.Namespace) -> int:
    """Replay and print the comparison."""
    from rovapp.errors import UsageError

    for path in args.recordings:
        if not path.is_file():
            raise UsageError(f"{path}: no such recording")
    result = asyncio.run(_replay(args))
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        print(
            f"{result['messages']} messages; cycles recorded {result['recorded_cycles']}, "
            f"replayed {result['replayed_cycles']}, compared {result['compared']}"
        )
        if result["identical"]:
            print("decisions: identical")
        else:
            div = result["first_divergence"]
            print(
                f"decisions: {result['differing_cycles']} of {result['compared']} cycles differ; "
                f"first at cycle {div['index']} (t={div['stamp']:.3f}): {', '.join(div['fields'])}"
            )
        rec, rep = result["mean_activation_recorded"], result["mean_activation_replayed"]
        for name in sorted(rec.keys() | rep.keys()):
            print(f"  {name:<10} mean activation {rec.get(name, 0):.3f} -> {rep.get(name, 0):.3f}")
    return 1 if args.expect_identical and not result["identical"] else 0
