#!/usr/bin/env bash
# Fault test (issue 14 part 3): lps_node killed with SIGKILL and restarted
# while lps_sim_pub keeps publishing and lps_echo keeps listening. Reports,
# per restart, the time from the new process's start to the first pose
# lps_echo receives from it, in seconds and in revolutions at 30 rev/s.
#
# Usage: tests/node_fault_restart.sh [build-dir] [restarts]
# Environment: LPS_FAULT_DOMAIN (default 157), LPS_FAULT_CONFIG
#              (default config/two_transmitters.yaml). Run it in a network
#              namespace of its own when other DDS programs run on the host.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-build}"
[[ "$build" = /* ]] || build="$here/$build"
restarts="${2:-3}"
bin="$build/bin"
dom="${LPS_FAULT_DOMAIN:-157}"
cfg="${LPS_FAULT_CONFIG:-$here/config/two_transmitters.yaml}"
log="$(mktemp -d /tmp/lps_fault_restart.XXXXXX)"
dur=$((10 + 8 * restarts))
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT

"$bin/lps_sim_pub" --config "$cfg" --domain "$dom" --duration "$dur" -q >"$log/sim.log" 2>&1 &
pids+=($!)
# Every pose line, stamped with the receive time (bash's $EPOCHREALTIME).
( "$bin/lps_echo" --config "$cfg" --domain "$dom" --duration "$dur" 2>"$log/echo.err" |
    while IFS= read -r line; do printf '%s %s\n' "$EPOCHREALTIME" "$line"; done >"$log/echo.log" ) &
pids+=($!)

first_after() {  # first pose line received after time $1 (within 10 s)
  local t0="$1" deadline=$((SECONDS + 10))
  while ((SECONDS < deadline)); do
    local t
    t=$(awk -v t0="$t0" '$1 > t0 && $2 == "tx" { print $1; exit }' "$log/echo.log")
    if [[ -n "$t" ]]; then echo "$t"; return 0; fi
    sleep 0.02
  done
  echo "none"
}

start=$EPOCHREALTIME
"$bin/lps_node" --config "$cfg" --domain "$dom" --log-level warn >"$log/node0.log" 2>&1 &
node=$!
pids+=($node)
t=$(first_after "$start")
echo "cold start: first pose $(awk -v a="$start" -v b="$t" 'BEGIN { printf "%.3f", b - a }') s after the process start"
for ((i = 1; i <= restarts; ++i)); do
  sleep 3
  kill -9 "$node"
  wait "$node" 2>/dev/null || true
  sleep 0.5
  start=$EPOCHREALTIME
  "$bin/lps_node" --config "$cfg" --domain "$dom" --log-level warn >"$log/node$i.log" 2>&1 &
  node=$!
  pids+=($node)
  t=$(first_after "$start")
  if [[ "$t" == none ]]; then
    echo "restart $i: no pose within 10 s"
    continue
  fi
  awk -v a="$start" -v b="$t" -v i="$i" \
    'BEGIN { d = b - a; printf "restart %d (after SIGKILL): first pose %.3f s after the process start = %.1f revolutions at 30 rev/s\n", i, d, d * 30 }'
done
echo "logs in $log"
