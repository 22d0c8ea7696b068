#!/usr/bin/env bash
# The service under a real systemd (issue 20): boots a Debian bookworm root file system with
# systemd-nspawn (systemd as PID 1, cgroup v2), installs rovapp into it with its own installer
# from an offline wheelhouse, and checks, against `rovapp sim` running inside the container:
#   1 no autopilot for BOOT_TEST_OUTAGE_S, then the sim: never failed, up, idle, never armed
#   2 a tether outage mid-mission (sim stopped while running), sim back: same, stays disarmed
#   3 a watchdog kill (SIGSTOP until WatchdogSec fires): restarted, disarmed, idle
#   4 an offline upgrade runs the new version; a same-version reinstall is refused or forced
#   5 `systemd-analyze security rovapp` inside the container
# Needs root and minutes (~13 with the default 10-minute outage): not part of CI; docs/boot-test.md.
#
# Usage: sudo scripts/systemd-boot-test.sh            (BOOT_TEST_* variables: docs/boot-test.md)
set -euo pipefail
shopt -s nullglob

repo=$(cd "$(dirname "$0")/.." && pwd)
cache=${BOOT_TEST_DIR:-/var/tmp/rovapp-boot-test}
outage_s=${BOOT_TEST_OUTAGE_S:-600}
tether_s=${BOOT_TEST_TETHER_OUTAGE_S:-90}
ready_s=${BOOT_TEST_READY_S:-120}
threshold=${BOOT_TEST_SECURITY_MAX:-3.0}
suite=bookworm
machine=rovapp-boot-test
t_start=$(date +%s)

say() { printf '[%4ds] %s\n' "$(($(date +%s) - t_start))" "$*"; }
die() { printf 'systemd-boot-test: %s\n' "$*" >&2; exit 2; }

# -- prerequisites --------------------------------------------------------------------------------
[ "$(id -u)" = 0 ] || die "needs root (debootstrap, systemd-nspawn, nsenter): run it with sudo"
for tool in debootstrap systemd-nspawn nsenter flock git; do
  command -v "$tool" >/dev/null ||
    die "$tool not found: apt-get install debootstrap systemd-container util-linux"
done
case $outage_s$tether_s$ready_s in *[!0-9]*) die "BOOT_TEST_*_S must be whole seconds" ;; esac
host_python=${BOOT_TEST_PYTHON:-}
if [ -z "$host_python" ]; then
  if [ -x "$repo/.venv/bin/python" ]; then host_python=$repo/.venv/bin/python; else host_python=python3; fi
fi
"$host_python" -m pip --version >/dev/null 2>&1 ||
  die "$host_python has no pip (set BOOT_TEST_PYTHON to an interpreter with pip)"
host_py=$("$host_python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
[ "$host_py" = 3.11 ] ||
  die "the wheelhouse is built with $host_python (Python $host_py); bookworm has 3.11: set BOOT_TEST_PYTHON"

mirror=${BOOT_TEST_MIRROR:-}
if [ -z "$mirror" ] && [ -r /etc/apt/sources.list.d/debian.sources ]; then
  # the first URIs: of a stanza whose Suites: has the plain suite (not -security)
  mirror=$(awk -v s="$suite" '
    /^URIs:/ { uri = $2 } /^Suites:/ { for (i = 2; i <= NF; i++) if ($i == s) ok = 1 }
    /^$/ { if (ok && uri != "") { print uri; exit } ok = 0; uri = "" }
    END { if (ok && uri != "") print uri }' /etc/apt/sources.list.d/debian.sources | head -n 1)
fi
if [ -z "$mirror" ] && [ -r /etc/apt/sources.list ]; then
  mirror=$(awk -v s="$suite" '$1 == "deb" && $3 == s { print $2; exit }' /etc/apt/sources.list)
fi
[ -n "$mirror" ] || die "no $suite mirror in the host's apt sources: set BOOT_TEST_MIRROR"

# -- state of this run, and the cleanup that always runs ------------------------------------------
run_dir=$cache/run
rootfs=$run_dir/rootfs
out=$run_dir/out
nspawn_pid=
leader=
results=()
failed=0

stop_container() {
  if [ -n "$nspawn_pid" ] && kill -0 "$nspawn_pid" 2>/dev/null; then
    say "stopping the container"
    # SIGRTMIN+3 to the container's systemd is a clean poweroff; nspawn then exits
    [ -n "$leader" ] && kill -s RTMIN+3 "$leader" 2>/dev/null || true
    for _ in $(seq 1 30); do kill -0 "$nspawn_pid" 2>/dev/null || break; sleep 1; done
    if kill -0 "$nspawn_pid" 2>/dev/null; then
      kill -s TERM "$nspawn_pid" 2>/dev/null || true
      sleep 3
      kill -s KILL "$nspawn_pid" 2>/dev/null || true
    fi
    wait "$nspawn_pid" 2>/dev/null || true
  fi
  nspawn_pid='' leader=''
}
cleanup() {
  local rc=$?
  trap - EXIT INT TERM
  stop_container
  # nspawn unmounts what it mounted when it exits; anything left below the rootfs is ours
  local m
  for m in $(awk -v r="$rootfs" 'index($2, r) == 1 { print $2 }' /proc/mounts | sort -r); do
    umount -l "$m" 2>/dev/null || true
  done
  if [ "${BOOT_TEST_KEEP:-0}" = 1 ]; then
    echo "kept: $rootfs (the container's files), $out (logs)"
  fi
  exit "$rc"
}
mkdir -p "$cache"
exec 9>"$cache/lock"
flock -n 9 || die "another boot test is running with $cache (its lock: $cache/lock)"
trap cleanup EXIT
trap 'echo "interrupted" >&2; exit 130' INT TERM

# -- 1. the root file system (debootstrap, cached) -----------------------------------------------
base=$cache/base-$suite
packages=systemd,systemd-sysv,dbus,python3,python3-venv,procps
if [ ! -f "$base/.rovapp-boot-test-complete" ] || [ "$(cat "$base/.rovapp-boot-test-complete")" != "$packages" ]; then
  say "debootstrap $suite from $mirror into $base (cached for the next runs)"
  rm -rf "$base"
  mkdir -p "$cache"
  nice -n 10 debootstrap --variant=minbase --include="$packages" "$suite" "$base" "$mirror" \
    >"$cache/debootstrap.log" 2>&1 || die "debootstrap failed: see $cache/debootstrap.log"
  echo "$packages" >"$base/.rovapp-boot-test-complete"
else
  say "root file system: cached $base"
fi
if awk -v r="$run_dir/" 'index($2, r) == 1 { found = 1 } END { exit !found }' /proc/mounts; then
  die "something is still mounted below $run_dir (a killed run?): umount it first"
fi
rm -rf "$run_dir"
mkdir -p "$run_dir" "$out"
say "copying the root file system for this run"
cp -a --reflink=auto "$base" "$rootfs"
echo "$machine" >"$rootfs/etc/hostname"
# no getty on the container's console (nspawn's pipe), nothing to wait for at boot
ln -sf /dev/null "$rootfs/etc/systemd/system/console-getty.service"
ln -sf /dev/null "$rootfs/etc/systemd/system/systemd-networkd-wait-online.service"

# -- 2. the source and the wheelhouses, built on the host -----------------------------------------
src=$rootfs/root/rovapp-src
mkdir -p "$src"
# the working tree's tracked and new files (not .venv, caches, build output)
(cd "$repo" && git ls-files -z --cached --others --exclude-standard | grep -zv '^\.venv$' |
  tar --null -T - -cf - 2>/dev/null) |
  tar -xf - -C "$src"
install -D -m 0644 "$repo/scripts/boot-test/status.py" "$rootfs/usr/local/lib/rovapp-boot-test/status.py"
version=$(awk -F'"' '/^version *= *"/ { print $2; exit }' "$src/pyproject.toml")
# a version computed at build time: the test's versions are then 0+boottest.…
version=${version:-0}
wheels=$cache/wheels   # the dependencies, cached between runs
mkdir -p "$wheels" "$run_dir/wh-base" "$run_dir/wh-new" "$run_dir/wh-same"

# build_wheel SRC_DIR VERSION DEST: a wheel of the rovapp at SRC_DIR, stamped VERSION
build_wheel() {
  local dir=$1 want=$2 dest=$3
  if grep -q '^version *= *"' "$dir/pyproject.toml"; then
    sed -i "s/^version *= *\"[^\"]*\"/version = \"$want\"/" "$dir/pyproject.toml"
  fi
  # a version computed at build time (e.g. from git) takes one of these, when it supports them
  SETUPTOOLS_SCM_PRETEND_VERSION=$want ROVAPP_BUILD_VERSION=$want \
    nice -n 10 "$host_python" -m pip wheel --no-deps --quiet -w "$dest" "$dir" \
    >>"$out/wheel-build.log" 2>&1 || die "building the rovapp wheel failed: see $out/wheel-build.log"
  local built=("$dest"/rovapp-*.whl)
  [ "${#built[@]}" = 1 ] || die "expected one rovapp wheel in $dest, found ${#built[@]}"
  case $(basename "${built[0]}") in
    rovapp-"${want//-/_}"-*) ;;
    *) die "asked for version $want, built $(basename "${built[0]}"): the script cannot set the build's version" ;;
  esac
}
say "wheelhouse: rovapp $version and its dependencies ($host_python -m pip wheel)"
stamp=$(date -u +%Y%m%d%H%M%S)
v_base="$version+boottest.$stamp.1"
v_new="$version+boottest.$stamp.2"
cp -a "$src" "$run_dir/src-base"
build_wheel "$run_dir/src-base" "$v_base" "$run_dir/wh-base"
nice -n 10 "$host_python" -m pip wheel --quiet -w "$wheels" --find-links "$wheels" \
  "$run_dir"/wh-base/rovapp-*.whl >>"$out/wheel-build.log" 2>&1 ||
  die "pip wheel of the dependencies failed: see $out/wheel-build.log"
rm -f "$wheels"/rovapp-*.whl
# the upgrade: the same sources, a new version; the same-version case: changed code, old version
cp -a "$src" "$run_dir/src-new"
build_wheel "$run_dir/src-new" "$v_new" "$run_dir/wh-new"
cp -a "$src" "$run_dir/src-same"
echo '"""Marker of the same-version rebuild (scripts/systemd-boot-test.sh)."""' \
  >"$run_dir/src-same/rovapp/_boot_test_marker.py"
build_wheel "$run_dir/src-same" "$v_new" "$run_dir/wh-same"
mkdir -p "$rootfs/wheelhouse"
cp "$wheels"/*.whl "$run_dir"/wh-base/*.whl "$rootfs/wheelhouse/"
mkdir -p "$rootfs/wheelhouse-new" "$rootfs/wheelhouse-same"
cp "$run_dir"/wh-new/*.whl "$rootfs/wheelhouse-new/"
cp "$run_dir"/wh-same/*.whl "$rootfs/wheelhouse-same/"
say "wheelhouse: $(ls "$rootfs/wheelhouse" | wc -l) wheels, $(du -sh "$rootfs/wheelhouse" | cut -f1)"

# -- 3. boot ---------------------------------------------------------------------------------------
boot() {
  say "booting the container (systemd-nspawn --boot, private network)"
  # --register=no --keep-unit: no system bus on the host; unified hierarchy: cgroup v2 as on Pi
  # OS bookworm; --system-call-filter=bpf: without it DevicePolicy= is silently not enforced.
  SYSTEMD_NSPAWN_UNIFIED_HIERARCHY=1 systemd-nspawn --quiet --boot --register=no --keep-unit \
    --machine="$machine" --directory="$rootfs" --private-network \
    --system-call-filter=bpf \
    </dev/null >"$out/console.log" 2>&1 &
  nspawn_pid=$!
  local _
  for _ in $(seq 1 60); do
    # the container's PID 1 is nspawn's child whose innermost pid is 1
    local c
    for c in $(cat /proc/"$nspawn_pid"/task/*/children 2>/dev/null); do
      if awk '/^NSpid:/ { exit !($NF == 1) }' "/proc/$c/status" 2>/dev/null; then leader=$c; fi
    done
    [ -n "$leader" ] && break
    kill -0 "$nspawn_pid" 2>/dev/null || die "systemd-nspawn exited: see $out/console.log"
    sleep 1
  done
  [ -n "$leader" ] || die "no container PID 1 after 60 s: see $out/console.log"
  local state
  state=$(in_ct timeout 120 systemctl is-system-running --wait 2>/dev/null || true)
  say "container up (PID 1 = host pid $leader): system $state"
  [ "$state" = running ] || [ "$state" = degraded ] || die "container did not boot ($state): $out/console.log"
  [ "$state" = running ] || in_ct systemctl --failed --no-legend >"$out/failed-at-boot.txt" || true
}
# in_ct CMD...: run CMD in the container's namespaces, as root, with a clean environment. It is
# a child of this script, not of the container's systemd: long-lived things go via systemd-run.
in_ct() {
  nsenter --target "$leader" --mount --uts --ipc --net --pid --cgroup --root -- \
    /usr/bin/env -i --chdir=/ PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    LANG=C.UTF-8 SYSTEMD_PAGER= SYSTEMD_COLORS=0 "$@"
}
show() { in_ct systemctl show -p "$2" --value "$1"; }


# -- checks ----------------------------------------------------------------------------------------
record() {   # record NAME PASS|FAIL EVIDENCE...
  local name=$1 verdict=$2; shift 2
  results+=("$verdict  $name")
  [ "$verdict" = PASS ] || failed=1
  say "$verdict  $name"
  local line
  for line in "$@"; do printf '        %s\n' "$line"; done
}
# svc_status: "STATE ARMED" from the service's status socket ("- -" when it does not answer)
svc_status() { in_ct python3 /usr/local/lib/rovapp-boot-test/status.py; }
cursor() { in_ct journalctl -n 0 --show-cursor --no-pager | sed -n 's/^-- cursor: //p'; }
journal_since() { in_ct journalctl -u "$1" --no-pager -o short-monotonic --after-cursor="$2"; }
# the service's own "armed" event, or the (simulated) autopilot's STATUSTEXT if it is logged
arm_pattern='"event": "armed"|Arming motors'
sim_start() {
  in_ct systemctl reset-failed rovapp-sim.service 2>/dev/null || true
  in_ct systemd-run --quiet --unit=rovapp-sim --property=KillSignal=SIGINT \
    /opt/rovapp/venv/bin/rovapp sim --config /etc/rovapp/config.toml
}
sim_stop() { in_ct systemctl stop rovapp-sim.service; }
# unit_state: "ACTIVESTATE SUBSTATE NRESTARTS" (show prints properties in its own order)
unit_state() {
  in_ct systemctl show -p ActiveState -p SubState -p NRestarts rovapp |
    awk -F= '{ v[$1] = $2 } END { print v["ActiveState"], v["SubState"], v["NRestarts"] }'
}
# sample SECONDS FILE: about once a second for SECONDS (wall clock), the unit's state, restarts,
# STATUS= and the service's answer
sample() {
  local end=$(($(date +%s) + $1))
  while :; do
    printf '%s %s | %s | %s\n' "$(($(date +%s) - t_start))" \
      "$(unit_state)" \
      "$(svc_status)" "$(show rovapp StatusText)" >>"$2"
    [ "$(date +%s)" -lt "$end" ] || break
    sleep 1
  done
}
# wait_up SECONDS FILE: sample until the service is active and idle; prints the seconds it took
wait_up() {
  local t0 end
  t0=$(date +%s) end=$(($(date +%s) + $1))
  local failed_for=0 active
  while [ "$(date +%s)" -lt "$end" ]; do
    sample 0 "$2"
    active=$(show rovapp ActiveState)
    if [ "$active" = active ] && [ "$(svc_status | cut -d' ' -f1)" = idle ]; then
      echo "up $(($(date +%s) - t0)) s"; return 0
    fi
    # failed for 5 s in a row is not a restart in passing: systemd gave up
    if [ "$active" = failed ]; then failed_for=$((failed_for + 1)); else failed_for=0; fi
    if [ "$failed_for" -ge 5 ]; then echo "still failed $(($(date +%s) - t0)) s"; return 1; fi
    sleep 1
  done
  echo "not up within $1 s"; return 1
}
# gave_up_after JOURNAL: seconds from the first start to "Start request repeated too quickly"
gave_up_after() {
  awk '/Starting rovapp.service/ && !t0 { t0 = substr($1, 2) + 0 }
    /Start request repeated too quickly/ && !t1 { t1 = substr($1, 2) + 0 }
    END { if (t0 && t1) printf "%.0f", t1 - t0; else printf "-" }' <<<"$1"
}
# verdict NAME CURSOR SAMPLES UP_OK [--allow-restart] EVIDENCE...: not given up, never failed
# (ActiveState), up, idle, disarmed now and in every sample, no arming in the journal since CURSOR
verdict() {
  local name=$1 cur=$2 samples=$3 up_ok=$4; shift 4
  local allow_restart=0
  if [ "${1:-}" = --allow-restart ]; then allow_restart=1; shift; fi
  local journal sim_journal ok=PASS why=() now props
  journal=$(journal_since rovapp.service "$cur")
  sim_journal=$(journal_since rovapp-sim.service "$cur")
  local tag=${name%% *}
  printf '%s\n' "$journal" >"$out/journal-check$tag.txt"
  props=$(in_ct systemctl show -p ActiveState,SubState,Result,NRestarts rovapp | paste -sd' ')
  now=$(svc_status)
  local repeated failures armings failed_samples armed_samples
  repeated=$(grep -c "Start request repeated too quickly" <<<"$journal" || true)
  failures=$(grep -c "Failed with result" <<<"$journal" || true)
  armings=$(printf '%s\n%s\n' "$journal" "$sim_journal" | grep -Ec "$arm_pattern" || true)
  failed_samples=$(grep -c '^[0-9]* failed ' "$samples" || true)
  # armed again once it had been seen disarmed (the mission of check 2 is armed until the
  # outage takes effect)
  armed_samples=$(awk -F' [|] ' '{ split($2, f, " ") }
    f[2] != "true" { seen = 1 } seen && f[2] == "true" { n++ } END { print n + 0 }' "$samples")
  [ "$repeated" = 0 ] ||
    { ok=FAIL; why+=("systemd gave up $(gave_up_after "$journal") s after the check's first start: \"Start request repeated too quickly\""); }
  [ "$failed_samples" = 0 ] || { ok=FAIL; why+=("ActiveState=failed in $failed_samples one-second samples"); }
  if [ "$allow_restart" = 0 ] && [ "$failures" != 0 ]; then
    ok=FAIL; why+=("the unit failed (and was restarted) $failures times: it should have stayed up")
  fi
  [ "$up_ok" = 0 ] || { ok=FAIL; why+=("not back to active and idle (limit ${ready_s}s)"); }
  [ "$now" = "idle false" ] || { ok=FAIL; why+=("service answers \"$now\" (want \"idle false\")"); }
  [ "$armed_samples" = 0 ] || { ok=FAIL; why+=("armed again in $armed_samples samples after being disarmed"); }
  [ "$armings" = 0 ] || { ok=FAIL; why+=("arming in the journal: $armings line(s)"); }
  record "$name" "$ok" "${why[@]}" "$@" "now: $props; status (state armed): $now" \
    "journal: $failures x \"Failed with result\", $repeated x \"Start request repeated too quickly\", $armings arming line(s): $out/journal-check$tag.txt" \
    "samples: $out/$(basename "$samples")"
}

boot
cur0=$(cursor)

# the installer exactly as docs/deploy.md runs it, pip made offline by its environment
say "install: python3 -m rovapp.commands.install_service --wheel (PIP_NO_INDEX=1, PIP_FIND_LINKS=/wheelhouse)"
offline=(env PIP_NO_INDEX=1 PIP_FIND_LINKS=/wheelhouse PIP_DISABLE_PIP_VERSION_CHECK=1)
base_whl=$(cd "$rootfs/wheelhouse" && ls rovapp-*.whl)
if ! in_ct "${offline[@]}" sh -c "cd /root/rovapp-src && python3 -m rovapp.commands.install_service \
    --source /root/rovapp-src --wheel /wheelhouse/$base_whl" >"$out/install.txt" 2>&1; then
  cat "$out/install.txt" >&2
  die "the installer failed (above; $out/install.txt)"
fi
say "installed: $(in_ct rovapp --version) ($(grep -c . "$out/install.txt") lines: $out/install.txt)"

# -- check 1: no autopilot for BOOT_TEST_OUTAGE_S, then it appears --------------------------------
say "check 1: starting rovapp with no autopilot; sampling for ${outage_s}s"
in_ct systemctl start --no-block rovapp.service
sample "$outage_s" "$out/samples-1.txt"
say "check 1: after ${outage_s}s: $(in_ct systemctl show -p ActiveState,SubState,Result,NRestarts rovapp | paste -sd' ')"
sim_start
up_ok=0; waited=$(wait_up "$ready_s" "$out/samples-1.txt") || up_ok=1
verdict "1 no autopilot for ${outage_s}s, then the sim" "$cur0" "$out/samples-1.txt" "$up_ok" \
  "after the sim started: $waited"
# ensure_up NEXT: the next checks need a running service; if systemd gave up, bring it back by
# hand (and say so: the check before has already failed for it)
ensure_up() {
  [ "$(show rovapp ActiveState)" = active ] && return 0
  say "the unit is $(show rovapp ActiveState): systemctl reset-failed + start, for $1"
  in_ct systemctl reset-failed rovapp.service || true
  in_ct systemctl start --no-block rovapp.service
  wait_up "$ready_s" "$out/samples-recovery.txt" >/dev/null ||
    die "the service is not up ${ready_s}s after a manual start: cannot run $1"
}
ensure_up "checks 2-5"

# -- check 2: a tether outage mid-mission ---------------------------------------------------------
answer=$(in_ct rovapp mission start 2>&1 || true)
sleep 3
before=$(svc_status)
say "check 2: mission start -> \"$before\"; stopping the sim for ${tether_s}s"
cur2=$(cursor)   # arming before this is the mission's own
sim_stop
sample "$tether_s" "$out/samples-2.txt"
sim_start
up_ok=0; waited=$(wait_up "$ready_s" "$out/samples-2.txt") || up_ok=1
ran=PASS
[ "$before" = "running true" ] || ran=FAIL
verdict "2 tether outage of ${tether_s}s mid-mission, then the sim" "$cur2" "$out/samples-2.txt" \
  "$up_ok" --allow-restart "mission start answered: $(tr '\n' ' ' <<<"$answer" | cut -c1-160)" \
  "before the outage: \"$before\" (want \"running true\")" "after the sim came back: $waited"
[ "$ran" = PASS ] || record "2a the mission was running before the outage" FAIL "service said \"$before\""

# -- check 3: a watchdog kill ---------------------------------------------------------------------
ensure_up "checks 3-5"
cur3=$(cursor)
restarts0=$(show rovapp NRestarts)
main_pid=$(show rovapp MainPID)
watchdog=$(show rovapp WatchdogUSec)
say "check 3: SIGSTOP to the main process (pid $main_pid in the container), WatchdogSec=$watchdog"
# never `kill 0`: that would be the caller's process group
case $main_pid in '' | 0 | *[!0-9]*) die "no main process to stop (MainPID=$main_pid)" ;; esac
in_ct kill -STOP "$main_pid"
for _ in $(seq 1 90); do
  sample 0 "$out/samples-3.txt"
  sleep 1
  [ "$(show rovapp NRestarts)" != "$restarts0" ] && break
done
up_ok=0; waited=$(wait_up "$ready_s" "$out/samples-3.txt") || up_ok=1
restarts1=$(show rovapp NRestarts)
wd_lines=$(journal_since rovapp.service "$cur3" | grep -c "Watchdog timeout" || true)
verdict "3 watchdog kill (SIGSTOP), restart" "$cur3" "$out/samples-3.txt" "$up_ok" --allow-restart \
  "NRestarts $restarts0 -> $restarts1, \"Watchdog timeout\" x$wd_lines, after the restart: $waited"
if [ "$restarts1" = "$restarts0" ] || [ "$wd_lines" = 0 ]; then
  record "3a the watchdog fired and systemd restarted the service" FAIL \
    "NRestarts $restarts0 -> $restarts1, \"Watchdog timeout\" x$wd_lines"
fi

# -- check 4: offline upgrade, same-version reinstall ---------------------------------------------
ensure_up "checks 4-5"
# the version the running process reports: its status answer (rovapp_version, the process's
# rovapp.__version__), asked as root over the status socket like an operator's `rovapp status`
reported_version() {
  in_ct sh -c 'rovapp status --json 2>&1 || true' | python3 -c '
import json, sys
text = sys.stdin.read()
try:
    print(json.loads(text).get("rovapp_version", "-"))
except ValueError:
    print("- (" + " ".join(text.split())[:200] + ")")'
}
installer() {   # installer WHEELHOUSE WHEEL [ARGS...]: the installed CLI, offline
  local house=$1 whl=$2; shift 2
  in_ct env PIP_NO_INDEX=1 PIP_FIND_LINKS="/wheelhouse $house" PIP_DISABLE_PIP_VERSION_CHECK=1 \
    rovapp install-service --source /root/rovapp-src --wheel "$house/$whl" "$@"
}
v_before=$(reported_version)
new_whl=$(cd "$rootfs/wheelhouse-new" && ls rovapp-*.whl)
say "check 4: upgrade $v_before -> $v_new: rovapp install-service --wheel /wheelhouse-new/$new_whl"
rc=0; installer /wheelhouse-new "$new_whl" >"$out/upgrade.txt" 2>&1 || rc=$?
up_ok=0; waited=$(wait_up "$ready_s" "$out/samples-4.txt") || up_ok=1
v_after=$(reported_version)
ok=PASS
[ "$rc" = 0 ] && [ "$v_after" = "$v_new" ] && [ "$up_ok" = 0 ] || ok=FAIL
upgraded=$ok
record "4a offline upgrade runs the new version" "$ok" \
  "installer exit $rc: $(grep -E '^(run |installed rovapp|nothing|rovapp: error)' "$out/upgrade.txt" | tr '\n' ';' | cut -c1-400)" \
  "service reports $v_before before, $v_after after (want $v_new); after the upgrade: $waited; $out/upgrade.txt"

same_whl=$(cd "$rootfs/wheelhouse-same" && ls rovapp-*.whl)
say "check 4: same version, changed code: rovapp install-service --wheel /wheelhouse-same/$same_whl"
rc=0; installer /wheelhouse-same "$same_whl" >"$out/same-version.txt" 2>&1 || rc=$?
wait_up "$ready_s" "$out/samples-4.txt" >/dev/null || true
marker=$(in_ct sh -c 'ls /opt/rovapp/venv/lib/python3*/site-packages/rovapp/_boot_test_marker.py 2>/dev/null' || true)
code=$([ -n "$marker" ] && echo "the new code is installed" || echo "the OLD code is still installed")
summary="exit $rc: $(grep -E '^(run |create |replace |installed rovapp|nothing|note|rovapp: error)' "$out/same-version.txt" | tr '\n' ';' | cut -c1-400)"
refusal=$(grep '^rovapp: error:' "$out/same-version.txt" | grep -v 'failed with exit status' || true)
if [ "$upgraded" != PASS ]; then
  ok=FAIL; how="not judged: the upgrade path itself failed (4a); exit $rc ($code)"
elif [ "$rc" != 0 ] && [ -z "$refusal" ]; then
  ok=FAIL; how="exit $rc, but a command failed rather than the installer refusing ($code)"
elif [ "$rc" != 0 ]; then
  ok=PASS; how="refused: $refusal"
  # if the installer has an explicit way to force it, check that it works
  force=$(in_ct rovapp install-service --help | grep -oE -- '--(force|reinstall)[a-z-]*' | head -n 1 || true)
  if [ -n "$force" ]; then
    rc=0; installer /wheelhouse-same "$same_whl" "$force" >"$out/same-version-forced.txt" 2>&1 || rc=$?
    wait_up "$ready_s" "$out/samples-4.txt" >/dev/null || true
    marker=$(in_ct sh -c 'ls /opt/rovapp/venv/lib/python3*/site-packages/rovapp/_boot_test_marker.py 2>/dev/null' || true)
    how="refused; with $force: exit $rc, $([ -n "$marker" ] && echo "new code installed" || echo "old code still installed")"
    [ "$rc" = 0 ] && [ -n "$marker" ] || ok=FAIL
  fi
else
  ok=FAIL; how="accepted without being forced ($code)"
fi
record "4b same-version reinstall refused or forced explicitly" "$ok" "$how" "$summary" \
  "service reports $(reported_version); $out/same-version.txt"

# -- check 5: systemd-analyze security, live --------------------------------------------------------
in_ct systemd-analyze security --no-pager rovapp.service >"$out/security.txt" 2>&1 || true
exposure=$(grep -o 'Overall exposure level for rovapp.service: [0-9.]*' "$out/security.txt" | awk '{ print $NF }')
ok=FAIL
[ -n "$exposure" ] && awk -v e="$exposure" -v t="$threshold" 'BEGIN { exit !(e <= t) }' && ok=PASS
record "5 systemd-analyze security rovapp.service (live) <= $threshold" "$ok" \
  "$(tail -n 1 "$out/security.txt")" "$out/security.txt"

# -- summary ----------------------------------------------------------------------------------------
in_ct journalctl -b --no-pager -o short-monotonic >"$out/journal-all.txt" 2>&1 || true
echo
echo "== systemd-boot-test summary (rovapp $version, outage ${outage_s}s, tether ${tether_s}s)"
for line in "${results[@]}"; do echo "  $line"; done
echo "  run time: $(($(date +%s) - t_start)) s; logs: $out"
exit "$failed"
