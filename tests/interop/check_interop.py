#!/usr/bin/env python3
"""Checks one run of lps_cyclone_client drive (tests/interop/cyclone_interop.sh).

DIR holds what the Cyclone client received from lps_node (native.csv:
lps/pose; ros_pose.csv, ros_sensor.csv, ros_twist.csv, ros_tf.csv: the ROS 2
topics), the timings it published (published.csv), lps_solve's poses for
those timings (solve.csv) and the simulator's truth (truth.csv, sim.csv).

(a) every lps/pose sample agrees with lps_solve on the same timings;
(b) every OK pose came as a geometry_msgs/PoseWithCovarianceStamped on the
    ROS 2 topic, each field right: position, quaternion (x, y, z, w),
    covariance (row-major over x, y, z, rx, ry, rz), stamp (the strobe on the
    host clock), frame_id; the twist and /tf too.
Prints what it checked; exit 1 on the first class of failure found.
"""
import csv
import math
import sys

STATUS = ["OK", "INSUFFICIENT_RECEIVERS", "DEGENERATE_GEOMETRY", "NOT_CONVERGED", "INVALID_INPUT", "AMBIGUOUS",
          "HIGH_RESIDUAL", "INTERNAL_ERROR"]
PERIOD_NS = 1e9 / 30

d = sys.argv[1]
failures = []


def fail(msg):
    failures.append(msg)
    print("FAIL:", msg)


def rows(name):
    with open(f"{d}/{name}") as f:
        return [r for r in csv.reader(f) if r]


# ---- (a) lps/pose against lps_solve
published = sorted({int(r[1]) for r in rows("published.csv")[1:]})
solve = {}
with open(f"{d}/solve.csv") as f:
    for r in csv.DictReader(f):
        solve[int(r["sweep"])] = r
native = {}
for r in rows("native.csv"):
    native[int(r[1])] = {"status": STATUS[int(r[2])], "p": [float(x) for x in r[3:6]],
                         "q": [float(x) for x in r[6:10]], "cov": [float(x) for x in r[10:46]],
                         "t0": int(r[46]), "stamp": int(r[47]), "raw_p": r[3:6], "raw_q": r[6:10],
                         "raw_cov": r[10:46]}
missing = [s for s in published if s not in native]
print(f"(a) published {len(published)} revolutions, lps/pose samples received {len(native)}, missing {len(missing)}")
if len(published) < 100:
    fail("fewer than 100 revolutions published")
if len(missing) > len(published) // 100:
    fail(f"more than 1 % of the poses missing: {missing[:10]}")
# A revolution lost before the node changes the tracker's history: compare
# up to the first one lost (all of them, normally).
upto = missing[0] if missing else max(published) + 1
compared = ok = 0
for s in published:
    if s >= upto:
        break
    n, e = native[s], solve.get(s)
    if e is None:
        fail(f"sweep {s}: not in lps_solve's output")
        continue
    compared += 1
    if n["status"] != e["status"]:
        fail(f"sweep {s}: node status {n['status']}, lps_solve {e['status']}")
        continue
    if n["status"] not in ("OK", "HIGH_RESIDUAL"):
        continue
    ok += n["status"] == "OK"
    dp = max(abs(a - float(e[k])) for a, k in zip(n["p"], "xyz"))
    dq = max(abs(a - float(e[k])) for a, k in zip(n["q"], ["qw", "qx", "qy", "qz"]))
    dc = max(abs(a - float(e[f"cov_{i}"])) / max(abs(a), 1e-30) for i, a in enumerate(n["cov"]) if a != 0)
    if dp > 2e-9 or dq > 2e-12 or dc > 2e-6:
        fail(f"sweep {s}: node and lps_solve differ: position {dp:.3g} m, quaternion {dq:.3g}, covariance rel {dc:.3g}")
print(f"(a) {compared} revolutions compared with lps_solve ({ok} OK): "
      f"{'agree' if not failures else 'DISAGREE'} (position 2e-9 m, quaternion 2e-12, covariance 2e-6 relative: "
      f"lps_solve's printed precision)")
if ok < 50:
    fail(f"only {ok} OK poses")

# ---- (b) ROS 2 pose
ok_native = {s: n for s, n in native.items() if n["status"] == "OK"}
by_pos = {tuple(n["raw_p"]): s for s, n in ok_native.items()}
ros = rows("ros_pose.csv")
print(f"(b) ROS 2 PoseWithCovarianceStamped received by the default (reliable) subscriber: {len(ros)}, "
      f"OK poses on lps/pose: {len(ok_native)}")
if len(ros) != len(ok_native):
    fail(f"{len(ros)} ROS 2 poses for {len(ok_native)} OK poses")
stamp_of = {}
worst_bias = 0
for r in ros:
    sec, nsec, stamp, frame = int(r[0]), int(r[1]), int(r[2]), r[3]
    pos, quat, cov = r[4:7], [float(x) for x in r[7:11]], [float(x) for x in r[11:47]]
    s = by_pos.get(tuple(pos))
    if s is None:
        fail(f"ROS 2 pose at {pos} is no OK lps/pose sample")
        continue
    n, e = native[s], solve.get(s)
    stamp_of[stamp] = s
    if frame != "map":
        fail(f"sweep {s}: frame_id '{frame}', expected 'map'")
    if not (0 <= nsec < 1_000_000_000) or sec * 1_000_000_000 + nsec != stamp:
        fail(f"sweep {s}: stamp sec {sec} nanosec {nsec} malformed")
    # Quaternion: ROS order (x, y, z, w) of the same rotation; native is (w, x, y, z).
    qw, qx, qy, qz = n["q"]
    if quat != [qx, qy, qz, qw]:
        fail(f"sweep {s}: ROS quaternion {quat} != lps/pose (x, y, z, w) {[qx, qy, qz, qw]}")
    if e is not None and s < upto:
        if max(abs(a - float(e[k])) for a, k in zip(quat, ["qx", "qy", "qz", "qw"])) > 2e-12:
            fail(f"sweep {s}: ROS quaternion differs from lps_solve's")
        # Covariance: row-major over (x, y, z, rx, ry, rz), lps_solve's cov_0..cov_35.
        if max(abs(a - float(e[f"cov_{i}"])) / max(abs(a), 1e-30) for i, a in enumerate(cov) if a != 0) > 2e-6:
            fail(f"sweep {s}: ROS covariance differs from lps_solve's cov_0..cov_35")
    if cov != n["cov"]:
        fail(f"sweep {s}: ROS covariance != lps/pose covariance")
    if any(cov[6 * i + j] != cov[6 * j + i] for i in range(6) for j in range(6)) or min(cov[7 * i] for i in range(6)) <= 0:
        fail(f"sweep {s}: ROS covariance not symmetric with a positive diagonal")
    # Stamp: the strobe on the host clock. The client's hub clock is this
    # host's CLOCK_REALTIME, so t0 itself is the true instant: the stamp is
    # never before it (HubClockMap), never after the pose was written, and
    # late by at most a revolution (the hub writes at its end) and a little.
    bias = stamp - n["t0"]
    worst_bias = max(worst_bias, bias)
    if bias < 0 or stamp > n["stamp"] or bias > PERIOD_NS + 10e6:
        fail(f"sweep {s}: stamp {stamp} vs strobe {n['t0']} (bias {bias / 1e6:.3f} ms) and publication {n['stamp']}")
print(f"(b) ROS 2 poses checked: position, quaternion (x, y, z, w), covariance order, frame_id, stamp "
      f"(strobe -> stamp at most {worst_bias / 1e6:.3f} ms late)")
sensor = rows("ros_sensor.csv")
print(f"(b) sensor-data (best-effort) subscriber received {len(sensor)}")
if len(sensor) < len(ok_native) // 2:
    fail("the sensor-data subscriber received fewer than half of the poses")

# ---- twist: against the truth's finite differences
t0 = {}
for r in rows("sim.csv")[1:]:
    t0.setdefault(int(r[1]), int(r[3]))
truth = {int(r[1]): [float(x) for x in r[2:5]] for r in rows("truth.csv")[1:]}
twist = rows("ros_twist.csv")
print(f"(b) TwistWithCovarianceStamped received: {len(twist)}")
if len(twist) != len(ok_native):
    fail(f"{len(twist)} twists for {len(ok_native)} OK poses")
worst_v = 0
for r in twist:
    stamp, frame, v, cov = int(r[0]), r[1], [float(x) for x in r[2:5]], [float(x) for x in r[8:44]]
    s = stamp_of.get(stamp)
    if s is None:
        fail(f"twist stamped {stamp}: no pose with that stamp")
        continue
    if frame != "map":
        fail(f"twist frame_id '{frame}'")
    if s - 1 in truth and s + 1 in truth and s >= 10:
        dt = (t0[s + 1] - t0[s - 1]) * 1e-9
        fd = [(a - b) / dt for a, b in zip(truth[s + 1], truth[s - 1])]
        worst_v = max(worst_v, max(abs(a - b) for a, b in zip(v, fd)))
    if any(cov[6 * i + j] != cov[6 * j + i] for i in range(6) for j in range(6)) or min(cov[7 * i] for i in range(6)) <= 0:
        fail(f"sweep {s}: twist covariance not symmetric with a positive diagonal")
print(f"(b) twist linear velocity vs the truth's central difference: worst {worst_v * 1e3:.2f} mm/s")
if worst_v > 0.02:
    fail(f"twist velocity off by {worst_v:.4f} m/s")

# ---- /tf
tf = rows("ros_tf.csv")
print(f"(b) /tf transforms received: {len(tf)}")
if len(tf) != len(ok_native):
    fail(f"{len(tf)} transforms for {len(ok_native)} OK poses")
for r in tf:
    stamp, frame, child, tr, rot = int(r[0]), r[1], r[2], r[3:6], [float(x) for x in r[6:10]]
    s = stamp_of.get(stamp)
    if s is None or frame != "map" or child != "lps_tx1":
        fail(f"/tf: stamp {stamp} frame '{frame}' child '{child}'")
        continue
    qw, qx, qy, qz = native[s]["q"]
    if tuple(tr) != tuple(native[s]["raw_p"]) or rot != [qx, qy, qz, qw]:
        fail(f"sweep {s}: /tf transform differs from the pose")

print("PASS" if not failures else f"{len(failures)} failure(s)")
sys.exit(1 if failures else 0)
