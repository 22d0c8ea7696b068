"""Coverage-guided fuzzing (atheris/libFuzzer) of every parser of outside bytes.

A separate bench job, not part of the test run. Each target runs for ``--runs`` inputs;
an input that raises anything but the parser's documented refusal is a crash (printed with its
bytes, as hex). Prints inputs tried and crashes found per target.

Usage: ``python bench/fuzz_atheris.py [--runs 20000] [TARGET ...]``
(targets: ping, ping_client, mavlink, mavlink_signed, nmea, config, model, replay)
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import atheris

with atheris.instrument_imports():
    from rovapp.classifier.modelfile import ModelFileError, load_model
    from rovapp.clock import VirtualClock
    from rovapp.config import load_config
    from rovapp.errors import ConfigError
    from rovapp.ops.replay import RecordingError, read_recording
    from rovapp.ping_protocol import PING1D_DEFINITIONS, PingFrameParser, decode_payload
    from rovapp.plugins import PluginRegistry
    from rovapp.sensors.compass_nmea import NmeaCompass, NmeaCompassConfig, NmeaLineSplitter
    from rovapp.sensors.fakes import FakeByteLink, FakeOpener
    from rovapp.sensors.health import HealthTracker
    from rovapp.sensors.ping_client import PingClient
    from rovapp.vehicle.session import MavlinkSession

import contextlib

from rovapp.bus import Bus
from rovapp.logs import get_logger
from rovapp.plugins import PluginContext

_REGISTRY = PluginRegistry.discover()
_TMP = Path(tempfile.mkdtemp(prefix="rovapp-fuzz-"))


def _ctx(name: str) -> PluginContext:
    clock = VirtualClock()
    return PluginContext(name, Bus(clock), clock, get_logger(name), {})


def _ping(data: bytes) -> None:
    parser = PingFrameParser()
    for frame in parser.feed(data):
        with contextlib.suppress(KeyError, ValueError):
            decode_payload(PING1D_DEFINITIONS, frame)


def _ping_client(data: bytes) -> None:
    clock = VirtualClock()
    ctx = _ctx("p")
    client = PingClient(
        FakeByteLink(), PING1D_DEFINITIONS, clock, HealthTracker("p", ctx.bus, clock)
    )
    client.feed(data)


def _mavlink(data: bytes) -> None:
    MavlinkSession().receive(data, 0.0)


_FUZZ_KEY = bytes(range(32))


def _mavlink_signed(data: bytes) -> None:
    # The signature check runs before pymavlink records a stream's timestamp (VerifyingMAVLink).
    session = MavlinkSession()
    session.enable_signing(_FUZZ_KEY, link_id=0, timestamp=1)
    session.receive(data, 0.0)


def _nmea(data: bytes) -> None:
    ctx = _ctx("n")
    driver = NmeaCompass(NmeaCompassConfig(require_checksum=False), ctx, opener=FakeOpener([]))
    for line in NmeaLineSplitter().feed(data + b"\n"):
        driver.handle_line(line, 0.0)


def _file(data: bytes) -> Path:
    path = _TMP / "input"
    path.write_bytes(data)
    return path


def _config(data: bytes) -> None:
    with contextlib.suppress(ConfigError):
        load_config(_file(data), _REGISTRY)


def _model(data: bytes) -> None:
    with contextlib.suppress(ModelFileError):
        load_model(_file(data))


def _replay(data: bytes) -> None:
    with contextlib.suppress(RecordingError):
        list(read_recording([_file(data)]))


TARGETS: dict[str, Callable[[bytes], None]] = {
    "ping": _ping,
    "ping_client": _ping_client,
    "mavlink": _mavlink,
    "mavlink_signed": _mavlink_signed,
    "nmea": _nmea,
    "config": _config,
    "model": _model,
    "replay": _replay,
}


def _run_child(name: str, runs: int) -> None:
    target = TARGETS[name]
    tried = 0
    crashes: list[str] = []

    def one(data: bytes) -> None:
        nonlocal tried
        tried += 1
        try:
            target(data)
        except Exception as exc:
            if len(crashes) < 5:
                crashes.append(f"{exc!r:.120} on {data[:64].hex()}")
            crashes_count[0] += 1
        if tried >= runs:
            print(f"{name:<12} inputs {tried:>8}  crashes {crashes_count[0]}", flush=True)
            for c in crashes:
                print(f"    {c}")
            os._exit(0)

    crashes_count = [0]
    atheris.Setup([sys.argv[0], "-atheris_runs=0"], one)
    atheris.Fuzz()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("targets", nargs="*", default=list(TARGETS), help="fuzz targets")
    parser.add_argument("--runs", type=int, default=20000, help="inputs per target")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        _run_child(args.child, args.runs)
        return 0
    for name in args.targets:
        t0 = time.perf_counter()
        # One process per target: libFuzzer owns its process and exits when done.
        subprocess.run(
            [sys.executable, __file__, "--child", name, "--runs", str(args.runs)], check=False
        )
        print(f"    ({time.perf_counter() - t0:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
