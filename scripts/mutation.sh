#!/usr/bin/env bash
# Mutation testing of the rooms that decide what reaches the thrusters (docs/testing.md).
#
#   bash scripts/mutation.sh [ROOM...]     no ROOM: every room; --list: the rooms
#
# Each room runs mutmut on its own file(s) with only the tests that cover it, in a scratch
# directory .mutation/ROOM/ (kept: a second run re-tests only the functions changed since the
# last one; after adding tests, MUTATION_FRESH=1, since mutmut does not re-test a survivor
# because its tests changed). Prints per room: mutants, killed, survived, no tests, equivalent, the score
# killed / (mutants - equivalent), and the diff of every surviving mutant not listed as
# equivalent in scripts/mutation-equivalent.txt. Exits 1 if a room has such a survivor.
#
# Environment: MUTATION_JOBS (default 1) mutants tested at once; MUTATION_FRESH=1 forgets the
# earlier results of the rooms named; MUTATION_PYTEST_ARGS more pytest arguments for every run
# (e.g. --ignore=tests/vehicle/test_wip.py while a test of unfinished work fails: mutmut
# refuses to start unless the room's tests pass on the real code). mutmut runs under nice.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD

MUTMUT_REQUIREMENT="mutmut==3.8.1"

# room | files mutated (globs, space separated) | tests run against them (space separated)
ROOMS="
output|rovapp/vehicle/output.py|tests/vehicle
session|rovapp/vehicle/session.py|tests/vehicle tests/fuzz/test_wire_parsers.py
commands|rovapp/vehicle/commands.py|tests/vehicle
safety|rovapp/safety/supervisor.py rovapp/safety/gate.py rovapp/safety/watch.py rovapp/safety/wall.py rovapp/safety/thrusters.py rovapp/safety/config.py rovapp/safety/protocols.py rovapp/safety/__init__.py|tests/faults/test_supervisor.py tests/faults/test_supervisor_edges.py tests/faults/test_thrusters.py
signing|rovapp/safety/signing.py|tests/security/test_signing.py tests/security/test_signing_edges.py
arbiter|rovapp/arbiter.py|tests/navigation/test_arbiter.py tests/navigation/test_arbiter_overrides.py tests/navigation/test_arbiter_edges.py
mission|rovapp/mission/machine.py|tests/navigation/test_mission.py tests/navigation/test_mission_edges.py tests/navigation/test_mission_turns.py tests/navigation/test_mission_limits.py
control|rovapp/control.py|tests/navigation/test_control.py tests/navigation/test_control_edges.py tests/navigation/test_closed_loop.py
fuzzy|rovapp/fuzzy/controllers.py|tests/navigation/test_controllers.py tests/navigation/test_controllers_edges.py tests/fuzzy
ping|rovapp/ping_protocol.py|tests/sensors/test_ping_checksum.py tests/sensors/test_ping_framing.py tests/sensors/test_ping1d.py tests/sensors/test_ping360.py tests/sensors/test_ping_streams.py tests/fuzz/test_wire_parsers.py
lifecycle|rovapp/lifecycle/*|tests/lifecycle/test_takeover_watch.py tests/lifecycle/test_relay_and_checks.py tests/lifecycle/test_controller_commands.py tests/lifecycle/test_controller_safety.py
takeover|rovapp/lifecycle/takeover.py|tests/lifecycle/test_takeover_watch.py
"

room_line() {
  printf '%s\n' "$ROOMS" | grep "^$1|" || true
}

if [ "${1:-}" = "--list" ]; then
  printf '%s\n' "$ROOMS" | grep . | cut -d'|' -f1,2 | tr '|' '\t'
  exit 0
fi

if [ "$#" -eq 0 ]; then
  mapfile -t selected < <(printf '%s\n' "$ROOMS" | grep . | cut -d'|' -f1)
else
  selected=("$@")
fi
for room in "${selected[@]}"; do
  if [ -z "$(room_line "$room")" ]; then
    echo "mutation.sh: unknown room '$room' (rooms: $(printf '%s\n' "$ROOMS" | grep . | cut -d'|' -f1 | tr '\n' ' '))" >&2
    exit 2
  fi
done

if [ ! -x .venv/bin/python ]; then
  echo "mutation.sh: no .venv: run bash scripts/setup.sh first" >&2
  exit 2
fi
if ! .venv/bin/python -c 'import mutmut' 2>/dev/null; then
  echo "== installing $MUTMUT_REQUIREMENT into .venv"
  .venv/bin/pip install -q "$MUTMUT_REQUIREMENT"
fi

# The real-firmware tests never run under a mutant: they need the SITL and take minutes.
export ROVAPP_SITL=""
JOBS="${MUTATION_JOBS:-1}"
failed=0
summary=()

for room in "${selected[@]}"; do
  IFS='|' read -r _ files tests <<<"$(room_line "$room")"
  work=".mutation/$room"
  if [ "${MUTATION_FRESH:-0}" = "1" ]; then
    rm -rf "$work"
  fi
  mkdir -p "$work"
  # The checkout as mutmut sees it: relative links, so nothing of this machine is written down.
  for item in rovapp tests config.toml docs data bench pyproject.toml; do
    ln -sfn "../../$item" "$work/$item"
  done
  # The repository's [mutmut] section, narrowed to this room's files and tests.
  .venv/bin/python - "$work/setup.cfg" "$files" "$tests" "${MUTATION_PYTEST_ARGS:-}" <<'EOF'
import configparser
import sys

target, files, tests, extra = sys.argv[1:]
cfg = configparser.ConfigParser()
cfg.read("setup.cfg")
section = cfg["mutmut"]
section["only_mutate"] = "\n" + "\n".join(files.split())
section["pytest_add_cli_args_test_selection"] = "\n" + "\n".join(tests.split())
if extra.split():
    section["pytest_add_cli_args"] += "\n" + "\n".join(extra.split())
out = configparser.ConfigParser()
out["mutmut"] = dict(section)
with open(target, "w", encoding="utf-8") as f:
    f.write("# generated by scripts/mutation.sh from the repository's setup.cfg: do not edit\n")
    out.write(f)
EOF
  echo "== room $room: $files  (tests: $tests)"
  start=$(date +%s)
  set +e
  (cd "$work" && nice -n 19 "$ROOT/.venv/bin/mutmut" run --max-children "$JOBS") \
    >"$work/run.log" 2>&1
  status=$?
  set -e
  elapsed=$(($(date +%s) - start))
  if [ "$status" -ne 0 ]; then
    echo "mutation.sh: mutmut failed in room $room (exit $status); the end of $work/run.log:" >&2
    tail -n 30 "$work/run.log" >&2
    failed=1
    continue
  fi
  (cd "$work" && "$ROOT/.venv/bin/mutmut" results --all true) >"$work/results.txt" 2>/dev/null
  report=$(
    .venv/bin/python - "$work/results.txt" scripts/mutation-equivalent.txt "$room" "$elapsed" <<'EOF'
import sys
from collections import Counter

results, equivalents, room, elapsed = sys.argv[1:]
known = {}
with open(equivalents, encoding="utf-8") as f:
    for line in f:
        line = line.strip()
        if line and not line.startswith("#"):
            name, _, reason = line.partition(" ")
            known[name] = reason.strip().lstrip("#").strip()
status = {}
with open(results, encoding="utf-8") as f:
    for line in f:
        name, sep, state = line.strip().rpartition(": ")
        if sep:
            status[name] = state
counts = Counter(status.values())
killed = sum(counts[s] for s in ("killed", "timeout", "segfault", "caught by type check"))
equivalent = [n for n, s in status.items() if n in known and s != "killed"]
survivors = [n for n, s in status.items() if s in ("survived", "no tests", "suspicious")]
open_survivors = [n for n in survivors if n not in known]
total = len(status)
denominator = total - len(equivalent)
score = 100.0 * killed / denominator if denominator else 100.0
print(
    f"SUMMARY {room}: {total} mutants, {killed} killed, {len(survivors)} survived"
    f" ({counts['no tests']} without tests), {len(equivalent)} equivalent,"
    f" score {score:.1f} % of non-equivalent, {elapsed} s"
)
for name in equivalent:
    print(f"EQUIVALENT {name}: {known[name]}")
for name in open_survivors:
    print(f"SURVIVOR {name}: {status[name]}")
EOF
  )
  printf '%s\n' "$report" | grep -v '^SURVIVOR' || true
  while read -r _ name _; do
    [ -n "$name" ] || continue
    name=${name%:}
    failed=1
    echo "-- surviving mutant ${name}"
    (cd "$work" && "$ROOT/.venv/bin/mutmut" show "$name") 2>/dev/null | tail -n +2
  done < <(printf '%s\n' "$report" | grep '^SURVIVOR' || true)
  summary+=("$(printf '%s\n' "$report" | grep '^SUMMARY')")
done

echo
echo "== mutation scores"
printf '%s\n' "${summary[@]}"
exit "$failed"
