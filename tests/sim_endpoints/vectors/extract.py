"""Cut the contract transcripts down to what the vector tests replay and compare.

Usage (from the repository root; the source folder is the shared research folder holding
``ardusub-sent.jsonl.gz`` and ``ardusub-received.jsonl.gz``)::

    python tests/sim_endpoints/vectors/extract.py SOURCE_DIR

Writes ``sent.jsonl.gz`` (every message the probe sent, plus phase markers) and
``received.jsonl.gz`` (COMMAND_ACK, STATUSTEXT, HEARTBEAT, MESSAGE_INTERVAL, PARAM_VALUE, and
SERVO_OUTPUT_RAW / RC_CHANNELS between 140 s and 320 s of run 1) next to this file.
"""

from __future__ import annotations

import gzip
import json
import sys
from pathlib import Path

__all__: list[str] = []

KEEP = {"COMMAND_ACK", "STATUSTEXT", "HEARTBEAT", "MESSAGE_INTERVAL", "PARAM_VALUE"}
WINDOWED = {"SERVO_OUTPUT_RAW", "RC_CHANNELS"}


def main(source: Path) -> None:
    here = Path(__file__).parent
    sent = gzip.decompress((source / "ardusub-sent.jsonl.gz").read_bytes())
    (here / "sent.jsonl.gz").write_bytes(gzip.compress(sent, mtime=0))
    lines = []
    with gzip.open(source / "ardusub-received.jsonl.gz", "rt") as f:
        for line in f:
            rec = json.loads(line)
            if rec["type"] in KEEP or (
                rec["type"] in WINDOWED and rec["run"] == 1 and 140.0 < rec["t"] < 320.0
            ):
                lines.append(line)
    (here / "received.jsonl.gz").write_bytes(gzip.compress("".join(lines).encode(), mtime=0))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
