"""Which rovapp the service runs: in its status answer, in `rovapp status`, and in the journal.

An upgrade check (docs/deploy.md, the boot test) compares the version the *running process*
reports with the one installed; before issue 20's fix only the console's BlueOS metadata had it.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
from pathlib import Path

import pytest
import structlog

import rovapp
from rovapp.app import App, AppParts
from rovapp.bus import Bus
from rovapp.clock import VirtualClock
from rovapp.commands import status as status_cmd
from rovapp.config import parse_config
from rovapp.messages import RangeReading, Topics
from rovapp.ops.fakes import FakeControlLoop
from rovapp.ops.runtime import build_ops, run_with_ops
from rovapp.plugins import PluginRegistry
from rovapp.testing import FakeOutput, FakeSensor


async def test_the_running_version_is_in_the_status_answer_what_status_prints_and_the_journal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    clock = VirtualClock()
    bus = Bus(clock)
    path = tmp_path / "status.sock"
    data = {"ops": {"status": {"socket": str(path)}, "console": {"enabled": False}}}
    config = parse_config(data, "t.toml", registry=PluginRegistry())
    ops = build_ops(config.root.ops, bus, clock)
    sensor = FakeSensor("ping", bus, clock, Topics.PING1D, lambda t: RangeReading(t, 1.0, 1.0))
    control = FakeControlLoop(clock, ops.watchdog, period=0.05)
    parts = AppParts(sensors=[sensor], output=FakeOutput(bus, clock), control=[control])
    app = App(config, parts, bus, clock)
    stop = asyncio.Event()
    with structlog.testing.capture_logs() as logs:
        task = asyncio.create_task(run_with_ops(app, stop, ops), name="test.service")
        await clock.advance(0.0)
        assert app.ready.is_set()
        text_args = argparse.Namespace(socket=path, json=False, timeout=3.0)
        assert await asyncio.to_thread(status_cmd.run, text_args) == 0
        text = capsys.readouterr().out
        json_args = argparse.Namespace(socket=path, json=True, timeout=3.0)
        assert await asyncio.to_thread(status_cmd.run, json_args) == 0
        answer = json.loads(capsys.readouterr().out)
        stop.set()
        await clock.advance(0.0)
        assert await task == 0
    assert answer["rovapp_version"] == rovapp.__version__ and answer["pid"] == os.getpid()
    lines = text.splitlines()
    assert lines[0].startswith("mission state: ")  # docs/operator.md: the state comes first
    assert lines[-1] == f"service: rovapp {rovapp.__version__}, pid {os.getpid()}"
    (starting,) = [e for e in logs if e["event"] == "service starting"]
    assert starting["version"] == rovapp.__version__ and starting["pid"] == os.getpid()
    assert starting["log_level"] == "info"
    # It is the first thing the service says.
    assert logs[0] is starting


def test_an_answer_without_a_version_prints_a_question_mark() -> None:
    """An older service's answer has no ``rovapp_version``: the text says it does not know."""
    from rovapp.ops.status import format_status

    assert format_status({}).splitlines()[-1] == "service: rovapp ?, pid ?"
