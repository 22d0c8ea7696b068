"""``rovapp bench``: the JSON shape of a quick run, and the latency bookkeeping it relies on."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from rovapp.bench.live import TimedTransport, _chain
from rovapp.bench.report import render_markdown
from rovapp.bench.suite import SECTIONS, TARGETS
from rovapp.vehicle.transports import memory_pair

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def quick_result() -> dict[str, object]:
    proc = subprocess.run(
        [sys.executable, "-m", "rovapp", "bench", "--quick", "--json"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=110,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    result: dict[str, object] = json.loads(proc.stdout)
    return result


def test_quick_json_has_every_section_without_errors(quick_result: dict[str, object]) -> None:
    sections = quick_result["sections"]
    assert isinstance(sections, dict)
    assert list(sections) == list(SECTIONS)
    assert not [name for name, data in sections.items() if "error" in data]
    assert quick_result["quick"] is True
    machine = quick_result["machine"]
    assert isinstance(machine, dict)
    assert {"cpu", "cpus", "python", "numpy", "system"} <= set(machine)


def test_quick_json_figures_have_the_documented_shape(quick_result: dict[str, object]) -> None:
    s = quick_result["sections"]
    assert isinstance(s, dict)
    classifier = s["classifier"]
    if "skipped" not in classifier:
        models = classifier["models"]
        assert set(models) == {"egt2felm", "it2felm-km", "fit2felm", "felm", "elm"}
        for figures in models.values():
            assert figures["cv_5fold_ms"] > 0
            assert figures["predict_single_us"] > 0
        assert models["fit2felm"]["onboard_predict_single_us"] > 0
    assert s["reducers"]["ratios"]["km/sc"] > 0
    assert s["controllers"]["update_us"]["it2_fpd[wu_mendel]"] > 0
    assert s["controllers"]["arbiter_evaluate_us"] > 0
    for part in ("models", "runner", "with_app"):
        assert s["simulator"][part]["rtf_wall"] > 0
    latency = s["latency"]
    assert latency["latency"]["total"]["n"] > 0
    assert latency["rates_hz"]["rc_override"] > 0
    assert latency["cpu_share_of_one_core"] > 0
    wake = s["wake"]
    for probe in ("sendto_us", "python_work_us"):
        assert wake[probe]["first"] > 0
        assert wake[probe]["warm"] > 0
    processes = s["processes"]
    assert processes["startup_to_ready_s"] > 0
    assert processes["peak_rss_mb"]["rovapp run"] > 0
    assert processes["peak_rss_mb"]["rovapp sim"] > 0
    targets = quick_result["targets"]
    assert isinstance(targets, list)
    assert [t["name"] for t in targets] == [t[0] for t in TARGETS]
    assert all(isinstance(t["value"], float) and isinstance(t["met"], bool) for t in targets)


def test_markdown_names_the_command_and_every_target(quick_result: dict[str, object]) -> None:
    text = render_markdown(quick_result, "rovapp bench --markdown")
    assert "`rovapp bench --markdown`" in text
    for name, *_ in TARGETS:
        assert f"| {name} |" in text
    assert quick_result["machine"]["cpu"] in text  # type: ignore[index]


def test_the_command_offers_every_section() -> None:
    from rovapp.commands.bench import _SECTIONS

    assert _SECTIONS == SECTIONS


def test_chain_follows_reading_to_next_fused_then_next_override() -> None:
    sensor = [0.0, 0.049, 0.2]
    fused = [0.01, 0.06, 0.11]
    sent = [0.005, 0.02, 0.065, 0.3]
    chains = _chain(sensor, fused, sent)
    # 0.0 -> fused 0.01 -> sent 0.02; 0.049 -> 0.06 -> 0.065; 0.2: no fused after it.
    assert chains["total"] == pytest.approx([0.02, 0.016])
    assert chains["sensor_to_fused"] == pytest.approx([0.01, 0.011])
    assert chains["fused_to_override"] == pytest.approx([0.01, 0.005])


def test_timed_transport_notes_only_rc_overrides() -> None:
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=191)
    override = mav.rc_channels_override_encode(1, 1, *([1500] * 8)).pack(mav)
    heartbeat = mav.heartbeat_encode(18, 8, 0, 0, 4).pack(mav)

    async def scenario() -> tuple[int, bytes]:
        app, peer = memory_pair()
        timed = TimedTransport(app)
        await timed.send(heartbeat)
        await timed.send(override)
        await peer.recv()
        return len(timed.sent), await peer.recv()

    count, last = asyncio.run(scenario())
    assert count == 1
    assert last == override
