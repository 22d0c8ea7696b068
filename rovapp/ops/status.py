"""The status server: answers ``rovapp status`` over a unix socket, from the bus alone.

Protocol: the client connects, sends one JSON line, and reads one JSON line back; then the server
closes the connection. ``{"request": "status"}`` answers the snapshot below;
``{"request": "command", "command": "start"}`` (start, pause, resume, abort, stop, pilot) is
passed to the lifecycle's command service, logged with the asking process's uid (SO_PEERCRED),
and answered with its :class:`~rovapp.messages.CommandAnswer`. The socket lives in the service's
runtime directory with mode 0600, so only the service user (and root) may ask.

Everything in the answer comes from bus topics — vehicle status, sensor health records, the
arbiter's debug record and the mission topic when there is one — plus the bus's own per-topic
statistics, so the server needs no reference to any other component — and the process's own
pid and rovapp version (``rovapp_version``: what an upgrade check compares).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import socket
import stat
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rovapp import __version__
from rovapp.bus import Bus, Topic
from rovapp.clock import Clock
from rovapp.lifecycle.states import CommandService
from rovapp.logs import get_logger
from rovapp.messages import SensorHealth, Topics
from rovapp.ops.encoding import to_jsonable

__all__ = [
    "PROTOCOL_VERSION",
    "StatusServer",
    "default_socket_path",
    "format_status",
    "socket_candidates",
    "status_snapshot",
]

#: Bumped when a key of the answer changes meaning.
PROTOCOL_VERSION = 1
_MAX_REQUEST = 4096


def socket_candidates(environ: Mapping[str, str] | None = None) -> list[Path]:
    """Where the status socket may be, most specific first (the client tries each)."""
    env = os.environ if environ is None else environ
    out = []
    if env.get("RUNTIME_DIRECTORY"):
        # systemd may list several directories separated by ':'; ours is the first.
        out.append(Path(env["RUNTIME_DIRECTORY"].split(":")[0]) / "status.sock")
    out.append(Path("/run/rovapp/status.sock"))
    if env.get("XDG_RUNTIME_DIR"):
        out.append(Path(env["XDG_RUNTIME_DIR"]) / "rovapp" / "status.sock")
    out.append(Path(f"/tmp/rovapp-{os.getuid()}/status.sock"))  # per-user dir, created 0700
    return out


def default_socket_path(configured: str = "", environ: Mapping[str, str] | None = None) -> Path:
    """The path the server binds: configured, else the runtime directory, else a user dir."""
    if configured:
        return Path(configured)
    env = os.environ if environ is None else environ
    if env.get("RUNTIME_DIRECTORY"):
        return socket_candidates(env)[0]
    if env.get("XDG_RUNTIME_DIR"):
        return Path(env["XDG_RUNTIME_DIR"]) / "rovapp" / "status.sock"
    return Path(f"/tmp/rovapp-{os.getuid()}/status.sock")  # per-user dir, created 0700


def status_snapshot(
    bus: Bus,
    clock: Clock,
    health: Mapping[str, tuple[float, SensorHealth]],
    mission_topic: Topic[Any] | None = None,
    active_threshold: float = 1e-6,
    lifecycle: Mapping[str, object] | None = None,
) -> dict[str, Any]:
    """The status answer, built from the bus.

    Args:
        bus: the bus.
        clock: the app's clock (ages are in its seconds).
        health: the newest health record per sensor and when it arrived.
        mission_topic: the mission progress topic, if the app has one.
        active_threshold: activations above this count as an active behaviour.
        lifecycle: the command service's snapshot (state, allowed commands, ...), if any.
    """
    now = clock.now()
    vehicle = bus.last(Topics.VEHICLE)
    debug = bus.last(Topics.ARBITER_DEBUG)
    contour = bus.last(Topics.CONTOUR)
    mission = bus.last(mission_topic) if mission_topic is not None else None
    activations = dict(debug.activations) if debug is not None else {}
    sensors = {}
    for name, (arrived, record) in sorted(health.items()):
        entry = to_jsonable(record)
        entry["report_age_s"] = now - arrived
        sensors[name] = entry
    return {
        "version": PROTOCOL_VERSION,
        # the version this process runs: after an upgrade, the new one only once restarted
        "rovapp_version": __version__,
        "time": now,
        "pid": os.getpid(),
        "lifecycle": to_jsonable(dict(lifecycle)) if lifecycle else None,
        "mode": vehicle.mode if vehicle is not None else None,
        "armed": vehicle.armed if vehicle is not None else None,
        "vehicle": None
        if vehicle is None
        else {**to_jsonable(vehicle), "age_s": bus.age(Topics.VEHICLE)},
        "behaviours": {
            "active": sorted(n for n, a in activations.items() if a > active_threshold),
            "activations": to_jsonable(activations),
            "rule_strengths": to_jsonable(debug.rule_strengths) if debug is not None else {},
            "fused": to_jsonable(debug.fused) if debug is not None else None,
            "age_s": bus.age(Topics.ARBITER_DEBUG),
        },
        "contour": to_jsonable(contour),
        "mission": to_jsonable(mission),
        # rovapp.safety: the supervisor's state and its last failsafe transition
        "safety": to_jsonable(bus.last(Topics.SAFETY)),
        "last_failsafe": to_jsonable(bus.last(Topics.FAILSAFE)),
        "sensors": sensors,
        "topics": {
            s.name: {"count": s.count, "rate_hz": s.rate_hz, "age_s": s.age_s}
            for s in bus.all_stats()
        },
    }


def _fmt(value: Any, unit: str = "", digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}{unit}"
    return f"{value}{unit}"


def format_status(data: Mapping[str, Any]) -> str:
    """The answer as text for a terminal."""
    armed = data.get("armed")
    life = data.get("lifecycle") or {}
    lines = [
        f"mission state: {life.get('state', '-')}"
        + (f" ({life['reason']})" if life.get("reason") else "")
        + (f"   allowed: {', '.join(life.get('allowed') or []) or 'none'}" if life else ""),
        f"mode: {data.get('mode') or 'unknown'}   armed: "
        + ("-" if armed is None else "yes" if armed else "no")
        + (
            f"   link: {'up' if data['vehicle'].get('link_up') else 'DOWN'}"
            f" (heartbeat {_fmt(data['vehicle'].get('age_s'), ' s', 1)} ago)"
            if data.get("vehicle")
            else "   link: no heartbeat yet"
        ),
    ]
    beh = data.get("behaviours") or {}
    acts = beh.get("activations") or {}
    lines.append("behaviours: " + (", ".join(beh.get("active") or []) or "none active"))
    for name, value in sorted(acts.items()):
        lines.append(f"  {name:<12} activation {_fmt(value)}")
    mission = data.get("mission")
    lines.append("mission: " + ("-" if mission is None else json.dumps(mission, sort_keys=True)))
    safety = data.get("safety")
    if safety:
        counts = ", ".join(f"{k} {v}" for k, v in sorted((safety.get("counts") or {}).items()))
        lines.append(
            f"safety: output {safety.get('output')}"
            + ("  mission HELD" if safety.get("mission_held") else "")
            + ("  mission ABORTED" if safety.get("mission_aborted") else "")
            + f"  active: {', '.join(safety.get('active') or []) or 'none'}"
            + (f"  failsafes: {counts}" if counts else "")
        )
        check = safety.get("thrusters")
        if check:  # how near the dead-thruster detector came to firing (none: it is off)
            lowest = check.get("lowest_yaw_authority")
            lines.append(
                f"  thruster check: {check.get('turn_samples', 0)} turn samples, lowest yaw"
                f" authority {'- (no median yet)' if lowest is None else f'{lowest:.3f}'},"
                f" longest roll {_fmt(check.get('highest_roll_s'), ' s', 2)}"
                + (f", {check['untimed']} untimed" if check.get("untimed") else "")
            )
    last = data.get("last_failsafe")
    if last:
        lines.append(
            f"  last failsafe: {last.get('fault')}:{last.get('source')} -> {last.get('reaction')}"
            f" ({'active' if last.get('active') else 'cleared'}) {last.get('detail', '')}"
        )
    lines.append("sensors:")
    sensors = data.get("sensors") or {}
    if not sensors:
        lines.append("  (no health reports yet)")
    for name, s in sensors.items():
        errors = ", ".join(
            f"{k} {s[k]}"
            for k in ("bad_checksums", "timeouts", "reconnects", "rejected")
            if s.get(k)
        )
        lines.append(
            f"  {name:<12} {s.get('state', '?'):<9} {_fmt(s.get('rate_hz'), ' Hz', 1):>9}"
            f"  last {_fmt(s.get('last_age_s'), ' s', 2)}"
            + (f"  errors: {errors}" if errors else "")
            + (f"  ({s['detail']})" if s.get("detail") else "")
        )
    lines.append(f"service: rovapp {data.get('rovapp_version') or '?'}, pid {data.get('pid', '?')}")
    return "\n".join(lines) + "\n"


def _peer(writer: asyncio.StreamWriter) -> str:
    """``uid N`` of the process at the other end of the unix socket (SO_PEERCRED)."""
    sock = writer.get_extra_info("socket")
    try:
        creds = sock.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
        _pid, uid, _gid = struct.unpack("3i", creds)
    except (OSError, AttributeError):
        return "uid ?"
    return f"uid {uid}"


class StatusServer:
    """Service: serves :func:`status_snapshot` on a unix socket (mode 0600).

    Args:
        bus: the bus to read.
        clock: the app's clock.
        path: the socket path (its directory is created 0700 if missing).
        mission_topic: the mission progress topic, once the app has one.
        log: a logger (default ``ops.status``).
        commands: the operator command service (``rovapp mission``); ``None``: refused.
    """

    name = "ops.status"

    def __init__(
        self,
        bus: Bus,
        clock: Clock,
        path: Path,
        mission_topic: Topic[Any] | None = None,
        log: Any = None,
        commands: CommandService | None = None,
    ) -> None:
        self._bus = bus
        self.commands = commands
        self._clock = clock
        self.path = path
        self.mission_topic = mission_topic
        self._log = log if log is not None else get_logger("ops.status")
        self.health: dict[str, tuple[float, SensorHealth]] = {}
        self.served = 0
        # Subscribed now so health records published before run() starts are not missed.
        self._health_sub = bus.queue(Topics.HEALTH, "ops.status", maxsize=256)

    def snapshot(self) -> dict[str, Any]:
        """The current answer."""
        self._drain()
        life = self.commands.snapshot() if self.commands is not None else None
        return status_snapshot(
            self._bus, self._clock, self.health, self.mission_topic, lifecycle=life
        )

    def _drain(self) -> None:
        while (record := self._health_sub.poll()) is not None:
            self.health[record.sensor] = (self._clock.now(), record)

    def _bind(self) -> socket.socket:
        self.path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        with contextlib.suppress(FileNotFoundError):
            if stat.S_ISSOCK(self.path.lstat().st_mode):
                self.path.unlink()  # a stale socket from a previous run
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        # The umask applies at bind(): the socket never exists with wider permissions.
        old = os.umask(0o177)
        try:
            sock.bind(str(self.path))
        except OSError:
            sock.close()
            raise
        finally:
            os.umask(old)
        os.chmod(self.path, 0o600)
        sock.listen(8)
        sock.setblocking(False)
        return sock

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            async with asyncio.timeout(2.0):  # a client that never sends must not pin a task
                line = await reader.readline()
            request = json.loads(line[:_MAX_REQUEST] or b"{}")
            kind = request.get("request", "status") if isinstance(request, dict) else None
            answer: dict[str, Any]
            if kind == "status":
                answer = self.snapshot()
            elif kind == "command" and isinstance(request.get("command"), str):
                answer = await self._command(str(request["command"]), _peer(writer))
            else:
                answer = {"error": f"unknown request {request!r}"}
            writer.write(json.dumps(answer, allow_nan=False).encode() + b"\n")
            await writer.drain()
            self.served += 1
        except (TimeoutError, ValueError, ConnectionError) as exc:
            self._log.warning("status_request_failed", error=repr(exc))
        finally:
            writer.close()
            with contextlib.suppress(ConnectionError):
                await writer.wait_closed()

    async def _command(self, command: str, who: str) -> dict[str, Any]:
        if self.commands is None:
            return {"error": "this service takes no commands"}
        answer = await self.commands.submit(command, who)
        result: dict[str, Any] = to_jsonable(answer)
        return result

    async def run(self, ready: asyncio.Event) -> None:
        """Serve until cancelled; the socket file is removed on the way out."""
        sock = self._bind()
        server = await asyncio.start_unix_server(self._handle, sock=sock)
        self._log.info("status_socket", path=str(self.path))
        ready.set()
        try:
            async with server:
                while True:
                    # Health records are folded in regularly so the queue never overflows.
                    record = await self._health_sub.get()
                    self.health[record.sensor] = (self._clock.now(), record)
                    self._drain()
        finally:
            self._health_sub.close()
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
