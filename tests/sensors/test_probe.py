from __future__ import annotations

import argparse
import io
import json

import pytest

from rovapp.clock import WallClock
from rovapp.commands import probe as probe_cmd
from rovapp.errors import UsageError
from rovapp.sensors.fakes import FakeByteLink, FakeMS5837, FakeOpener
from rovapp.sensors.i2c import I2C_OPENER_SERVICE, I2CDevice
from rovapp.sensors.links import LINK_OPENER_SERVICE
from tests.sensors.helpers import nmea
from tests.sensors.test_against_sim import simulator


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    probe_cmd.register(sub)
    return parser.parse_args(["probe", *argv])


def test_arguments_parse() -> None:
    args = parse("ping1d", "--connect", "udp:127.0.0.1:9", "--json", "--count", "3")
    assert (args.sensor, args.connect, args.json, args.count) == (
        "ping1d",
        "udp:127.0.0.1:9",
        True,
        3,
    )
    assert args.handler is not None


async def test_unknown_sensor_and_bad_uri_are_usage_errors() -> None:
    with pytest.raises(UsageError, match="no sensor plugin"):
        await probe_cmd.probe(parse("sonarz"), io.StringIO())
    with pytest.raises(UsageError, match="--connect"):
        await probe_cmd.probe(parse("ping1d", "--connect", "i2c:1:0x76"), io.StringIO())


@pytest.mark.parametrize("sensor", ["ping1d", "ping360", "compass_mavlink", "depth_mavlink"])
async def test_probe_against_the_simulator(sensor: str) -> None:
    async with simulator(WallClock()) as sim:
        if sensor in ("ping1d", "ping360"):
            host, port = sim.addresses[sensor]
            uri = f"udp:{host}:{port}"
        else:
            host, port = sim.addresses["mavlink"]
            uri = f"udpout:{host}:{port}"
        out = io.StringIO()
        args = parse(sensor, "--connect", uri, "--json", "--count", "3", "--timeout", "10")
        status = await probe_cmd.probe(args, out)
    assert status == 0
    lines = [json.loads(line) for line in out.getvalue().splitlines()]
    readings = [x for x in lines if x["topic"] != "sensors.health"]
    assert len(readings) == 3
    assert {x["topic"] for x in readings} == {
        "ping1d": {"sensors.ping1d"},
        "ping360": {"sensors.sonar"},
        "compass_mavlink": {"sensors.heading"},
        "depth_mavlink": {"sensors.depth"},
    }[sensor]
    assert any(x["topic"] == "sensors.health" and x["state"] == "ok" for x in lines)


async def test_probe_text_output_and_timeout_exit_status() -> None:
    link = FakeByteLink()
    link.feed(nmea("HCHDT,45.0,T"))  # already on the line when the probe opens it
    out = io.StringIO()
    args = parse("compass_nmea", "--count", "1", "--timeout", "5")
    status = await probe_cmd.probe(args, out, services={LINK_OPENER_SERVICE: FakeOpener([link])})
    assert status == 0
    assert "heading   45.00°  (nmea.HDT)" in out.getvalue()
    silent = await probe_cmd.probe(
        parse("compass_nmea", "--timeout", "0.05"),
        out2 := io.StringIO(),
        services={LINK_OPENER_SERVICE: FakeOpener([FakeByteLink()])},
    )
    assert silent == 1 and "no reading within" in out2.getvalue()


async def test_probe_bar30_surface_calibration() -> None:
    async def open_fake(uri: str) -> I2CDevice:
        return FakeMS5837(d1=4_510_345)

    out = io.StringIO()
    args = parse("bar30_i2c", "--calibrate-surface", "--count", "2")
    status = await probe_cmd.probe(args, out, services={I2C_OPENER_SERVICE: open_fake})
    assert status == 0
    assert "depth.surface_pressure_pa = 101290.0" in out.getvalue()
