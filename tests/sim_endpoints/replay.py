"""Replay the contract probe's transmissions into the emulator on simulated time."""

from __future__ import annotations

import gzip
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.sim.autopilot import ArduSubEmulator
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import AutopilotSettings
from rovapp.sim.engine import Simulation

VECTORS = Path(__file__).parent / "vectors"


def load(name: str) -> list[dict[str, Any]]:
    with gzip.open(VECTORS / name, "rt") as f:
        return [json.loads(line) for line in f]


@dataclass
class Replay:
    sent: list[dict[str, Any]]
    received: list[tuple[float, Any]] = field(default_factory=list)

    def of_type(self, mtype: str) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.received if m.get_type() == mtype]


def encode(enc: mavlink.MAVLink, rec: dict[str, Any]) -> bytes:
    fields = dict(rec["fields"])
    for key, value in fields.items():
        if isinstance(value, str):
            fields[key] = value.encode()
    enc.srcSystem, enc.srcComponent = rec["src"]
    msg = getattr(enc, rec["type"].lower() + "_encode")(**fields)
    return bytes(msg.pack(enc))


def replay(
    run: int, *, until: float | None = None, settings: AutopilotSettings | None = None
) -> Replay:
    """Feed run ``run``'s transmissions at their recorded times; collect what comes back.

    The run's vehicle had SITL's simulated RC receiver (SIM_RC_FAIL=0) until the probe set
    SIM_RC_FAIL=1 itself, so the emulator starts with one too.
    """
    events = [e for e in load("sent.jsonl.gz") if e["run"] == run and e["event"] == "tx"]
    if until is not None:
        events = [e for e in events if e["t"] <= until]
    sim = Simulation(SimConfig())
    ap = ArduSubEmulator(sim, settings, boot_time=0.0, rc_receiver=True)
    enc = mavlink.MAVLink(None, 255, 190)
    parser = mavlink.MAVLink(None, 255, 190)
    result = Replay(events)
    dt = sim.physics_dt
    steps = 0

    def collect(t: float) -> None:
        for data in ap.drain():
            for msg in parser.parse_buffer(data) or ():
                result.received.append((t, msg))

    end = (events[-1]["t"] if events else 0.0) + 1.0
    i = 0
    while steps * dt <= end:
        t = steps * dt
        while i < len(events) and events[i]["t"] <= t:
            ap.feed(encode(enc, events[i]), events[i]["t"])
            collect(events[i]["t"])
            i += 1
        sim.step()
        steps += 1
        ap.tick(steps * dt)
        collect(steps * dt)
    return result
