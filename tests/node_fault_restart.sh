#!/usr/bin/env bash
# Fault test (issue 14 part 3): lps_node killed with SIGKILL and restarted
# while lps_sim_pub keeps publishing and lps_echo keeps listening. Reports,
# for the cold start and each restart, in seconds after the new process's
# exec: when it discovered lps_sim_pub's participant (SPDP), when its timing
# reader matched lps_sim_pub's writer (SEDP), and when lps_echo received the
# first pose and the first OK pose from it. The bound (issue 14): first pose
# within 1 s of the process start. Results and their analysis:
# bench/e2e/RESTART.md.
#
# Usage: tests/node_fault_restart.sh [build-dir] [restarts]
# Environment: LPS_FAULT_DOMAIN (default 157), LPS_FAULT_CONFIG
#              (default config/two_transmitters.yaml; its node.qos_file is
#              used by all three programs). Run it in a network namespace of
#              its own when other DDS programs run on the host.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-build}"
[[ "$build" = /* ]] || build="$here/$build"
restarts="${2:-5}"
bin="$build/bin"
dom="${LPS_FAULT_DOMAIN:-157}"
cfg="${LPS_FAULT_CONFIG:-$here/config/two_transmitters.yaml}"
log="$(mktemp -d /tmp/lps_fault_restart.XXXXXX)"
runs=$((restarts + 1))
dur=$((4 + 5 * runs))
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT

"$bin/lps_sim_pub" --config "$cfg" --domain "$dom" --duration "$dur" -q >"$log/sim.log" 2>&1 &
sim=$!
pids+=($sim)
# Every pose line, stamped with the receive time (bash's $EPOCHREALTIME).
( "$bin/lps_echo" --config "$cfg" --domain "$dom" --duration "$dur" 2>"$log/echo.err" |
    while IFS= read -r line; do printf '%s %s\n' "$EPOCHREALTIME" "$line"; done >"$log/echo.log" ) &
pids+=($!)
sleep 2
for ((i = 0; i < runs; ++i)); do
  echo "$i $EPOCHREALTIME" >>"$log/starts"
  # debug: the node logs each participant it discovers (LpsParticipant).
  "$bin/lps_node" --config "$cfg" --domain "$dom" --log-level debug >"$log/node$i.log" 2>&1 &
  node=$!
  pids+=($node)
  sleep 4
  kill -9 "$node"
  wait "$node" 2>/dev/null || true
  sleep 0.5
done
wait "$sim" || true
sleep 1
python3 - "$log" "$runs" <<'PY'
import sys
log, n = sys.argv[1], int(sys.argv[2])
starts = dict(l.split() for l in open(f"{log}/starts"))
echo = []
for l in open(f"{log}/echo.log"):
    p = l.split(maxsplit=1)
    if len(p) == 2 and p[1].startswith("tx "):
        echo.append((float(p[0]), p[1]))
def at(line, s):  # "[HH:MM:SS.mmm] ..." (local time of the node) -> seconds after s
    h, m, x = line[1:13].split(":")
    t = int(h) * 3600 + int(m) * 60 + float(x)
    import time
    off = time.localtime(s).tm_gmtoff
    day = (s + off) - ((s + off) % 86400)
    return day + t - off - s
f = lambda x: "none" if x is None else f"{x:.3f}"
firsts = []
for i in range(n):
    s = float(starts[str(i)])
    d = m = None
    for l in open(f"{log}/node{i}.log"):
        if d is None and "DDS participant lps_sim_pub discovered" in l: d = at(l, s)
        if m is None and "timing reader: 1 writer" in l: m = at(l, s)
    fp = next((t - s for t, r in echo if t > s), None)
    fo = next((t - s for t, r in echo if t > s and " OK " in r), None)
    if fp is not None and i > 0: firsts.append(fp)
    kind = "cold start" if i == 0 else f"restart {i} (after SIGKILL)"
    extra = "" if fp is None else f" = {fp * 30:.1f} revolutions at 30 rev/s"
    print(f"{kind}: sim_pub discovered {f(d)} s, timing reader matched {f(m)} s, first pose {f(fp)} s{extra}, first OK pose {f(fo)} s")
if firsts:
    firsts.sort()
    print(f"restarts: first pose median {firsts[len(firsts) // 2]:.3f} s, max {firsts[-1]:.3f} s; within 1 s: {sum(x <= 1 for x in firsts)} of {len(firsts)}")
PY
echo "logs in $log"
