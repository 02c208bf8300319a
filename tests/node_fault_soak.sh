#!/usr/bin/env bash
# Soak (issue 14 part 3): lps_node serving 100 transmitters at 30 Hz for
# 10 minutes (config/lps.yaml's first transmitter replicated as ids 1..100,
# the shipped node section: inline dispatch, tracker), lps_sim_pub and
# lps_echo alongside, all under nice. lps_node's RSS is sampled every 10 s
# into rss.csv; the report gives its first, last, minimum and maximum, the
# growth over the second half (after warm-up), and lps_echo's summary (poses,
# OK share, errors, node health).
#
# Usage: tests/node_fault_soak.sh [build-dir] [seconds]   (default 600)
# Environment: LPS_FAULT_DOMAIN (default 155). Run it in a network namespace.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-build}"
[[ "$build" = /* ]] || build="$here/$build"
secs="${2:-600}"
bin="$build/bin"
dom="${LPS_FAULT_DOMAIN:-155}"
log="$(mktemp -d /tmp/lps_fault_soak.XXXXXX)"
python3 - "$here/config/lps.yaml" "$log/soak.yaml" <<'PY'
import copy, os, sys, yaml
src, dst = sys.argv[1], sys.argv[2]
c = yaml.safe_load(open(src))
t0 = c["transmitters"][0]
c["transmitters"] = [dict(copy.deepcopy(t0), id=i) for i in range(1, 101)]
n = c.setdefault("node", {})
q = n.get("qos_file", "lps_qos.xml")
n["qos_file"] = q if os.path.isabs(q) else os.path.join(os.path.dirname(os.path.abspath(src)), q)
n["log_level"] = "warn"
if c.get("plugin_dir") and not os.path.isabs(c["plugin_dir"]):
    c["plugin_dir"] = os.path.join(os.path.dirname(os.path.abspath(src)), c["plugin_dir"])
yaml.safe_dump(c, open(dst, "w"), sort_keys=False)
PY
cfg="$log/soak.yaml"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
nice -n 10 "$bin/lps_node" --config "$cfg" --domain "$dom" >"$log/node.log" 2>&1 &
node=$!
pids+=($node)
nice -n 10 "$bin/lps_echo" --config "$cfg" --domain "$dom" --duration $((secs + 4)) --json >"$log/echo.json" 2>"$log/echo.err" &
echo_pid=$!
pids+=($echo_pid)
sleep 1
nice -n 10 "$bin/lps_sim_pub" --config "$cfg" --domain "$dom" --duration "$secs" >"$log/sim.log" 2>&1 &
sim=$!
pids+=($sim)
echo "t_s,rss_kb" >"$log/rss.csv"
t0=$SECONDS
while kill -0 "$sim" 2>/dev/null; do
  echo "$((SECONDS - t0)),$(awk '/VmRSS/ { print $2 }' "/proc/$node/status")" >>"$log/rss.csv"
  sleep 10
done
wait "$echo_pid" || true
kill -INT "$node"; wait "$node" 2>/dev/null || true
python3 - "$log" "$secs" <<'PY'
import json, sys
log, secs = sys.argv[1], int(sys.argv[2])
rows = [tuple(map(int, l.split(","))) for l in open(f"{log}/rss.csv").read().split()[1:]]
rss = [r for _, r in rows]
half = [r for t, r in rows if t >= secs // 2]
print(f"lps_node RSS over {rows[-1][0]} s ({len(rows)} samples): first {rss[0]} kB, last {rss[-1]} kB, min {min(rss)} kB, max {max(rss)} kB; "
      f"second half {half[0]} -> {half[-1]} kB ({half[-1] - half[0]:+d} kB)")
j = json.load(open(f"{log}/echo.json"))
ok = j["by_status"].get("OK", 0)
print(f"lps_echo: {j['poses']} poses ({j['poses_per_s']:.0f}/s), OK {ok} ({100.0 * ok / max(1, j['poses']):.2f} %), "
      f"position error median {j['pos_err_median_mm']:.3f} mm worst {j['pos_err_max_mm']:.3f} mm, latency median {j['latency_median_ms']:.3f} ms p99 {j['latency_p99_ms']:.3f} ms")
print(f"node health: dropped stale {j.get('dropped_stale')}, sweeps missed {j.get('sweeps_missed')}, lost in DDS {j.get('samples_lost_in_dds')}, "
      f"deadline misses {j.get('deadline_missed_requested')} requested / {j.get('deadline_missed_offered')} offered")
PY
grep -h "published" "$log/sim.log" || true
echo "logs in $log (rss.csv)"
