#!/usr/bin/env bash
# CI check of the systemd unit: `systemd-analyze verify` must be clean and the offline security
# exposure must be <= 3.0 (systemd-analyze's --threshold is on a 0-100 scale: 30).
#
# verify checks that ExecStart's binary exists, which it does not on a build machine, so the
# unit is verified inside a throw-away root holding the host's system units, the unit itself and a
# stand-in executable at /opt/rovapp/venv/bin/rovapp. The unit file is checked unchanged.
# Usage: scripts/check-systemd.sh [UNIT]   (default: systemd/rovapp.service)
set -euo pipefail
cd "$(dirname "$0")/.."
unit=${1:-systemd/rovapp.service}
threshold=${ROVAPP_SECURITY_THRESHOLD:-30}
name=$(basename "$unit")

if ! command -v systemd-analyze >/dev/null; then
  echo "check-systemd: systemd-analyze not found (apt-get install systemd)" >&2
  exit 1
fi

root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
mkdir -p "$root/etc/systemd/system" "$root/usr/lib/systemd" "$root/opt/rovapp/venv/bin"
cp -a /usr/lib/systemd/system "$root/usr/lib/systemd/"
cp "$unit" "$root/etc/systemd/system/$name"
printf '#!/bin/sh\nexit 0\n' > "$root/opt/rovapp/venv/bin/rovapp"
chmod 0755 "$root/opt/rovapp/venv/bin/rovapp"

echo "== systemd-analyze verify $unit"
# verify reports some problems (unknown keys, bad values) as warnings with exit status 0, so any
# output at all fails the check.
out=$(systemd-analyze verify --man=no --root="$root" "$name" 2>&1) || {
  echo "$out" >&2
  echo "check-systemd: verify failed" >&2
  exit 1
}
if [ -n "$out" ]; then
  echo "$out" >&2
  echo "check-systemd: verify printed warnings" >&2
  exit 1
fi
echo "verify: clean"

echo "== systemd-analyze security --offline=true (threshold $threshold/100)"
systemd-analyze security --offline=true --threshold="$threshold" "$unit" | tail -n 1
