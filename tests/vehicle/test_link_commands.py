"""Arm, disarm, mode and stream commands of the link, as the autopilot received them.

Boundaries of the arm retries (exactly ``arm_attempts``), which results are retried, what a
refusal carries (the result, its name, the autopilot's STATUSTEXT reason since the command),
the HEARTBEAT confirmation and its deadline, and the stream requests on every link-up.
"""

from __future__ import annotations

import asyncio
import itertools
from collections.abc import Coroutine
from typing import Any

import pytest
from structlog.testing import capture_logs

from rovapp.vehicle import VehicleConfig
from rovapp.vehicle.errors import CommandRejectedError, CommandTimeoutError
from rovapp.vehicle.fakes import FakeArduSub
from rovapp.vehicle.session import message_id

from .conftest import Rig, fake_rig, run_until

ARM_DISARM, SET_MODE, SET_INTERVAL = 400, 176, 511


async def call(rig: Rig, coro: Coroutine[Any, Any, Any], step: float = 0.05) -> asyncio.Task[Any]:
    task = asyncio.create_task(coro)
    await run_until(rig.clock, task.done, step=step)
    return task


def sent(rig: Rig, command: int) -> list[tuple[float, tuple[float, ...]]]:
    return [(t, p) for t, cmd, p in rig.fake.commands if cmd == command]


class ScriptedArduSub(FakeArduSub):
    """Answers chosen commands with a chosen result (and text), or not at all (``None``)."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        #: (command, param1) -> (result or None, STATUSTEXT or "")
        self.script: dict[tuple[int, float], tuple[int | None, str]] = {}
        #: accept arm/disarm/mode but never show it in the HEARTBEAT
        self.frozen = False
        #: command -> how many of its next frames go unanswered (then answered as usual)
        self.drop_first: dict[int, int] = {}
        #: (command, confirmation) of every COMMAND_LONG received
        self.confirmations: list[tuple[int, int]] = []

    def _command(self, msg: Any, src: tuple[int, int], now: float) -> list[bytes]:
        key = (int(msg.command), float(msg.param1))
        self.confirmations.append((key[0], int(msg.confirmation)))
        if self.drop_first.get(key[0], 0) > 0:
            self.drop_first[key[0]] -= 1
            return []
        if key in self.script:
            result, text = self.script[key]
            params = tuple(float(getattr(msg, f"param{i}")) for i in range(1, 8))
            self.commands.append((now, key[0], params))
            if result is None:
                return []
            return ([self._text(4, text)] if text else []) + [self._ack(key[0], result, src)]
        if self.frozen and key[0] in (ARM_DISARM, SET_MODE):
            armed, mode = self.armed, self.custom_mode
            out = super()._command(msg, src, now)
            self.armed, self.custom_mode = armed, mode
            return [f for f in out if b"rming" not in f]
        return super()._command(msg, src, now)


async def link_up(rig: Rig) -> None:
    await run_until(rig.clock, lambda: rig.link.link_up)


@pytest.mark.parametrize(("refuse_for", "attempts"), [(4 * 0.75 - 0.01, 5), (4 * 0.75 + 0.01, 5)])
async def test_arm_tries_exactly_arm_attempts_times_through_the_boot_refusal(
    refuse_for: float, attempts: int
) -> None:
    fake = FakeArduSub(boot_refuse_arm_s=0.0)
    async with fake_rig(fake=fake) as rig:
        await link_up(rig)
        # The refusal ends just before / just after the 5th try (4 retries, 0.75 s apart).
        fake.boot_refuse_arm_s = rig.clock.now() + refuse_for
        with capture_logs() as logs:
            task = await call(rig, rig.link.arm(), step=0.01)
        tries = sent(rig, ARM_DISARM)
        assert len(tries) == attempts
        gaps = [b[0] - a[0] for a, b in itertools.pairwise(tries)]
        assert all(g == pytest.approx(0.75, abs=0.011) for g in gaps)
        assert all(p[:2] == (1.0, 0.0) for _, p in tries)  # arm, not forced
        if refuse_for < 3.0:
            assert task.exception() is None and fake.armed
            assert rig.link.autopilot is not None and rig.link.autopilot.armed  # confirmed
            assert [e["event"] for e in logs if e["event"] == "armed"] == ["armed"]
        else:
            err = task.exception()
            assert isinstance(err, CommandRejectedError) and not fake.armed
            assert (err.what, err.result) == ("arm", 4)
            assert err.statustext == ["Arm: Battery 1 unhealthy"]  # the last try's reason only
            assert str(err) == "arm: 4 FAILED (Arm: Battery 1 unhealthy)"


@pytest.mark.parametrize(
    ("result", "name", "tries"),
    [(1, "TEMPORARILY_REJECTED", 5), (4, "FAILED", 5), (2, "DENIED", 1), (3, "UNSUPPORTED", 1)],
)
async def test_only_temporarily_rejected_and_failed_arms_are_retried(
    result: int, name: str, tries: int
) -> None:
    fake = ScriptedArduSub()
    fake.script[(ARM_DISARM, 1.0)] = (result, "")
    async with fake_rig(fake=fake) as rig:
        await link_up(rig)
        task = await call(rig, rig.link.arm())
        err = task.exception()
        assert isinstance(err, CommandRejectedError) and err.result == result
        assert str(err) == f"arm: {result} {name}"
        assert len(sent(rig, ARM_DISARM)) == tries


async def test_an_unknown_result_is_named_with_a_question_mark() -> None:
    fake = ScriptedArduSub()
    fake.script[(ARM_DISARM, 0.0)] = (9, "")
    async with fake_rig(fake=fake) as rig:
        await link_up(rig)
        err = (await call(rig, rig.link.disarm())).exception()
        assert isinstance(err, CommandRejectedError)
        assert (err.what, err.result, str(err)) == ("disarm", 9, "disarm: 9 ?")


async def test_a_refusal_carries_only_the_text_sent_since_the_command() -> None:
    fake = ScriptedArduSub()
    fake.script[(SET_MODE, 1.0)] = (4, "Mode change failed: POSHOLD requires position")
    async with fake_rig(fake=fake) as rig:
        await link_up(rig)
        old = (rig.clock.now() - 0.5, 4, "an older message")
        rig.link.statustext.append(old)
        err = (await call(rig, rig.link.set_mode("poshold"))).exception()
        assert isinstance(err, CommandRejectedError)
        assert err.what == "set mode POSHOLD" and err.result == 4
        assert err.statustext == ["Mode change failed: POSHOLD requires position"]


async def test_disarm_sends_force_only_when_asked_and_waits_for_the_heartbeat() -> None:
    async with fake_rig() as rig:
        await link_up(rig)
        (await call(rig, rig.link.arm())).result()
        with capture_logs() as logs:
            (await call(rig, rig.link.disarm())).result()
        assert rig.link.autopilot is not None and not rig.link.autopilot.armed
        assert sent(rig, ARM_DISARM)[-1][1][:2] == (0.0, 0.0)
        assert [e for e in logs if e["event"] == "disarmed"] != []
        (await call(rig, rig.link.arm())).result()
        (await call(rig, rig.link.disarm(force=True))).result()
        assert sent(rig, ARM_DISARM)[-1][1][:2] == (0.0, 21196.0)


async def test_disarm_passes_its_timeout_and_retries_to_the_link() -> None:
    fake = ScriptedArduSub()
    fake.script[(ARM_DISARM, 0.0)] = (None, "")
    async with fake_rig(fake=fake) as rig:
        await link_up(rig)
        t0 = rig.clock.now()
        err = (await call(rig, rig.link.disarm(timeout_s=0.1, retries=2), step=0.01)).exception()
        assert isinstance(err, CommandTimeoutError)
        assert str(err) == "disarm: no answer after 3 attempt(s), 0.10 s each"
        assert rig.clock.now() - t0 == pytest.approx(0.3, abs=0.015)
        assert len(sent(rig, ARM_DISARM)) == 3


@pytest.mark.parametrize("what", ["arm", "disarm", "mode"])
async def test_an_accepted_command_the_heartbeat_never_shows_times_out_at_confirm_timeout(
    what: str,
) -> None:
    fake = ScriptedArduSub()
    config = VehicleConfig(confirm_timeout_s=1.5)
    async with fake_rig(config, fake=fake) as rig:
        await link_up(rig)
        if what == "disarm":
            (await call(rig, rig.link.arm())).result()
        fake.frozen = True
        coro = {
            "arm": rig.link.arm,
            "disarm": rig.link.disarm,
            "mode": lambda: rig.link.set_mode("stabilize"),
        }[what]()
        t0 = rig.clock.now()
        err = (await call(rig, coro, step=0.01)).exception()
        assert isinstance(err, CommandTimeoutError)
        label = {"arm": "arm", "disarm": "disarm", "mode": "set mode STABILIZE"}[what]
        assert (
            str(err)
            == f"{label} (HEARTBEAT confirmation): no answer after 1 attempt(s), 1.50 s each"
        )
        assert rig.clock.now() - t0 == pytest.approx(1.5, abs=0.02)


@pytest.mark.parametrize("confirm", [True, False])
async def test_set_mode_sends_the_custom_mode_and_confirms_only_when_asked(confirm: bool) -> None:
    async with fake_rig() as rig:
        await link_up(rig)
        assert rig.link.autopilot is not None and rig.link.autopilot.mode == "MANUAL"
        with capture_logs() as logs:
            (await call(rig, rig.link.set_mode("alt_hold", confirm=confirm), step=0.01)).result()
        assert sent(rig, SET_MODE)[-1][1][:2] == (1.0, 2.0)  # custom-mode flag, ALT_HOLD
        (done,) = [e for e in logs if e["event"] == "mode set"]
        assert done["mode"] == "ALT_HOLD"
        # Confirmed: the link's state already says ALT_HOLD; unconfirmed: the next HEARTBEAT.
        assert (rig.link.autopilot.mode == "ALT_HOLD") is confirm


async def test_arm_without_confirm_returns_at_the_ack() -> None:
    async with fake_rig() as rig:
        await link_up(rig)
        (await call(rig, rig.link.arm(confirm=False), step=0.01)).result()
        assert rig.fake.armed
        assert rig.link.autopilot is not None and not rig.link.autopilot.armed  # not yet seen


async def test_stream_requests_at_link_up_and_on_request_report_each_result() -> None:
    fake = ScriptedArduSub()
    config = VehicleConfig(
        streams={"ATTITUDE": 10.0, "SCALED_PRESSURE2": 4.0, "VFR_HUD": 2.0},
        command_retries=0,
    )
    fake.script[(SET_INTERVAL, float(message_id("VFR_HUD")))] = (3, "")
    fake.script[(SET_INTERVAL, float(message_id("SCALED_PRESSURE2")))] = (None, "")
    async with fake_rig(config, fake=fake) as rig:
        await link_up(rig)
        # The link asks by itself at link-up (ArduSub forgets the intervals when it reboots).
        await run_until(rig.clock, lambda: rig.link.streams_requested == 1)
        assert len(sent(rig, SET_INTERVAL)) == 3
        rig.fake.commands.clear()
        with capture_logs() as logs:
            results = (await call(rig, rig.link.request_streams())).result()
        assert rig.link.streams_requested == 2
        assert results == {"ATTITUDE": 0, "SCALED_PRESSURE2": -1, "VFR_HUD": 3}
        (warning,) = [e for e in logs if e["event"] == "stream requests not accepted"]
        assert warning["results"] == {"SCALED_PRESSURE2": -1, "VFR_HUD": 3}
        assert warning["log_level"] == "warning"
        lost = [e["what"] for e in logs if e["event"] == "no COMMAND_ACK"]
        assert lost == ["stream SCALED_PRESSURE2"]
        intervals = {p[0]: p[1] for _, p in sent(rig, SET_INTERVAL)}
        assert intervals[float(message_id("ATTITUDE"))] == 100_000.0  # µs
        assert intervals[float(message_id("SCALED_PRESSURE2"))] == 250_000.0
        assert intervals[float(message_id("VFR_HUD"))] == 500_000.0


async def test_all_streams_accepted_logs_no_warning() -> None:
    async with fake_rig(VehicleConfig(streams={"ATTITUDE": 10.0})) as rig:
        await link_up(rig)
        with capture_logs() as logs:
            results = (await call(rig, rig.link.request_streams())).result()
        assert results == {"ATTITUDE": 0}
        assert [e for e in logs if e["event"] == "stream requests not accepted"] == []


@pytest.mark.parametrize("what", ["arm", "mode"])
async def test_an_unanswered_command_names_itself_in_the_timeout_and_the_log(what: str) -> None:
    fake = ScriptedArduSub()
    fake.script[(ARM_DISARM, 1.0)] = (None, "")
    fake.script[(SET_MODE, 1.0)] = (None, "")
    async with fake_rig(fake=fake) as rig:
        await link_up(rig)
        coro = rig.link.arm() if what == "arm" else rig.link.set_mode("stabilize")
        with capture_logs() as logs:
            err = (await call(rig, coro)).exception()
        label = "arm" if what == "arm" else "set mode STABILIZE"
        assert isinstance(err, CommandTimeoutError)
        assert str(err) == f"{label}: no answer after 4 attempt(s), 0.50 s each"
        lost = [e for e in logs if e["event"] == "no COMMAND_ACK"]
        assert [e["what"] for e in lost] == [label] * 4


async def test_a_forced_arm_says_so_on_the_wire() -> None:
    async with fake_rig() as rig:
        await link_up(rig)
        (await call(rig, rig.link.arm(force=True))).result()
        assert sent(rig, ARM_DISARM)[-1][1][:2] == (1.0, 21196.0)


async def test_every_resend_counts_up_the_confirmation_field() -> None:
    """MAVLink: ``confirmation`` is 0 on the first send and counts the retransmissions."""
    fake = ScriptedArduSub()
    config = VehicleConfig(streams={"ATTITUDE": 10.0})
    async with fake_rig(config, fake=fake) as rig:
        await link_up(rig)
        await run_until(rig.clock, lambda: rig.link.streams_requested == 1)
        fake.confirmations.clear()
        fake.drop_first = {ARM_DISARM: 2, SET_MODE: 1, SET_INTERVAL: 3}
        (await call(rig, rig.link.arm())).result()
        fake.drop_first[ARM_DISARM] = 1
        (await call(rig, rig.link.disarm())).result()
        (await call(rig, rig.link.set_mode("stabilize"))).result()
        assert (await call(rig, rig.link.request_streams())).result() == {"ATTITUDE": 0}
        assert fake.confirmations == [
            (ARM_DISARM, 0),
            (ARM_DISARM, 1),
            (ARM_DISARM, 2),
            (ARM_DISARM, 0),
            (ARM_DISARM, 1),
            (SET_MODE, 0),
            (SET_MODE, 1),
            (SET_INTERVAL, 0),
            (SET_INTERVAL, 1),
            (SET_INTERVAL, 2),
            (SET_INTERVAL, 3),
        ]
