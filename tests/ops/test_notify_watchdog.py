"""sd_notify over a fake NOTIFY_SOCKET, and the heartbeat-gated watchdog."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from rovapp.clock import VirtualClock
from rovapp.ops.fakes import NotifySocket
from rovapp.ops.notify import Notifier, notify_address
from rovapp.ops.watchdog import WatchdogPinger


@pytest.fixture
def sock(tmp_path: Path) -> Iterator[NotifySocket]:
    s = NotifySocket(tmp_path / "notify.sock")
    yield s
    s.close()


def test_path_socket_receives_ready_status_watchdog_stopping(sock: NotifySocket) -> None:
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": sock.address})
    assert notifier.enabled
    assert notifier.ready("running")
    assert notifier.watchdog()
    assert notifier.status("line one\nline two")
    assert notifier.stopping()
    assert sock.receive() == [
        {"READY": "1", "STATUS": "running"},
        {"WATCHDOG": "1"},
        {"STATUS": "line one line two"},  # a newline would have started a new assignment
        {"STOPPING": "1"},
    ]
    assert notifier.sent == 4 and notifier.errors == 0
    notifier.close()


def test_abstract_socket_address() -> None:
    assert notify_address("@foo/bar") == b"\0foo/bar"
    sock = NotifySocket(None)
    try:
        assert sock.address.startswith("@")
        notifier = Notifier.from_environ({"NOTIFY_SOCKET": sock.address})
        notifier.ready()
        notifier.close()
        assert sock.receive() == [{"READY": "1"}]
    finally:
        sock.close()


def test_bad_address_is_rejected() -> None:
    with pytest.raises(ValueError, match="absolute path"):
        notify_address("relative/path")


def test_without_notify_socket_everything_is_a_no_op() -> None:
    notifier = Notifier.from_environ({})
    assert not notifier.enabled
    assert notifier.ready() is False and notifier.watchdog() is False
    assert notifier.watchdog_interval_s is None


def test_vanished_socket_counts_errors_never_raises(tmp_path: Path) -> None:
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert notifier.watchdog() is False
    notifier.close()
    assert notifier.errors == 1 and "FileNotFoundError" in notifier.last_error


def test_watchdog_usec_sets_half_interval_only_for_our_pid() -> None:
    env = {"NOTIFY_SOCKET": "/x", "WATCHDOG_USEC": "5000000"}
    assert Notifier.from_environ(env).watchdog_interval_s == 2.5
    other = {**env, "WATCHDOG_PID": "1"}
    assert Notifier.from_environ(other).watchdog_interval_s is None


async def test_pinger_pings_only_while_heartbeats_arrive(sock: NotifySocket) -> None:
    clock = VirtualClock()
    notifier = Notifier.from_environ({"NOTIFY_SOCKET": sock.address, "WATCHDOG_USEC": "2000000"})
    pinger = WatchdogPinger(notifier, clock)
    assert pinger.interval_s == 1.0
    pinger.heartbeat()
    assert pinger.tick() is True  # beat since the last tick
    assert pinger.tick() is False  # none since
    assert pinger.missed == 1
    pinger.heartbeat()
    assert pinger.tick() is True and pinger.missed == 0
    notifier.close()
    assert sock.receive() == [{"WATCHDOG": "1"}, {"WATCHDOG": "1"}]


def test_pinger_rejects_non_positive_interval() -> None:
    with pytest.raises(ValueError, match="> 0"):
        WatchdogPinger(Notifier(None), VirtualClock(), interval_s=0.0)
