// The ROS 2 output without a DDS participant: the hub -> host clock map of the ROS 2
// stamps, the QoS bookkeeping (policy names, per-policy counts, silent
// writers, encodings), the `node.ros2` configuration and its errors, and the
// ROS 2 messages filled from a pose (field by field), and a ROS 2 IMU
// message turned into a gyro sample on the hub clock.
#include <lps_node/hub_clock.h>
#include <lps_node/node_options.h>
#include <lps_node/qos_watch.h>
#include <lps_node/ros2_imu_input.h>
#include <lps_node/ros2_output.h>

#include <ros2_msgs.h>

#include <gtest/gtest.h>

#include <random>

namespace lps::node {
namespace {

// ------------------------------------------------------------ HubClockMap
TEST(HubClockMap, NeverBeforeTheTruthAndConvergesToTheSmallestDelay) {
  // Host = hub + 5 s. Each sample is taken 0.2-3 ms after its last hit;
  // one revolution in 20 has the smallest delay, 0.2 ms.
  constexpr int64_t kOffset = 5'000'000'000;
  HubClockMap m;
  EXPECT_FALSE(m.have());
  EXPECT_EQ(m.ToHost(123), 123);
  std::mt19937 rng(3);
  std::uniform_int_distribution<int64_t> delay(200'000, 3'000'000);
  for (int k = 0; k < 300; ++k) {
    const int64_t t0 = 1'000'000'000 + k * 33'333'333LL, last_hit = t0 + 30'000'000;
    const int64_t d = k % 20 == 7 ? 200'000 : delay(rng);
    m.Observe(last_hit, last_hit + kOffset + d);
    ASSERT_TRUE(m.have());
    EXPECT_GE(m.ToHost(t0), t0 + kOffset) << k;  // never before the strobe's true host instant
    if (k >= 7) {
      EXPECT_EQ(m.offset_ns(), kOffset + 200'000) << k;  // the window holds a fastest sample
    }
  }
  EXPECT_EQ(m.resets(), 0);
}

TEST(HubClockMap, ForgetsOldMinimaSoThatDriftIsFollowed) {
  // The host clock runs 100 ppm faster than the hub's; the delay is
  // constant. The estimate lags by at most one window of drift.
  HubClockMap m;
  const int window = HubClockMap::kBlock * HubClockMap::kBlocks;
  int64_t host_offset = 0;
  for (int k = 0; k < 10 * window; ++k) {
    const int64_t hub = k * 33'333'333LL;
    host_offset = hub / 10'000;  // 100 ppm
    m.Observe(hub, hub + host_offset + 1'000'000);
    EXPECT_LE(m.offset_ns(), host_offset + 1'000'000);
    EXPECT_GE(m.offset_ns(), host_offset + 1'000'000 - (window + HubClockMap::kBlock) * 33'333'333LL / 10'000 - 1) << k;
  }
}

TEST(HubClockMap, AJumpStartsAfresh) {
  HubClockMap m;
  for (int k = 0; k < 50; ++k) m.Observe(k * 33'333'333LL, k * 33'333'333LL + 1'000'000);
  EXPECT_EQ(m.offset_ns(), 1'000'000);
  // Hub restarted: its clock starts at 0 again while the host's goes on.
  const int64_t host = 50 * 33'333'333LL;
  m.Observe(0, host + 2'000'000);
  EXPECT_EQ(m.resets(), 1);
  EXPECT_EQ(m.offset_ns(), host + 2'000'000);
}

// ---------------------------------------------------------------- QoS names
TEST(QosWatch, PolicyNames) {
  EXPECT_EQ(QosPolicyName(8), "LIVELINESS");  // "policy id 8" in the old log line
  EXPECT_EQ(QosPolicyName(2), "DURABILITY");
  EXPECT_EQ(QosPolicyName(4), "DEADLINE");
  EXPECT_EQ(QosPolicyName(11), "RELIABILITY");
  EXPECT_EQ(QosPolicyName(23), "DATA_REPRESENTATION");
  EXPECT_EQ(QosPolicyName(25), "DISABLE_POSITIVE_ACKS");
  EXPECT_EQ(QosPolicyName(99), "POLICY_99");
  EXPECT_NE(std::string(QosPolicyHint(8, true)).find("lease"), std::string::npos);
}

TEST(QosWatch, CountsEveryPolicyThatGrewPerEntity) {
  QosWatch w;
  // A writer incompatible in liveliness and reliability at once.
  std::string line = w.OnIncompatible("lps/timing reader", true, {{8, 1}, {11, 1}}, 11, 1);
  EXPECT_NE(line.find("lps/timing reader"), std::string::npos) << line;
  EXPECT_NE(line.find("LIVELINESS"), std::string::npos) << line;
  EXPECT_NE(line.find("RELIABILITY"), std::string::npos) << line;
  EXPECT_EQ(line.find("id 8"), std::string::npos) << line;
  // The same entity again: the status counts are cumulative, only the growth counts.
  line = w.OnIncompatible("lps/timing reader", true, {{8, 2}, {11, 1}}, 8, 1);
  EXPECT_NE(line.find("LIVELINESS"), std::string::npos) << line;
  EXPECT_EQ(line.find("RELIABILITY"), std::string::npos) << line;
  // Another entity has its own cumulative counts.
  line = w.OnIncompatible("lps/pose writer", false, {{4, 1}}, 4, 1);
  EXPECT_NE(line.find("a reader (DEADLINE)"), std::string::npos) << line;
  // A status without per-policy counts: its last_policy_id.
  w.OnIncompatible("lps/health writer", false, {}, 2, 1);
  // Found by the node itself.
  line = w.OnIncompatiblePolicy("lps/timing reader", true, 23, "writer 01 offers XCDR2 only");
  EXPECT_NE(line.find("DATA_REPRESENTATION"), std::string::npos) << line;
  EXPECT_NE(line.find("XCDR2 only"), std::string::npos) << line;
  const QosCounters c = w.Snapshot();
  EXPECT_EQ(c.incompatible_qos, 5u);
  EXPECT_EQ(c.liveliness, 2u);
  EXPECT_EQ(c.reliability, 1u);
  EXPECT_EQ(c.deadline, 1u);
  EXPECT_EQ(c.durability, 1u);
  EXPECT_EQ(c.data_representation, 1u);
  EXPECT_EQ(c.other, 0u);
  EXPECT_EQ(c.last_incompatible_qos, "lps/timing reader: DATA_REPRESENTATION");
  w.OnIncompatible("x", true, {{9, 1}}, 9, 1);  // TIME_BASED_FILTER: no field of its own
  EXPECT_EQ(w.Snapshot().other, 1u);
}

TEST(QosWatch, SilentMatchedWriters) {
  QosWatch w;
  QosWatch::Handle a{}, b{};
  a[15] = 1;
  b[15] = 2;
  std::vector<QosWatch::Handle> newly;
  w.WriterMatched(a, 0);
  w.WriterMatched(b, 0);
  EXPECT_EQ(w.CheckSilent(50, 100, &newly), 0);
  w.Delivered(a, 90);
  EXPECT_EQ(w.CheckSilent(150, 100, &newly), 1);  // b: nothing since its match
  ASSERT_EQ(newly.size(), 1u);
  EXPECT_EQ(newly[0], b);
  newly.clear();
  EXPECT_EQ(w.CheckSilent(160, 100, &newly), 1);  // reported once
  EXPECT_TRUE(newly.empty());
  EXPECT_EQ(w.CheckSilent(250, 100, &newly), 2);  // a: silent too now
  ASSERT_EQ(newly.size(), 1u);
  EXPECT_EQ(newly[0], a);
  w.Delivered(b, 260);
  w.WriterUnmatched(a);
  newly.clear();
  EXPECT_EQ(w.CheckSilent(270, 100, &newly), 0);
  EXPECT_EQ(w.CheckSilent(270, 0, &newly), 0);  // off
  const QosCounters c = w.Snapshot();
  EXPECT_EQ(c.silent_timing_writers, 0);
  EXPECT_EQ(c.silent_timing_writer_reports, 2u);
  EXPECT_EQ(HandleHex(b), "00000000000000000000000000000002");
}

TEST(QosWatch, OnlyPlainCdrIsDecodable) {
  const uint8_t cdr_le[] = {0, 1, 0, 0, 7, 0, 0, 0}, cdr_be[] = {0, 0, 0, 0, 0, 0, 0, 7};
  const uint8_t pl_cdr[] = {0, 3, 0, 0, 0, 0, 0, 0}, cdr2_le[] = {0, 7, 0, 0, 0, 0, 0, 0},
                d_cdr2_le[] = {0, 9, 0, 0, 0, 0, 0, 0}, junk[] = {1, 1, 0, 0, 0, 0, 0, 0};
  EXPECT_TRUE(IsPlainCdr(cdr_le, 8));
  EXPECT_TRUE(IsPlainCdr(cdr_be, 8));
  EXPECT_FALSE(IsPlainCdr(pl_cdr, 8));
  EXPECT_FALSE(IsPlainCdr(cdr2_le, 8));
  EXPECT_FALSE(IsPlainCdr(d_cdr2_le, 8));
  EXPECT_FALSE(IsPlainCdr(junk, 8));
  EXPECT_TRUE(IsPlainCdr(cdr2_le, 3));  // too short for a header: deserialisation decides
}

TEST(QosWatch, EveryQosEventOfTheNodeIsCountedEvenWhenNoPolicyGrew) {
  // A DDS status whose per-policy counts did not move (or are absent) still
  // counts as an event, under its last_policy_id.
  QosWatch w;
  w.OnIncompatible("lps/pose writer", false, {{4, 3}}, 4, 1);
  w.OnIncompatible("lps/pose writer", false, {{4, 3}}, 4, 1);
  const QosCounters c = w.Snapshot();
  EXPECT_EQ(c.incompatible_qos, 2u);
  EXPECT_EQ(c.deadline, 4u);  // 3 from the first status's counts, 1 from the second's last_policy_id
}

// ------------------------------------------------------- node.ros2 options
const char* kTx = R"(
transmitters:
  - id: 1
    rev_per_s: 30
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    chain: [closed_form_3pt, ml_refine]
)";
const char* kTx2 = R"(
  - id: 7
    rev_per_s: 30
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    chain: [closed_form_3pt, ml_refine]
)";
const char* kLandmarks = R"(
landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
)";

NodeOptions Parse(const std::string& ros2, bool two = false) {
  const std::string y = std::string(kTx) + (two ? kTx2 : "") + kLandmarks + "node:\n  qos_file: \"\"\n" + ros2;
  return ParseNodeOptions(ParseConfig(y, "test.yaml"));
}

std::string ErrorOf(const std::string& ros2, bool two = false) {
  try {
    Parse(ros2, two);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Ros2Options, OffWithoutTheSectionOnWithIt) {
  EXPECT_FALSE(Parse("").ros2.enabled);
  const NodeOptions a = Parse("  ros2:\n");
  EXPECT_TRUE(a.ros2.enabled);
  EXPECT_EQ(a.ros2.RosPoseTopic(1), "/lps/tx1/pose");
  EXPECT_EQ(Ros2Options::DdsTopic(a.ros2.RosPoseTopic(1)), "rt/lps/tx1/pose");
  EXPECT_EQ(a.ros2.ChildFrame(1), "lps_tx1");
  EXPECT_FALSE(a.ros2.publish_tf);
  EXPECT_TRUE(a.ros2.publish_twist);
  EXPECT_TRUE(a.ros2.imu_input);
  EXPECT_EQ(Ros2Options::DdsTopic(a.ros2.RosImuTopic(3)), "rt/lps/tx3/imu");
  EXPECT_FALSE(Parse("  ros2:\n    imu_input: false\n").ros2.imu_input);
  const NodeOptions b = Parse(
      "  ros2:\n    namespace: /robot_1/lps\n    frame_id: world\n    child_frame_id: laser_{id}_base\n"
      "    publish_tf: true\n    publish_twist: false\n",
      true);
  EXPECT_TRUE(b.ros2.enabled);
  EXPECT_EQ(Ros2Options::DdsTopic(b.ros2.RosTwistTopic(7)), "rt/robot_1/lps/tx7/twist");
  EXPECT_EQ(b.ros2.frame_id, "world");
  EXPECT_EQ(b.ros2.ChildFrame(7), "laser_7_base");
  EXPECT_TRUE(b.ros2.publish_tf);
  EXPECT_FALSE(b.ros2.publish_twist);
  EXPECT_EQ(b.ros2.transmitter_ids, (std::vector<int>{1, 7}));
  const NodeOptions c = Parse("  ros2:\n    namespace: /\n");
  EXPECT_EQ(Ros2Options::DdsTopic(c.ros2.RosPoseTopic(1)), "rt/tx1/pose");
  EXPECT_FALSE(Parse("  ros2:\n    enabled: false\n").ros2.enabled);
}

TEST(Ros2Options, BadValuesNameFileLineAndField) {
  struct Case {
    std::string yaml, field, what;
    bool two = false;
  };
  const Case cases[] = {
      {"  ros2:\n    namespace: lps\n", "node.ros2.namespace", "must start with '/'"},
      {"  ros2:\n    namespace: /lps/\n", "node.ros2.namespace", "must not end with '/'"},
      {"  ros2:\n    namespace: /a//b\n", "node.ros2.namespace", "empty token"},
      {"  ros2:\n    namespace: /1lps\n", "node.ros2.namespace", "must not start with a digit"},
      {"  ros2:\n    namespace: /l-ps\n", "node.ros2.namespace", "only letters"},
      {"  ros2:\n    frame_id: /map\n", "node.ros2.frame_id", "leading slash"},
      {"  ros2:\n    frame_id: \"\"\n", "node.ros2.frame_id", "must not be empty"},
      {"  ros2:\n    frame_id: \"my map\"\n", "node.ros2.frame_id", "whitespace"},
      {"  ros2:\n    child_frame_id: lps\n", "node.ros2.child_frame_id", "must contain {id}", true},
      {"  ros2:\n    child_frame_id: map\n", "node.ros2.child_frame_id", "is frame_id itself"},
      {"  ros2:\n    publish_tf: maybe\n", "node.ros2.publish_tf", "expected true or false"},
      {"  ros2:\n    enabled: 2\n", "node.ros2.enabled", "expected true or false"},
      {"  ros2:\n    topic: pose\n", "node.ros2.topic", "unknown key"},
      {"  ros2: [1, 2]\n", "node.ros2", "expected a mapping"},
  };
  for (const auto& c : cases) {
    const std::string e = ErrorOf(c.yaml, c.two);
    EXPECT_NE(e.find("test.yaml:"), std::string::npos) << c.yaml << " -> " << e;
    EXPECT_NE(e.find(c.field + ":"), std::string::npos) << c.yaml << " -> " << e;
    EXPECT_NE(e.find(c.what), std::string::npos) << c.yaml << " -> " << e;
  }
}

TEST(Ros2Options, ProfilesAreConfigurable) {
  const NodeOptions o = Parse("  profiles: {ros2_writer: w, ros2_tf_writer: t}\n");
  EXPECT_EQ(o.profiles.ros2_writer, "w");
  EXPECT_EQ(o.profiles.ros2_tf_writer, "t");
}

// ---------------------------------------------------------- ROS 2 messages
PoseOut SamplePose() {
  PoseOut p;
  p.transmitter_id = 1;
  p.status = SolveStatus::OK;
  // 90 degrees about z, then 10 about x: every quaternion component differs.
  const Eigen::Quaterniond q = Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ()) * Eigen::AngleAxisd(0.17, Vec3::UnitX());
  p.pose = Pose::FromQuaternion(q, Vec3(1.5, -2.25, 3.125));
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) {
      p.covariance(r, c) = 10 * r + c + 0.5;  // element (r, c) is identifiable
      p.twist_covariance(r, c) = -(10 * r + c + 0.25);
    }
  p.has_twist = true;
  p.twist.v = Vec3(0.1, 0.2, 0.3);
  p.twist.w = Vec3(-0.01, -0.02, -0.03);
  return p;
}

TEST(Ros2Messages, PoseWithCovarianceStampedFieldByField) {
  const PoseOut p = SamplePose();
  geometry_msgs::msg::dds_::PoseWithCovarianceStamped_ m;
  ToRos2(p, 1'700'000'000'123'456'789LL, &m);
  EXPECT_EQ(m.header().stamp().sec(), 1'700'000'000);
  EXPECT_EQ(m.header().stamp().nanosec(), 123'456'789u);
  EXPECT_EQ(m.pose().pose().position().x(), 1.5);
  EXPECT_EQ(m.pose().pose().position().y(), -2.25);
  EXPECT_EQ(m.pose().pose().position().z(), 3.125);
  const Eigen::Quaterniond q = p.pose.Quaternion();
  ASSERT_GT(q.w(), 0);
  // ROS order x, y, z, w; the rotation of body axes into frame_id.
  EXPECT_EQ(m.pose().pose().orientation().x(), q.x());
  EXPECT_EQ(m.pose().pose().orientation().y(), q.y());
  EXPECT_EQ(m.pose().pose().orientation().z(), q.z());
  EXPECT_EQ(m.pose().pose().orientation().w(), q.w());
  const Eigen::Quaterniond back(m.pose().pose().orientation().w(), m.pose().pose().orientation().x(),
                                m.pose().pose().orientation().y(), m.pose().pose().orientation().z());
  EXPECT_LT((back.toRotationMatrix() - p.pose.C).norm(), 1e-15);
  // Row-major (x, y, z, rx, ry, rz): element 6 r + c is (r, c).
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) EXPECT_EQ(m.pose().covariance()[static_cast<size_t>(6 * r + c)], 10 * r + c + 0.5);
}

TEST(Ros2Messages, TwistAndTransform) {
  const PoseOut p = SamplePose();
  geometry_msgs::msg::dds_::TwistWithCovarianceStamped_ t;
  ToRos2(p, 5, &t);
  EXPECT_EQ(t.header().stamp().sec(), 0);
  EXPECT_EQ(t.header().stamp().nanosec(), 5u);
  EXPECT_EQ(t.twist().twist().linear().x(), 0.1);
  EXPECT_EQ(t.twist().twist().linear().z(), 0.3);
  EXPECT_EQ(t.twist().twist().angular().y(), -0.02);
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) EXPECT_EQ(t.twist().covariance()[static_cast<size_t>(6 * r + c)], -(10 * r + c + 0.25));
  tf2_msgs::msg::dds_::TFMessage_ tf;
  ToRos2Tf(p, 2'000'000'001LL, &tf);
  ASSERT_EQ(tf.transforms().size(), 1u);
  const auto& x = tf.transforms()[0];
  EXPECT_EQ(x.header().stamp().sec(), 2);
  EXPECT_EQ(x.header().stamp().nanosec(), 1u);
  EXPECT_EQ(x.transform().translation().y(), -2.25);
  EXPECT_EQ(x.transform().rotation().w(), p.pose.Quaternion().w());
  EXPECT_EQ(x.transform().rotation().x(), p.pose.Quaternion().x());
}

// sensor_msgs/Imu -> a gyro sample: stamp (host clock) minus the hub
// clock's offset, angular_velocity as it is; the frame must be the
// transmitter's; nothing is converted before the hub clock is known.
TEST(Ros2Imu, StampMapsBackToTheHubClockAndTheFrameIsChecked) {
  sensor_msgs::msg::dds_::Imu_ m;
  m.header().frame_id("lps_tx1");
  m.header().stamp().sec(1'700'000'000);
  m.header().stamp().nanosec(123'456'789);
  m.angular_velocity().x(0.1);
  m.angular_velocity().y(-0.2);
  m.angular_velocity().z(3.5);
  const int64_t host = 1'700'000'000'123'456'789LL;
  const int64_t offset = host - 42'000'000'000LL;  // host - hub: the hub clock started 42 s ago
  TimedRate g;
  std::string why;
  ASSERT_EQ(FromRos2Imu(m, "lps_tx1", true, offset, &g, &why), ImuVerdict::OK) << why;
  EXPECT_EQ(g.t_ns, 42'000'000'000LL);
  EXPECT_EQ(g.w, Vec3(0.1, -0.2, 3.5));
  // The inverse of the ROS 2 output's stamp: hub -> host -> hub is exact.
  HubClockMap map;
  map.Observe(42'000'000'000LL - 1'000'000, host - 1'000'000);  // a revolution taken at once
  ASSERT_TRUE(map.have());
  ASSERT_EQ(FromRos2Imu(m, "lps_tx1", true, map.offset_ns(), &g, &why), ImuVerdict::OK);
  EXPECT_EQ(map.ToHost(g.t_ns), host);

  const TimedRate before = g;
  EXPECT_EQ(FromRos2Imu(m, "lps_tx1", false, offset, &g, &why), ImuVerdict::NO_HUB_CLOCK);
  EXPECT_EQ(g.t_ns, before.t_ns);
  EXPECT_NE(why.find("first OK pose"), std::string::npos) << why;
  why.clear();
  EXPECT_EQ(FromRos2Imu(m, "lps_tx2", true, offset, &g, &why), ImuVerdict::WRONG_FRAME);
  EXPECT_NE(why.find("'lps_tx1' is not the transmitter's frame 'lps_tx2'"), std::string::npos) << why;
  m.header().frame_id("");
  EXPECT_EQ(FromRos2Imu(m, "lps_tx1", true, offset, &g, &why), ImuVerdict::WRONG_FRAME);
  m.header().frame_id("lps_tx1");
  m.header().stamp().nanosec(1'000'000'000u);
  why.clear();
  EXPECT_EQ(FromRos2Imu(m, "lps_tx1", true, offset, &g, &why), ImuVerdict::BAD_STAMP);
  EXPECT_NE(why.find("nanosec = 1000000000"), std::string::npos) << why;
  EXPECT_EQ(g.t_ns, before.t_ns);
  EXPECT_STREQ(ToString(ImuVerdict::WRONG_FRAME), "WRONG_FRAME");
}

}  // namespace
}  // namespace lps::node
