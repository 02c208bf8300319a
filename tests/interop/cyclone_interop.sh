#!/usr/bin/env bash
# Cyclone DDS interop tests of lps_node (issue 16; tests/interop_tests.cmake).
#   cyclone_interop.sh drive <build-dir> <domain>
#     lps_node with node.ros2 on; lps_cyclone_client drives it with a
#     default-QoS Cyclone writer and reads lps/pose and the ROS 2 topics;
#     lps_solve solves the same timings; check_interop.py compares.
#   cyclone_interop.sh xcdr2 <build-dir> <domain>
#     an XCDR2-only Cyclone writer: the node must refuse it, say so
#     (DATA_REPRESENTATION in its log and health) and let no timing through.
# Stops everything it started. Exit 0 = pass.
set -euo pipefail
mode=$1
build=$2
domain=$3
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
bin="$build/bin"
work="$(mktemp -d -t lps_interop.XXXXXX)"
# Cyclone's default interface choice (eth0 on a plain host, lo in a network
# namespace that has nothing else), plus a unicast discovery peer on
# 127.0.0.1, so it finds the node wherever Fast DDS announces itself. Pinning
# Cyclone to lo broke on a host with eth0: Fast DDS multicasts its
# discovery on eth0 and announces eth0's address, which a lo-only Cyclone
# neither hears nor sends to (CI, stop 14). LPS_TEST_CYCLONE_URI overrides.
export CYCLONEDDS_URI="${LPS_TEST_CYCLONE_URI:-<CycloneDDS><Domain id=\"any\"><Discovery><Peers><Peer address=\"127.0.0.1\"/></Peers><ParticipantIndex>auto</ParticipantIndex></Discovery></Domain></CycloneDDS>}"
node_pid=""
node_rc=0
cleanup() {
  if [[ -n "$node_pid" ]]; then
    kill -INT "$node_pid" 2>/dev/null || true
    wait "$node_pid" 2>/dev/null || node_rc=$?
    node_pid=""
  fi
}
trap cleanup EXIT

# The reference configuration, the node on our domain, ROS 2 output on.
cfg="$work/lps.yaml"
sed -e "s#^  qos_file: lps_qos.xml#  qos_file: $here/config/lps_qos.xml#" \
    -e "s#^  domain_id: 0#  domain_id: $domain#" "$here/config/lps.yaml" >"$cfg"
cat >>"$cfg" <<YAML
  ros2:
    namespace: /lps
    frame_id: map
    child_frame_id: lps_tx{id}
    publish_tf: true
YAML
"$bin/lps_sim" --config "$cfg" -n 150 --timing "$work/sim.csv" --truth "$work/truth.csv" >"$work/sim.log" 2>&1

"$bin/lps_node" --config "$cfg" >"$work/node.log" 2>&1 &
node_pid=$!
for _ in $(seq 100); do
  grep -q "subscribed to" "$work/node.log" && break
  kill -0 "$node_pid" 2>/dev/null || { echo "lps_node died:"; cat "$work/node.log"; exit 1; }
  sleep 0.1
done
grep -q "subscribed to" "$work/node.log" || { echo "lps_node did not start:"; cat "$work/node.log"; exit 1; }

status=0
case "$mode" in
  drive)
    "$bin/lps_cyclone_client" drive --domain "$domain" --timing "$work/sim.csv" --tx 1 --ns /lps --tf --out "$work" || status=$?
    cleanup
    if [[ $status -eq 0 ]]; then
      "$bin/lps_solve" --config "$cfg" --input "$work/published.csv" --output "$work/solve.csv" >"$work/solve.log" 2>&1
      python3 "$here/tests/interop/check_interop.py" "$work" || status=$?
    fi
    ;;
  xcdr2)
    "$bin/lps_cyclone_client" xcdr2 --domain "$domain" --timing "$work/sim.csv" --tx 1 --out "$work" || status=$?
    cleanup
    if [[ $status -eq 0 ]]; then
      cat "$work/health.txt"
      get() { awk -v k="$1" '$1 == k { print $2 }' "$work/health.txt"; }
      fail() { echo "FAIL: $*"; status=1; }
      [[ "$(get samples_in)" == 0 ]] || fail "timings of an XCDR2 writer reached the node (samples_in $(get samples_in))"
      [[ "$(get incompatible_qos_data_representation)" -ge 1 ]] || fail "health incompatible_qos_data_representation is not counted"
      grep -q "^last_incompatible_qos .*DATA_REPRESENTATION" "$work/health.txt" || fail "health last_incompatible_qos does not name DATA_REPRESENTATION"
      grep -q "lps/timing reader: incompatible QoS with a writer (DATA_REPRESENTATION)" "$work/node.log" ||
        fail "the node's log does not name DATA_REPRESENTATION"
      # Cyclone refuses the node's XCDR1 reader on its side; Fast DDS 2.9's
      # reader matches the writer all the same (it checks the representation
      # only as a writer), so the node also reports it as a silent writer.
      [[ "$(get writer_matched)" == 0 ]] || fail "the XCDR2 writer is matched by Cyclone"
      [[ "$(get silent_timing_writers)" -ge 1 ]] || fail "health silent_timing_writers does not show the silent writer"
      grep -q "has delivered no sample the node could use" "$work/node.log" || fail "the node's log does not report the silent writer"
      [[ $status -eq 0 ]] && echo "PASS: the XCDR2 writer was refused, reported as DATA_REPRESENTATION and as a silent writer, and no timing got through"
    fi
    ;;
  *) echo "unknown mode $mode"; exit 2 ;;
esac
# The node must stop cleanly (a sanitizer finding makes its exit status non-zero).
if [[ $node_rc -ne 0 ]]; then
  echo "FAIL: lps_node exited with status $node_rc"
  status=1
fi
if [[ $status -ne 0 ]]; then
  echo "--- node log ($work/node.log)"; tail -40 "$work/node.log"
else
  rm -rf "$work"
fi
exit $status
