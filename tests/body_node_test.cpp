// The node's body mode (docs/bodies.md "In the node"): BodyCore's checks
// without DDS, then the BodyNode in-process over loopback with simulated
// Crazyflie angles on lps/angles, its lps/body_pose compared with the
// offline tracker (lps::TrackBody) on the same input, and its ROS 2 output.
// Each DDS test case has its own domain (195-199).
#include <lps/lh2_input.h>
#include <lps/lh2_sim.h>
#include <lps/site.h>
#include <lps_node/body_node.h>
#include <lps_node/ros2_body_output.h>

#include <ros2_msgs.h>
#include <ros2_msgsPubSubTypes.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <thread>

namespace lps::node {
namespace {

using eprosima::fastrtps::types::ReturnCode_t;
constexpr int kDomainBase = 195;

// config/crazyflie_lh2.yaml with the simulator's truths: exact hit instants
// and exact stations (no timing error, no floor), its angle noise.
SiteConfig TestSite() {
  SiteConfig s = LoadSite(std::string(LPS_SOURCE_DIR) + "/config/crazyflie_lh2.yaml");
  for (auto& t : s.transmitters) t.sigma_rad = 1e-4;
  s.tracker.hit_time_sigma_s = 0;
  s.tracker.hit_time_jitter_s = 0;
  s.tracker.position_floor_m = 0;
  return s;
}

NodeOptions Opt(int domain) {
  NodeOptions o;
  o.name = "body_node_test";
  o.domain_id = domain;
  o.qos_file = std::string(LPS_SOURCE_DIR) + "/config/lps_qos.xml";
  return o;
}

// A 3 s circle at 1 m/s seen by both stations, angle noise 1e-4 rad, no IMU.
Lh2Input Simulated(const SiteConfig& site) {
  Lh2SimOptions o;
  o.duration_s = 3;
  o.sigma_rad = 1e-4;
  o.seed = 11;
  Lh2Input in = SimulateLh2(site, site.bodies[0], CircleTrajectory(Vec3(0, 0, 1), 0.6, 1.0), o);
  in.imu.clear();
  return in;
}

// The wire form of each revolution (hit instants in integer ns).
std::vector<AnglesSample> ToSamples(const Lh2Input& in, int body_id) {
  std::vector<AnglesSample> out;
  int64_t n = 0;
  for (const AngleRevolution& r : in.revolutions) {
    AnglesSample s;
    s.body_id = body_id;
    s.transmitter_id = r.transmitter;
    s.revolution = n++;
    for (const AngleHit& h : r.hits) s.hits.push_back({h.sensor, h.sweep, h.angle, std::llround(h.t * 1e9)});
    out.push_back(s);
  }
  return out;
}

// The offline tracker's input for the same samples: what the node builds
// from each (t_ns * 1e-9 per hit, the revolution at their mean), no IMU.
Lh2Input Offline(const std::vector<AnglesSample>& samples) {
  Lh2Input in;
  for (const AnglesSample& s : samples) {
    AngleRevolution r;
    r.transmitter = s.transmitter_id;
    double tsum = 0;
    for (const AnglesHitIn& h : s.hits) {
      AngleHit a;
      a.sensor = h.sensor;
      a.sweep = h.sweep;
      a.angle = h.angle_rad;
      a.t = static_cast<double>(h.t_ns) * 1e-9;
      tsum += a.t;
      r.hits.push_back(a);
    }
    r.t = tsum / static_cast<double>(r.hits.size());
    in.revolutions.push_back(r);
  }
  return in;
}

// Samples that are each wrong in one way, for body `body_id` of the site.
std::vector<std::pair<AnglesReject, AnglesSample>> BadSamples(const AnglesSample& good) {
  std::vector<std::pair<AnglesReject, AnglesSample>> bad;
  auto with = [&](AnglesReject r, const std::function<void(AnglesSample*)>& f) {
    AnglesSample s = good;
    f(&s);
    bad.emplace_back(r, s);
  };
  with(AnglesReject::kUnknownBody, [](AnglesSample* s) { s->body_id = 99; });
  with(AnglesReject::kUnknownTransmitter, [](AnglesSample* s) { s->transmitter_id = 7; });
  with(AnglesReject::kSensorOutsideBody, [](AnglesSample* s) { s->hits[1].sensor = 4; });
  with(AnglesReject::kSensorOutsideBody, [](AnglesSample* s) { s->hits[0].sensor = -1; });
  with(AnglesReject::kBadSweep, [](AnglesSample* s) { s->hits[2].sweep = 2; });
  with(AnglesReject::kNonFiniteAngle,
       [](AnglesSample* s) { s->hits[0].angle_rad = std::numeric_limits<double>::quiet_NaN(); });
  with(AnglesReject::kNonFiniteAngle,
       [](AnglesSample* s) { s->hits[3].angle_rad = std::numeric_limits<double>::infinity(); });
  with(AnglesReject::kTooManyHits, [](AnglesSample* s) { s->hits.resize(65, s->hits[0]); });
  with(AnglesReject::kNoHits, [](AnglesSample* s) { s->hits.clear(); });
  return bad;
}

void ExpectSame(const BodyEstimate& e, const BodyPoseOut& p, size_t k) {
  EXPECT_EQ(p.status, e.status) << "revolution " << k << ": " << p.message << " / " << e.message;
  EXPECT_EQ(p.has_pose, e.has_pose) << "revolution " << k;
  EXPECT_EQ(p.t_ns, std::llround(e.t * 1e9)) << "revolution " << k;
  EXPECT_EQ(p.hits_used, e.hits_used) << "revolution " << k;
  EXPECT_EQ(p.hits_rejected, e.hits_rejected) << "revolution " << k;
  if (!e.has_pose) return;
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(p.pose.T[i], e.pose.T[i]) << "revolution " << k;
    EXPECT_EQ(p.v[i], e.v[i]) << "revolution " << k;
    EXPECT_EQ(p.w[i], e.w[i]) << "revolution " << k;
  }
  EXPECT_TRUE(p.pose.C == e.pose.C) << "revolution " << k;
  EXPECT_TRUE(p.cov == e.cov) << "revolution " << k;
}

TEST(BodyCore, EveryRevolutionMatchesTheOfflineTrackerAndBadSamplesLeaveTheTrackAlone) {
  const SiteConfig site = TestSite();
  const std::vector<AnglesSample> samples = ToSamples(Simulated(site), site.bodies[0].id);
  ASSERT_GT(samples.size(), 200u);
  const std::vector<BodyEstimate> offline = TrackBody(Offline(samples), site, site.bodies[0]);
  BodyCore core(site, 64, "lps/angles");
  const auto bad = BadSamples(samples[10]);
  int ok = 0;
  for (size_t k = 0; k < samples.size(); ++k) {
    if (k == 100)  // in the middle of a running track
      for (const auto& [kind, s] : bad) {
        const BodyPoseOut* p = core.Process(s);
        if (kind == AnglesReject::kUnknownBody) {
          EXPECT_EQ(p, nullptr);
          continue;
        }
        ASSERT_NE(p, nullptr) << AnglesRejectName(kind);
        EXPECT_EQ(p->status, SolveStatus::INVALID_INPUT) << AnglesRejectName(kind);
        EXPECT_EQ(p->message.rfind(AnglesRejectName(kind), 0), 0u) << p->message;
        EXPECT_FALSE(p->has_pose);
      }
    const BodyPoseOut* p = core.Process(samples[k]);
    ASSERT_NE(p, nullptr);
    ExpectSame(offline[k], *p, k);
    ok += p->status == SolveStatus::OK;
  }
  EXPECT_GT(ok, static_cast<int>(samples.size()) * 9 / 10);
  EXPECT_EQ(core.rejected(AnglesReject::kUnknownBody), 1u);
  EXPECT_EQ(core.rejected(AnglesReject::kUnknownTransmitter), 1u);
  EXPECT_EQ(core.rejected(AnglesReject::kSensorOutsideBody), 2u);
  EXPECT_EQ(core.rejected(AnglesReject::kBadSweep), 1u);
  EXPECT_EQ(core.rejected(AnglesReject::kNonFiniteAngle), 2u);
  EXPECT_EQ(core.rejected(AnglesReject::kTooManyHits), 1u);
  EXPECT_EQ(core.rejected(AnglesReject::kNoHits), 1u);
  EXPECT_EQ(core.rejected(), bad.size());
  EXPECT_EQ(core.last_unknown_body(), 99);
  EXPECT_EQ(core.samples_in(), samples.size() + bad.size());
  EXPECT_EQ(core.poses_out(), samples.size() + bad.size() - 1);

  // A revolution older than the body's last one.
  AnglesSample old = samples[5];
  const BodyPoseOut* p = core.Process(old);
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->status, SolveStatus::INVALID_INPUT);
  EXPECT_EQ(core.rejected(AnglesReject::kTimeBackwards), 1u);
}

// --- over DDS -------------------------------------------------------------

struct Received {
  std::mutex m;
  std::condition_variable cv;
  std::vector<msg::BodyPose> poses;
  std::vector<geometry_msgs::msg::dds_::PoseWithCovarianceStamped_> ros_poses;
  std::vector<tf2_msgs::msg::dds_::TFMessage_> tf;
};

class BodyPoseL : public dds::DataReaderListener {
 public:
  explicit BodyPoseL(Received* r) : r_(r) {}
  void on_data_available(dds::DataReader* rd) override {
    dds::SampleInfo info;
    while (rd->take_next_sample(&m_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> l(r_->m);
      r_->poses.push_back(m_);
      r_->cv.notify_all();
    }
  }

 private:
  Received* r_;
  msg::BodyPose m_;
};

template <typename T, std::vector<T> Received::*field>
class CollectL : public dds::DataReaderListener {
 public:
  explicit CollectL(Received* r) : r_(r) {}
  void on_data_available(dds::DataReader* rd) override {
    dds::SampleInfo info;
    T m;
    while (rd->take_next_sample(&m, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> l(r_->m);
      (r_->*field).push_back(m);
      r_->cv.notify_all();
    }
  }

 private:
  Received* r_;
};
using RosPoseL = CollectL<geometry_msgs::msg::dds_::PoseWithCovarianceStamped_, &Received::ros_poses>;
using TfL = CollectL<tf2_msgs::msg::dds_::TFMessage_, &Received::tf>;

// The remote side: a receiver writing angles, a user reading body poses.
class Peer {
 public:
  explicit Peer(const NodeOptions& opt) : pl_(&rx) {
    std::string e;
    part_ = LpsParticipant::Create(opt, "body_test_peer", &e);
    EXPECT_TRUE(part_) << e;
    if (!part_) return;
    EXPECT_TRUE(CreateBodyTopics(part_.get(), opt, &topics_, &e)) << e;
    angles_ = part_->CreateWriter(topics_.angles, opt.profiles.timing_writer, nullptr, dds::StatusMask::none(), &e);
    EXPECT_TRUE(angles_) << e;
    poses_ = part_->CreateReader(topics_.body_pose, opt.profiles.pose_reader, &pl_, dds::StatusMask::data_available(),
                                 &e);
    EXPECT_TRUE(poses_) << e;
  }
  // The ROS 2 topics of body `name` (ros2 namespace /lps).
  void SubscribeRos2(const NodeOptions& opt, const std::string& name) {
    std::string e;
    auto* dp = part_->participant();
    dds::TypeSupport pose_ts(new geometry_msgs::msg::dds_::PoseWithCovarianceStamped_PubSubType());
    dds::TypeSupport tf_ts(new tf2_msgs::msg::dds_::TFMessage_PubSubType());
    ASSERT_EQ(pose_ts.register_type(dp), ReturnCode_t::RETCODE_OK);
    ASSERT_EQ(tf_ts.register_type(dp), ReturnCode_t::RETCODE_OK);
    dds::Topic* pt = dp->create_topic(Ros2Options::DdsTopic(RosBodyPoseTopic(opt.ros2, name)),
                                      pose_ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    dds::Topic* tt = dp->create_topic("rt/tf", tf_ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    ASSERT_TRUE(pt && tt);
    ros_pose_ = part_->CreateReader(pt, opt.profiles.pose_reader, &rpl_, dds::StatusMask::data_available(), &e);
    ASSERT_TRUE(ros_pose_) << e;
    tf_ = part_->CreateReader(tt, opt.profiles.pose_reader, &tfl_, dds::StatusMask::data_available(), &e);
    ASSERT_TRUE(tf_) << e;
  }
  ~Peer() { part_.reset(); }

  // Both directions matched with the node (and the ROS 2 readers, if any).
  bool WaitMatched() {
    for (int i = 0; i < 3000; ++i) {
      dds::PublicationMatchedStatus w;
      dds::SubscriptionMatchedStatus r, r2, r3;
      angles_->get_publication_matched_status(w);
      poses_->get_subscription_matched_status(r);
      bool ok = w.current_count >= 1 && r.current_count >= 1;
      if (ros_pose_) {
        ros_pose_->get_subscription_matched_status(r2);
        tf_->get_subscription_matched_status(r3);
        ok = ok && r2.current_count >= 1 && r3.current_count >= 1;
      }
      if (ok) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  void Write(const AnglesSample& s) {
    ToMsg(s, &msg_);
    EXPECT_TRUE(angles_->write(&msg_));
  }
  // Waits (up to 10 s) for n body poses in all.
  bool WaitPoses(size_t n) {
    std::unique_lock<std::mutex> l(rx.m);
    return rx.cv.wait_for(l, std::chrono::seconds(10), [&] { return rx.poses.size() >= n; });
  }

  Received rx;

 private:
  BodyPoseL pl_;
  RosPoseL rpl_{&rx};
  TfL tfl_{&rx};
  std::unique_ptr<LpsParticipant> part_;
  BodyTopics topics_;
  dds::DataWriter* angles_ = nullptr;
  dds::DataReader* poses_ = nullptr;
  dds::DataReader* ros_pose_ = nullptr;
  dds::DataReader* tf_ = nullptr;
  msg::Angles msg_;
};

// Waits until the node's side of both matches is there too (up to 30 s):
// its angles reader has the peer's writer and its pose writer the peer's
// reader. A match is seen on each side on its own; a sample sent before the
// receiving side has matched is not delivered (slow builds showed it).
bool WaitNodeMatched(BodyNode& node) {
  for (int i = 0; i < 3000; ++i) {
    dds::SubscriptionMatchedStatus in;
    dds::PublicationMatchedStatus out;
    node.angles_reader()->get_subscription_matched_status(in);
    node.pose_writer()->get_publication_matched_status(out);
    bool ros = true;
    if (node.ros2()) {
      dds::PublicationMatchedStatus p, t;
      node.ros2()->tf_writer()->get_publication_matched_status(t);
      ros = t.current_count >= 1;
      for (const auto& b : node.core().site().bodies) {
        dds::DataWriter* w = node.ros2()->pose_writer(b.id);
        if (!w) continue;
        w->get_publication_matched_status(p);
        ros = ros && p.current_count >= 1;
      }
    }
    if (in.current_count >= 1 && out.current_count >= 1 && ros) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

// Waits until the node has taken n samples (up to 10 s).
bool WaitTaken(const BodyNode& node, uint64_t n) {
  for (int i = 0; i < 1000 && node.core().samples_in() < n; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  return node.core().samples_in() >= n;
}

TEST(BodyNodeDds, EveryRevolutionGetsOneBodyPoseEqualToTheOfflineTracker) {
  const NodeOptions opt = Opt(kDomainBase + 0);
  const SiteConfig site = TestSite();
  const std::vector<AnglesSample> samples = ToSamples(Simulated(site), site.bodies[0].id);
  const std::vector<BodyEstimate> offline = TrackBody(Offline(samples), site, site.bodies[0]);
  std::string e;
  auto node = BodyNode::Create(opt, site, &e);
  ASSERT_TRUE(node) << e;
  ASSERT_TRUE(node->StartInput(&e)) << e;
  Peer peer(opt);
  ASSERT_TRUE(peer.WaitMatched());
  ASSERT_TRUE(WaitNodeMatched(*node));

  // One sample at a time: each pose (or, for an unknown body, the node's
  // count) is in before the next sample goes out, so the k-th pose is the
  // k-th sample's.
  const auto bad = BadSamples(samples[10]);
  std::vector<int> expected;  // index into samples of each pose, -1 - b for bad sample b
  uint64_t sent = 0;
  auto send = [&](const AnglesSample& s, int tag, bool gives_pose) {
    peer.Write(s);
    ++sent;
    if (gives_pose) {
      expected.push_back(tag);
      ASSERT_TRUE(peer.WaitPoses(expected.size())) << "no pose for sample " << sent;
    } else {
      ASSERT_TRUE(WaitTaken(*node, sent)) << "sample " << sent << " not taken";
    }
  };
  for (size_t k = 0; k < samples.size(); ++k) {
    if (k == 100)
      for (size_t b = 0; b < bad.size(); ++b) {
        send(bad[b].second, -1 - static_cast<int>(b), bad[b].first != AnglesReject::kUnknownBody);
        if (HasFatalFailure()) return;
      }
    send(samples[k], static_cast<int>(k), true);
    if (HasFatalFailure()) return;
  }
  node->StopInput();

  std::lock_guard<std::mutex> l(peer.rx.m);
  ASSERT_EQ(peer.rx.poses.size(), expected.size());
  int ok = 0, compared = 0;
  for (size_t i = 0; i < expected.size(); ++i) {
    const msg::BodyPose& m = peer.rx.poses[i];
    EXPECT_EQ(m.body_id(), site.bodies[0].id);
    if (expected[i] < 0) {
      const auto& [kind, s] = bad[static_cast<size_t>(-1 - expected[i])];
      EXPECT_EQ(m.status(), msg::INVALID_INPUT) << AnglesRejectName(kind);
      EXPECT_EQ(m.message().to_string().rfind(AnglesRejectName(kind), 0), 0u) << m.message().to_string();
      continue;
    }
    const size_t k = static_cast<size_t>(expected[i]);
    const BodyEstimate& est = offline[k];
    EXPECT_EQ(static_cast<int>(m.status()), static_cast<int>(est.status)) << "revolution " << k << ": "
                                                                          << m.message().to_string();
    EXPECT_EQ(m.transmitter_id(), samples[k].transmitter_id);
    EXPECT_EQ(m.t_ns(), std::llround(est.t * 1e9));
    EXPECT_EQ(m.hits_used(), est.hits_used);
    EXPECT_EQ(m.hits_rejected(), est.hits_rejected);
    if (!est.has_pose) continue;
    ++compared;
    ok += m.status() == msg::OK;
    // Bit-identical is what the node does; 1e-9 m is the requirement.
    EXPECT_NEAR(m.position().x(), est.pose.T.x(), 1e-9) << "revolution " << k;
    EXPECT_NEAR(m.position().y(), est.pose.T.y(), 1e-9) << "revolution " << k;
    EXPECT_NEAR(m.position().z(), est.pose.T.z(), 1e-9) << "revolution " << k;
    EXPECT_EQ(m.position().x(), est.pose.T.x()) << "revolution " << k;
    const Eigen::Quaterniond q = est.pose.Quaternion();
    EXPECT_EQ(m.orientation().w(), q.w());
    EXPECT_EQ(m.orientation().x(), q.x());
    EXPECT_EQ(m.orientation().y(), q.y());
    EXPECT_EQ(m.orientation().z(), q.z());
    EXPECT_EQ(m.velocity().x(), est.v.x());
    EXPECT_EQ(m.angular_velocity().z(), est.w.z());
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) EXPECT_EQ(m.covariance()[static_cast<size_t>(6 * r + c)], est.cov(r, c));
  }
  EXPECT_GT(ok, static_cast<int>(samples.size()) * 9 / 10);
  EXPECT_GT(compared, 0);
  EXPECT_EQ(node->core().rejected(AnglesReject::kUnknownBody), 1u);
  EXPECT_EQ(node->core().rejected(AnglesReject::kSensorOutsideBody), 2u);
  EXPECT_EQ(node->core().rejected(), bad.size());
  EXPECT_EQ(node->pose_writes_failed(), 0u);
}

TEST(BodyNodeDds, Ros2PoseAndTfForEveryOkPose) {
  NodeOptions opt = Opt(kDomainBase + 1);
  opt.ros2.enabled = true;
  const SiteConfig site = TestSite();
  std::vector<AnglesSample> samples = ToSamples(Simulated(site), site.bodies[0].id);
  samples.resize(60);
  const std::vector<BodyEstimate> offline = TrackBody(Offline(samples), site, site.bodies[0]);
  std::string e;
  auto node = BodyNode::Create(opt, site, &e);
  ASSERT_TRUE(node) << e;
  ASSERT_TRUE(node->ros2());
  ASSERT_TRUE(node->StartInput(&e)) << e;
  Peer peer(opt);
  peer.SubscribeRos2(opt, site.bodies[0].name);
  ASSERT_TRUE(peer.WaitMatched());
  ASSERT_TRUE(WaitNodeMatched(*node));
  std::vector<size_t> ok;
  for (size_t k = 0; k < samples.size(); ++k) {
    peer.Write(samples[k]);
    ASSERT_TRUE(peer.WaitPoses(k + 1)) << "no pose for sample " << k;
    if (offline[k].status == SolveStatus::OK) ok.push_back(k);
  }
  ASSERT_FALSE(ok.empty());
  {
    // The ROS 2 messages of the last OK pose follow its body pose.
    std::unique_lock<std::mutex> l(peer.rx.m);
    ASSERT_TRUE(peer.rx.cv.wait_for(l, std::chrono::seconds(10), [&] {
      return peer.rx.ros_poses.size() >= ok.size() && peer.rx.tf.size() >= ok.size();
    }));
  }
  node->StopInput();
  std::lock_guard<std::mutex> l(peer.rx.m);
  EXPECT_EQ(peer.rx.ros_poses.size(), ok.size());
  EXPECT_EQ(peer.rx.tf.size(), ok.size());
  EXPECT_EQ(node->ros2()->poses_out(), ok.size());
  for (size_t i = 0; i < ok.size() && i < peer.rx.ros_poses.size() && i < peer.rx.tf.size(); ++i) {
    const BodyEstimate& est = offline[ok[i]];
    const auto& p = peer.rx.ros_poses[i];
    EXPECT_EQ(p.header().frame_id(), opt.ros2.frame_id);
    EXPECT_EQ(p.pose().pose().position().x(), est.pose.T.x());
    EXPECT_EQ(p.pose().pose().position().z(), est.pose.T.z());
    EXPECT_EQ(p.pose().pose().orientation().w(), est.pose.Quaternion().w());
    EXPECT_EQ(p.pose().covariance()[0], est.cov(0, 0));
    ASSERT_EQ(peer.rx.tf[i].transforms().size(), 1u);
    const auto& t = peer.rx.tf[i].transforms()[0];
    EXPECT_EQ(t.child_frame_id(), site.bodies[0].name);
    EXPECT_EQ(t.header().frame_id(), opt.ros2.frame_id);
    EXPECT_EQ(t.transform().translation().y(), est.pose.T.y());
  }
}

}  // namespace
}  // namespace lps::node
