"""Render a :func:`rovapp.bench.suite.run_suite` result as plain text or Markdown."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["render_markdown", "render_text"]


def _num(value: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, int):
        return f"{value:,}"
    if not math.isfinite(value):
        return "n/a"
    magnitude = abs(value)
    if magnitude >= 1000:
        return f"{value:,.0f}"
    if magnitude >= 10:
        return f"{value:.1f}"
    if magnitude >= 0.1:
        return f"{value:.3f}"
    return f"{value:.4g}"


def _flatten(node: Any, prefix: str = "") -> list[tuple[str, str]]:
    if isinstance(node, dict):
        rows: list[tuple[str, str]] = []
        for key, value in node.items():
            if key == "traceback":
                continue
            rows += _flatten(value, f"{prefix}.{key}" if prefix else str(key))
        return rows
    return [(prefix, _num(node))]


def _machine_line(result: dict[str, Any]) -> str:
    m = result["machine"]
    load = m.get("load_average_1min")
    load_text = "n/a" if load is None else f"{load:.2f}"
    return (
        f"{m['cpu']} ({m['machine']}, {m['cpus']} CPUs), {m['system']}, {m['python']}, "
        f"numpy {m['numpy']}, load average {load_text} at start"
    )


def _target_rows(result: dict[str, Any]) -> list[tuple[str, str, str, str, str]]:
    rows = []
    for t in result["targets"]:
        if t.get("value") is None:
            rows.append((t["name"], t["target"], "not measured", "", ""))
            continue
        met = "met" if t["met"] else "MISSED"
        pi3 = ""
        if "pi3_estimate" in t:
            pi3 = f"{_num(t['pi3_estimate'])} ({'met' if t['pi3_met'] else 'missed'})"
        rows.append((t["name"], t["target"], f"{_num(t['value'])} {t['unit']}", met, pi3))
    return rows


def render_text(result: dict[str, Any]) -> str:
    """A human-readable listing: machine, targets, then every figure of every section."""
    lines = [f"machine: {_machine_line(result)}"]
    if result.get("quick"):
        lines.append("QUICK run: tiny budgets, the figures are not meaningful")
    lines.append("")
    lines.append("targets (issue 9; Pi 3 estimate = this machine x 9 for CPU-bound figures):")
    for name, target, value, met, pi3 in _target_rows(result):
        extra = f"   Pi 3: {pi3}" if pi3 else ""
        lines.append(f"  {name:26s} {target:18s} {value:22s} {met}{extra}")
    for section, data in result["sections"].items():
        lines.append("")
        lines.append(f"[{section}]  ({result['section_wall_s'][section]:.1f} s)")
        lines += [f"  {key} = {value}" for key, value in _flatten(data)]
    return "\n".join(lines) + "\n"


def render_markdown(result: dict[str, Any], command: str) -> str:
    """``bench/RESULTS.md``: the command and machine, the targets table, every figure."""
    out = [
        "# Benchmark results",
        "",
        f"Produced by `{command}` (regenerate with the same command).",
        "",
        f"Machine: {_machine_line(result)}.",
        "",
        "Ratios compare figures taken in the same run. Pi 3 estimates scale the CPU-bound "
        "figures by 9 (a Pi 3 is roughly 8-10x slower per core).",
        "",
        "## Targets",
        "",
        "| target | goal | measured | status | Pi 3 estimate |",
        "|---|---|---|---|---|",
    ]
    out += [f"| {a} | {b} | {c} | {d} | {e} |" for a, b, c, d, e in _target_rows(result)]
    for section, data in result["sections"].items():
        out += ["", f"## {section}", "", "| figure | value |", "|---|---|"]
        out += [f"| {key} | {value} |" for key, value in _flatten(data)]
    return "\n".join(out) + "\n"
