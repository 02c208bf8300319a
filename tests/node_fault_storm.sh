#!/usr/bin/env bash
# Fault test (issue 14 part 3 and "No deadlock"): 1000 distinct unconfigured
# transmitter ids at 1 kHz (each id at 1 rev/s) for 60 s against a running
# lps_node process, while transmitter 1 publishes at 30 Hz before, during
# and after the storm. Reports transmitter 1's OK poses as a share of its
# revolutions during the storm and after it (bound: >= 99 % each), the node's
# count of unknown-id samples, and the time lps_node takes to exit on SIGINT
# after the storm (bound: it exits).
#
# Usage: tests/node_fault_storm.sh [build-dir] [storm-seconds]
# Environment: LPS_FAULT_DOMAIN (default 156), LPS_FAULT_CONFIG (default
#              config/two_transmitters.yaml). Run it in a network namespace.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-build}"
[[ "$build" = /* ]] || build="$here/$build"
storm_s="${2:-60}"
bin="$build/bin"
dom="${LPS_FAULT_DOMAIN:-156}"
cfg="${LPS_FAULT_CONFIG:-$here/config/two_transmitters.yaml}"
log="$(mktemp -d /tmp/lps_fault_storm.XXXXXX)"
# The storm's own configuration: 1000 copies of transmitter 1 as ids
# 1000..1999 at 1 rev/s, with a QoS file whose timing writer may register
# 2000 instances (the shipped one allows 256 per writer).
python3 - "$cfg" "$log" <<'PY'
import copy, os, re, sys, yaml
cfg, log = sys.argv[1], sys.argv[2]
c = yaml.safe_load(open(cfg))
n = c.setdefault("node", {})
q = n.get("qos_file", "lps_qos.xml")
q = q if os.path.isabs(q) else os.path.join(os.path.dirname(os.path.abspath(cfg)), q)
x = open(q).read()
def widen(m):  # every resource limit: 2000 instances, max_samples to match
    b = m.group(0)
    per = re.search(r"<max_samples_per_instance>(\d+)</max_samples_per_instance>", b)
    per = int(per.group(1)) if per else 1
    b = re.sub(r"<max_instances>\d+</max_instances>", "<max_instances>2000</max_instances>", b)
    b = re.sub(r"<max_samples>\d+</max_samples>", f"<max_samples>{2000 * per}</max_samples>", b)
    return b
x = re.sub(r"<resourceLimitsQos>.*?</resourceLimitsQos>", widen, x, flags=re.S)
open(f"{log}/storm_qos.xml", "w").write(x)
t0 = c["transmitters"][0]
txs = []
for i in range(1000):
    t = copy.deepcopy(t0)
    t["id"] = 1000 + i
    t["rev_per_s"] = 1
    txs.append(t)
c["transmitters"] = txs
n["qos_file"] = f"{log}/storm_qos.xml"
yaml.safe_dump(c, open(f"{log}/storm.yaml", "w"), sort_keys=False)
PY
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
total=$((storm_s + 15))
"$bin/lps_node" --config "$cfg" --domain "$dom" --log-level info >"$log/node.log" 2>&1 &
node=$!
pids+=($node)
( "$bin/lps_echo" --config "$cfg" --domain "$dom" --duration $((total + 1)) 2>"$log/echo.err" |
    while IFS= read -r line; do printf '%s %s\n' "$EPOCHREALTIME" "$line"; done >"$log/echo.log" ) &
pids+=($!)
sleep 1
"$bin/lps_sim_pub" --config "$cfg" --domain "$dom" -t 1 --duration "$total" >"$log/sim1.log" 2>&1 &
pids+=($!)
sleep 5
echo "start $EPOCHREALTIME" >"$log/times"
"$bin/lps_sim_pub" --config "$log/storm.yaml" --domain "$dom" --duration "$storm_s" --wait-match 0 >"$log/storm.log" 2>&1 &
storm=$!
pids+=($storm)
wait "$storm" || true
echo "end $EPOCHREALTIME" >>"$log/times"
sleep 9
t_int=$EPOCHREALTIME
kill -INT "$node"
for i in $(seq 1 100); do kill -0 "$node" 2>/dev/null || break; sleep 0.1; done
if kill -0 "$node" 2>/dev/null; then
  echo "lps_node did NOT exit within 10 s of SIGINT"
else
  wait "$node" 2>/dev/null || true
  awk -v a="$t_int" -v b="$EPOCHREALTIME" 'BEGIN { printf "lps_node exited %.2f s after SIGINT\n", b - a }'
fi
grep -h "published\|cannot" "$log/storm.log" "$log/sim1.log" | sed 's/^/  /' || true
grep -h "served\|not configured" "$log/node.log" | tail -2 | sed 's/^/  node: /' || true
python3 - "$log" <<'PY'
import sys
log = sys.argv[1]
times = dict(l.split() for l in open(f"{log}/times"))
a, b = float(times["start"]), float(times["end"])
win = {"before": {}, "during": {}, "after": {}}
for l in open(f"{log}/echo.log"):
    p = l.split()
    if len(p) < 6 or p[1] != "tx" or p[2] != "1":
        continue
    t, sweep, ok = float(p[0]), int(p[4]), p[5] == "OK"
    w = "before" if t < a else "during" if t <= b else "after"
    win[w][sweep] = win[w].get(sweep, False) or ok
for w, d in win.items():
    if not d:
        print(f"  transmitter 1 {w} the storm: no pose"); continue
    span = max(d) - min(d) + 1
    n_ok = sum(d.values())
    print(f"  transmitter 1 {w} the storm: {n_ok} OK of {span} revolutions ({100.0 * n_ok / span:.2f} %)")
PY
echo "logs in $log"
