"""The udpin peer lock: one peer, learnt from the autopilot's HEARTBEAT or pinned; no strangers.

Real sockets on 127.0.0.1 (free ports from the kernel) with the link on a VirtualClock: the
autopilot and the strangers are plain UDP sockets, so what a stranger received is read straight
from its socket. Loopback ``sendto`` queues the datagram at the receiver before it returns, so
"nothing arrived" is checked after a later datagram to the real peer did arrive.
"""

from __future__ import annotations

import asyncio
import socket
from collections.abc import AsyncIterator, Callable, Iterator
from contextlib import asynccontextmanager, contextmanager
from pathlib import Path
from typing import Any

import pytest
import structlog
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.bus import Bus
from rovapp.clock import VirtualClock, WallClock
from rovapp.config import load_config
from rovapp.errors import ConfigError, UsageError
from rovapp.messages import Topics
from rovapp.vehicle import VehicleConfig, VehicleLink
from rovapp.vehicle.fakes import FakeArduSub
from rovapp.vehicle.transports import PeerLock, UdpTransport, open_transport, parse_peer, parse_uri

from .conftest import run_until

ALT_HOLD, MANUAL = 2, 19
TIMEOUT = 10.0  # wall-clock bound on any single wait


def frame(build: Callable[[Any], Any], src: tuple[int, int] = (1, 1)) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    return bytes(build(mav).pack(mav))


def heartbeat(
    mode: int = MANUAL, base_mode: int = 81, src: tuple[int, int] = (1, 1), kind: int = 12
) -> bytes:
    return frame(lambda m: m.heartbeat_encode(kind, 3, base_mode, mode, 3, 3), src)


def attitude(yaw: float = 1.0) -> bytes:
    return frame(lambda m: m.attitude_encode(1, 0.1, 0.2, yaw, 0.0, 0.0, 0.0))


class Udp:
    """A plain UDP socket on 127.0.0.1 with the ``send``/``recv`` a FakeArduSub serves on."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.target: tuple[str, int] | None = None
        self.received: list[bytes] = []  # what recv() returned (to whoever serves on it)

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()
        return str(host), int(port)

    @property
    def uri_peer(self) -> str:
        return f"{self.address[0]}:{self.address[1]}"

    def sendto(self, data: bytes) -> None:
        assert self.target is not None
        self.sock.sendto(data, self.target)

    async def send(self, data: bytes) -> None:
        self.sendto(data)

    async def recv(self) -> bytes:
        data, _ = await asyncio.get_running_loop().sock_recvfrom(self.sock, 65535)
        self.received.append(bytes(data))
        return bytes(data)

    def drain(self) -> list[bytes]:
        """Everything queued at this socket now."""
        out = []
        while True:
            try:
                out.append(self.sock.recv(65535))
            except BlockingIOError:
                return out

    def close(self) -> None:
        self.sock.close()


@contextmanager
def sockets(n: int) -> Iterator[list[Udp]]:
    ends = [Udp() for _ in range(n)]
    try:
        yield ends
    finally:
        for end in ends:
            end.close()


@asynccontextmanager
async def udpin_link(clock: VirtualClock, **config: Any) -> AsyncIterator[VehicleLink]:
    cfg = VehicleConfig(connection="udpin:127.0.0.1:0", streams={}, **config)
    async with VehicleLink(cfg, Bus(clock), clock) as link:
        yield link


def link_address(link: VehicleLink) -> tuple[str, int]:
    transport = link._transport
    assert isinstance(transport, UdpTransport)
    return transport.local_address


@asynccontextmanager
async def serving(fake: FakeArduSub, end: Udp, clock: VirtualClock) -> AsyncIterator[FakeArduSub]:
    task = asyncio.create_task(fake.serve(end, clock), name="test.fake-ardusub")
    try:
        yield fake
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


async def drive(clock: VirtualClock, coro: Any) -> Any:
    """Run ``coro`` while virtual time moves on (it waits on the link's clock)."""
    task = asyncio.ensure_future(coro)
    await run_until(clock, task.done)
    return task.result()


def lock_of(link: VehicleLink) -> PeerLock:
    lock = link.peer_lock
    assert lock is not None
    return lock


# -- the heartbeat check and the lock's rules, without sockets -----------------------------------


def test_only_a_clean_autopilot_heartbeat_passes_the_check() -> None:
    link = VehicleLink(VehicleConfig(), Bus(WallClock()), WallClock())
    good = heartbeat()
    assert link.carries_autopilot_heartbeat(good)
    assert link.carries_autopilot_heartbeat(attitude() + good + attitude())
    rejected = {
        "garbage": b"\x00garbage\xff" * 4,
        "empty": b"",
        "attitude only": attitude(),
        "other system": heartbeat(src=(2, 1)),
        "other component": heartbeat(src=(1, 2)),
        "a GCS heartbeat": heartbeat(src=(255, 190), kind=mavlink.MAV_TYPE_GCS),
        "not a submarine": heartbeat(kind=mavlink.MAV_TYPE_QUADROTOR),
        "garbage first": b"garbage" + good,
        # a v1 start byte: pymavlink would wait for 261 bytes and swallow the next datagrams
        "partial frame after it": good + b"\xfe",
        "truncated": good[:-3],
        "bad CRC": good[:-1] + bytes([good[-1] ^ 0xFF]),
    }
    passed = [name for name, data in rejected.items() if link.carries_autopilot_heartbeat(data)]
    assert passed == []
    assert link.session.received == 0  # the check never touches the link's own session


def test_the_check_needs_our_signature_on_a_signed_link(tmp_path: Path) -> None:
    from rovapp.safety.signing import make_signing

    key = bytes(range(32))
    key_file = tmp_path / "key"
    key_file.write_bytes(key)
    key_file.chmod(0o600)

    def signed(with_key: bytes) -> bytes:
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        mav.signing = make_signing(with_key, link_id=0, timestamp=10**12, sign_outgoing=True)
        return bytes(mav.heartbeat_encode(12, 3, 81, MANUAL, 3, 3).pack(mav))

    async def check() -> list[bool]:
        clock = VirtualClock()
        cfg = VehicleConfig(connection="udpin:127.0.0.1:0", signing_key_file=str(key_file))
        async with VehicleLink(cfg, Bus(clock), clock) as link:
            return [
                link.carries_autopilot_heartbeat(data)
                for data in (signed(key), heartbeat(), signed(bytes(32)))
            ]

    assert asyncio.run(check()) == [True, False, False]  # ours; unsigned; another key


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


AP, STRANGER, ROUTER2 = ("127.0.0.1", 14551), ("127.0.0.1", 40000), ("127.0.0.1", 40001)


def test_lock_rules_before_after_and_on_a_peer_change() -> None:
    link = VehicleLink(VehicleConfig(), Bus(WallClock()), WallClock())
    now, down = Clock(), [False]
    lock = PeerLock(
        link.carries_autopilot_heartbeat,
        relock_after_s=4.0,
        may_relock=lambda: down[0],
        now=now,
    )
    # before the lock: only the autopilot's heartbeat locks, whoever sends it
    assert not lock.admit(b"garbage", STRANGER)
    assert not lock.admit(attitude(), AP)
    assert not lock.admit(heartbeat(src=(2, 1)), STRANGER)
    assert (lock.peer, lock.unlocked, lock.strangers) == (None, 3, 0)
    assert lock.admit(heartbeat(), AP)
    assert lock.peer == AP
    # after it: the peer's datagrams pass whatever they hold, nobody else's
    assert lock.admit(b"anything", AP)
    assert not lock.admit(heartbeat(mode=ALT_HOLD), STRANGER)
    assert not lock.admit(attitude(), STRANGER)
    assert lock.strangers == 2
    # a peer change: silent peer AND a lost link AND the autopilot's heartbeat
    now.t += 4.5
    assert not lock.admit(heartbeat(), ROUTER2)  # the link is not (yet) down
    down[0] = True
    now.t = 100.0 + 3.9
    assert not lock.admit(heartbeat(), ROUTER2)  # silent for less than 4 s
    now.t = 100.0 + 4.5
    assert not lock.admit(attitude(), ROUTER2)  # not a heartbeat
    assert lock.admit(heartbeat(), ROUTER2)
    assert (lock.peer, lock.relocks) == (ROUTER2, 1)
    assert not lock.admit(heartbeat(), AP)  # the old peer is a stranger now


def test_a_pinned_peer_never_changes() -> None:
    now = Clock()
    lock = PeerLock(lambda _data: True, pinned=AP, may_relock=lambda: True, now=now)
    assert lock.peer == AP
    assert not lock.admit(heartbeat(), STRANGER)  # before AP ever said anything
    now.t += 3600.0
    assert not lock.admit(heartbeat(), STRANGER)
    assert lock.admit(b"", AP)
    assert (lock.peer, lock.relocks, lock.strangers) == (AP, 0, 2)


def test_stranger_warnings_are_rate_limited_per_address() -> None:
    now = Clock()
    lock = PeerLock(lambda _data: True, pinned=AP, now=now, warn_interval_s=5.0)
    with structlog.testing.capture_logs() as logs:
        for i in range(100):  # 100 datagrams in 1 s from one address
            now.t = 100.0 + i * 0.01
            lock.admit(b"x", STRANGER)
        now.t = 104.9
        lock.admit(b"x", ROUTER2)  # another address has its own budget
        now.t = 105.1
        lock.admit(b"x", STRANGER)
    warnings = [(e["source"], e["dropped"]) for e in logs if e["log_level"] == "warning"]
    assert warnings == [("127.0.0.1:40000", 1), ("127.0.0.1:40001", 1), ("127.0.0.1:40000", 100)]
    assert logs[0]["event"] == "datagram from another address dropped"
    assert logs[0]["peer"] == "127.0.0.1:14551"
    assert lock.strangers == 102


def test_a_flood_from_many_ports_keeps_the_log_and_the_table_bounded() -> None:
    now = Clock()
    lock = PeerLock(lambda _data: True, pinned=AP, now=now, warn_interval_s=5.0)
    with structlog.testing.capture_logs() as logs:
        for port in range(1024, 11024):  # 10000 source ports in 1 s
            now.t += 0.0001
            lock.admit(b"x", ("127.0.0.1", port))
    assert lock.strangers == 10000
    assert len(logs) <= 33  # 32 addresses one by one, the rest as one
    assert len(lock._last_warn) <= 33


def test_parse_peer_and_the_transport_refuse_what_cannot_work() -> None:
    assert parse_peer("127.0.0.1:14551") == ("127.0.0.1", 14551)
    assert parse_peer("[0:0::1]:9") == ("::1", 9)
    for bad in ("localhost:14551", "127.0.0.1", "0.0.0.0:1", "224.0.0.1:5", "1.2.3.4:0", "::1:5"):
        with pytest.raises(ValueError, match="HOST:PORT"):
            parse_peer(bad)

    async def open_with_a_lock(uri: str) -> None:
        await open_transport(uri, lock=PeerLock(lambda _data: True))

    for uri in ("udpout:127.0.0.1:14550", "tcp:127.0.0.1:1"):
        with pytest.raises(UsageError, match="only udpin"):
            asyncio.run(open_with_a_lock(uri))


# -- config -------------------------------------------------------------------------------------

PEER_ERRORS = [
    ('peer = "localhost:14551"', ["vehicle.peer = 'localhost:14551'", "not an IP address"]),
    ('peer = "127.0.0.1"', ["vehicle.peer = '127.0.0.1'", "expected HOST:PORT"]),
    ('peer = "127.0.0.1:0"', ["vehicle.peer = '127.0.0.1:0'", "port 0 out of range"]),
    ('peer = "0.0.0.0:14551"', ["vehicle.peer = '0.0.0.0:14551'", "not one host's address"]),
    ('peer = "::1:14551"', ["vehicle.peer = '::1:14551'", "needs brackets ([::1]:14551)"]),
    ('peer = "[::1]:14551"', ["vehicle.peer = '[::1]:14551'", "IPv4 and IPv6 differ"]),
    (
        'connection = "udpout:127.0.0.1:14550"\npeer = "127.0.0.1:14551"',
        ["vehicle.peer = '127.0.0.1:14551'", "peer needs a udpin: connection"],
    ),
    (
        'backend = "mavsdk"\npeer = "127.0.0.1:14551"',
        ["vehicle: ", "the udpin peer lock cannot be kept"],
    ),
    ("peer = 14551", ["vehicle.peer = 14551", "valid string"]),
]


@pytest.mark.parametrize(("lines", "fragments"), PEER_ERRORS, ids=[e[0] for e in PEER_ERRORS])
def test_bad_peer_config_message(tmp_path: Path, lines: str, fragments: list[str]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(f"version = 1\n[vehicle]\n{lines}\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"


def test_good_peer_config(tmp_path: Path) -> None:
    path = tmp_path / "good.toml"
    path.write_text('version = 1\n[vehicle]\npeer = "127.0.0.1:14551"\n', encoding="utf-8")
    assert load_config(path).root.vehicle.peer == "127.0.0.1:14551"
    v6 = VehicleConfig(connection="udpin:::1:14550", peer="[::1]:14551")
    assert parse_uri(v6.connection).host == "::1" and parse_peer(v6.peer) == ("::1", 14551)
    assert VehicleConfig(connection="udpin:localhost:14550", peer="127.0.0.1:1").peer


# -- the link over real sockets -------------------------------------------------------------------


async def test_a_stranger_before_the_lock_is_not_answered_and_does_not_lock() -> None:
    clock = VirtualClock()
    with sockets(2) as (ap, stranger):
        async with udpin_link(clock) as link:
            ap.target = stranger.target = link_address(link)
            lock = lock_of(link)
            junk = [
                b"garbage\x00\xfe",
                attitude(),
                heartbeat(src=(2, 1)),
                heartbeat() + b"\xfe",
                frame(lambda m: m.statustext_encode(2, b"forged")),
            ]
            for data in junk:
                stranger.sendto(data)
            await run_until(clock, lambda: lock.unlocked == len(junk))
            await clock.advance(2.0)  # two of our heartbeats are due: nobody to send them to
            transport = link._transport
            assert isinstance(transport, UdpTransport)
            assert transport.dropped_sends >= 2 and lock.peer is None
            assert link.autopilot is None and link.session.received == 0
            assert not link.statustext
            async with serving(FakeArduSub(), ap, clock):
                await run_until(clock, lambda: link.link_up)
                await clock.advance(1.5)
                assert lock.peer == ap.address
                assert ap.received  # our heartbeats go to the autopilot ...
                assert stranger.drain() == []  # ... and never went to the stranger
            assert "peer=127.0.0.1:" in repr(link) and "unlocked=5" in repr(link)


async def test_after_the_lock_a_stranger_gets_nothing_and_changes_nothing() -> None:
    clock = VirtualClock()
    with sockets(2) as (ap, stranger):
        async with udpin_link(clock) as link:
            ap.target = stranger.target = link_address(link)
            heartbeats: list[tuple[int, bool]] = []

            def record(msg: Any, _now: float) -> None:
                if msg.get_type() == "HEARTBEAT":
                    heartbeats.append((int(msg.custom_mode), bool(msg.base_mode & 0x80)))

            async with serving(FakeArduSub(), ap, clock) as fake:
                await run_until(clock, lambda: link.link_up)
                await drive(clock, link.arm())  # confirmed by the next heartbeat
                assert link.status().armed and link.status().mode == "MANUAL"
                link.listeners.append(record)
                # The attack: garbage, then a forged disarmed ALT_HOLD heartbeat, plus
                # everything else a spoofer would try from the autopilot's own sysid/compid.
                forged = [
                    b"garbage" + heartbeat(mode=ALT_HOLD),
                    heartbeat(mode=ALT_HOLD),
                    attitude(yaw=-3.0),
                    frame(lambda m: m.statustext_encode(2, b"forged")),
                    frame(lambda m: m.command_ack_encode(400, 0, 0, 0, 255, 191)),
                ]
                for data in forged:
                    stranger.sendto(data)
                # 3 s of overrides at 20 Hz, the forged datagrams repeated in between
                before = len(fake.overrides)
                for i in range(60):
                    await link.send_rc_override([1500, 1500, 1500, 1500, 1600, 1500, 1500, 1500])
                    stranger.sendto(forged[i % len(forged)])
                    await clock.advance(0.05)
                await run_until(clock, lambda: len(fake.overrides) - before >= 60)
                assert stranger.drain() == []  # not one of our heartbeats or overrides
                assert link.stranger_datagrams == len(forged) + 60
                assert link.status().armed and link.status().mode == "MANUAL" and link.link_up
                assert heartbeats and set(heartbeats) == {(MANUAL, True)}
                assert link.bus.last(Topics.ATTITUDE) is None  # the fake sends none
                assert all(text != "forged" for _, _, text in link.statustext)
                assert lock_of(link).peer == ap.address


async def test_a_forged_ack_from_the_autopilot_ids_at_another_address_is_ignored() -> None:
    clock = VirtualClock()
    with sockets(2) as (ap, stranger):
        async with udpin_link(clock) as link:
            ap.target = stranger.target = link_address(link)
            async with serving(FakeArduSub(), ap, clock):
                await run_until(clock, lambda: link.link_up)
                command = 31010  # MAV_CMD_USER_1: the fake answers UNSUPPORTED (3)
                task = asyncio.create_task(
                    link.command("user 1", command, lambda c: link.session.command_long(command))
                )
                await asyncio.sleep(0)  # the COMMAND_LONG is out, its ACK awaited
                # queued at our socket before the real ACK exists: without the lock it won
                stranger.sendto(frame(lambda m: m.command_ack_encode(command, 0, 0, 0, 255, 191)))
                assert await asyncio.wait_for(task, TIMEOUT) == 3
                assert link.stranger_datagrams == 1


async def test_a_pinned_peer_is_talked_to_first_and_never_replaced() -> None:
    clock = VirtualClock()
    with sockets(3) as (ap, stranger, other):
        async with udpin_link(clock, peer=ap.uri_peer) as link:
            ap.target = stranger.target = other.target = link_address(link)
            lock = lock_of(link)
            await clock.advance(0.1)
            assert len(ap.drain()) == 1  # our first heartbeat, before the autopilot said a word
            stranger.sendto(heartbeat())  # would have won the race without the pin
            await run_until(clock, lambda: lock.strangers == 1)
            assert link.autopilot is None
            async with serving(FakeArduSub(), ap, clock):
                await run_until(clock, lambda: link.link_up)
            # the autopilot falls silent; a second "autopilot" heartbeats for 10 s
            async with serving(FakeArduSub(), other, clock):
                await clock.advance(10.0)
            assert not link.link_up and link.link_losses == 1
            assert lock.peer == ap.address and lock.relocks == 0 and lock.strangers > 10
            assert stranger.drain() == [] and other.drain() == []


async def test_the_peer_changes_only_after_the_link_has_been_lost_for_a_second() -> None:
    # The router restarts and comes back on another port (a new source port).
    clock = VirtualClock()
    with structlog.testing.capture_logs() as logs, sockets(2) as (old, new):
        async with udpin_link(clock) as link:
            old.target = new.target = link_address(link)
            names = (old.uri_peer, new.uri_peer)
            lock = lock_of(link)
            async with serving(FakeArduSub(), old, clock):
                await run_until(clock, lambda: link.link_up)
                await clock.advance(0.45)  # the fake beats at t = 0, 1, ...: between two
                last = link.session.last_rx
                assert last is not None
            async with serving(FakeArduSub(), new, clock) as fake:
                # Within heartbeat_timeout_s + 1 s the new address is a stranger, link up or not.
                await run_until(clock, lambda: not link.link_up, step=0.01)
                lost_at = clock.now()
                await run_until(clock, lambda: lock.peer == new.address, step=0.01)
                relocked_at = clock.now()
                old.drain()  # what we sent before the change
                await link.send_rc_override([1500, 1500, 1500, 1500, 1700, 1500, 1500, 1500])
                await run_until(clock, lambda: link.link_up and bool(fake.overrides))
                assert old.drain() == []  # after the change nothing goes to the old address
                strangers = link.stranger_datagrams  # the new router's beats before the change
                assert strangers == 4
                old.sendto(heartbeat(mode=ALT_HOLD))  # the old address is a stranger now
                await run_until(clock, lambda: link.stranger_datagrams == strangers + 1)
                await clock.advance(1.0)
                assert link.status().mode == "MANUAL" and lock.peer == new.address
    assert 3.0 < lost_at - last <= 3.05
    assert 4.0 < relocked_at - last <= 5.0  # the new router's next heartbeat after 4 s
    assert lock.relocks == 1 and link.link_losses == 1  # the loss was declared first
    changed = [e for e in logs if e["event"] == "vehicle peer changed"]
    assert len(changed) == 1 and changed[0]["log_level"] == "warning"
    assert (changed[0]["old"], changed[0]["new"]) == names
    assert changed[0]["silent_s"] > 4.0


async def test_udpin_against_the_simulator_locks_onto_its_port() -> None:
    # `rovapp sim` pushes from its UDP server port to a udpin listener, as `rovapp run` uses it.
    from rovapp.sim.config import SimConfig
    from rovapp.sim.endpoints_config import EndpointsConfig
    from rovapp.sim.runner import SimRunner

    clock = WallClock()
    config = VehicleConfig(connection="udpin:127.0.0.1:0", streams={"ATTITUDE": 20.0})
    with sockets(1) as (stranger,):
        async with VehicleLink(config, Bus(clock), clock) as link:
            host, port = link_address(link)
            endpoints = EndpointsConfig(
                mavlink_udp_port=0,
                mavlink_udp_out=(f"{host}:{port}",),
                mavlink_tcp_port=None,
                ping1d_port=None,
                ping360_port=None,
            )
            runner = SimRunner(SimConfig(), clock, endpoints=endpoints)
            ready = asyncio.Event()
            sim = asyncio.create_task(runner.run(ready), name="test.sim")
            try:
                await asyncio.wait_for(ready.wait(), TIMEOUT)
                await link.wait_heartbeat(TIMEOUT)
                assert lock_of(link).peer == runner.addresses["mavlink"]
                stranger.target = (host, port)
                stranger.sendto(heartbeat(mode=ALT_HOLD))
                await link.set_mode("ALT_HOLD")
                await link.set_mode("MANUAL")
                assert await link.request_streams() == {"ATTITUDE": 0}
                await link.send_rc_override([1500, 1500, 1600, 1500, 1500, 1500, 1500, 1500])
                assert await link.request_streams() == {"ATTITUDE": 0}  # the override is in
                assert runner.autopilot.channels(clock.now())[2] == 1600
                assert link.status().mode == "MANUAL"
                assert link.stranger_datagrams == 1 and stranger.drain() == []
            finally:
                runner.stop()
                await asyncio.wait_for(sim, TIMEOUT)
