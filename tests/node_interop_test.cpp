// In-process over loopback with Fast DDS peers: default-QoS and
// best-effort writers drive the node; incompatible readers and writers are
// named and counted per policy in health; an XCDR2 writer is refused and
// reported; a matched writer that sends nothing is reported; the ROS 2 pose
// topic matches ROS 2's default and sensor-data subscribers and carries the
// pose; a ROS 2 IMU (sensor_msgs/Imu) is the tracker's gyro input. Domains
// 183-189 (tests/ros2_tests.cmake).
#include <lps_node/dds_node.h>
#include <lps_node/node_core.h>
#include <lps_node/ros2_imu_input.h>
#include <lps_node/ros2_output.h>
#include <lps_node/sim_source.h>

#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>

#include <ros2_msgs.h>
#include <ros2_msgsPubSubTypes.h>

#include "sanitizer_build.h"

#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <map>
#include <mutex>
#include <thread>

namespace lps::node {
namespace {

using eprosima::fastrtps::types::ReturnCode_t;
namespace gm = geometry_msgs::msg::dds_;
namespace sm = sensor_msgs::msg::dds_;

std::string Yaml(int domain, const std::string& node_extra = "") {
  return "plugin_dir: " + std::string(LPS_PLUGIN_DIR) + R"(
transmitters:
  - id: 1
    rev_per_s: 30
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    chain: [closed_form_3pt, ml_refine]
landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
  - {id: 4, x: 4.724948, y: 4.671676, z: 2.144130}
  - {id: 5, x: 4.719113, y: 5.831355, z: 2.150470}
  - {id: 6, x: 6.604870, y: 6.478240, z: 1.601700}
node:
  name: interop_node
  qos_file: )" + std::string(LPS_SOURCE_DIR) +
         "/config/lps_qos.xml\n  domain_id: " + std::to_string(domain) +
         "\n  dispatch: inline\n  health_period_s: 0.1\n  timing_deadline_s: 0.05\n  log_level: warn\n" + node_extra;
}

Config Cfg(const std::string& text) { return ParseConfig(text, std::string(LPS_SOURCE_DIR) + "/config/test.yaml"); }

class InProcessNode {
 public:
  explicit InProcessNode(const Config& cfg) {
    std::string e;
    opt = ParseNodeOptions(cfg);
    dds_ = DdsNode::Create(opt, &e);
    EXPECT_TRUE(dds_) << e;
    if (!dds_) return;
    core = std::make_unique<NodeCore>(dds_.get());
    EXPECT_TRUE(core->Start(cfg, &e)) << e;
    EXPECT_TRUE(dds_->StartInput(core.get(), &e)) << e;
  }
  ~InProcessNode() {
    if (dds_) dds_->StopInput();
    if (core) core->Stop();
    dds_.reset();
  }
  DdsNode* dds() { return dds_.get(); }
  NodeOptions opt;
  std::unique_ptr<NodeCore> core;

 private:
  std::unique_ptr<DdsNode> dds_;
};

// Collects samples of one type; waits with a bound.
template <class T>
class Collect : public dds::DataReaderListener {
 public:
  void on_data_available(dds::DataReader* r) override {
    dds::SampleInfo info;
    T m;
    while (r->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> l(m_);
      all.push_back(m);
      cv_.notify_all();
    }
  }
  template <class F>
  bool Wait(F pred, double seconds = 10) {
    std::unique_lock<std::mutex> l(m_);
    return cv_.wait_for(l, std::chrono::duration<double>(seconds), [&] { return pred(all); });
  }
  std::vector<T> Copy() {
    std::lock_guard<std::mutex> l(m_);
    return all;
  }

 private:
  std::mutex m_;
  std::condition_variable cv_;
  std::vector<T> all;
};

// The peer: its own participant with the LPS topics.
struct Peer {
  explicit Peer(const NodeOptions& opt) {
    std::string e;
    part = LpsParticipant::Create(opt, "interop_peer", &e);
    EXPECT_TRUE(part) << e;
    health_reader = part->CreateReader(part->health(), opt.profiles.health_reader, &health, dds::StatusMask::all(), &e);
    pose_reader = part->CreateReader(part->pose(), opt.profiles.pose_reader, &poses, dds::StatusMask::all(), &e);
  }
  // Everything, readers first, while the listeners are still there.
  ~Peer() { part.reset(); }
  dds::DataWriter* TimingWriter(const dds::DataWriterQos& q) {
    dds::DataWriter* w = part->participant()->create_publisher(dds::PUBLISHER_QOS_DEFAULT)->create_datawriter(
        part->timing(), q);
    EXPECT_TRUE(w);
    writers.push_back(w);
    return w;
  }
  static int Matched(dds::DataWriter* w) {
    dds::PublicationMatchedStatus s;
    w->get_publication_matched_status(s);
    return s.current_count;
  }
  static int Matched(dds::DataReader* r) {
    dds::SubscriptionMatchedStatus s;
    r->get_subscription_matched_status(s);
    return s.current_count;
  }
  // Matching is one-sided: a reader can have matched a writer that has not
  // yet matched it, and a volatile writer's samples before that are lost.
  // So a test waits on both ends of every pair it counts samples on.
  template <class E>
  static bool WaitMatched(E* e, int count = 1, double seconds = 10) {
    for (int i = 0; i < seconds * 100; ++i) {
      if (Matched(e) >= count) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  // A ROS 2 topic on the peer: registers the type (whose DDS name must be
  // `type_name`) and creates the topic; nullptr (and a test failure) if not.
  dds::Topic* Ros2Topic(dds::TopicDataType* type, const std::string& type_name, const std::string& topic) {
    dds::TypeSupport ts(type);
    EXPECT_EQ(ts.get_type_name(), type_name);
    EXPECT_EQ(ts.register_type(part->participant()), ReturnCode_t::RETCODE_OK);
    dds::Topic* t = part->participant()->create_topic(topic, ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    EXPECT_TRUE(t) << topic;
    return ts.get_type_name() == type_name ? t : nullptr;
  }
  // Health of the node satisfying pred (the latest sample).
  template <class F>
  bool WaitHealth(F pred, double seconds = 10) {
    return health.Wait([&](const std::vector<msg::Health>& v) { return !v.empty() && pred(v.back()); }, seconds);
  }

  std::unique_ptr<LpsParticipant> part;
  Collect<msg::Health> health;
  Collect<msg::Pose> poses;
  dds::DataReader* health_reader = nullptr;
  dds::DataReader* pose_reader = nullptr;
  std::vector<dds::DataWriter*> writers;
  std::vector<dds::DataReader*> readers;
};

// One simulated revolution as a Timing sample, stamped now, written by w.
bool WriteRevolution(dds::DataWriter* w, const SimRevolution& r, msg::Timing* m) {
  TimingSample s;
  s.transmitter_id = r.transmitter_id;
  s.sweep = r.sweep;
  s.source_stamp_ns = HostNowNs();
  s.hits = r.hits;
  ToMsg(s, m);
  return w->write(m);
}

// n revolutions of transmitter 1, in real time (30 Hz), through w.
void Publish(dds::DataWriter* w, const Config& cfg, int n) {
  SimSourceOptions so;
  SimSource src(cfg, {}, so);
  msg::Timing m;
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < n; ++k) {
    std::this_thread::sleep_until(start + std::chrono::microseconds(33333 * (k + 1)));
    WriteRevolution(w, src.Next(0), &m);
  }
}

// ---------------------------------------------------------------------------
// The timing reader used to request a 2 s liveliness lease, so a
// default-QoS writer (infinite lease) was refused (LIVELINESS).
class DefaultWriters : public ::testing::TestWithParam<bool> {};

TEST_P(DefaultWriters, DriveTheNode) {
  const bool reliable = GetParam();
  const Config cfg = Cfg(Yaml(reliable ? 183 : 184));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  dds::DataWriterQos q = dds::DATAWRITER_QOS_DEFAULT;  // RELIABLE, KEEP_LAST 1, infinite lease
  if (!reliable) q.reliability().kind = dds::BEST_EFFORT_RELIABILITY_QOS;
  dds::DataWriter* w = peer.TimingWriter(q);
  ASSERT_TRUE(Peer::WaitMatched(w));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->timing_reader()));
  ASSERT_TRUE(Peer::WaitMatched(peer.pose_reader));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->pose_writer()));
  Publish(w, cfg, 45);
  EXPECT_TRUE(peer.poses.Wait([](const std::vector<msg::Pose>& v) {
    int ok = 0;
    for (const auto& p : v) ok += p.status() == msg::OK;
    return ok >= 40;  // the tracker's first OK pose is its third revolution
  })) << peer.poses.Copy().size() << " poses";
  EXPECT_TRUE(peer.WaitHealth([](const msg::Health& h) { return h.samples_in() >= 45; }));
  const msg::Health h = peer.health.Copy().back();
  EXPECT_EQ(h.incompatible_qos(), 0u) << h.last_incompatible_qos().to_string();
  EXPECT_EQ(h.silent_timing_writers(), 0);
}
INSTANTIATE_TEST_SUITE_P(Reliability, DefaultWriters, ::testing::Values(true, false),
                         [](const auto& i) { return i.param ? std::string("Reliable") : std::string("BestEffort"); });

TEST(NodeInterop, IncompatibleEndpointsAreNamedAndCountedPerPolicy) {
  const Config cfg = Cfg(Yaml(185));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  ASSERT_TRUE(peer.WaitHealth([](const msg::Health&) { return true; }));
  // A pose reader wanting a 1 ms deadline (the node offers 50 ms): DEADLINE on lps/pose's writer.
  dds::DataReaderQos rq = dds::DATAREADER_QOS_DEFAULT;
  rq.deadline().period = eprosima::fastrtps::Duration_t(0, 1'000'000);
  auto* sub = peer.part->participant()->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  peer.readers.push_back(sub->create_datareader(peer.part->pose(), rq));
  // A health reader accepting at most a 100 ms liveliness lease (offered 5 s): LIVELINESS on lps/health's writer.
  dds::DataReaderQos hq = dds::DATAREADER_QOS_DEFAULT;
  hq.liveliness().lease_duration = eprosima::fastrtps::Duration_t(0, 100'000'000);
  peer.readers.push_back(sub->create_datareader(peer.part->health(), hq));
  // An EXCLUSIVE-ownership timing writer (the node's reader is SHARED): OWNERSHIP on lps/timing's reader.
  dds::DataWriterQos wq = dds::DATAWRITER_QOS_DEFAULT;
  wq.ownership().kind = dds::EXCLUSIVE_OWNERSHIP_QOS;
  peer.TimingWriter(wq);
  EXPECT_TRUE(peer.WaitHealth([](const msg::Health& h) {
    return h.incompatible_qos_deadline() >= 1 && h.incompatible_qos_liveliness() >= 1 &&
           h.incompatible_qos_ownership() >= 1;
  }));
  const msg::Health h = peer.health.Copy().back();
  EXPECT_GE(h.incompatible_qos(), 3u);
  EXPECT_EQ(h.incompatible_qos_durability(), 0u);
  EXPECT_EQ(h.incompatible_qos_reliability(), 0u);
  EXPECT_EQ(h.incompatible_qos_data_representation(), 0u);
  const std::string last = h.last_incompatible_qos().to_string();
  EXPECT_TRUE(last == "lps/pose writer: DEADLINE" || last == "lps/health writer: LIVELINESS" ||
              last == "lps/timing reader: OWNERSHIP")
      << last;
}

// Fast DDS 2.9 has no XCDR2 encoder: a Fast DDS writer configured for XCDR2
// announces no representation and writes XCDR1, so it drives the node like
// any other (no false DATA_REPRESENTATION report). The refusal of a real
// XCDR2 writer is tested with Cyclone DDS (interop_cyclone_xcdr2).
TEST(NodeInterop, FastDdsXcdr2WriterWritesXcdr1AndIsServed) {
  const Config cfg = Cfg(Yaml(186));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  dds::DataWriterQos q = dds::DATAWRITER_QOS_DEFAULT;
  q.representation().m_value = {dds::XCDR2_DATA_REPRESENTATION};
  dds::DataWriter* w = peer.TimingWriter(q);
  ASSERT_TRUE(Peer::WaitMatched(w));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->timing_reader()));
  Publish(w, cfg, 10);
  EXPECT_TRUE(peer.WaitHealth([](const msg::Health& h) { return h.samples_in() >= 10; }));
  const msg::Health h = peer.health.Copy().back();
  EXPECT_EQ(h.incompatible_qos(), 0u) << h.last_incompatible_qos().to_string();
  EXPECT_EQ(h.rejected_encoding(), 0u);
}

TEST(NodeInterop, SilentMatchedWriterIsReportedUntilItDelivers) {
  const Config cfg = Cfg(Yaml(187));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  dds::DataWriter* w = peer.TimingWriter(dds::DATAWRITER_QOS_DEFAULT);
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->timing_reader()));
  // 5 timing deadlines of 50 ms without a sample.
  EXPECT_TRUE(peer.WaitHealth([](const msg::Health& h) {
    return h.silent_timing_writers() == 1 && h.silent_timing_writer_reports() == 1;
  }));
  Publish(w, cfg, 10);
  EXPECT_TRUE(peer.WaitHealth([](const msg::Health& h) { return h.samples_in() >= 10 && h.silent_timing_writers() == 0; }));
}

TEST(NodeInterop, Ros2PoseMatchesDefaultAndSensorDataSubscribersAndCarriesThePose) {
  const Config cfg = Cfg(Yaml(188, "  ros2:\n    namespace: /lps\n    frame_id: map\n"));
  Collect<gm::PoseWithCovarianceStamped_> ros_def, ros_sensor;  // outlive the peer's readers
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  ASSERT_TRUE(node.dds()->ros2());
  Peer peer(node.opt);
  dds::Topic* t = peer.Ros2Topic(new gm::PoseWithCovarianceStamped_PubSubType(),
                                 "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_", "rt/lps/tx1/pose");
  ASSERT_TRUE(t);
  auto* sub = peer.part->participant()->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  dds::DataReaderQos def = dds::DATAREADER_QOS_DEFAULT;  // rclcpp default: reliable, volatile, keep last 10
  def.reliability().kind = dds::RELIABLE_RELIABILITY_QOS;
  def.history().kind = dds::KEEP_LAST_HISTORY_QOS;
  def.history().depth = 10;
  dds::DataReaderQos sensor = def;  // rclcpp SensorDataQoS: best effort, keep last 5
  sensor.reliability().kind = dds::BEST_EFFORT_RELIABILITY_QOS;
  sensor.history().depth = 5;
  peer.readers.push_back(sub->create_datareader(t, def, &ros_def));
  peer.readers.push_back(sub->create_datareader(t, sensor, &ros_sensor));
  ASSERT_TRUE(Peer::WaitMatched(peer.readers[0]));
  ASSERT_TRUE(Peer::WaitMatched(peer.readers[1]));
  dds::DataWriter* w = peer.TimingWriter(dds::DATAWRITER_QOS_DEFAULT);
  ASSERT_TRUE(Peer::WaitMatched(w));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->timing_reader()));
  ASSERT_TRUE(Peer::WaitMatched(peer.pose_reader));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->pose_writer()));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->ros2()->pose_writer(1), 2));  // default and sensor-data readers
  Publish(w, cfg, 20);
  ASSERT_TRUE(peer.poses.Wait([](const std::vector<msg::Pose>& v) { return v.size() >= 20; }))
      << peer.poses.Copy().size() << " poses; node samples_in "
      << (peer.health.Copy().empty() ? -1 : static_cast<long long>(peer.health.Copy().back().samples_in()));
  int ok = 0;
  for (const auto& p : peer.poses.Copy()) ok += p.status() == msg::OK;
  ASSERT_GE(ok, 15);
  ASSERT_TRUE(ros_def.Wait([&](const auto& v) { return static_cast<int>(v.size()) >= ok; }));
  EXPECT_TRUE(ros_sensor.Wait([&](const auto& v) { return !v.empty(); }));
  // Each ROS 2 pose is an OK lps/pose sample, field by field.
  const auto native = peer.poses.Copy();
  int checked = 0;
  for (const auto& r : ros_def.Copy()) {
    EXPECT_EQ(r.header().frame_id(), "map");
    for (const auto& n : native) {
      if (n.status() != msg::OK || n.position().x() != r.pose().pose().position().x()) continue;
      ++checked;
      EXPECT_EQ(n.position().y(), r.pose().pose().position().y());
      EXPECT_EQ(n.position().z(), r.pose().pose().position().z());
      EXPECT_EQ(n.orientation().x(), r.pose().pose().orientation().x());
      EXPECT_EQ(n.orientation().y(), r.pose().pose().orientation().y());
      EXPECT_EQ(n.orientation().z(), r.pose().pose().orientation().z());
      EXPECT_EQ(n.orientation().w(), r.pose().pose().orientation().w());
      for (size_t i = 0; i < 36; ++i) EXPECT_EQ(n.covariance()[i], r.pose().covariance()[i]);
      const int64_t stamp = int64_t{r.header().stamp().sec()} * 1'000'000'000 + r.header().stamp().nanosec();
      EXPECT_LE(stamp, n.stamp_ns());  // mapped strobe: before the pose was written
    }
  }
  EXPECT_EQ(checked, ok);
  // The writer counts a pose after its twist and /tf writes: the reader can
  // see the pose first (it did under ASan). Bounded wait, then exact.
  for (int i = 0; i < 200 && node.dds()->ros2()->poses_out() < static_cast<uint64_t>(ok); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(node.dds()->ros2()->poses_out(), static_cast<uint64_t>(ok));
}

// sensor_msgs/Imu on rt/lps/tx1/imu, stamped on the host clock as a ROS 2
// driver stamps it, is the tracker's angular-rate input. The peer runs the
// hub clock at a fixed offset C from the host clock and publishes each
// revolution just after its last hit (real time, 30 Hz), its IMU samples
// (200 Hz) first. The node learns host - hub from its own ROS 2 pose stamps
// and maps each IMU stamp back: if the mapping were wrong by more than a few
// milliseconds (or its sign), the samples would fall outside their
// revolutions and count as late or unused, not used. Samples before the
// first OK pose are unused (no clock yet); a sample in another frame is
// rejected and counted.
TEST(NodeInterop, Ros2ImuIsTheTrackersGyroInput) {
  const Config cfg = Cfg(Yaml(189, "  ros2:\n    namespace: /lps\n"));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  ASSERT_TRUE(node.dds()->ros2_imu());
  Peer peer(node.opt);
  dds::Topic* t = peer.Ros2Topic(new sm::Imu_PubSubType(), "sensor_msgs::msg::dds_::Imu_", "rt/lps/tx1/imu");
  ASSERT_TRUE(t);
  dds::DataWriterQos q = dds::DATAWRITER_QOS_DEFAULT;  // rclcpp's default publisher: reliable, keep last 10
  q.history().kind = dds::KEEP_LAST_HISTORY_QOS;
  q.history().depth = 10;
  dds::DataWriter* imu = peer.part->participant()->create_publisher(dds::PUBLISHER_QOS_DEFAULT)->create_datawriter(t, q);
  ASSERT_TRUE(imu);
  dds::DataWriter* w = peer.TimingWriter(dds::DATAWRITER_QOS_DEFAULT);
  ASSERT_TRUE(Peer::WaitMatched(imu));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->ros2_imu()->reader(1)));
  ASSERT_TRUE(Peer::WaitMatched(w));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->timing_reader()));
  ASSERT_TRUE(Peer::WaitMatched(peer.pose_reader));
  ASSERT_TRUE(Peer::WaitMatched(node.dds()->pose_writer()));

  SimSourceOptions so;
  so.seed = 5;
  so.speed = 0.5;
  SimSource src(cfg, {}, so);
  const int kRevs = 40;
  sm::Imu_ m;
  m.header().frame_id("lps_tx1");
  msg::Timing tm;
  int64_t host_minus_hub = 0;
  uint64_t sent = 0, sent_wrong_frame = 0;
  int first_ok = -1;
  for (int k = 0; k < kRevs; ++k) {
    const std::vector<TimedRate> g = src.GyroOfNext(0, GyroSimOptions());
    const SimRevolution r = src.Next(0);
    int64_t last = 0;
    for (const auto& h : r.hits) last = std::max({last, h.t0, h.t1, h.t2});
    if (k == 0) host_minus_hub = HostNowNs() - (g.empty() ? r.hits[0].t0 : g.front().t_ns);
    // Publish once the revolution (and its gyro samples) has happened, on the host clock.
    while (HostNowNs() < last + host_minus_hub) std::this_thread::sleep_for(std::chrono::microseconds(200));
    for (const auto& x : g) {
      const int64_t host = x.t_ns + host_minus_hub;
      m.header().stamp().sec(static_cast<int32_t>(host / 1'000'000'000));
      m.header().stamp().nanosec(static_cast<uint32_t>(host % 1'000'000'000));
      m.angular_velocity().x(x.w.x());
      m.angular_velocity().y(x.w.y());
      m.angular_velocity().z(x.w.z());
      ASSERT_TRUE(imu->write(&m));
      ++sent;
    }
    if (k % 10 == 5) {  // an IMU in another frame: rejected, named in the log, counted
      m.header().frame_id("imu_link");
      ASSERT_TRUE(imu->write(&m));
      m.header().frame_id("lps_tx1");
      ++sent_wrong_frame;
    }
    ASSERT_TRUE(WriteRevolution(w, r, &tm));
    if (first_ok < 0 && node.dds()->ros2()->poses_out() > 0) first_ok = k;
  }
  ASSERT_TRUE(peer.poses.Wait([&](const std::vector<msg::Pose>& v) { return static_cast<int>(v.size()) >= kRevs; }))
      << peer.poses.Copy().size() << " poses";
  ASSERT_GE(first_ok, 0) << "no OK pose: the node never had a hub clock";
  int ok = 0;
  for (const auto& p : peer.poses.Copy()) ok += p.status() == msg::OK;
  EXPECT_GE(ok, kRevs - 3);
  // The node's host - hub is the peer's C plus the smallest delay from a
  // revolution's last hit to the node taking it: never less than C.
  int64_t node_offset = 0;
  ASSERT_TRUE(node.dds()->ros2()->HostMinusHub(1, &node_offset));
  EXPECT_GE(node_offset, host_minus_hub);
  EXPECT_LT(node_offset - host_minus_hub, 20'000'000) << "the clock map is more than 20 ms off";
  RecordProperty("clock_map_bias_us", static_cast<int>((node_offset - host_minus_hub) / 1000));
  const auto h = node.core->health().Snapshot();
  const auto* t1 = h.Find(1);
  ASSERT_TRUE(t1);
  // Best effort on loopback: every sample arrives (a loss would show here).
  EXPECT_EQ(t1->rate_samples_in, sent + sent_wrong_frame);
  EXPECT_EQ(t1->rate_samples_rejected, sent_wrong_frame);
  // Before the clock: unused. After it: used, but for a few at revolution
  // boundaries, placed early by the clock map's bias into the revolution
  // before, already solved: late (about bias / 5 ms per revolution at
  // 200 Hz; the bias grows under a sanitizer).
  const uint64_t after_clock = sent * static_cast<uint64_t>(kRevs - first_ok - 1) / kRevs;
  const uint64_t late_max = test::kSanitizerBuild ? sent / 4 : sent / 10;
  EXPECT_GE(t1->rate_samples_used + late_max, after_clock)
      << "used " << t1->rate_samples_used << ", late " << t1->rate_samples_late << ", unused "
      << t1->rate_samples_unused << " of " << sent << " (first OK pose after revolution " << first_ok << ")";
  EXPECT_LE(t1->rate_samples_late, late_max);
  RecordProperty("imu_sent", static_cast<int>(sent));
  RecordProperty("imu_used", static_cast<int>(t1->rate_samples_used));
  RecordProperty("imu_late", static_cast<int>(t1->rate_samples_late));
  RecordProperty("imu_unused", static_cast<int>(t1->rate_samples_unused));
  RecordProperty("first_ok_revolution", first_ok);
  EXPECT_LE(t1->rate_samples_used + t1->rate_samples_late + t1->rate_samples_unused, sent);
}

}  // namespace
}  // namespace lps::node
