"""The MAVSDK backend: its message conversion, and the same link tests on both backends.

The conversion tests feed MavlinkDirect-shaped messages (name, header, JSON fields, as
MAVSDK 4.1 delivered them from the simulator) and read the frames with pymavlink. The link
tests run against the simulator's ArduSub emulator over real UDP and TCP, on the wall clock,
parametrised over ``backend``: everything the pymavlink link does at start and in flight must
hold on MAVSDK too. Every wait is on a message or an event, bounded; nothing sleeps.
"""

from __future__ import annotations

import asyncio
import json
import tomllib
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from rovapp import cli
from rovapp.bus import Bus, LatestValue
from rovapp.clock import WallClock
from rovapp.commands.config import to_toml
from rovapp.messages import Attitude, FusedCommand, Topics
from rovapp.sim.runner import SimRunner
from rovapp.vehicle import VehicleConfig
from rovapp.vehicle.errors import LinkOpenError
from rovapp.vehicle.mavsdk_backend import MavsdkLink, MavsdkTransport, mavsdk_url
from rovapp.vehicle.mavsdk_codec import DirectMessage, FrameCodecError, FrameEncoder, decode_frames
from rovapp.vehicle.params import read_param
from rovapp.vehicle.service import make_output_stage, open_link
from rovapp.vehicle.session import MavlinkSession, mavlink, mode_number

from .test_transports import served_sim

BACKENDS = ["pymavlink", "mavsdk"]
ROOT = Path(__file__).resolve().parents[2]


def _parse(frame: bytes) -> list[object]:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return list(parser.parse_buffer(frame) or [])


# -- conversion -----------------------------------------------------------------------------------


def test_url_translation() -> None:
    assert mavsdk_url("udpout:127.0.0.1:14550") == "udpout://127.0.0.1:14550"
    assert mavsdk_url("tcp:10.0.0.2:5760") == "tcpout://10.0.0.2:5760"
    assert mavsdk_url("serial:/dev/ttyACM0:115200") == "serial:///dev/ttyACM0:115200"
    with pytest.raises(LinkOpenError, match="in-memory"):
        mavsdk_url("memory:sim:0")


def test_a_heartbeat_becomes_the_autopilot_state_of_the_session() -> None:
    # As MAVSDK delivered it from the emulator (ALT_HOLD = 2, armed, STANDBY).
    fields = '{"message_id":0,"message_name":"HEARTBEAT","autopilot":3,"base_mode":209,'
    fields += '"custom_mode":2,"mavlink_version":3,"system_status":3,"type":12}'
    frame = FrameEncoder().frame(DirectMessage("HEARTBEAT", 1, 1, 0, 0, fields))
    session = MavlinkSession(source_system=255, source_component=191)
    [msg] = session.receive(frame, 5.0)
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (1, 1)
    state = session.autopilot
    assert state is not None and state.armed and state.mode == "ALT_HOLD"
    assert state.system_status == 3


def test_strings_arrays_and_missing_extensions() -> None:
    encoder = FrameEncoder()
    value = DirectMessage(
        "PARAM_VALUE",
        1,
        1,
        0,
        0,
        '{"param_count":14,"param_id":"RC_OVERRIDE_TIME","param_index":65535,'
        '"param_type":9,"param_value":3.0}',
    )
    [msg] = _parse(encoder.frame(value))
    assert msg.param_id == "RC_OVERRIDE_TIME" and msg.param_value == 3.0  # type: ignore[attr-defined]
    # BATTERY_STATUS with the ten cell voltages and no extension fields at all.
    cells = [16000] + [65535] * 9
    battery = DirectMessage(
        "BATTERY_STATUS", 1, 1, 0, 0, json.dumps({"voltages": cells, "battery_remaining": 80})
    )
    [msg] = _parse(encoder.frame(battery))
    assert list(msg.voltages) == cells and msg.battery_remaining == 80  # type: ignore[attr-defined]
    assert list(msg.voltages_ext) == [0, 0, 0, 0] and msg.fault_bitmask == 0  # type: ignore[attr-defined]


def test_each_sender_keeps_its_own_sequence() -> None:
    encoder = FrameEncoder()
    hb = '{"type":12,"autopilot":3,"base_mode":81,"custom_mode":19,"system_status":3}'
    seqs = []
    for sender in [(1, 1), (1, 1), (2, 1), (1, 1)]:
        [msg] = _parse(encoder.frame(DirectMessage("HEARTBEAT", *sender, 0, 0, hb)))
        seqs.append((sender, msg.get_seq()))  # type: ignore[attr-defined]
    assert seqs == [((1, 1), 0), ((1, 1), 1), ((2, 1), 0), ((1, 1), 2)]


@pytest.mark.parametrize(
    ("name", "fields", "error"),
    [
        ("NO_SUCH_MESSAGE", "{}", "not in pymavlink"),
        ("ATTITUDE", "{not json", "not JSON"),
        ("ATTITUDE", "[1, 2]", "not a JSON object"),
        ("ATTITUDE", '{"roll": "level"}', "ATTITUDE"),
    ],
)
def test_unconvertible_messages_raise_a_codec_error(name: str, fields: str, error: str) -> None:
    with pytest.raises(FrameCodecError, match=error):
        FrameEncoder().frame(DirectMessage(name, 1, 1, 0, 0, fields))


def test_our_frames_become_direct_messages_with_their_targets() -> None:
    session = MavlinkSession(source_system=255, source_component=191)
    data = session.rc_override([1500, 1500, 1600, 1500, 1500, 1500, 1500, 1500])
    data += session.param_request_read("RC_OVERRIDE_TIME")
    parser = mavlink.MAVLink(None)
    override, request = decode_frames(parser, data)
    assert override.message_name == "RC_CHANNELS_OVERRIDE"
    assert (override.system_id, override.component_id) == (255, 191)
    assert (override.target_system_id, override.target_component_id) == (1, 1)
    assert json.loads(override.fields_json)["chan3_raw"] == 1600
    assert request.message_name == "PARAM_REQUEST_READ"
    assert json.loads(request.fields_json)["param_id"] == "RC_OVERRIDE_TIME"
    # And back: what MAVSDK would deliver of it re-frames to the same message.
    [again] = _parse(FrameEncoder().frame(override))
    assert again.chan3_raw == 1600 and again.get_srcSystem() == 255  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("update", "error"),
    [
        ({"connection": "udpin:127.0.0.1:14550"}, "udpin peer lock"),
        ({"connection": "udpout:127.0.0.1:14551", "signing_key_file": "key"}, "no MAVLink signing"),
    ],
)
def test_what_mavsdk_cannot_do_is_refused_at_config_check(
    update: dict[str, str], error: str
) -> None:
    with pytest.raises(ValidationError, match=error):
        VehicleConfig(backend="mavsdk", **update)


# -- the same link on both backends, against the emulator over real sockets -----------------------


def _config(
    backend: str, runner: SimRunner, kind: str = "udpout", **extra: object
) -> VehicleConfig:
    host, port = runner.addresses["mavlink" if kind == "udpout" else "mavlink_tcp"]
    return VehicleConfig(backend=backend, connection=f"{kind}:{host}:{port}", **extra)  # type: ignore[arg-type]


async def _until(predicate: Callable[[], bool], beats: LatestValue[Attitude], what: str) -> None:
    """Wait for ``predicate`` one autopilot ATTITUDE at a time (bounded)."""
    for _ in range(200):
        if predicate():
            return
        await asyncio.wait_for(beats.get(), 5)
    raise AssertionError(f"never: {what}")


@pytest.mark.parametrize("kind", ["udpout", "tcp"])
@pytest.mark.parametrize("backend", BACKENDS)
async def test_start_up_modes_streams_params_and_override(backend: str, kind: str) -> None:
    async with served_sim() as runner:
        clock = WallClock()
        config = _config(backend, runner, kind, streams={"ATTITUDE": 20.0})
        link = open_link(config, Bus(clock), clock)
        assert isinstance(link, MavsdkLink) == (backend == "mavsdk")
        async with link:
            state = await link.wait_heartbeat(15.0)
            assert state.mode == "MANUAL"
            assert await link.wait_booted(10.0)
            await link.set_mode("ALT_HOLD")  # confirmed by the autopilot's HEARTBEAT
            assert link.status().mode == "ALT_HOLD" and runner.autopilot.mode == mode_number(
                "ALT_HOLD"
            )
            assert await link.request_streams() == {"ATTITUDE": 0}
            assert await read_param(link, "RC_OVERRIDE_TIME") == 3.0
            await link.arm()
            assert runner.autopilot.armed and link.status().armed
            await link.send_rc_override([1500, 1500, 1600, 1500, 1500, 1500, 1500, 1500])
            # A command round trip after it: the override went out first, on one sender thread.
            assert await link.request_streams() == {"ATTITUDE": 0}
            assert runner.autopilot.channels(clock.now())[2] == 1600
            await link.disarm()
            assert not runner.autopilot.armed
            if isinstance(link, MavsdkLink):
                assert link.mavsdk is not None and link.mavsdk.unconvertible == 0


@pytest.mark.parametrize("backend", BACKENDS)
async def test_the_output_stage_drives_then_stops_neutral_and_disarmed(backend: str) -> None:
    async with served_sim() as runner:
        clock = WallClock()
        bus = Bus(clock)
        config = _config(backend, runner)
        link = open_link(config, bus, clock)
        async with link:
            await link.wait_heartbeat(15.0)
            assert await link.wait_booted(10.0)
            await link.arm()
            beats = bus.latest(Topics.ATTITUDE, "test")
            stage = make_output_stage(link, bus, clock, config)
            # Surge 0.5 on the forward channel (5) of the RC override, through the DOF's gain.
            expected = 1500 + round(0.5 * config.output.surge.gain * config.output.surge.span_us)
            bus.publish(Topics.FUSED, FusedCommand(clock.now(), surge=0.5))
            ready = asyncio.Event()
            async with asyncio.TaskGroup() as tg:
                task = tg.create_task(stage.run(ready), name="test.output")
                await asyncio.wait_for(ready.wait(), 10)

                def surging() -> bool:
                    bus.publish(Topics.FUSED, FusedCommand(clock.now(), surge=0.5))  # kept fresh
                    return runner.autopilot.channels(clock.now())[4] == expected

                await _until(surging, beats, f"ch5 = {expected}")
                stage.request_stop()
                await asyncio.wait_for(task, 15)
            assert runner.autopilot.channels(clock.now())[4] == 1500
            assert not runner.autopilot.armed


@pytest.mark.parametrize("backend", BACKENDS)
async def test_link_loss_is_seen_within_the_heartbeat_timeout(backend: str) -> None:
    async with served_sim() as runner:
        clock = WallClock()
        bus = Bus(clock)
        status = bus.latest(Topics.VEHICLE, "test")
        link = open_link(_config(backend, runner, heartbeat_timeout_s=1.5), bus, clock)
        async with link:
            await link.wait_heartbeat(15.0)
            runner.stop()  # the autopilot goes silent: a cut tether
            lost_at = clock.now()
            while True:  # the link's VEHICLE status, published when link_up changes
                message = await asyncio.wait_for(status.get(), 10)
                if not message.link_up:
                    break
            assert 1.5 <= clock.now() - lost_at < 3.0
            assert link.link_losses == 1 and not link.link_up


async def test_a_connection_mavsdk_cannot_open_is_a_link_open_error() -> None:
    clock = WallClock()
    config = VehicleConfig(backend="mavsdk", connection="serial:/dev/rovapp-no-such-tty:115200")
    with pytest.raises(LinkOpenError, match="rovapp-no-such-tty"):
        async with MavsdkLink(config, Bus(clock), clock):
            pass


async def test_frames_before_discovery_are_dropped_and_counted() -> None:
    # Nobody at this port: MAVSDK never discovers an autopilot, so our frames go nowhere.
    transport = MavsdkTransport(VehicleConfig(backend="mavsdk", connection="udpout:127.0.0.1:9"))
    await transport.open()
    try:
        await transport.send(MavlinkSession().heartbeat())
        assert transport.dropped_before_discovery == 1 and transport.sent == 0
    finally:
        await transport.aclose()
    with pytest.raises(ConnectionError):
        await transport.recv()


def test_the_emulator_demo_refuses_mavsdk_and_says_what_works(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = tomllib.loads((ROOT / "config.toml").read_text(encoding="utf-8"))
    data["vehicle"].update(backend="mavsdk", connection="udpout:127.0.0.1:14551")
    path = tmp_path / "mavsdk.toml"
    path.write_text(to_toml(data), encoding="utf-8")
    assert cli.main(["demo", "--config", str(path), "--max-sim-s", "5"]) == 2
    err = capsys.readouterr().err
    assert "backend = 'mavsdk'" in err and "--autopilot sitl" in err
    assert "Traceback" not in err


_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True),
    st.text(max_size=40),
    st.lists(st.integers(-(2**40), 2**40), max_size=40),
)


@settings(max_examples=300, deadline=None)
@given(
    name=st.sampled_from(["HEARTBEAT", "PARAM_VALUE", "BATTERY_STATUS", "STATUSTEXT", "ATTITUDE"]),
    fields=st.dictionaries(
        st.sampled_from(["type", "param_id", "voltages", "text", "roll", "custom_mode", "x"]),
        _VALUES,
        max_size=6,
    ),
)
def test_any_fields_give_a_frame_or_a_codec_error(name: str, fields: dict[str, object]) -> None:
    # What MAVSDK hands over is outside our control: the reader may only ever see a frame that
    # parses back to the same message, or a FrameCodecError (counted and skipped).
    try:
        frame = FrameEncoder().frame(DirectMessage(name, 1, 1, 0, 0, json.dumps(fields)))
    except FrameCodecError:
        return
    [msg] = _parse(frame)
    assert msg.get_type() == name  # type: ignore[attr-defined]
