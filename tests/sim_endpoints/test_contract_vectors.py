"""The emulator against the recorded ArduSub 4.7 transcript (ardusub-contract.md).

The probe's own transmissions are replayed at their recorded times into an emulator driving a
real :class:`Simulation`; what comes back is compared with what the real firmware sent.
"""

from __future__ import annotations

import bisect
from collections import Counter
from typing import Any

import pytest

from tests.sim_endpoints.replay import Replay, load, replay

# DO_SET_MODE into modes that need a position estimate: SITL had GPS, the simulated BlueROV2
# has no position source, so these fail (docs/simulator-endpoints.md, "Deliberate differences").
POSITION_MODE_NOTES = {"DO_SET_MODE POSHOLD(16)", "DO_SET_MODE GUIDED(4)", "DO_SET_MODE CIRCLE(7)"}


@pytest.fixture(scope="module")
def run1() -> Replay:
    return replay(1, until=318.0)


@pytest.fixture(scope="module")
def run2() -> Replay:
    return replay(2)


@pytest.fixture(scope="module")
def received() -> list[dict[str, Any]]:
    return load("received.jsonl.gz")


def _acks_expected(
    run: int, received: list[dict[str, Any]], until: float
) -> list[tuple[str, int | None]]:
    sent = [
        e
        for e in load("sent.jsonl.gz")
        if e["run"] == run and e.get("type") in ("COMMAND_LONG", "COMMAND_INT") and e["t"] <= until
    ]
    acks = [r for r in received if r["run"] == run and r["type"] == "COMMAND_ACK"]
    out = []
    for e in sent:
        match = next(
            (
                a["fields"]["result"]
                for a in acks
                if a["fields"]["command"] == e["fields"]["command"] and 0 <= a["t"] - e["t"] < 0.5
            ),
            None,
        )
        out.append((e.get("note", ""), match))
    return out


def _acks_got(rep: Replay) -> list[int | None]:
    acks = rep.of_type("COMMAND_ACK")
    out = []
    for e in rep.sent:
        if e["type"] not in ("COMMAND_LONG", "COMMAND_INT"):
            continue
        out.append(
            next(
                (
                    m.result
                    for t, m in acks
                    if m.command == e["fields"]["command"] and 0 <= t - e["t"] < 0.5
                ),
                None,
            )
        )
    return out


@pytest.mark.parametrize("run", [1, 2])
def test_command_ack_results_match_the_firmware(
    run: int, run1: Replay, run2: Replay, received: list[dict[str, Any]]
) -> None:
    rep = run1 if run == 1 else run2
    expected = _acks_expected(run, received, 318.0)
    got = _acks_got(rep)
    assert len(got) == len(expected) > 5
    mismatches = [
        (note, want, have) for (note, want), have in zip(expected, got, strict=True) if want != have
    ]
    # the only differences are the documented position-mode refusals (4 FAILED instead of 0)
    assert all(note in POSITION_MODE_NOTES and have == 4 for note, _, have in mismatches), (
        mismatches
    )
    assert len(mismatches) == (3 if run == 1 else 0)


def test_acks_are_addressed_to_the_sender(run1: Replay) -> None:
    acks = [m for _, m in run1.of_type("COMMAND_ACK")]
    assert acks
    assert {(m.target_system, m.target_component, m.progress, m.result_param2) for m in acks} == {
        (255, 190, 0, 0)
    }


def _steady(samples: list[tuple[float, tuple[int, ...]]]) -> list[tuple[float, tuple[int, ...]]]:
    # a sample whose neighbours carry the same values: not in a transition
    return [
        samples[i]
        for i in range(1, len(samples) - 1)
        if samples[i - 1][1] == samples[i][1] == samples[i + 1][1]
    ]


@pytest.mark.parametrize(
    ("mtype", "fields"),
    [
        ("SERVO_OUTPUT_RAW", [f"servo{i}_raw" for i in (1, 2, 3, 4, 5, 6, 7, 9, 11)]),
        ("RC_CHANNELS", [f"chan{i}_raw" for i in range(1, 9)] + ["chancount", "rssi"]),
    ],
)
def test_outputs_match_in_every_steady_state(
    run1: Replay, received: list[dict[str, Any]], mtype: str, fields: list[str]
) -> None:
    """Mixing, MANUAL_CONTROL mapping, the sysid gate and override expiry (phases 5, 4a-4d)."""
    theirs = _steady(
        [
            (r["t"], tuple(r["fields"][f] for f in fields))
            for r in received
            if r["run"] == 1 and r["type"] == mtype and r["t"] < 317.0
        ]
    )
    ours = [(t, tuple(getattr(m, f) for f in fields)) for t, m in run1.of_type(mtype)]
    times = [t for t, _ in ours]
    assert len(theirs) > 500
    compared = 0
    for t, want in theirs:
        i = bisect.bisect_left(times, t)
        near = [v for tt, v in ours[max(0, i - 2) : i + 2] if abs(tt - t) < 0.11]
        assert near, f"no {mtype} near t={t:.2f}"
        assert want in near, (t, want, near)
        compared += 1
    assert compared == len(theirs)


def test_statustexts_and_failsafe_timing(run1: Replay, received: list[dict[str, Any]]) -> None:
    watched = (
        "No such mode",
        "Arming motors",
        "Disarming motors",
        "Lost manual control",
        "MYGCS: 255, heartbeat lost",
        "GCS Failsafe Cleared",
    )

    def keep(text: str) -> bool:
        return text.startswith(watched)

    theirs = [
        (r["t"], r["fields"]["text"])
        for r in received
        if r["run"] == 1
        and r["type"] == "STATUSTEXT"
        and r["t"] <= 318.0
        and keep(r["fields"]["text"])
    ]
    ours = [(t, m.text) for t, m in run1.of_type("STATUSTEXT") if keep(m.text)]
    assert Counter(x for _, x in ours) == Counter(x for _, x in theirs)
    # the failsafes fire at the recorded instants: 3.0 s without pilot input, 5.05 s of GCS
    # silence (within one 0.1 s period of the probe); the firmware reports the clearing from a
    # slower loop, so that one only within 0.5 s
    tolerance = {
        "Lost manual control": 0.1,
        "MYGCS: 255, heartbeat lost": 0.1,
        "GCS Failsafe Cleared": 0.5,
    }
    for text, tol in tolerance.items():
        t_theirs = [t for t, x in theirs if x == text]
        t_ours = [t for t, x in ours if x == text]
        assert len(t_ours) == len(t_theirs) > 0
        for a, b in zip(t_ours, t_theirs, strict=True):
            assert abs(a - b) < tol, (text, a, b)


def test_heartbeat_fields(run1: Replay, received: list[dict[str, Any]]) -> None:
    def combos(items: list[tuple[int, int, int, int, int, int]]) -> set[tuple[int, ...]]:
        return set(items)

    theirs = combos(
        [
            (
                f["type"],
                f["autopilot"],
                f["base_mode"],
                f["custom_mode"],
                f["system_status"],
                f["mavlink_version"],
            )
            for r in received
            if r["run"] == 1 and r["type"] == "HEARTBEAT" and 20 < r["t"] <= 318
            for f in [r["fields"]]
        ]
    )
    ours = combos(
        [
            (m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status, m.mavlink_version)
            for t, m in run1.of_type("HEARTBEAT")
            if t > 20
        ]
    )
    # POSHOLD/GUIDED/CIRCLE are refused here, so their GUIDED-flag heartbeats cannot appear
    theirs_reachable = {c for c in theirs if c[3] not in (4, 7, 16)}
    assert ours == theirs_reachable | {c for c in ours if c[4] == 5}
    assert {c[4] for c in ours} >= {3, 4, 5}


def test_message_interval_replies(run1: Replay, received: list[dict[str, Any]]) -> None:
    theirs = [
        (r["fields"]["message_id"], r["fields"]["interval_us"])
        for r in received
        if r["run"] == 1 and r["type"] == "MESSAGE_INTERVAL"
    ]
    ours = [(m.message_id, m.interval_us) for _, m in run1.of_type("MESSAGE_INTERVAL")]
    assert ours == theirs


def test_requested_rates_take_effect(run1: Replay) -> None:
    def rate(mtype: str, t0: float, t1: float) -> float:
        return sum(1 for t, _ in run1.of_type(mtype) if t0 <= t < t1) / (t1 - t0)

    # contract §2: defaults, then 2a (ATTITUDE 50 Hz, SCALED_PRESSURE2 10 Hz), then 2b (all 10)
    assert rate("ATTITUDE", 10, 20) == pytest.approx(10, abs=0.2)
    assert rate("SCALED_PRESSURE2", 10, 20) == pytest.approx(2, abs=0.2)
    assert rate("ATTITUDE", 30, 39) == pytest.approx(50, abs=0.5)
    assert rate("SCALED_PRESSURE2", 30, 39) == pytest.approx(10, abs=0.2)
    assert rate("ATTITUDE", 41, 49) == pytest.approx(10, abs=0.2)
    assert rate("SYS_STATUS", 41, 49) == pytest.approx(10, abs=0.2)
    assert rate("HEARTBEAT", 41, 49) == pytest.approx(1, abs=0.2)
    assert rate("SERVO_OUTPUT_RAW", 70, 80) == pytest.approx(20, abs=0.3)


def test_param_reads_answer_like_the_firmware(run1: Replay, received: list[dict[str, Any]]) -> None:
    ours = {m.param_id: m.param_value for t, m in run1.of_type("PARAM_VALUE") if t < 28}
    theirs = {
        r["fields"]["param_id"]: r["fields"]["param_value"]
        for r in received
        if r["run"] == 1 and r["type"] == "PARAM_VALUE" and 20 < r["t"] < 28
    }
    common = set(ours) & set(theirs)
    assert len(common) >= 10
    assert {k: ours[k] for k in common} == pytest.approx({k: theirs[k] for k in common})
    # names the firmware does not know get no reply, from either
    assert not {"SYSID_THISMAV", "SYSID_MYGCS", "SR0_EXTRA1"} & set(ours)


def test_camera_tilt_integrates_and_holds(run1: Replay, received: list[dict[str, Any]]) -> None:
    def tilt(samples: list[tuple[float, int, int]], t0: float, t1: float) -> list[int]:
        return [s8 for t, s8, _ in samples if t0 <= t < t1]

    ours = [(t, m.servo8_raw, m.servo10_raw) for t, m in run1.of_type("SERVO_OUTPUT_RAW")]
    theirs = [
        (r["t"], r["fields"]["servo8_raw"], r["fields"]["servo10_raw"])
        for r in received
        if r["run"] == 1 and r["type"] == "SERVO_OUTPUT_RAW"
    ]
    assert all(a == b for _, a, b in ours)  # servo10 mirrors servo8, as in the transcript
    assert all(a == b for _, a, b in theirs)
    # ch8=1900 from ~188.6 s: the tilt ramps at ~265 µs/s, holds at ch8=1500, then ch8=1100
    for t0, t1 in ((188.8, 189.9), (190.3, 191.5), (192.0, 193.0)):
        a, b = tilt(ours, t0, t1), tilt(theirs, t0, t1)
        assert a and b
        assert abs(a[0] - b[0]) <= 12 and abs(a[-1] - b[-1]) <= 12, (t0, a, b)
