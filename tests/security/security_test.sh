#!/usr/bin/env bash
# DDS Security tests of lps_node, lps_sim_pub and lps_echo over loopback
# (issue 16 part 4; tests/security_tests.cmake, docs/security.md). Each run
# makes a fresh demo PKI (scripts/make_demo_pki.sh) in a temporary directory,
# so no key is ever committed, and uses the reference configuration with the
# identities given by --security-dir.
#
#   security_test.sh e2e <build-dir> <domain>
#     node, lps_sim_pub and lps_echo, each with its own identity: 500
#     revolutions at 60 Hz; the node takes >= 99 % and >= 99 % of those
#     published come back to lps_echo as OK poses.
#   security_test.sh unauth_writer <build-dir> <domain>
#     timings from a participant without credentials and from one whose
#     identity another CA signed: the node's health samples_in stays 0; then
#     the authenticated simulator's are counted.
#   security_test.sh unauth_reader <build-dir> <domain>
#     a reader without credentials beside an authenticated one: it gets no
#     pose (and no health), the authenticated one gets them all.
#   security_test.sh forbidden_writer <build-dir> <domain>
#     an identity whose permissions do not allow publishing lps/timing: its
#     writer cannot be created (Access-Permissions refuses it locally), its
#     lps_sim_pub exits with an error naming the topic, samples_in stays 0;
#     the same identity, used as a reader, is authenticated and gets poses.
#   security_test.sh bad_credentials <build-dir> <domain>
#     wrong files are refused at start with errors naming the field and the
#     file: a missing file, an unsigned governance, a key that does not match
#     the certificate (refused by Fast DDS when the participant is created).
# Stops everything it started. Exit 0 = pass.
set -euo pipefail
mode=$1
build=$2
domain=$3
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
bin="$build/bin"
cfg="$here/config/lps.yaml"
work="$(mktemp -d -t lps_security.XXXXXX)"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -INT "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  pids=()
}
trap 'cleanup; [[ -n "${LPS_KEEP_WORK:-}" ]] || rm -rf "$work"' EXIT
fail() {
  echo "FAIL: $*"
  for f in "$work"/*.log "$work"/*.json; do
    [[ -f "$f" ]] || continue
    echo "---- $(basename "$f")"
    tail -40 "$f"
  done
  exit 1
}

bash "$here/scripts/make_demo_pki.sh" "$work/pki" >/dev/null
pki="$work/pki"
common=(--config "$cfg" --domain "$domain")

# Starts lps_node with the node identity and waits until it subscribes.
start_node() {
  "$bin/lps_node" "${common[@]}" --security-dir "$pki/node" "$@" >"$work/node.log" 2>&1 &
  node_pid=$!
  pids+=("$node_pid")
  for _ in $(seq 300); do
    grep -q "subscribed to" "$work/node.log" && return 0
    kill -0 "$node_pid" 2>/dev/null || fail "lps_node exited at start"
    sleep 0.1
  done
  fail "lps_node did not subscribe within 30 s"
}
stop() {  # pid: SIGINT, then wait until it has exited (at most 60 s)
  kill -INT "$1" 2>/dev/null || true
  # start_echo's processes are not this shell's children (started inside
  # $(...)), so `wait` returns at once for them: poll until the process is
  # gone or a zombie. Under ASan, lps_echo took long enough to exit that its
  # JSON summary was read before it was written.
  local st
  for _ in $(seq 600); do
    st=$(ps -o stat= -p "$1" 2>/dev/null) || break
    [[ $st == Z* ]] && break
    sleep 0.1
  done
  wait "$1" 2>/dev/null || true
}
# An lps_echo summary as JSON in $work/$1.json; the rest of the arguments go to lps_echo.
start_echo() {
  local name=$1
  shift
  "$bin/lps_echo" "${common[@]}" --json --duration 120 "$@" >"$work/$name.json" 2>"$work/$name.log" &
  echo $!
}
# Waits until the node's pose writer has matched n readers (its log line).
wait_pose_readers() {
  for _ in $(seq 300); do
    grep -q "pose writer: $1 reader(s) matched" "$work/node.log" && return 0
    sleep 0.1
  done
  fail "the node's pose writer did not match $1 reader(s) within 30 s"
}
json() {  # file python-expression-on-j (the summary: from the line "{" on; Fast DDS logs its errors to stdout)
  python3 -c "
import json, sys
t = open(sys.argv[1]).read()
i = t.find('\n{') + 1 if not t.startswith('{') else 0
j = json.JSONDecoder().raw_decode(t[i:])[0]
print($2)" "$1"
}
node_served() {  # the "served N samples" count lps_node logs at exit
  sed -n 's/.*served \([0-9]*\) samples.*/\1/p' "$work/node.log" | tail -1
}

case "$mode" in
  e2e)
    n=500
    start_node
    echo_pid=$(start_echo reader --security-dir "$pki/reader")
    pids+=("$echo_pid")
    wait_pose_readers 1
    "$bin/lps_sim_pub" "${common[@]}" --security-dir "$pki/sim" -n $n --speedup 2 --wait-match 20 \
      >"$work/sim.log" 2>&1 || fail "the authenticated lps_sim_pub failed"
    grep -q "1 reader(s)" "$work/sim.log" || fail "lps_sim_pub did not match the node"
    sleep 1.5  # the last poses and a health sample
    stop "$echo_pid"
    stop "$node_pid"
    ok=$(json "$work/reader.json" "j['by_status'].get('OK', 0)")
    poses=$(json "$work/reader.json" "j['poses']")
    truth=$(json "$work/reader.json" "j['matched_truth']")
    served=$(node_served)
    echo "published $n, node served $served, reader got $poses poses, $ok OK, $truth matched to truth"
    # The tracker's first two revolutions are not OK by design (docs/tracking.md).
    ((served * 100 >= n * 99)) || fail "the node took $served of $n timings (< 99 %)"
    ((ok * 100 >= n * 99)) || fail "$ok OK poses of $n revolutions (< 99 %)"
    # lps_sim_pub waits at most 1 s for the truth reader: under load the
    # reader's handshake with it can take longer and miss the first truths.
    ((truth * 100 >= n * 90)) || fail "$truth poses matched to the (encrypted) truth topic (< 90 %)"
    grep -q "DDS Security on for participant lps_node" "$work/node.log" || fail "the node did not log security on"
    ;;
  unauth_writer)
    start_node
    echo_pid=$(start_echo reader --security-dir "$pki/reader")
    pids+=("$echo_pid")
    wait_pose_readers 1
    # At the same time: 1. no credentials at all; 2. a complete identity of
    # another PKI (its own CAs), whose authentication fails.
    bash "$here/scripts/make_demo_pki.sh" "$work/rogue" >/dev/null
    "$bin/lps_sim_pub" "${common[@]}" --no-security -n 60 --wait-match 3 >"$work/sim_plain.log" 2>&1 &
    plain_pid=$!
    "$bin/lps_sim_pub" "${common[@]}" --security-dir "$work/rogue/sim" -n 60 --wait-match 3 \
      >"$work/sim_rogue.log" 2>&1 &
    rogue_pid=$!
    wait "$plain_pid" || fail "the plain lps_sim_pub failed"
    wait "$rogue_pid" || fail "the rogue lps_sim_pub failed"
    for who in plain rogue; do
      grep -q "0 reader(s)" "$work/sim_$who.log" || fail "the $who lps_sim_pub matched a reader"
      grep -q "published 60 revolutions" "$work/sim_$who.log" || fail "the $who lps_sim_pub did not publish"
    done
    # The node's samples_in now, from a health sample published after both
    # (every node.health_period_s = 1 s): it must still be 0.
    sleep 1.2
    "$bin/lps_echo" "${common[@]}" --security-dir "$pki/reader" --json --duration 4 >"$work/between.json" \
      2>"$work/between.log" || fail "lps_echo (between) failed"
    between=$(json "$work/between.json" "j.get('samples_in', -1)")
    echo "node health samples_in after 120 timings from outsiders: $between"
    [[ "$between" == 0 ]] || fail "samples_in is $between after the outsiders' timings (expected 0)"
    # 3. The authenticated simulator: the path works.
    "$bin/lps_sim_pub" "${common[@]}" --security-dir "$pki/sim" -n 30 --wait-match 20 >"$work/sim.log" 2>&1 ||
      fail "the authenticated lps_sim_pub failed"
    grep -q "1 reader(s)" "$work/sim.log" || fail "the authenticated lps_sim_pub did not match the node"
    sleep 1.5
    stop "$echo_pid"
    stop "$node_pid"
    served=$(node_served)
    samples=$(json "$work/reader.json" "j.get('samples_in', -1)")
    echo "node served $served samples (health samples_in $samples): 60 unauthenticated, 60 from another CA, then 30 authenticated"
    # The authenticated path works (a best-effort reader may miss the first one or two).
    ((served >= 27 && served <= 30)) || fail "the node took $served timings, expected the 30 authenticated ones"
    [[ "$samples" == "$served" ]] || fail "health samples_in $samples, the node's log $served"
    ;;
  unauth_reader)
    n=90
    start_node
    echo_pid=$(start_echo reader --security-dir "$pki/reader")
    plain_pid=$(start_echo plain --no-security)
    pids+=("$echo_pid" "$plain_pid")
    wait_pose_readers 1
    "$bin/lps_sim_pub" "${common[@]}" --security-dir "$pki/sim" -n $n --wait-match 20 >"$work/sim.log" 2>&1 ||
      fail "the authenticated lps_sim_pub failed"
    sleep 1.5
    stop "$echo_pid"
    stop "$plain_pid"
    stop "$node_pid"
    got=$(json "$work/reader.json" "j['poses']")
    plain=$(json "$work/plain.json" "j['poses']")
    plain_health=$(json "$work/plain.json" "j['have_health']")
    echo "authenticated reader: $got poses; reader without credentials: $plain poses, health received: $plain_health"
    # The path works (a best-effort reader may miss the first one or two);
    # the 99 % bound is security_e2e's.
    ((got >= n - 3)) || fail "the authenticated reader got $got of $n poses"
    [[ "$plain" == 0 ]] || fail "the reader without credentials received $plain poses"
    [[ "$plain_health" == False ]] || fail "the reader without credentials received health"
    if grep -q "pose writer: 2 reader(s) matched" "$work/node.log"; then fail "the node matched the plain reader"; fi
    ;;
  forbidden_writer)
    start_node
    # The no_timing identity as a reader: authenticated and allowed to read poses.
    echo_pid=$(start_echo no_timing --security-dir "$pki/no_timing")
    pids+=("$echo_pid")
    wait_pose_readers 1
    rc=0
    "$bin/lps_sim_pub" "${common[@]}" --security-dir "$pki/no_timing" -n 60 --wait-match 3 \
      >"$work/sim_forbidden.log" 2>&1 || rc=$?
    echo "lps_sim_pub with the no_timing identity: exit $rc: $(grep 'lps_sim_pub: cannot' "$work/sim_forbidden.log" | head -1)"
    [[ $rc == 1 ]] || fail "lps_sim_pub with no permission for lps/timing exited $rc (expected 1)"
    grep -q "cannot create a writer on lps/timing" "$work/sim_forbidden.log" ||
      fail "lps_sim_pub's error does not name lps/timing"
    if grep -q "published" "$work/sim_forbidden.log"; then fail "it published"; fi
    "$bin/lps_sim_pub" "${common[@]}" --security-dir "$pki/sim" -n 30 --wait-match 20 >"$work/sim.log" 2>&1 ||
      fail "the authenticated lps_sim_pub failed"
    sleep 1.5
    stop "$echo_pid"
    stop "$node_pid"
    served=$(node_served)
    got=$(json "$work/no_timing.json" "j['poses']")
    echo "node served $served samples; the no_timing identity read $got poses"
    ((served >= 27 && served <= 30)) || fail "the node took $served timings, expected the 30 authenticated ones"
    ((got >= 27)) || fail "the no_timing identity, as a reader, got $got poses (its credentials should be valid)"
    ;;
  bad_credentials)
    expect() {  # exit-code regex args...: lps_node must exit with that code, its log matching the regex
      local want=$1 re=$2 rc=0
      shift 2
      timeout 60 "$bin/lps_node" "${common[@]}" "$@" >"$work/bad.log" 2>&1 || rc=$?
      echo "  exit $rc: $(grep -E 'critical|DDS:' "$work/bad.log" | head -1 | cut -c1-400)"
      [[ $rc == "$want" ]] || fail "expected exit $want, got $rc for $*"
      grep -Eq "$re" "$work/bad.log" || fail "the error does not match '$re' for $*"
    }
    expect 2 "node.security.identity_certificate: .*nope.pem: no such file" \
      --security-dir "$pki/node" --security-certificate "$work/nope.pem"
    expect 2 "node.security.governance: .*governance.xml: an unsigned XML document" \
      --security-dir "$pki/node" --security-governance "$pki/governance.xml"
    expect 2 "node.security.private_key: .*cert.pem: holds a certificate" \
      --security-dir "$pki/node" --security-private-key "$pki/node/cert.pem"
    expect 1 "with DDS Security .*identity .*node/cert.pem" \
      --security-dir "$pki/node" --security-private-key "$pki/sim/key.pem"
    expect 1 "with DDS Security .*permissions .*sim/permissions.p7s" \
      --security-dir "$pki/node" --security-permissions "$pki/sim/permissions.p7s"
    ;;
  *)
    echo "unknown mode $mode" >&2
    exit 2
    ;;
esac
echo PASS
