#!/usr/bin/env bash
# Data-sharing vs shared-memory transport round trip (lps_bench_pingpong).
#
#   bench/e2e/pingpong/run_pingpong.sh BUILD_DIR OUT_DIR
#
# Every profile of profiles.xml x {keyed, unkeyed}: two interleaved rounds of
# ${SECONDS_30:-20} s at 30 Hz, then each once at 1000 Hz for ${SECONDS_1K:-5} s.
# Combinations Fast DDS refuses to create are recorded with the reason.
# Writes OUT_DIR/pingpong.jsonl (one JSON line per run), OUT_DIR/pingpong.md
# (table), OUT_DIR/logs/ (stderr of both processes) and OUT_DIR/shm_*.txt
# (/dev/shm data-sharing files seen while a run was going).
set -euo pipefail

if [[ $# -ne 2 ]]; then
  echo "usage: $0 BUILD_DIR OUT_DIR" >&2
  exit 64
fi
BUILD=$1
OUT=$2
HERE=$(cd "$(dirname "$0")" && pwd)
BIN=$BUILD/bin/lps_bench_pingpong
QOS=$HERE/profiles.xml
DOMAIN=${DOMAIN:-37}
S30=${SECONDS_30:-20}
S1K=${SECONDS_1K:-5}
PROFILES=(ds_auto_rel ds_off_rel ds_auto_be ds_off_be ds_on_rel)
TYPES=(keyed unkeyed)

[[ -x $BIN ]] || { echo "$0: $BIN not found (build target lps_bench_pingpong)" >&2; exit 1; }
mkdir -p "$OUT/logs"
JSONL=$OUT/pingpong.jsonl
: >"$JSONL"

PONG=""
cleanup() { if [[ -n $PONG ]]; then kill "$PONG" 2>/dev/null || true; wait "$PONG" 2>/dev/null || true; fi; }
trap cleanup EXIT

strip() { sed 's/\x1b\[[0-9;]*m//g' "$@"; }

# run TYPE PROFILE RATE SECONDS TAG
run() {
  local type=$1 prof=$2 rate=$3 secs=$4 tag=$5
  local base=$OUT/logs/${tag}_${type}_${prof}
  local load
  load=$(cut -d' ' -f1 /proc/loadavg)
  "$BIN" --role pong --type "$type" --profile "$prof" --qos "$QOS" --domain "$DOMAIN" \
    --pong-timeout $((secs + 60)) 2>"$base.pong.err" &
  PONG=$!
  for _ in $(seq 100); do
    grep -q "ready" "$base.pong.err" 2>/dev/null && break
    kill -0 "$PONG" 2>/dev/null || break
    sleep 0.1
  done
  if ! kill -0 "$PONG" 2>/dev/null; then
    # pong could not create its entities: record ping's own verdict anyway
    wait "$PONG" || true
    PONG=""
  fi
  ( sleep $((secs / 2 + 2)); ls /dev/shm | grep fast_datasharing >"$OUT/shm_${tag}_${type}_${prof}.txt" || true ) &
  local snap=$!
  local line rc=0
  line=$("$BIN" --role ping --type "$type" --profile "$prof" --qos "$QOS" --domain "$DOMAIN" \
    --rate "$rate" --seconds "$secs" --match-timeout 15 2>"$base.ping.err") || rc=$?
  kill "$snap" 2>/dev/null || true
  wait "$snap" 2>/dev/null || true
  cleanup
  PONG=""
  [[ -n $line ]] || line='{"ok":false,"error":"ping printed nothing"}'
  local fdds_err ds_log
  fdds_err=$(strip "$base.ping.err" | grep -o '\[[A-Z_]* Error\] [^-]*' | head -1 | sed 's/ *$//') || true
  ds_log=$(strip "$base.ping.err" "$base.pong.err" | grep -c 'add_datasharing_writer') || true
  python3 - "$line" "$tag" "$rc" "$fdds_err" "$ds_log" "$type" "$prof" "$rate" "$load" >>"$JSONL" <<'EOF'
import json, sys
line, tag, rc, err, ds_log, typ, prof, rate, load = sys.argv[1:]
j = json.loads(line)
j["loadavg1_at_start"] = float(load)
j.setdefault("type", typ); j.setdefault("profile", prof); j.setdefault("rate_hz", float(rate))
j["run"] = tag
j["exit_code"] = int(rc)
j["fastdds_error"] = err
j["add_datasharing_writer_logged"] = int(ds_log or 0)
print(json.dumps(j, sort_keys=True))
EOF
  echo "$tag $type $prof ${rate}Hz: rc $rc $(tail -1 "$JSONL" | cut -c1-160)" >&2
}

uptime >"$OUT/uptime_before.txt"
for round in 1 2; do
  for prof in "${PROFILES[@]}"; do
    for type in "${TYPES[@]}"; do run "$type" "$prof" 30 "$S30" "r${round}_30hz"; done
  done
done
for prof in "${PROFILES[@]}"; do
  for type in "${TYPES[@]}"; do run "$type" "$prof" 1000 "$S1K" "r1_1000hz"; done
done
uptime >"$OUT/uptime_after.txt"

python3 - "$JSONL" "$OUT/pingpong.md" "$OUT/uptime_before.txt" "$OUT/uptime_after.txt" <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
up0, up1 = open(sys.argv[3]).read().strip(), open(sys.argv[4]).read().strip()
out = ["# lps_bench_pingpong: round trip of a 604-byte sample, two processes, one host", "",
       f"uptime before: `{up0}`  ", f"uptime after: `{up1}`", "",
       "Round trip = ping write -> pong take + write -> ping take, CLOCK_MONOTONIC, microseconds.",
       "ds segs = fast_datasharing_* segments mapped by the ping process (4 = data-sharing in both",
       "directions: own pool + own reader notification + pong's pool + pong's reader notification; 0 = none).",
       "ds log = Fast DDS 'add_datasharing_writer' messages in the two processes' logs.",
       "load = 1-min load average when the run started (2 cores).", "",
       "| type | profile | rate Hz | run | sent | lost | p50 | p90 | p99 | max | ds segs | ds log | load |",
       "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
for r in rows:
    if not r.get("ok"):
        why = r.get("fastdds_error") or ""
        out.append(f"| {r['type']} | {r['profile']} | {r['rate_hz']:g} | {r['run']} | FAILED: {r.get('error','')}"
                   f"{'; Fast DDS: ' + why if why else ''} | | | | | | | | {r['loadavg1_at_start']} |")
        continue
    out.append(f"| {r['type']} | {r['profile']} | {r['rate_hz']:g} | {r['run']} | {r['sent']} | {r['lost']} | "
               f"{r['p50_us']:.0f} | {r['p90_us']:.0f} | {r['p99_us']:.0f} | {r['max_us']:.0f} | "
               f"{r['datasharing_segments_mapped']} | {r['add_datasharing_writer_logged']} | {r['loadavg1_at_start']} |")
out += ["", "Raw JSON lines: pingpong.jsonl; logs: logs/."]
open(sys.argv[2], "w").write("\n".join(out) + "\n")
EOF
echo "wrote $OUT/pingpong.md" >&2
