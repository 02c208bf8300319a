#!/usr/bin/env bash
# Fault test (issue 14 part 3): lps_sim_pub (the hub) killed with SIGKILL and
# restarted with its sweep counter back at 0 (its trajectory starts over too:
# the transmitter "jumps" back to the start of its path), twice: once 0.3 s
# after the kill (the old writer is not yet known to be gone: its samples'
# source times out after 0.5 s) and once 1.5 s after. lps_node and lps_echo
# run throughout. Reports, per restart, the time to the first OK pose of each
# transmitter after the restart, and over the whole run the OK poses off by
# more than 1 cm or 0.01 rad (2063 arcsec) from the simulated truth (must be
# 0), from lps_echo's live lines; and the node's sweep counters.
#
# Usage: tests/node_fault_sim_restart.sh [build-dir]
# Environment: LPS_FAULT_DOMAIN (default 158), LPS_FAULT_CONFIG (default
#              config/two_transmitters.yaml). Run it in a network namespace.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-build}"
[[ "$build" = /* ]] || build="$here/$build"
bin="$build/bin"
dom="${LPS_FAULT_DOMAIN:-158}"
cfg="${LPS_FAULT_CONFIG:-$here/config/two_transmitters.yaml}"
log="$(mktemp -d /tmp/lps_fault_sim_restart.XXXXXX)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT

"$bin/lps_node" --config "$cfg" --domain "$dom" --log-level info >"$log/node.log" 2>&1 &
node=$!
pids+=($node)
( "$bin/lps_echo" --config "$cfg" --domain "$dom" --duration 24 --live --json 2>"$log/echo.err" |
    while IFS= read -r line; do printf '%s %s\n' "$EPOCHREALTIME" "$line"; done >"$log/echo.log" ) &
pids+=($!)
sleep 1
sim() { "$bin/lps_sim_pub" --config "$cfg" --domain "$dom" --duration 30 -q >>"$log/sim.log" 2>&1 & sp=$!; pids+=($sp); }
sim
sleep 6
for delay in 0.3 1.5; do
  kill -9 "$sp"; wait "$sp" 2>/dev/null || true
  sleep "$delay"
  echo "$delay $EPOCHREALTIME" >>"$log/restarts"
  sim
  sleep 6
done
kill -9 "$sp"; wait "$sp" 2>/dev/null || true
sleep 3
kill -INT "$node"; wait "$node" 2>/dev/null || true
python3 - "$log" <<'PY'
import re, sys, json
log = sys.argv[1]
restarts = [tuple(map(float, l.split())) for l in open(f"{log}/restarts")]
lines = []
for l in open(f"{log}/echo.log"):
    p = l.split(maxsplit=1)
    if len(p) == 2 and p[1].startswith("tx "):
        lines.append((float(p[0]), p[1]))
ok = wrong = no_truth = 0
worst_mm = worst_as = 0.0
for t, r in lines:
    if " OK " not in r:
        continue
    ok += 1
    m = re.search(r"err ([0-9.]+) mm ([0-9.]+)\"", r)
    if not m:
        no_truth += 1
        continue
    mm, arcsec = float(m.group(1)), float(m.group(2))
    worst_mm, worst_as = max(worst_mm, mm), max(worst_as, arcsec)
    if mm > 10 or arcsec > 2063:
        wrong += 1
        print("WRONG OK POSE:", r.strip())
for delay, t0 in restarts:
    out = []
    for tx in (1, 2):
        # The new source's poses: received after its start, sweep numbers from 0 again.
        new = [(t, r.split()) for t, r in lines if t > t0 and r.split()[1] == str(tx) and int(r.split()[3]) < 300]
        if not new:
            out.append(f"tx {tx}: no pose"); continue
        t_first, f = new[0]
        fo = next(((t, x) for t, x in new if x[4] == "OK"), None)
        if fo is None:
            out.append(f"tx {tx}: no OK pose"); continue
        out.append(f"tx {tx}: first pose (sweep {f[3]}) {t_first - t0:.3f} s after the new lps_sim_pub's start, "
                   f"first OK pose sweep {fo[1][3]} ({int(fo[1][3]) - int(f[3]) + 1} revolutions later), {fo[0] - t0:.3f} s")
    print(f"restart after {delay} s down: " + "; ".join(out))
print(f"OK poses {ok}: {wrong} off by > 1 cm or > 0.01 rad (worst {worst_mm:.3f} mm, {worst_as:.1f} arcsec), {no_truth} not matched to a truth")
PY
grep -E "source changed|second source|backwards|jump|served" "$log/node.log" | sed 's/^/node: /' | head -12
echo "logs in $log"
