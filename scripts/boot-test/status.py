"""One status query to the rovapp service's socket, printed as ``STATE ARMED`` (or ``- -``).

Run inside the boot-test container by scripts/systemd-boot-test.sh with the system Python: it
imports nothing from rovapp, so sampling once a second stays cheap. The request and the answer's
keys are those of ``rovapp status --json`` (rovapp/commands/status.py, rovapp/ops/status.py).
"""

import json
import socket
import sys

path = sys.argv[1] if len(sys.argv) > 1 else "/run/rovapp/status.sock"
try:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(3.0)
        sock.connect(path)
        sock.sendall(b'{"request": "status"}\n')
        chunks = []
        while chunk := sock.recv(65536):
            chunks.append(chunk)
    answer = json.loads(b"".join(chunks))
except (OSError, ValueError):
    print("- -")
    sys.exit(0)
state = (answer.get("lifecycle") or {}).get("state")
armed = answer.get("armed")
print(state or "-", "-" if armed is None else str(armed).lower())
