#!/usr/bin/env bash
# Paired end-to-end runs (bench/README.md): the echo baseline and lps_node are
# driven at the same time, each by its own lps_bench_e2e on its own DDS domain,
# so both see the same host load and scheduling events (run_e2e.sh runs them
# one after the other, minutes apart, and the p99 difference then swings by
# milliseconds on a shared VM). Usage:
#   bench/e2e/run_paired.sh [BUILD_DIR] [OUT_DIR] [SECONDS] [ROUNDS] [TRANSMITTERS]
# Defaults: 30 s, 3 rounds, 1 transmitter, 30 Hz, profiles/baseline.xml.
# LPS_PAIRED_DEFAULT_ECHO=1 adds a third driver at the same time: the echo with
# Fast DDS's default QoS (no XML), the issue's "faster than the default-QoS
# echo" reference. LPS_PAIRED_NODE_ARGS adds lps_bench_e2e options to the node
# driver (e.g. "--prewarm 0").
# Writes OUT_DIR/paired_<round>_{echo,node[,defecho]}.json and OUT_DIR/PAIRED.md.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-$here/../../build}"
out="${2:-$build/e2e-paired}"
secs="${3:-30}"
rounds="${4:-3}"
ntx="${5:-1}"
bin="$build/bin"
qos="${LPS_PAIRED_QOS:-$here/profiles/baseline.xml}"
dom="${LPS_BENCH_DOMAIN:-81}"
[[ -x "$bin/lps_bench_e2e" ]] || { echo "$0: $bin/lps_bench_e2e not found (build with LPS_BUILD_BENCH=ON)" >&2; exit 1; }
mkdir -p "$out/logs_echo" "$out/logs_node"

for r in $(seq 1 "$rounds"); do
  echo "round $r/$rounds: echo and node, ${ntx} transmitter(s) x 30 Hz, ${secs} s, at the same time" >&2
  "$bin/lps_bench_e2e" --domain "$dom" --logdir "$out/logs_echo" --qos "$qos" --label "paired_${r}_echo" \
    --case "echo:${ntx}:30:${secs}" --out "$out/paired_${r}_echo.json" >/dev/null &
  pe=$!
  "$bin/lps_bench_e2e" --domain $((dom + 1)) --logdir "$out/logs_node" --qos "$qos" --label "paired_${r}_node" \
    --case "node:${ntx}:30:${secs}" --out "$out/paired_${r}_node.json" ${LPS_PAIRED_NODE_ARGS:-} >/dev/null &
  pn=$!
  pd=
  if [[ "${LPS_PAIRED_DEFAULT_ECHO:-0}" == 1 ]]; then
    mkdir -p "$out/logs_defecho"
    "$bin/lps_bench_e2e" --domain $((dom + 2)) --logdir "$out/logs_defecho" --qos none --label "paired_${r}_defecho" \
      --case "echo:${ntx}:30:${secs}" --out "$out/paired_${r}_defecho.json" >/dev/null &
    pd=$!
  fi
  rc=0
  wait "$pe" || rc=$?
  wait "$pn" || rc=$?
  [[ -z "$pd" ]] || wait "$pd" || rc=$?
  [[ $rc -eq 0 ]] || { echo "$0: round $r failed (see $out/logs_*)" >&2; exit "$rc"; }
done

python3 - "$out" "$rounds" "$secs" "$ntx" "$qos" > "$out/PAIRED.md" <<'PY'
import json, os, sys
out, rounds, secs, ntx, qos = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
print(f"# Paired end-to-end runs: echo and node at the same time ({ntx} tx x 30 Hz, {secs} s per round, {os.path.basename(qos)})")
print()
print("| round | echo p50 | node p50 | Δp50 | echo p99 | node p99 | Δp99 | solve p50 | solve p99 | Δp50 ≤ solve p50 + 50 | Δp99 ≤ solve p99 + 50 | lost (echo/node) | echo in p50 | node: hop in p50 | node: inside p50 |")
print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- | --- | ---: | ---: | ---: |")
for r in range(1, rounds + 1):
    e = json.load(open(f"{out}/paired_{r}_echo.json"))["cases"][0]
    n = json.load(open(f"{out}/paired_{r}_node.json"))["cases"][0]
    if not (e["ok"] and n["ok"]):
        print(f"| {r} | failed: {e.get('error', '')} {n.get('error', '')} |")
        continue
    el, nl, sp, ns = e["latency_us"], n["latency_us"], n["split_us"], n.get("node_split_us", {})
    d50, d99 = nl["p50"] - el["p50"], nl["p99"] - el["p99"]
    yes = lambda ok: "yes" if ok else "no"
    print(f"| {r} | {el['p50']:.0f} | {nl['p50']:.0f} | {d50:.0f} | {el['p99']:.0f} | {nl['p99']:.0f} | {d99:.0f} | "
          f"{sp['solve_p50']:.0f} | {sp['solve_p99']:.0f} | {yes(d50 <= sp['solve_p50'] + 50)} | "
          f"{yes(d99 <= sp['solve_p99'] + 50)} | {e['lost']}/{n['lost']} | {e['split_us']['in_p50']:.0f} | "
          f"{ns.get('before_p50', -1):.0f} | {ns.get('inside_p50', -1):.0f} |")
defs = [json.load(open(f"{out}/paired_{r}_defecho.json"))["cases"][0] if os.path.exists(f"{out}/paired_{r}_defecho.json")
        else None for r in range(1, rounds + 1)]
if any(defs):
    print()
    print("Against the echo with Fast DDS's default QoS (no XML), driven at the same time:")
    print()
    print("| round | default echo p50 | node p50 | node faster at p50 | default echo p99 | node p99 | node faster at p99 | lost (default echo) |")
    print("| --- | ---: | ---: | --- | ---: | ---: | --- | ---: |")
    for r, d in enumerate(defs, 1):
        if d is None:
            continue
        n = json.load(open(f"{out}/paired_{r}_node.json"))["cases"][0]
        if not (d["ok"] and n["ok"]):
            print(f"| {r} | failed: {d.get('error', '')} {n.get('error', '')} |")
            continue
        dl, nl = d["latency_us"], n["latency_us"]
        yes = lambda ok: "yes" if ok else "no"
        print(f"| {r} | {dl['p50']:.0f} | {nl['p50']:.0f} | {yes(nl['p50'] < dl['p50'])} | {dl['p99']:.0f} | "
              f"{nl['p99']:.0f} | {yes(nl['p99'] < dl['p99'])} | {d['lost']} |")
print()
print("echo in = timing written -> echo publishes; node: hop in = the timing's source stamp -> the node takes it, "
      "inside = taken -> pose stamped (lps_node's own split, logged at exit, warm-up included); -1 = not logged.")
PY
cat "$out/PAIRED.md"
