#!/usr/bin/env bash
# Live demo (issue 5): starts lps_node, lps_sim_pub and lps_echo on one DDS
# domain for about ten seconds, prints lps_echo's summary (poses/s, position
# and angle error against truth, latency, deadline misses) and stops
# everything it started. Builds nothing.
#
# Usage: scripts/live_demo.sh [build-dir]   (default: $LPS_BUILD_DIR, else build)
# Environment: LPS_DEMO_CONFIG (default config/two_transmitters.yaml),
#              LPS_DEMO_SECONDS (10), LPS_DEMO_DOMAIN (default: 170 + PID % 60, so that
#              concurrent runs do not hear each other), LPS_DEMO_JSON=1 for JSON.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-${LPS_BUILD_DIR:-build}}"
[[ "$build" = /* ]] || build="$here/$build"
config="${LPS_DEMO_CONFIG:-$here/config/two_transmitters.yaml}"
seconds="${LPS_DEMO_SECONDS:-10}"
domain="${LPS_DEMO_DOMAIN:-$((170 + $$ % 60))}"
bin="$build/bin"
for t in lps_node lps_sim_pub lps_echo; do
  if [[ ! -x "$bin/$t" ]]; then
    echo "live_demo: $bin/$t not found; build first (cmake --build $build)" >&2
    exit 1
  fi
done

logdir="$(mktemp -d -t lps_demo.XXXXXX)"
pids=()
cleanup() {
  for p in "${pids[@]}"; do
    kill -TERM "$p" 2>/dev/null || true
  done
  for p in "${pids[@]}"; do
    wait "$p" 2>/dev/null || true
  done
}
trap cleanup EXIT INT TERM

echo "live_demo: config $config, DDS domain $domain, ${seconds} s; logs in $logdir"
"$bin/lps_node" --config "$config" --domain "$domain" >"$logdir/node.log" 2>&1 &
pids+=($!)
sleep 1
if ! kill -0 "${pids[0]}" 2>/dev/null; then
  echo "live_demo: lps_node failed to start:" >&2
  cat "$logdir/node.log" >&2
  exit 1
fi
# lps_echo listens until it is interrupted after the publisher ends (or a
# generous timeout), then prints its summary.
echo_args=(--config "$config" --domain "$domain" --duration "$((seconds + 15))" --summary)
[[ "${LPS_DEMO_JSON:-0}" = 1 ]] && echo_args+=(--json)
"$bin/lps_echo" "${echo_args[@]}" >"$logdir/echo.txt" 2>&1 &
echo_pid=$!
pids+=($echo_pid)
sleep 0.5
"$bin/lps_sim_pub" --config "$config" --domain "$domain" --duration "$seconds" >"$logdir/sim_pub.log" 2>&1 &
sim_pid=$!
pids+=($sim_pid)
wait "$sim_pid" || true
sleep 0.3
kill -INT "$echo_pid" 2>/dev/null || true
wait "$echo_pid" || true
sed 's/^/  /' "$logdir/sim_pub.log"
grep -E "plugins in|chain" "$logdir/node.log" | sed 's/^/  node: /' || true
cat "$logdir/echo.txt"
