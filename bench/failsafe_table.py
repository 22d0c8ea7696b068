"""Run every failsafe scenario and write docs/failsafes.md (the same table as the fault tests).

Usage: ``python bench/failsafe_table.py [--out docs/failsafes.md] [NAME ...]``
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

from rovapp.demo.failsafe_doc import format_table, write_table
from rovapp.demo.fault_scenarios import SCENARIOS, ScenarioResult, run_scenario, scenario

ROOT = Path(__file__).resolve().parents[1]


async def run(names: list[str], data: dict[str, Any]) -> list[ScenarioResult]:
    """Run the named scenarios (all when empty), printing one line each."""
    chosen = [scenario(n) for n in names] if names else list(SCENARIOS)
    results = []
    for sc in chosen:
        t0 = time.perf_counter()
        result = await run_scenario(sc, data)
        results.append(result)
        measured = "-" if result.reaction_s is None else f"{result.reaction_s:.2f} s"
        print(
            f"{sc.name:<26} {'pass' if result.passed else 'FAIL'}  reaction {measured:>8}"
            f"  bound {sc.bound_s:5.2f} s  ({time.perf_counter() - t0:.1f} s wall)"
            f"  {result.detail}",
            flush=True,
        )
    return results


def main(names: list[str], out: Path) -> int:
    """Run, then write the table (all scenarios) or print it (a selection)."""
    data = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    results = asyncio.run(run(names, data))
    if not names:
        write_table(out, results)  # the hand-written sections at its end are kept
        print(f"wrote {out}")
    else:
        print(format_table(results))
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="scenario names (default: all, and write --out)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "failsafes.md")
    args = parser.parse_args()
    sys.exit(main(args.names, args.out))
