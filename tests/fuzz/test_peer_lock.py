"""Fuzzing the udpin peer lock: random datagrams from random source ports mixed into a real stream.

Property: once the autopilot's first HEARTBEAT has locked the link onto its address, nothing
another address sends, however well forged (the autopilot's sysid/compid, other modes, ACKs)
or broken, is delivered: the peer, the autopilot state and every decoded message stay the
autopilot's own, and nothing we send goes anywhere else. Before the lock, only a datagram that
is clean MAVLink holding an autopilot HEARTBEAT can lock.
"""

from __future__ import annotations

import asyncio
import socket
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rovapp.bus import Bus
from rovapp.clock import WallClock
from rovapp.vehicle import VehicleConfig, VehicleLink
from rovapp.vehicle.session import MavlinkSession
from rovapp.vehicle.transports import PeerLock, UdpTransport
from tests.fuzz.seeds import mavlink_frames
from tests.fuzz.strategies import wire

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SOCKETS = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])

AP = ("127.0.0.1", 14551)
MANUAL, ALT_HOLD = 19, 2


def _frame(build: Any, src: tuple[int, int] = (1, 1)) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    return bytes(build(mav).pack(mav))


#: The real autopilot: armed MANUAL heartbeats and ATTITUDE with yaw 0.5.
GENUINE = (
    _frame(lambda m: m.heartbeat_encode(12, 3, 209, MANUAL, 4, 3)),
    _frame(lambda m: m.attitude_encode(1, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)),
)
#: What a spoofer sends from the autopilot's own ids: another mode, disarmed, an ACK, text.
FORGED = (
    _frame(lambda m: m.heartbeat_encode(12, 3, 81, ALT_HOLD, 3, 3)),
    _frame(lambda m: m.attitude_encode(1, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0)),
    _frame(lambda m: m.command_ack_encode(400, 0, 0, 0, 255, 191)),
    _frame(lambda m: m.statustext_encode(2, b"forged")),
)
stranger_datagrams = st.one_of(
    st.sampled_from(FORGED),
    wire(mavlink_frames()),
    st.lists(st.sampled_from(FORGED), min_size=1, max_size=3).map(b"".join),
)
addresses = st.tuples(
    st.sampled_from(["127.0.0.1", "127.0.0.2", "10.0.0.7"]), st.integers(1, 65535)
).filter(lambda a: a != AP)


def _link() -> VehicleLink:
    clock = WallClock()
    return VehicleLink(VehicleConfig(), Bus(clock), clock)


def _has_autopilot_heartbeat(data: bytes) -> bool:
    # an independent check: a plain pymavlink parse of the datagram on its own
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    msgs = parser.parse_buffer(data) or []
    return any(
        m.get_type() == "HEARTBEAT" and (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
        for m in msgs
    )


@FUZZ
@given(
    before=st.lists(st.tuples(addresses, stranger_datagrams), max_size=6),
    mix=st.lists(
        st.tuples(st.one_of(st.none(), addresses), stranger_datagrams, st.integers(0, 1)),
        min_size=1,
        max_size=40,
    ),
    steps=st.lists(st.floats(0.0, 0.09), min_size=1, max_size=40),  # 40 steps < 4 s
)
def test_after_the_lock_nothing_from_another_address_gets_through(
    before: list[tuple[tuple[str, int], bytes]],
    mix: list[tuple[tuple[str, int] | None, bytes, int]],
    steps: list[float],
) -> None:
    link = _link()
    session = MavlinkSession(decode=("ATTITUDE",))  # what the link's reader would feed
    t = [0.0]
    lock = PeerLock(
        link.carries_autopilot_heartbeat,
        relock_after_s=4.0,
        may_relock=lambda: not session.link_up(t[0]),
        now=lambda: t[0],
    )
    # Before the lock, a stranger can lock only with a datagram holding the autopilot's beat.
    for addr, data in before:
        if lock.admit(data, addr):
            assert lock.peer == addr and _has_autopilot_heartbeat(data)
            return  # a forged heartbeat that came first wins: the documented limit
        assert lock.peer is None
    assert lock.admit(GENUINE[0], AP)
    session.receive(GENUINE[0], t[0])
    for i, (source, data, which) in enumerate(mix):
        t[0] += steps[i % len(steps)]  # the autopilot never falls silent for 4 s here
        if source is None:
            assert lock.admit(GENUINE[which], AP)
            msgs = session.receive(GENUINE[which], t[0])
            assert [m.get_type() for m in msgs] == [("HEARTBEAT", "ATTITUDE")[which]]
        else:
            assert not lock.admit(data, source)
        assert lock.peer == AP and lock.relocks == 0
        state = session.autopilot
        assert state is not None and (state.custom_mode, state.armed) == (MANUAL, True)
    assert lock.strangers == sum(1 for addr, _, _ in mix if addr is not None)


async def _over_sockets(plan: list[tuple[int, bytes]], n_strangers: int) -> None:
    clock = WallClock()
    config = VehicleConfig(connection="udpin:127.0.0.1:0", streams={})
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n_strangers + 1)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))  # the kernel's ephemeral ports: random source ports
            s.setblocking(False)
        ap, strangers = socks[0], socks[1:]
        async with VehicleLink(config, Bus(clock), clock) as link:
            transport = link._transport
            assert isinstance(transport, UdpTransport)
            target = transport.local_address
            seen: list[tuple[str, Any]] = []
            expected = 1 + sum(1 for who, _ in plan if who == 0)
            done: asyncio.Future[None] = asyncio.get_running_loop().create_future()

            def record(msg: Any, _now: float) -> None:
                kind = msg.get_type()
                value = msg.custom_mode if kind == "HEARTBEAT" else getattr(msg, "yaw", None)
                seen.append((kind, value))
                if len(seen) == expected and not done.done():
                    done.set_result(None)

            link.listeners.append(record)
            ap.sendto(GENUINE[0], target)
            await link.wait_heartbeat(5.0)
            lock = link.peer_lock
            assert lock is not None and lock.peer == ap.getsockname()
            strays = 0
            for who, data in plan:
                if who == 0:
                    ap.sendto(data, target)
                else:
                    strangers[(who - 1) % n_strangers].sendto(data, target)
                    strays += 1
                await link.send_rc_override([1500] * 8)
            await asyncio.wait_for(done, 5.0)  # the autopilot's last datagram was read ...
            # ... so every stranger datagram queued before it was judged, too
            assert link.stranger_datagrams == strays and lock.relocks == 0
            assert lock.peer == ap.getsockname()
            assert set(seen) <= {("HEARTBEAT", MANUAL), ("ATTITUDE", 0.5)}
            assert link.status().mode == "MANUAL" and link.status().armed
            for s in strangers:
                try:
                    s.recv(65535)
                except BlockingIOError:
                    continue
                raise AssertionError("a stranger received a datagram of ours")
    finally:
        for s in socks:
            s.close()


@SOCKETS
@given(
    n_strangers=st.integers(1, 4),
    plan=st.lists(
        st.one_of(
            st.tuples(st.just(0), st.sampled_from(GENUINE)),
            st.tuples(st.integers(1, 4), stranger_datagrams),
        ),
        min_size=1,
        max_size=30,
    ),
)
def test_over_real_sockets_the_lock_and_the_state_never_change(
    n_strangers: int, plan: list[tuple[int, bytes]]
) -> None:
    # the final datagram is the autopilot's, so its arrival proves the rest was judged
    asyncio.run(_over_sockets([*plan, (0, GENUINE[1])], n_strangers))
