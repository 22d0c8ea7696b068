"""Real-time simulator benchmark: frame jitter while serving one MAVLink client and the Pings.

Run: ``.venv/bin/python bench/bench_sim_realtime.py [--seconds 20]`` (prints figures; no
pass/fail). Target (issue 3): the real-time mode keeps its rates with < 5 ms jitter (p99) while
serving one client.

The simulator runs in this process on the wall clock, serving UDP on loopback. The clients run
in a child process (so they do not compete for this interpreter's GIL): one MAVLink client (a
pymavlink ``udpout`` link, like a GCS) asks for ATTITUDE at 50 Hz and
SERVO_OUTPUT_RAW / RC_CHANNELS at 20 Hz, sends heartbeats at 1 Hz and RC overrides at 20 Hz;
a brping Ping1D client polls ``distance`` at 10 Hz and a Ping360 client transmits back to back.
Jitter is the lateness of each simulator frame's wake-up against its schedule; the received
message rates show the telemetry keeps up. A second part measures the lockstep speed of the
same runner (virtual clock, in-memory link) for comparison.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import statistics
import sys
import threading
import time
from collections import Counter

from brping import Ping1D, Ping360
from brping import definitions as d
from pymavlink import mavutil

from rovapp.bench.simulator import runner_rtf
from rovapp.clock import WallClock
from rovapp.sim.config import SimConfig
from rovapp.sim.endpoints_config import AutopilotSettings, EndpointsConfig
from rovapp.sim.runner import SimRunner

ENDPOINTS = EndpointsConfig(
    mavlink_udp_port=0,
    mavlink_udp_out=(),
    mavlink_tcp_port=None,
    ping1d_port=0,
    ping360_port=0,
    autopilot=AutopilotSettings(boot_time=0.0),
)


def mavlink_client(port: int, stop: threading.Event, counts: Counter[str]) -> None:
    m = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega"
    )
    m.mav.heartbeat_send(6, 8, 0, 0, 4)
    m.wait_heartbeat(timeout=5)
    for msg_id, us in ((30, 20_000), (36, 50_000), (65, 50_000)):
        m.mav.command_long_send(1, 1, 511, 0, msg_id, us, 0, 0, 0, 0, 0)
    m.arducopter_arm()
    next_rc = next_hb = time.monotonic()
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_rc:
            m.mav.rc_channels_override_send(1, 1, 1500, 1500, 1500, 1520, 1550, 1500, 1500, 1500)
            next_rc += 0.05
        if now >= next_hb:
            m.mav.heartbeat_send(6, 8, 0, 0, 4)
            next_hb += 1.0
        msg = m.recv_match(blocking=True, timeout=0.01)
        if msg is not None:
            counts[msg.get_type()] += 1
    m.close()


def ping_clients(p1: int, p360: int, stop: threading.Event, counts: Counter[str]) -> None:
    a = Ping1D(payload_dict=d.payload_dict_ping1d)
    a.connect_udp("127.0.0.1", p1)
    b = Ping360()
    b.connect_udp("127.0.0.1", p360)
    b.initialize()
    angle = 0
    while not stop.is_set():
        if a.get_distance() is not None:
            counts["ping1d.distance"] += 1
        if b.transmitAngle(angle) is not None:
            counts["ping360.device_data"] += 1
        angle = (angle + 1) % 400


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


async def realtime(seconds: float) -> None:
    runner = SimRunner(SimConfig(), WallClock(), endpoints=ENDPOINTS)
    ready = asyncio.Event()
    async with asyncio.TaskGroup() as tg:
        tg.create_task(runner.run(ready), name="bench.sim")
        await ready.wait()
        addr = runner.addresses
        child = await asyncio.create_subprocess_exec(
            sys.executable,
            __file__,
            "--client",
            str(seconds + 2.0),
            str(addr["mavlink"][1]),
            str(addr["ping1d"][1]),
            str(addr["ping360"][1]),
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.DEVNULL,
        )
        await asyncio.sleep(2.0)  # warm-up (client start, arming); measure from here
        s0 = runner.stats()
        t0 = time.monotonic()
        await asyncio.sleep(seconds)
        elapsed = time.monotonic() - t0
        s1 = runner.stats()
        out, _ = await child.communicate()
        runner.stop()
    rates = json.loads(out.decode().strip().splitlines()[-1])
    late = [x * 1000 for x in s1.lateness[len(s0.lateness) :]]
    busy = [x * 1000 for x in s1.busy[len(s0.busy) :]]
    frames = s1.frames - s0.frames
    print(
        f"real time, {elapsed:.1f} s, frame {runner.frame_dt * 1000:.1f} ms "
        f"(physics {1 / runner.sim.physics_dt:.0f} Hz), one MAVLink client + Ping1D + Ping360"
    )
    print(
        f"  frames {frames} ({frames / elapsed:.1f} /s, scheduled {1 / runner.frame_dt:.0f} /s), "
        f"overruns {s1.overruns - s0.overruns}"
    )
    print(
        f"  wake-up lateness ms: p50 {statistics.median(late):.3f}  p99 {pct(late, 0.99):.3f}  "
        f"max {max(late):.3f}   (target p99 < 5 ms)"
    )
    print(
        f"  frame work ms:        p50 {statistics.median(busy):.3f}  p99 {pct(busy, 0.99):.3f}  "
        f"max {max(busy):.3f}   (host load average {os.getloadavg()[0]:.2f} on "
        f"{os.cpu_count()} CPUs)"
    )
    for name, rate in rates.items():
        print(f"  client received {name:20s} {rate:7.1f} /s")


def client_main(seconds: float, mav_port: int, p1: int, p360: int) -> None:
    stop = threading.Event()
    counts: Counter[str] = Counter()
    threads = [
        threading.Thread(target=mavlink_client, args=(mav_port, stop, counts)),
        threading.Thread(target=ping_clients, args=(p1, p360, stop, counts)),
    ]
    for t in threads:
        t.start()
    time.sleep(seconds)
    stop.set()
    for t in threads:
        t.join()
    names = (
        "ATTITUDE",
        "SERVO_OUTPUT_RAW",
        "RC_CHANNELS",
        "VFR_HUD",
        "HEARTBEAT",
        "ping1d.distance",
        "ping360.device_data",
    )
    print(json.dumps({n: counts[n] / seconds for n in names}))


def lockstep(seconds: float) -> None:
    wall, cpu = runner_rtf(seconds)
    print(
        f"lockstep, {seconds:.0f} s simulated: {wall:.0f}x real time (CPU {cpu:.0f}x; "
        "autopilot + telemetry to one in-memory client; Pings idle)"
    )


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--client":
        seconds, *ports = sys.argv[2:]
        client_main(float(seconds), *(int(p) for p in ports))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="measured real-time window")
    args = parser.parse_args()
    print(f"{platform.python_implementation()} {platform.python_version()}, {platform.machine()}")
    asyncio.run(realtime(args.seconds))
    lockstep(120.0)


if __name__ == "__main__":
    main()
