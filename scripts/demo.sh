#!/usr/bin/env bash
# Quick start, demo: set up, build, then
#  1. offline: simulate a moving transmitter (300 revolutions, 0.2 m/s, sigma 2")
#     and solve it with the configured chain, printing errors against truth;
#  2. live: lps_node + lps_sim_pub + lps_echo over DDS for about ten seconds,
#     printing poses/s, errors against truth, latency and deadline misses.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
BUILD=${LPS_BUILD_DIR:-build}
out=$(mktemp -d -t lps_offline.XXXXXX)
echo
echo "== offline: lps_sim -> lps_solve (reference configuration, moving transmitter) =="
"$BUILD/bin/lps_sim" --timing "$out/timing.csv" --truth "$out/truth.csv" -n 300 --seed 7
"$BUILD/bin/lps_solve" --input "$out/timing.csv" --output "$out/poses.csv" --truth "$out/truth.csv" --quiet
echo "   (files in $out)"
if [[ -x "$BUILD/bin/lps_node" && -f scripts/live_demo.sh ]]; then
  echo
  echo "== live: lps_node + lps_sim_pub + lps_echo over DDS =="
  bash scripts/live_demo.sh "$BUILD"
fi
