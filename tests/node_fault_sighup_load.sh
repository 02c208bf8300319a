#!/usr/bin/env bash
# Fault test (issue 14 part 3): SIGHUP with a changed chain under a 1 kHz
# stream. 34 transmitters at 30 Hz (1020 samples/s; config/two_transmitters.yaml's
# first transmitter replicated), lps_node reloaded 10 times, every 0.5 s,
# alternating every transmitter's chain between [closed_form_3pt, ml_refine]
# and [closed_form_3pt, penalty_lm, ml_refine]. Reports whether the node survived, its reload
# counts, and per-transmitter totals from its own health (samples in = poses
# out, nothing dropped: no lost revolution), and the OK share lps_echo saw
# (the tracker restarts its track on a reload: the two revolutions after each
# reload converge and are not OK).
#
# Usage: tests/node_fault_sighup_load.sh [build-dir]
# Environment: LPS_FAULT_DOMAIN (default 154). Run it in a network namespace.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-build}"
[[ "$build" = /* ]] || build="$here/$build"
bin="$build/bin"
dom="${LPS_FAULT_DOMAIN:-154}"
log="$(mktemp -d /tmp/lps_fault_sighup.XXXXXX)"
gen() {  # gen CHAIN OUT
  python3 - "$here/config/two_transmitters.yaml" "$2" "$1" <<'PY'
import copy, os, sys, yaml
src, dst, chain = sys.argv[1], sys.argv[2], sys.argv[3].split(",")
c = yaml.safe_load(open(src))
t0 = c["transmitters"][0]
c["transmitters"] = [dict(copy.deepcopy(t0), id=i, chain=chain) for i in range(1, 35)]
n = c.setdefault("node", {})
q = n.get("qos_file", "lps_qos.xml")
n["qos_file"] = q if os.path.isabs(q) else os.path.join(os.path.dirname(os.path.abspath(src)), q)
n["log_level"] = "warn"
yaml.safe_dump(c, open(dst, "w"), sort_keys=False)
PY
}
gen closed_form_3pt,ml_refine "$log/a.yaml"
gen closed_form_3pt,penalty_lm,ml_refine "$log/b.yaml"
cp "$log/a.yaml" "$log/node.yaml"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
"$bin/lps_node" --config "$log/node.yaml" --domain "$dom" >"$log/node.log" 2>&1 &
node=$!
pids+=($node)
"$bin/lps_echo" --config "$log/a.yaml" --domain "$dom" --duration 12 --json >"$log/echo.json" 2>"$log/echo.err" &
echo_pid=$!
pids+=($echo_pid)
sleep 1
"$bin/lps_sim_pub" --config "$log/a.yaml" --domain "$dom" --duration 9 >"$log/sim.log" 2>&1 &
sim=$!
pids+=($sim)
sleep 2
for i in $(seq 1 10); do
  if ((i % 2)); then cp "$log/b.yaml" "$log/node.yaml"; else cp "$log/a.yaml" "$log/node.yaml"; fi
  kill -HUP "$node"
  sleep 0.5
done
wait "$sim" || true
wait "$echo_pid" || true
alive=yes
kill -0 "$node" 2>/dev/null || alive=NO
kill -INT "$node"; wait "$node" 2>/dev/null; rc=$?
echo "lps_node alive after 10 reloads: $alive; exit status on SIGINT: $rc"
grep -h "published" "$log/sim.log" | sed 's/^/  /' || true
python3 - "$log/echo.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
h = j.get("health_transmitters", {})
si = sum(x["samples_in"] for x in h.values()); po = sum(x["poses_out"] for x in h.values())
ds = sum(x["dropped_stale"] for x in h.values()); dr = sum(x.get("dropped_over_rate", 0) for x in h.values())
sm = sum(x["sweeps_missed"] for x in h.values())
print(f"  node health, {len(h)} transmitters: samples in {si}, poses out {po}, dropped stale {ds}, dropped over rate {dr}, sweeps missed {sm}")
print(f"  node health: reloads ok {j.get('reloads_ok')}, failed {j.get('reloads_failed')}")
print(f"  lps_echo: {j['poses']} poses, by status {j['by_status']}, position error worst {j['pos_err_max_mm']:.3f} mm")
PY
grep -E "critical|error" "$log/node.log" | head -3 || true
echo "logs in $log"
