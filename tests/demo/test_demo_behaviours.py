"""``rovapp demo`` shows what the behaviours did: a short lockstep run, summary and plot."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rovapp.cli import main

ROOT = Path(__file__).resolve().parents[2]
#: Long enough for scan, align, approach and the first follow (~15 s in), short enough to be cheap.
ARGS = ["demo", "--seed", "2", "--max-sim-s", "25"]


def test_json_summary_has_behaviours_and_rules_and_out_writes_the_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)
    out = tmp_path / "figs"
    assert main([*ARGS, "--json", "--out", str(out)]) == 1  # stopped before the circuits
    summary = json.loads(capsys.readouterr().out)
    assert summary == json.loads((out / "summary.json").read_text(encoding="utf-8"))
    arbiter = summary["arbiter"]
    assert arbiter["min_activation"] == 0.05 and arbiter["cycles"] > 100
    # the control loop starts after the app's start-up and stops at --max-sim-s
    assert 15.0 < arbiter["time_s"] <= summary["sim_time_s"]
    behaviours = summary["behaviours"]
    assert list(behaviours) == ["heading", "depth", "edge", "cruise", "contour"]
    for figures in behaviours.values():
        assert 0.0 <= figures["active_share"] <= 1.0
        assert 0.0 <= figures["mean_activation"] <= 1.0
    for name in ("heading", "depth"):  # the shipped table never throttles them
        assert behaviours[name]["active_share"] >= 0.99
    assert behaviours["cruise"]["active_share"] < 0.9  # off while the heading is far off
    rules = summary["rules"]
    assert len(rules) == 8  # every rule of the shipped 2³ table, not only the top five
    assert all(" & " in label and "yaw=" in label for label in rules)
    strengths = [r["mean_strength"] for r in rules.values()]
    assert strengths == sorted(strengths, reverse=True)
    # A complete table with complementary terms: the strengths sum to 1 every cycle, and
    # some rule is the strongest at every moment.
    assert math.isclose(sum(strengths), 1.0, abs_tol=1e-3)
    assert math.isclose(sum(r["strongest_share"] for r in rules.values()), 1.0, abs_tol=1e-3)
    plot = out / "activations.png"
    assert plot.stat().st_size > 10_000


def test_human_summary_prints_the_behaviours_table_and_the_top_rules(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(ROOT)
    assert main([*ARGS, "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert main(ARGS) == 1  # the same run again: deterministic for a seed
    text = capsys.readouterr().out
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("behaviours"))
    assert f"{summary['arbiter']['cycles']} arbiter cycles" in lines[start]
    heading = summary["behaviours"]["heading"]
    assert lines[start + 1].split() == [
        "heading",
        f"{100 * heading['active_share']:.1f}%",
        f"{heading['mean_activation']:.2f}",
    ]
    top = next(i for i, line in enumerate(lines) if line.startswith("rules fired most"))
    assert top == start + 6  # five behaviours
    assert "(5 of 8)" in lines[top]
    shown = lines[top + 1 : top + 6]
    assert [line.split(None, 2)[2] for line in shown] == list(summary["rules"])[:5]
    assert lines[top + 6 :] == []
