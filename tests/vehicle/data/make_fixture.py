"""Cut the contract transcripts down to what tests/vehicle needs (run once, by hand).

Usage: python tests/vehicle/data/make_fixture.py ../shared/vectors

Keeps every HEARTBEAT, COMMAND_ACK, STATUSTEXT, BAD_DATA and MESSAGE_INTERVAL the vehicle sent,
plus its ATTITUDE, VFR_HUD, SCALED_PRESSURE2 and SERVO_OUTPUT_RAW of the first 20 s of each run;
and every message the probe sent except MANUAL_CONTROL and PARAM_* traffic.
"""

from __future__ import annotations

import gzip
import json
import sys
from pathlib import Path

KEEP_ALL = {"HEARTBEAT", "COMMAND_ACK", "STATUSTEXT", "BAD_DATA", "MESSAGE_INTERVAL"}
KEEP_EARLY = {"ATTITUDE", "VFR_HUD", "SCALED_PRESSURE2", "SERVO_OUTPUT_RAW"}
DROP_SENT = {"MANUAL_CONTROL", "PARAM_REQUEST_READ", "PARAM_SET"}


def main(src: Path) -> None:
    here = Path(__file__).parent
    with (
        gzip.open(src / "ardusub-received.jsonl.gz", "rt") as f,
        gzip.open(here / "ardusub-received-core.jsonl.gz", "wt") as out,
    ):
        for line in f:
            rec = json.loads(line)
            if rec["type"] in KEEP_ALL or (rec["type"] in KEEP_EARLY and rec["t"] < 20.0):
                out.write(line)
    with (
        gzip.open(src / "ardusub-sent.jsonl.gz", "rt") as f,
        gzip.open(here / "ardusub-sent-core.jsonl.gz", "wt") as out,
    ):
        for line in f:
            rec = json.loads(line)
            if rec.get("type") not in DROP_SENT:
                out.write(line)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
