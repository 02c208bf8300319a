#!/usr/bin/env bash
# Fault test (issue 14 part 3): a flood of 10 kHz on one transmitter.
# Transmitter 1's revolutions are published 333 x faster than real time
# (lps_sim_pub --speedup 333: valid revolutions whose hub clock still advances
# one period each, 10 000 samples/s) for 5 s, while transmitter 2 runs at its
# real 30 Hz for 9 s. Reports the node's counters for both (samples in, poses
# out, dropped as stale by the bounded queue, sweeps lost before the node),
# transmitter 2's OK poses against what was published, and lps_node's RSS
# before, during and after the flood (bounded queues: it must not grow with
# the flood). Run once per dispatch mode.
#
# Usage: tests/node_fault_flood.sh [build-dir]
# Environment: LPS_FAULT_DOMAIN (default 159), LPS_FAULT_CONFIG (default
#              config/two_transmitters.yaml), LPS_FAULT_DISPATCH (worker |
#              inline; default: the configuration's). Run it in a network namespace.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-build}"
[[ "$build" = /* ]] || build="$here/$build"
bin="$build/bin"
dom="${LPS_FAULT_DOMAIN:-159}"
cfg0="${LPS_FAULT_CONFIG:-$here/config/two_transmitters.yaml}"
log="$(mktemp -d /tmp/lps_fault_flood.XXXXXX)"
cfg="$cfg0"
if [[ -n "${LPS_FAULT_DISPATCH:-}" ]]; then
  cfg="$log/config.yaml"
  python3 - "$cfg0" "$cfg" "$LPS_FAULT_DISPATCH" <<'PY'
import os, sys, yaml
c = yaml.safe_load(open(sys.argv[1]))
n = c.setdefault("node", {})
n["dispatch"] = sys.argv[3]
q = n.get("qos_file", "lps_qos.xml")
n["qos_file"] = q if os.path.isabs(q) else os.path.join(os.path.dirname(os.path.abspath(sys.argv[1])), q)
yaml.safe_dump(c, open(sys.argv[2], "w"), sort_keys=False)
PY
fi
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
rss() { awk '/VmRSS/ { print $2 }' "/proc/$1/status"; }

"$bin/lps_node" --config "$cfg" --domain "$dom" --log-level warn >"$log/node.log" 2>&1 &
node=$!
pids+=($node)
"$bin/lps_echo" --config "$cfg" --domain "$dom" --duration 12 --json >"$log/echo.json" 2>"$log/echo.err" &
echo_pid=$!
pids+=($echo_pid)
sleep 1
"$bin/lps_sim_pub" --config "$cfg" --domain "$dom" -t 2 --duration 9 >"$log/sim2.log" 2>&1 &
pids+=($!)
sleep 1.5
rss_before=$(rss "$node")
"$bin/lps_sim_pub" --config "$cfg" --domain "$dom" -t 1 --speedup 333 --duration 5 >"$log/sim1.log" 2>&1 &
flood=$!
pids+=($flood)
rss_max=$rss_before
while kill -0 "$flood" 2>/dev/null; do r=$(rss "$node"); ((r > rss_max)) && rss_max=$r; sleep 0.2; done
sleep 3
rss_after=$(rss "$node")
wait "$echo_pid" || true
kill -INT "$node"; wait "$node" 2>/dev/null || true
echo "dispatch: ${LPS_FAULT_DISPATCH:-as configured ($(grep -m1 'dispatch:' "$cfg0" | awk '{print $2}'))}"
grep -h "published" "$log/sim1.log" "$log/sim2.log" | sed 's/^/  /'
python3 - "$log/echo.json" "$rss_before" "$rss_max" "$rss_after" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
for tx, h in sorted(j.get("health_transmitters", {}).items()):
    print(f"  node tx {tx}: samples in {h['samples_in']}, poses out {h['poses_out']} (OK {h['poses_ok']}), dropped over rate {h.get('dropped_over_rate')}, dropped stale {h['dropped_stale']}, "
          f"sweeps missed {h['sweeps_missed']}, solve p50 {h['solve_ns_p50'] / 1e3:.0f} us p99 {h['solve_ns_p99'] / 1e3:.0f} us")
print(f"  node: samples lost in DDS {j.get('samples_lost_in_dds')}, dropped stale {j.get('dropped_stale')}")
t2 = j.get("transmitters", {}).get("2", {}).get("by_status", {})
print(f"  lps_echo: transmitter 2 poses by status {t2}; latency median {j['latency_median_ms']:.3f} ms, p99 {j['latency_p99_ms']:.3f} ms (all poses)")
print(f"  lps_node RSS: {sys.argv[2]} kB before the flood, max {sys.argv[3]} kB during, {sys.argv[4]} kB after")
PY
echo "logs in $log"
