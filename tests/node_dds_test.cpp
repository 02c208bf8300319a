// In-process DDS tests of the node over loopback: NodeCore + DdsNode
// in this process, a test participant publishing simulated timings in real
// time and reading poses and health. Each test case has its own DDS domain.
// One test runs the real lps_node binary (SIGHUP reload, SIGTERM shutdown).
#include <lps_node/dds_node.h>
#include <lps_node/node_core.h>
#include <lps_node/sim_source.h>

#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include "sanitizer_build.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <set>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <thread>

namespace lps::node {
namespace {

using eprosima::fastrtps::types::ReturnCode_t;

// Domain ids 160-169 are this test's (other suites use other ranges).
constexpr int kDomainBase = 160;

const char* kPlanes = R"(
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
)";

std::string Yaml(const std::string& chain1, const std::string& chain2, int domain, const std::string& extra2 = "",
                 const std::string& top = "", const std::string& estimator = "") {
  // estimator "" leaves tracking: out, so the node serves with the default
  // estimator, the tracker: the first OK pose of a track is its
  // third revolution. The tests that check which chain served each pose
  // (reloads that swap chains) pass "chain", the single-revolution chain.
  std::string y = top + "plugin_dir: " + std::string(LPS_PLUGIN_DIR) + "\n" +
                  (estimator.empty() ? std::string() : "tracking:\n  estimator: " + estimator + "\n") +
                  "transmitters:\n";
  y += "  - id: 1\n    rev_per_s: 30\n" + std::string(kPlanes) + "    chain: " + chain1 + "\n";
  y += "  - id: 2\n    rev_per_s: 30\n" + std::string(kPlanes) + "    chain: " + chain2 + "\n" + extra2;
  y += R"(landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
  - {id: 4, x: 4.724948, y: 4.671676, z: 2.144130}
  - {id: 5, x: 4.719113, y: 5.831355, z: 2.150470}
  - {id: 6, x: 6.604870, y: 6.478240, z: 1.601700}
node:
  name: test_node
  qos_file: )" + std::string(LPS_SOURCE_DIR) + R"(/config/lps_qos.xml
  domain_id: )" + std::to_string(domain) + R"(
  health_period_s: 0.2
  queue_depth: 4
  max_hits: 8
  log_level: warn
)";
  return y;
}

// With the tracker, revolutions 0 and 1 of a track are not OK (converging).
constexpr int kTrackStart = 2;

// Chains that solve every revolution of these tests (the closed form alone is
// a seed: it flags most poses HIGH_RESIDUAL).
const std::string kChainA = "[closed_form_3pt, ml_refine]";
const std::string kChainB = "[linear_lsq, ml_refine]";
const std::string kChainC = "[penalty_lm, ml_refine]";
std::string ChainString(const std::string& list) {
  std::string s;
  for (char c : list)
    if (c == ',') s += '>';
    else if (c != '[' && c != ']' && c != ' ') s += c;
  return s;
}

// A transmitter standing still: every chain solves it (the solver tests cover motion).
SimSourceOptions Static() {
  SimSourceOptions o;
  o.speed = 0;
  o.weave_deg = 0;
  return o;
}

// "a!HIGH_RESIDUAL>b" -> "a>b": the stages that ran, without their statuses.
std::string StripStatuses(const std::string& chain) {
  std::string s;
  bool skip = false;
  for (char c : chain) {
    if (c == '!') skip = true;
    else if (c == '>') skip = false;
    if (!skip) s += c;
  }
  return s;
}

Config Cfg(const std::string& text) { return ParseConfig(text, std::string(LPS_SOURCE_DIR) + "/config/test.yaml"); }

struct Received {
  std::mutex m;
  std::condition_variable cv;
  std::map<std::pair<int, int64_t>, msg::Pose> poses;  // by (transmitter, sweep)
  std::vector<msg::Pose> all;
  msg::Health health;                       // the newest sample (any page)
  std::map<uint32_t, msg::Health> health_pages;  // the newest sample of each page
  int health_samples = 0;
};

class PoseL : public dds::DataReaderListener {
 public:
  explicit PoseL(Received* r) : r_(r) {}
  void on_data_available(dds::DataReader* rd) override {
    dds::SampleInfo info;
    while (rd->take_next_sample(&m_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> l(r_->m);
      r_->poses[{m_.transmitter_id(), m_.sweep()}] = m_;
      r_->all.push_back(m_);
      r_->cv.notify_all();
    }
  }

 private:
  Received* r_;
  msg::Pose m_;
};

class HealthL : public dds::DataReaderListener {
 public:
  explicit HealthL(Received* r) : r_(r) {}
  void on_data_available(dds::DataReader* rd) override {
    dds::SampleInfo info;
    while (rd->take_next_sample(&m_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      std::lock_guard<std::mutex> l(r_->m);
      r_->health = m_;
      r_->health_pages[m_.page()] = m_;
      ++r_->health_samples;
      r_->cv.notify_all();
    }
  }

 private:
  Received* r_;
  msg::Health m_;
};

// The remote side: a "hub" writing timings, a user reading poses and health.
class Peer {
 public:
  explicit Peer(const NodeOptions& opt) : pl_(&rx), hl_(&rx) {
    std::string e;
    part_ = LpsParticipant::Create(opt, "test_peer", &e);
    EXPECT_TRUE(part_) << e;
    if (!part_) return;
    writer = part_->CreateWriter(part_->timing(), opt.profiles.timing_writer, nullptr, dds::StatusMask::none(), &e);
    EXPECT_TRUE(writer) << e;
    pose_reader_ = part_->CreateReader(part_->pose(), opt.profiles.pose_reader, &pl_, dds::StatusMask::all(), &e);
    EXPECT_TRUE(pose_reader_) << e;
    health_reader_ = part_->CreateReader(part_->health(), opt.profiles.health_reader, &hl_, dds::StatusMask::all(), &e);
    EXPECT_TRUE(health_reader_) << e;
  }
  ~Peer() {
    if (!part_) return;
    part_->Delete(rate_writer_);
    part_->Delete(pose_reader_);
    part_->Delete(health_reader_);
  }
  // Waits until the node's reader and writer are matched with ours. Our side
  // matching is not enough: the timing and pose readers are BEST_EFFORT
  // (config/lps_qos.xml), so a sample written before the other side has
  // matched too is dropped, not repaired. With the node in this process
  // (node != nullptr) its side is checked as well.
  bool WaitMatched(DdsNode* node = nullptr) {
    for (int i = 0; i < 500; ++i) {
      dds::PublicationMatchedStatus pm, node_pm;
      dds::SubscriptionMatchedStatus sm, node_sm;
      writer->get_publication_matched_status(pm);
      pose_reader_->get_subscription_matched_status(sm);
      if (node) {
        node->pose_writer()->get_publication_matched_status(node_pm);
        node->timing_reader()->get_subscription_matched_status(node_sm);
      }
      if (pm.current_count > 0 && sm.current_count > 0 &&
          (!node || (node_pm.current_count > 0 && node_sm.current_count > 0)))
        return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  void Write(const TimingSample& s) {
    ToMsg(s, &m_);
    EXPECT_TRUE(writer->write(&m_));
  }
  // A gyro writer on <prefix>rate (created on first use), matched with the
  // node's gyro reader (bounded wait).
  bool WaitRateMatched(DdsNode* node, const NodeOptions& opt) {
    std::string e;
    if (!rate_writer_) rate_writer_ = part_->CreateRateWriter(opt.profiles.rate_writer, &e);
    if (!rate_writer_ || !node->rate_reader()) return false;
    for (int i = 0; i < 500; ++i) {
      dds::PublicationMatchedStatus pm;
      dds::SubscriptionMatchedStatus sm;
      rate_writer_->get_publication_matched_status(pm);
      node->rate_reader()->get_subscription_matched_status(sm);
      if (pm.current_count > 0 && sm.current_count > 0) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  void WriteRate(const RateBatch& b) {
    ToMsg(b, &rm_);
    EXPECT_TRUE(rate_writer_->write(&rm_));
  }
  // Waits (bounded) for a pose of (tx, sweep).
  bool WaitPose(int tx, int64_t sweep, double seconds = 5) {
    std::unique_lock<std::mutex> l(rx.m);
    return rx.cv.wait_for(l, std::chrono::duration<double>(seconds), [&] { return rx.poses.count({tx, sweep}) > 0; });
  }
  // Waits (bounded) for a health sample satisfying pred.
  template <class F>
  bool WaitHealth(F pred, double seconds = 5) {
    std::unique_lock<std::mutex> l(rx.m);
    return rx.cv.wait_for(l, std::chrono::duration<double>(seconds), [&] { return rx.health_samples > 0 && pred(rx.health); });
  }

  Received rx;
  dds::DataWriter* writer = nullptr;

 private:
  PoseL pl_;
  HealthL hl_;
  std::unique_ptr<LpsParticipant> part_;
  dds::DataReader* pose_reader_ = nullptr;
  dds::DataReader* health_reader_ = nullptr;
  dds::DataWriter* rate_writer_ = nullptr;
  msg::Timing m_;
  msg::Rate rm_;
};

// lps_node in this process.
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

TimingSample ToSample(const SimRevolution& r) {
  TimingSample s;
  s.transmitter_id = r.transmitter_id;
  s.sweep = r.sweep;
  s.source_stamp_ns = HostNowNs();
  s.hits = r.hits;
  return s;
}

// Publishes `n` revolutions of every transmitter of src in real time (each
// at its own rate), calling edit(sample) before writing.
template <class Edit>
std::vector<SimRevolution> PublishRealTime(Peer& peer, SimSource& src, int n, Edit edit) {
  std::vector<SimRevolution> out;
  const double t_first = src.NextTime(src.Earliest());
  const auto start = std::chrono::steady_clock::now();
  std::vector<int> done(src.size(), 0);
  for (;;) {
    size_t i = src.Earliest();
    bool all = true;
    for (size_t k = 0; k < src.size(); ++k) all &= done[k] >= n;
    if (all) break;
    if (done[i] >= n) {
      src.Next(i);
      continue;
    }
    const double t = src.NextTime(i) - t_first + src.period_s(i);
    std::this_thread::sleep_until(start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                              std::chrono::duration<double>(t)));
    SimRevolution r = src.Next(i);
    TimingSample s = ToSample(r);
    edit(s);
    peer.Write(s);
    out.push_back(std::move(r));
    ++done[i];
  }
  return out;
}
std::vector<SimRevolution> PublishRealTime(Peer& peer, SimSource& src, int n) {
  return PublishRealTime(peer, src, n, [](TimingSample&) {});
}

// ------------------------------------------------------------------------
TEST(NodeDds, EndToEndTwoTransmittersTwoChainsMatchOffline) {
  // Moving transmitters (CircleWeave, 0.2 m/s), served by the default
  // tracker, seeded by two chains (the refinement estimating the motion
  // jointly; transmitter 2 runs an extra Levenberg-Marquardt stage).
  const std::string chain1 = "[closed_form_3pt, ml_refine]", chain2 = "[closed_form_3pt, penalty_lm, ml_refine]";
  const Config cfg = Cfg(Yaml(chain1, chain2, kDomainBase + 0, "", "solver_options:\n  ml_refine: {motion: joint}\n"));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  ASSERT_TRUE(peer.WaitMatched(node.dds()));

  constexpr int kRevs = 320;
  SimSourceOptions so;
  so.seed = 7;
  SimSource src(cfg, {}, so);
  const auto revs = PublishRealTime(peer, src, kRevs);
  ASSERT_EQ(revs.size(), 2u * kRevs);
  ASSERT_TRUE(peer.WaitPose(1, kRevs - 1));
  ASSERT_TRUE(peer.WaitPose(2, kRevs - 1));

  // The same revolutions solved offline by the same chains.
  std::map<int, std::unique_ptr<Pipeline>> offline;
  for (const auto& t : cfg.transmitters) {
    std::string e;
    offline[t.calib.id] = Pipeline::Create(test::Plugins(), t, cfg, &e);
    ASSERT_TRUE(offline[t.calib.id]) << e;
  }
  std::map<int, double> worst_offline;
  std::map<std::pair<int, int64_t>, SolveResult> off;
  for (const auto& r : revs) {
    Pipeline& p = *offline[r.transmitter_id];
    std::vector<Observation> obs;
    for (const auto& h : r.hits) {
      Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = cfg.landmarks.Find(h.receiver_id)->p;
      std::string e;
      ASSERT_TRUE(TimingToAngles(h, p.calib().omega, &o.theta[0], &o.theta[1], &e)) << e;
      obs.push_back(o);
    }
    SolveResult res;
    std::string stages;
    p.Solve(obs.data(), static_cast<int>(obs.size()), p.calib().omega, 1e-9 * static_cast<double>(r.t0 - revs[0].t0),
            &res, &stages);
    if (res.status == SolveStatus::OK)
      worst_offline[r.transmitter_id] = std::max(worst_offline[r.transmitter_id], (res.pose.T - r.truth.T).norm());
    off[{r.transmitter_id, r.sweep}] = res;
  }

  std::lock_guard<std::mutex> l(peer.rx.m);
  std::map<int, int> ok, same_status;
  std::map<int, std::map<std::string, int>> node_status, offline_status;
  for (const auto& [k, res] : off) ++offline_status[k.first][ToString(res.status)];
  for (const auto& r : revs) {
    auto it = peer.rx.poses.find({r.transmitter_id, r.sweep});
    if (it == peer.rx.poses.end()) continue;
    ++node_status[r.transmitter_id][StatusName(it->second.status())];
    same_status[r.transmitter_id] += StatusName(it->second.status()) == std::string(ToString(off[{r.transmitter_id, r.sweep}].status));
    if (it->second.status() != msg::OK) continue;
    const msg::Pose& m = it->second;
    const Pose p = PoseOf(m);
    // Within the accuracy the chain achieves offline on the same data.
    EXPECT_LE((p.T - r.truth.T).norm(), worst_offline[r.transmitter_id] * (1 + 1e-6) + 1e-9)
        << "tx " << r.transmitter_id << " sweep " << r.sweep;
    // Served by the tracker (the default estimator); the chains only seed it.
    EXPECT_EQ(StripStatuses(m.chain().to_string()), "tracker") << "tx " << r.transmitter_id << " sweep " << r.sweep;
    EXPECT_EQ(m.hits_rejected(), (off[{r.transmitter_id, r.sweep}].hits_rejected))
        << "tx " << r.transmitter_id << " sweep " << r.sweep;
    EXPECT_GT(m.solve_ns(), 0);
    EXPECT_GE(m.receivers_used(), 3);
    EXPECT_GT(m.covariance()[0], 0.0);
    ++ok[r.transmitter_id];
  }
  for (int id : {1, 2}) {
    std::string st;
    for (const auto& [n, c] : node_status[id]) st += " " + n + "=" + std::to_string(c);
    st += "; offline:";
    for (const auto& [n, c] : offline_status[id]) st += " " + n + "=" + std::to_string(c);
    // Under a sanitizer the node runs several times slower and a few
    // revolutions arrive late or not at all (lost to DDS, counted); what is
    // received must still match the offline result.
    const int need = test::kSanitizerBuild ? kRevs * 95 / 100 : kRevs * 99 / 100;
    EXPECT_GE(ok[id], need) << "transmitter " << id << ":" << st;
    EXPECT_GE(same_status[id], need) << "transmitter " << id << ":" << st;
    RecordProperty("ok_poses_tx" + std::to_string(id), ok[id]);
  }
  // Every pose solved went out: the pose writer refused none (two workers
  // write at once here; Fast DDS's key hashing is not thread-safe, dds_node.h).
  EXPECT_EQ(node.dds()->PoseWritesFailed(), 0u);
  const auto h = node.core->health().Snapshot();
  EXPECT_EQ(h.samples_in, 2u * kRevs);
  EXPECT_EQ(h.rejected, 0u);
  EXPECT_EQ(h.Find(2)->chain, ChainString(chain2));
  EXPECT_GT(h.Find(1)->solve_ns_p50, 0);

  // The node's own latency split (logged by lps_node at exit): every pose
  // (all were solved: nothing rejected), with the hop into the node (the peer
  // stamps source_stamp_ns on this host's clock).
  const std::string lat = node.dds()->LatencySummary();
  EXPECT_NE(lat.find("latency of the last " + std::to_string(h.poses_out) + " solved poses: inside the node"),
            std::string::npos)
      << lat;
  EXPECT_NE(lat.find("; source stamp -> taken (same-host clocks only) p50 "), std::string::npos) << lat;
}

TEST(NodeDds, BadSamplesGiveInvalidInputPosesAndHealthWhileTheOtherTransmitterWorks) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB, kDomainBase + 1));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  ASSERT_TRUE(peer.WaitMatched(node.dds()));
  EXPECT_EQ(node.dds()->LatencySummary(), "");  // no pose solved yet
  // Transmitter 2's sweeps 3, 6, 9, ... are broken, one kind after the other.
  const std::vector<std::pair<std::string, std::function<void(TimingSample&)>>> kinds = {
      {"UNKNOWN_RECEIVER", [](TimingSample& s) { s.hits[0].receiver_id = 77; }},
      {"DUPLICATE_RECEIVER", [](TimingSample& s) { s.hits[1].receiver_id = s.hits[0].receiver_id; }},
      {"TIME_OUT_OF_RANGE", [](TimingSample& s) { s.hits[0].t1 = s.hits[0].t0 - 10; }},
      {"TIME_OUT_OF_RANGE", [](TimingSample& s) { s.hits[0].t2 = s.hits[0].t0 + 40000000; }},
      {"BAD_TIMESTAMP", [](TimingSample& s) { s.hits[0].t0 = 0; }},
      {"BAD_TIMESTAMP", [](TimingSample& s) { s.hits[0].t1 = 9000000000000000000LL; }},
      {"TOO_MANY_HITS", [](TimingSample& s) { s.hits.resize(9, s.hits[0]); }},  // node.max_hits: 8
      // More hits than any solver takes (64): these reach the validator (the
      // wire bound is 256) instead of being dropped inside Fast DDS.
      {"TOO_MANY_HITS", [](TimingSample& s) { s.hits.resize(65, s.hits[0]); }},
      {"TOO_MANY_HITS", [](TimingSample& s) { s.hits.resize(256, s.hits[0]); }},
      {"UNKNOWN_TRANSMITTER", [](TimingSample& s) { s.transmitter_id = 9; }},
  };
  std::map<int64_t, std::string> broken;
  SimSource src(cfg, {}, Static());
  const int n = static_cast<int>(3 * kinds.size() + 6);
  PublishRealTime(peer, src, n, [&](TimingSample& s) {
    if (s.transmitter_id != 2 || s.sweep % 3 != 0 || s.sweep == 0) return;
    const size_t k = static_cast<size_t>(s.sweep / 3 - 1);
    if (k >= kinds.size()) return;
    kinds[k].second(s);
    broken[s.sweep] = kinds[k].first;
  });
  ASSERT_EQ(broken.size(), kinds.size());
  ASSERT_TRUE(peer.WaitPose(1, n - 1));
  ASSERT_TRUE(peer.WaitPose(2, n - 1));
  ASSERT_TRUE(peer.WaitHealth([&](const msg::Health& h) { return h.rejected() >= kinds.size(); }));
  std::lock_guard<std::mutex> l(peer.rx.m);
  for (int64_t k = 0; k < n; ++k) {
    ASSERT_TRUE(peer.rx.poses.count({1, k})) << "tx 1 sweep " << k;
    if (k >= kTrackStart) {
      EXPECT_EQ((peer.rx.poses[{1, k}].status()), msg::OK) << "tx 1 sweep " << k;
    }
    auto b = broken.find(k);
    if (b != broken.end() && b->second == "UNKNOWN_TRANSMITTER") {
      // Counted only: no pose (and so no pose instance) for an unconfigured id.
      EXPECT_FALSE(peer.rx.poses.count({9, k}));
      EXPECT_FALSE(peer.rx.poses.count({2, k}));
      continue;
    }
    const int tx = 2;
    ASSERT_TRUE(peer.rx.poses.count({tx, k})) << "tx " << tx << " sweep " << k;
    const msg::Pose& p = peer.rx.poses[{tx, k}];
    if (b == broken.end()) {
      if (k >= kTrackStart) {
        EXPECT_EQ(p.status(), msg::OK) << "tx 2 sweep " << k << ": " << p.message();
      }
    } else {
      EXPECT_EQ(p.status(), msg::INVALID_INPUT) << b->second;
      EXPECT_NE(p.message().to_string().find(b->second), std::string::npos) << p.message();
    }
  }
  const msg::Health& h = peer.rx.health;
  EXPECT_EQ(h.node_name().to_string(), "test_node");
  EXPECT_EQ(h.rejected(), kinds.size());
  EXPECT_EQ(h.rejected_unknown_transmitter(), 1u);
  EXPECT_EQ(h.last_unknown_transmitter(), 9);
  const msg::TransmitterHealth* t2 = nullptr;
  const msg::TransmitterHealth* t1 = nullptr;
  for (const auto& t : h.transmitters()) (t.transmitter_id() == 2 ? t2 : t1) = &t;
  ASSERT_TRUE(t1 && t2);
  EXPECT_EQ(t1->rejected(), 0u);
  EXPECT_EQ(t2->rejected(), kinds.size() - 1);
  EXPECT_EQ(t2->rejected_unknown_receiver(), 1u);
  EXPECT_EQ(t2->rejected_duplicate_receiver(), 1u);
  EXPECT_EQ(t2->rejected_time_out_of_range(), 2u);
  EXPECT_EQ(t2->rejected_bad_timestamp(), 2u);
  EXPECT_EQ(t2->rejected_too_many_hits(), 3u);
  EXPECT_EQ(t2->poses_invalid_input(), kinds.size() - 1);
  EXPECT_NE(t2->last_reject().to_string().find("TOO_MANY_HITS"), std::string::npos);
}

TEST(NodeDds, PausingThePublisherCountsDeadlineMissesAndResumingRestoresPoses) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB, kDomainBase + 2));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  ASSERT_TRUE(peer.WaitMatched(node.dds()));
  SimSource src(cfg, {}, Static());
  PublishRealTime(peer, src, 15);
  ASSERT_TRUE(peer.WaitPose(2, 14));
  const auto before = node.core->health().Snapshot();
  // Pause: the rotors keep turning (15 revolutions, 0.5 s) but nothing is published.
  for (int k = 0; k < 15; ++k)
    for (size_t i = 0; i < src.size(); ++i) src.Next(i);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto paused = node.core->health().Snapshot();
  for (int id : {1, 2}) {
    // 0.5 s without data at a 50 ms deadline: about ten misses per instance, both directions.
    EXPECT_GE(paused.Find(id)->requested_deadline_missed, before.Find(id)->requested_deadline_missed + 3) << id;
    EXPECT_GE(paused.Find(id)->offered_deadline_missed, before.Find(id)->offered_deadline_missed + 3) << id;
  }
  ASSERT_TRUE(peer.WaitHealth([&](const msg::Health& h) {
    return h.requested_deadline_missed() >= paused.requested_deadline_missed &&
           h.offered_deadline_missed() >= paused.offered_deadline_missed;
  }));
  // Resume.
  const auto revs = PublishRealTime(peer, src, 15);
  ASSERT_TRUE(peer.WaitPose(1, revs.back().sweep));
  ASSERT_TRUE(peer.WaitPose(2, revs.back().sweep));
  // 0.5 s without data is a gap for the tracker (max_gap_s): it may start a
  // new track, whose first OK pose is its third revolution; no wrong OK pose.
  std::lock_guard<std::mutex> l(peer.rx.m);
  std::map<int, int> index;
  for (const auto& r : revs) {
    ASSERT_TRUE(peer.rx.poses.count({r.transmitter_id, r.sweep}));
    const msg::Pose& p = peer.rx.poses[{r.transmitter_id, r.sweep}];
    if (index[r.transmitter_id]++ >= kTrackStart) {
      EXPECT_EQ(p.status(), msg::OK) << r.sweep << " " << p.message();
    }
    if (p.status() == msg::OK) {
      EXPECT_LT((PoseOf(p).T - r.truth.T).norm(), 0.01) << r.sweep;
    }
  }
}

TEST(NodeDds, RuntimeChainSwapTakesEffectOnTheNextRevolutionAndBadConfigKeepsTheOld) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB, kDomainBase + 3, "", "", "chain"));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  ASSERT_TRUE(peer.WaitMatched(node.dds()));
  SimSource src(cfg, {}, Static());
  auto phase = [&](int n) {
    const auto revs = PublishRealTime(peer, src, n);
    EXPECT_TRUE(peer.WaitPose(1, revs.back().sweep));
    EXPECT_TRUE(peer.WaitPose(2, revs.back().sweep));
    return revs;
  };
  const std::string second = kChainC;
  phase(10);
  std::string e;
  ASSERT_TRUE(node.core->Reload(Cfg(Yaml(kChainA, second, kDomainBase + 3, "", "", "chain")), &e)) << e;
  const auto after_swap = phase(10);
  EXPECT_FALSE(node.core->Reload(Cfg(Yaml(kChainA, "[not_a_solver]", kDomainBase + 3, "", "", "chain")), &e));
  EXPECT_NE(e.find("not_a_solver"), std::string::npos) << e;
  const auto after_bad = phase(10);
  std::lock_guard<std::mutex> l(peer.rx.m);
  int missing = 0;
  for (int64_t k = 0; k < 30; ++k) {
    // Under a sanitizer a pose can be lost to the slowed-down DDS path (at
    // most 3 of the 60): a missing pose is counted, a received one must
    // carry the right chain.
    if (test::kSanitizerBuild && (!peer.rx.poses.count({1, k}) || !peer.rx.poses.count({2, k}))) {
      ++missing;
      continue;
    }
    EXPECT_EQ((peer.rx.poses[{1, k}].chain().to_string()), ChainString(kChainA)) << k;
    const std::string want = k < 10 ? ChainString(kChainB) : ChainString(second);
    EXPECT_EQ((peer.rx.poses[{2, k}].chain().to_string()), want) << "tx 2 sweep " << k;
    EXPECT_EQ((peer.rx.poses[{2, k}].status()), msg::OK) << k;
  }
  EXPECT_LE(missing, 3);
  EXPECT_EQ(after_swap.front().sweep, 10);
  EXPECT_EQ(after_bad.front().sweep, 20);
}

// The lps_node binary: SIGHUP reloads the file (a bad file is rejected and the
// chain stays), SIGTERM exits cleanly with status 0.
TEST(NodeDds, LpsNodeProcessReloadsOnSighupAndExitsOnSigterm) {
  const int domain = kDomainBase + 4;
  const std::string path = ::testing::TempDir() + "/lps_node_process_test.yaml";
  const std::string second = kChainC;
  std::ofstream(path) << Yaml(kChainA, kChainB, domain, "", "", "chain");
  const Config cfg = LoadConfig(path);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    execl(LPS_BIN_DIR "/lps_node", "lps_node", "--config", path.c_str(), "--log-level", "warn",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  struct Reaper {
    pid_t pid;
    ~Reaper() {
      if (pid > 0) {
        kill(pid, SIGKILL);
        waitpid(pid, nullptr, 0);
      }
    }
  } reaper{pid};
  Peer peer(ParseNodeOptions(cfg));
  ASSERT_TRUE(peer.WaitMatched());  // our side only: the node's first revolutions may be dropped (see WaitMatched)
  SimSource src(cfg, {}, Static());
  auto phase = [&](int n) {
    const auto revs = PublishRealTime(peer, src, n);
    EXPECT_TRUE(peer.WaitPose(2, revs.back().sweep));
    return revs.back().sweep;
  };
  phase(5);
  std::ofstream(path) << Yaml(kChainA, second, domain, "", "", "chain");
  ASSERT_EQ(kill(pid, SIGHUP), 0);
  // The reload is asynchronous: wait (bounded) until health reports it.
  ASSERT_TRUE(peer.WaitHealth([](const msg::Health& h) { return h.reloads_ok() >= 1; }));
  const int64_t last = phase(5);
  std::ofstream(path) << "transmitters: [ {id: 1\n";  // broken YAML
  ASSERT_EQ(kill(pid, SIGHUP), 0);
  ASSERT_TRUE(peer.WaitHealth([](const msg::Health& h) { return h.reloads_failed() >= 1; }));
  // Files that aborted lps_node on SIGHUP: each is rejected, counted, and the node runs on.
  const std::string good = Yaml(kChainA, second, domain, "", "", "chain");
  const std::vector<std::string> malformed = {
      good.substr(0, good.find("node:")) + "node: 5\n",
      "{k: v}: 1\n" + good,
      // (the same twist_window as the original probe's, inside this file's tracking: section)
      [&good] {
        std::string y = good;
        const std::string key = "  estimator: chain\n";
        return y.insert(y.find(key) + key.size(), "  twist_window: 2000000000\n");
      }(),
      good.substr(0, good.find("node:")) + "node:\n  {a: 1}: 2\n",
  };
  for (size_t i = 0; i < malformed.size(); ++i) {
    std::ofstream(path) << malformed[i];
    ASSERT_EQ(kill(pid, SIGHUP), 0);
    const uint64_t want = 2 + i;
    ASSERT_TRUE(peer.WaitHealth([&](const msg::Health& h) { return h.reloads_failed() >= want; }))
        << "malformed file " << i << " not counted (node dead?)";
    ASSERT_EQ(waitpid(pid, nullptr, WNOHANG), 0) << "lps_node died on malformed file " << i;
  }
  const int64_t last2 = phase(5);
  {
    std::lock_guard<std::mutex> l(peer.rx.m);
    const auto first = peer.rx.poses.lower_bound({2, 0});  // the earliest pose of transmitter 2, before the reload
    ASSERT_TRUE(first != peer.rx.poses.end() && first->first.first == 2 && first->first.second < 5);
    EXPECT_EQ(first->second.chain().to_string(), ChainString(kChainB));
    EXPECT_EQ((peer.rx.poses[{2, last}].chain().to_string()), ChainString(second));
    EXPECT_EQ((peer.rx.poses[{2, last2}].chain().to_string()), ChainString(second));
    EXPECT_EQ((peer.rx.poses[{2, last2}].status()), msg::OK);
  }
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  int status = 0;
  pid_t r = 0;
  for (int i = 0; i < 500 && r == 0; ++i) {
    r = waitpid(pid, &status, WNOHANG);
    if (r == 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(r, pid) << "lps_node did not exit within 5 s of SIGTERM";
  reaper.pid = 0;
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

// ------------------------------------------------------------------------ hostile input
// Kills the process if a test hangs (a deadlock would otherwise hold ctest
// until its timeout and leave nothing to read).
class Watchdog {
 public:
  Watchdog(double seconds, const char* what) : what_(what) {
    t_ = std::thread([this, seconds] {
      std::unique_lock<std::mutex> l(m_);
      if (!cv_.wait_for(l, std::chrono::duration<double>(seconds), [this] { return done_; })) {
        std::fprintf(stderr, "WATCHDOG: %s did not finish within %.0f s (deadlock?)\n", what_, seconds);
        std::fflush(stderr);
        std::_Exit(98);
      }
    });
  }
  ~Watchdog() {
    {
      std::lock_guard<std::mutex> l(m_);
      done_ = true;
    }
    cv_.notify_all();
    t_.join();
  }

 private:
  const char* what_;
  std::mutex m_;
  std::condition_variable cv_;
  bool done_ = false;
  std::thread t_;
};

// A second participant writing timings with its own writer (another
// publication handle): a hostile or duplicate source. Its writer takes any
// number of instances (best effort, keep last 1), so a storm of ids reaches
// the node's reader.
class ExtraWriter {
 public:
  ExtraWriter(const NodeOptions& opt, int max_instances) {
    std::string e;
    part_ = LpsParticipant::Create(opt, "test_extra_writer", &e);
    EXPECT_TRUE(part_) << e;
    if (!part_) return;
    pub_ = part_->participant()->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
    dds::DataWriterQos q;
    EXPECT_EQ(pub_->get_datawriter_qos_from_profile(opt.profiles.timing_writer, q), ReturnCode_t::RETCODE_OK);
    q.reliability().kind = dds::BEST_EFFORT_RELIABILITY_QOS;
    q.history().kind = dds::KEEP_LAST_HISTORY_QOS;
    q.history().depth = 1;
    q.resource_limits().max_instances = max_instances;
    q.resource_limits().max_samples = max_instances;
    q.resource_limits().max_samples_per_instance = 1;
    q.resource_limits().allocated_samples = 64;
    q.endpoint().history_memory_policy = eprosima::fastrtps::rtps::DYNAMIC_REUSABLE_MEMORY_MODE;
    writer = pub_->create_datawriter(part_->timing(), q);
    EXPECT_TRUE(writer);
  }
  ~ExtraWriter() {
    if (writer) pub_->delete_datawriter(writer);
    if (pub_) part_->participant()->delete_publisher(pub_);
  }
  bool WaitMatched() {
    for (int i = 0; i < 500; ++i) {
      dds::PublicationMatchedStatus pm;
      writer->get_publication_matched_status(pm);
      if (pm.current_count > 0) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return false;
  }
  bool Write(const TimingSample& s) {
    ToMsg(s, &m_);
    return writer->write(&m_);
  }
  dds::DataWriter* writer = nullptr;

 private:
  std::unique_ptr<LpsParticipant> part_;
  dds::Publisher* pub_ = nullptr;
  msg::Timing m_;
};

// The deadlock: 1000 distinct transmitter ids at ~2 kHz for 3 s
// while transmitter 1 runs at 30 rev/s. Before the fix the node deadlocked
// within about a second (lock-order inversion between Publish's
// register_instance and the writer's deadline callback) or lost transmitter
// 1's poses to the exhausted pose instances. Now: transmitter 1 keeps >= 99 %
// of its poses during and after the storm, transmitter 2 starting after the
// storm is served, the unknown ids are counted, and the node stops in time.
TEST(NodeDds, StormOfUnknownIdsNeitherDeadlocksNorStarvesTheConfiguredTransmitters) {
  Watchdog dog(90, "StormOfUnknownIds");
  const Config cfg = Cfg(Yaml(kChainA, kChainB, kDomainBase + 5));
  auto node = std::make_unique<InProcessNode>(cfg);
  ASSERT_TRUE(node->core);
  Peer peer(node->opt);
  ASSERT_TRUE(peer.WaitMatched(node->dds()));
  ExtraWriter storm(node->opt, 2000);
  ASSERT_TRUE(storm.WaitMatched());

  SimSource src1(cfg, {1}, Static());
  std::atomic<bool> stop{false};
  std::atomic<uint64_t> storm_written{0}, storm_failed{0};
  SimSource proto(cfg, {1}, Static());
  const TimingSample tmpl = ToSample(proto.Next(0));
  std::thread storm_thread([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));  // transmitter 1 first
    TimingSample s = tmpl;
    const auto start = std::chrono::steady_clock::now();
    for (uint64_t k = 0; !stop && std::chrono::steady_clock::now() - start < std::chrono::seconds(3); ++k) {
      s.transmitter_id = 1000 + static_cast<int>(k % 1000);
      s.sweep = static_cast<int64_t>(k / 1000);
      (storm.Write(s) ? storm_written : storm_failed)++;
      std::this_thread::sleep_until(start + std::chrono::microseconds(500 * (k + 1)));
    }
  });
  // 4 s of transmitter 1: before, during (3 s) and after the storm.
  const auto during = PublishRealTime(peer, src1, 120);
  stop = true;
  storm_thread.join();
  // After the storm: transmitter 1 goes on, transmitter 2 starts (a new
  // instance in the node's reader after the storm's keys).
  SimSource src2(cfg, {2}, Static());
  for (int k = 0; k < 120; ++k) src2.Next(0);  // same hub time as transmitter 1
  const auto after1 = PublishRealTime(peer, src1, 30);
  const auto after2 = PublishRealTime(peer, src2, 30);
  ASSERT_TRUE(peer.WaitPose(2, after2.back().sweep));
  ASSERT_TRUE(peer.WaitHealth([](const msg::Health& h) { return h.rejected_unknown_transmitter() > 0; }));

  int ok_during = 0, ok_after = 0, ok2 = 0;
  {
    std::lock_guard<std::mutex> l(peer.rx.m);
    for (const auto& r : during) {
      auto it = peer.rx.poses.find({1, r.sweep});
      ok_during += it != peer.rx.poses.end() && it->second.status() == msg::OK;
    }
    for (const auto& r : after1) {
      auto it = peer.rx.poses.find({1, r.sweep});
      ok_after += it != peer.rx.poses.end() && it->second.status() == msg::OK;
    }
    for (const auto& r : after2) {
      auto it = peer.rx.poses.find({2, r.sweep});
      ok2 += it != peer.rx.poses.end() && it->second.status() == msg::OK;
    }
    for (const auto& p : peer.rx.all) EXPECT_LT(p.transmitter_id(), 1000) << "a pose for an unconfigured id";
  }
  const auto h = node->core->health().Snapshot();
  std::printf("storm: %llu samples of 1000 ids written (%llu writes failed); node counted %llu unknown, %llu "
              "rejected in DDS, %llu lost in DDS; tx 1 OK %d/120 during, %d/30 after; tx 2 OK %d/30\n",
              static_cast<unsigned long long>(storm_written.load()), static_cast<unsigned long long>(storm_failed.load()),
              static_cast<unsigned long long>(h.rejected_unknown_transmitter),
              static_cast<unsigned long long>(h.samples_rejected_in_dds),
              static_cast<unsigned long long>(h.samples_lost_in_dds), ok_during, ok_after, ok2);
  RecordProperty("storm_written", static_cast<int>(storm_written.load()));
  RecordProperty("unknown_counted", static_cast<int>(h.rejected_unknown_transmitter));
  EXPECT_GE(storm_written.load(), 3000u);
  // The bound, >= 99 %, of the revolutions the tracker can make OK
  // (its track starts with transmitter 1, 0.3 s before the storm: the first
  // kTrackStart converge). 118/118 in the runs here; the 60 s storm against
  // the lps_node process gives 100 % too (tests/node_fault_storm.sh,
  // bench/FAULTS.md). A deadlock or the old instance exhaustion loses them all.
  EXPECT_GE(ok_during, (120 - kTrackStart) * 99 / 100);
  EXPECT_GE(ok_after, 30 * 99 / 100);
  EXPECT_GE(ok2, 30 - kTrackStart);  // transmitter 2's track starts after the storm
  EXPECT_GT(h.rejected_unknown_transmitter, 0u);
  EXPECT_EQ(h.transmitters.size(), 2u);
  // Stops cleanly (the watchdog bounds it).
  const auto t0 = std::chrono::steady_clock::now();
  node.reset();
  RecordProperty("stop_ms", static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                                 std::chrono::steady_clock::now() - t0)
                                                 .count()));
}

// A second writer replaying plausible transmitter-1 samples (transmitter 2's
// revolutions relabelled): detected and reported in health and the log
// within 1 s, its samples ignored, transmitter 1's poses as accurate as
// without it. Before: 28 936 foreign poses were published as transmitter 1.
TEST(NodeDds, ASecondSourceForATransmitterIsReportedAndIgnored) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB, kDomainBase + 6));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  ASSERT_TRUE(peer.WaitMatched(node.dds()));
  ExtraWriter dup(node.opt, 16);
  ASSERT_TRUE(dup.WaitMatched());
  SimSource legit(cfg, {1}, Static());
  SimSource foreign(cfg, {2}, Static());
  PublishRealTime(peer, legit, 10);  // the legitimate source is first
  std::atomic<bool> stop{false};
  std::atomic<int64_t> first_dup_ns{0};
  std::thread dup_thread([&] {
    first_dup_ns = SteadyNowNs();
    for (int k = 0; !stop && k < 200; ++k) {
      SimRevolution r = foreign.Next(0);
      TimingSample s = ToSample(r);
      s.transmitter_id = 1;
      s.sweep = 10 + k;  // the same sweep numbers as the real one
      dup.Write(s);
      std::this_thread::sleep_for(std::chrono::microseconds(33333));
    }
  });
  // Reported within 1 s.
  const bool reported = peer.WaitHealth(
      [](const msg::Health& h) {
        for (const auto& t : h.transmitters())
          if (t.transmitter_id() == 1 && t.duplicate_sources() >= 1) return true;
        return false;
      },
      1.0 + node.opt.health_period_s);
  const double report_s = 1e-9 * static_cast<double>(SteadyNowNs() - first_dup_ns.load());
  const auto revs = PublishRealTime(peer, legit, 90);
  stop = true;
  dup_thread.join();
  ASSERT_TRUE(peer.WaitPose(1, revs.back().sweep));
  EXPECT_TRUE(reported);
  EXPECT_LE(report_s, 1.0 + node.opt.health_period_s);
  std::printf("duplicate source reported in health after %.3f s\n", report_s);
  std::lock_guard<std::mutex> l(peer.rx.m);
  std::map<int64_t, Pose> truth;
  for (const auto& r : revs) truth[r.sweep] = r.truth;
  int ok = 0;
  double worst = 0;
  for (const auto& p : peer.rx.all) {
    if (p.transmitter_id() != 1 || p.status() != msg::OK || !truth.count(p.sweep())) continue;
    worst = std::max(worst, (PoseOf(p).T - truth[p.sweep()].T).norm());
    ++ok;
  }
  EXPECT_GE(ok, 90 * 99 / 100);
  EXPECT_LE(ok, 90);  // no foreign pose published as transmitter 1
  EXPECT_LT(worst, 0.005) << "a foreign pose got through";
  const auto h = node.core->health().Snapshot();
  EXPECT_GE(h.Find(1)->duplicate_sources, 1u);
  EXPECT_GE(h.Find(1)->duplicate_source_samples, 20u);
  EXPECT_EQ(h.Find(2)->duplicate_sources, 0u);
  RecordProperty("duplicate_samples_ignored", static_cast<int>(h.Find(1)->duplicate_source_samples));
}

// Health carries every configured transmitter (the IDL bound was 64, then
// 256): 600 transmitters go out as 3 pages of at most HEALTH_PAGE_TRANSMITTERS,
// each its own instance, with the node-wide counters and stamp in each, and
// every transmitter in exactly one page.
TEST(NodeDds, HealthIsPagedAndCoversEveryTransmitter) {
  constexpr int kTx = 600;
  std::string y = Yaml(kChainA, kChainB, kDomainBase + 7);
  std::string more;
  for (int id = 3; id <= kTx; ++id)
    more += "  - id: " + std::to_string(id) + "\n    rev_per_s: 30\n" + std::string(kPlanes) + "    chain: " + kChainA + "\n";
  y.insert(y.find("landmarks:"), more);
  const Config cfg = Cfg(y);
  ASSERT_EQ(cfg.transmitters.size(), static_cast<size_t>(kTx));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  ASSERT_TRUE(peer.WaitMatched(node.dds()));
  ASSERT_TRUE(peer.WaitHealth([&](const msg::Health&) {
    if (peer.rx.health_pages.size() < 3) return false;
    const int64_t stamp = peer.rx.health_pages.begin()->second.stamp_ns();
    for (const auto& [p, h] : peer.rx.health_pages)
      if (h.stamp_ns() != stamp) return false;  // pages of one period
    return true;
  })) << "health pages seen: " << peer.rx.health_pages.size();
  std::lock_guard<std::mutex> l(peer.rx.m);
  ASSERT_EQ(peer.rx.health_pages.size(), 3u);
  std::multiset<int> ids;
  for (const auto& [p, h] : peer.rx.health_pages) {
    EXPECT_EQ(h.pages(), 3u);
    EXPECT_EQ(h.page(), p);
    EXPECT_EQ(h.transmitters().size(), p < 2 ? msg::HEALTH_PAGE_TRANSMITTERS : kTx - 2 * msg::HEALTH_PAGE_TRANSMITTERS);
    EXPECT_EQ(h.samples_in(), peer.rx.health_pages.at(0).samples_in());
    for (const auto& t : h.transmitters()) ids.insert(t.transmitter_id());
  }
  ASSERT_EQ(ids.size(), static_cast<size_t>(kTx));
  int expect = 1;
  for (int id : ids) EXPECT_EQ(id, expect++);  // 1..600, each once
}

// A survey flag's alternatives and ambiguity reach Health (at most
// MAX_FLAG_ALTERNATIVES of them, in order).
TEST(NodeDds, FlaggedReceiverAlternativesReachTheHealthMessage) {
  HealthSnapshot h;
  h.node_name = "n";
  TransmitterHealthSnapshot t;
  t.transmitter_id = 7;
  SurveyFlagSnapshot f;
  f.transmitter_id = 7;
  f.receiver_id = 5;
  f.statistic = 308;
  f.threshold = 48;
  f.alternatives = {4, 3, 2, 1, 6};
  f.ambiguous = true;
  t.flagged_receivers.push_back(f);
  h.transmitters.push_back(t);
  msg::Health m;
  ToMsg(h, 123, 0, &m);
  ASSERT_EQ(m.flagged_receivers().size(), 1u);
  const msg::FlaggedReceiver& o = m.flagged_receivers()[0];
  EXPECT_EQ(o.receiver_id(), 5);
  EXPECT_TRUE(o.ambiguous());
  ASSERT_EQ(o.alternatives().size(), static_cast<size_t>(msg::MAX_FLAG_ALTERNATIVES));
  EXPECT_EQ(o.alternatives(), (std::vector<int32_t>{4, 3, 2, 1}));
  f.alternatives.clear();
  f.ambiguous = false;
  h.transmitters[0].flagged_receivers[0] = f;
  ToMsg(h, 124, 0, &m);
  EXPECT_TRUE(m.flagged_receivers()[0].alternatives().empty());
  EXPECT_FALSE(m.flagged_receivers()[0].ambiguous());
}

// The gyro over DDS: Rate samples on <prefix>rate reach the
// tracker of their transmitter. A moving transmitter (0.5 m/s), 200 Hz gyro;
// each revolution's gyro is written first and seen by the node before its
// timing, so that the poses are reproducible: they must equal, to the bit,
// those of a NodeCore fed the same samples directly (node_core_test compares
// that one with Pipeline::Solve offline), and every gyro sample is used.
TEST(NodeDds, GyroSamplesOverDdsReachTheTracker) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB, kDomainBase + 8));
  InProcessNode node(cfg);
  ASSERT_TRUE(node.core);
  Peer peer(node.opt);
  ASSERT_TRUE(peer.WaitMatched(node.dds()));
  ASSERT_TRUE(peer.WaitRateMatched(node.dds(), node.opt));
  struct Sink : PoseSink {
    std::mutex m;
    std::vector<PoseOut> poses;
    void Publish(const PoseOut& p) override {
      std::lock_guard<std::mutex> l(m);
      poses.push_back(p);
    }
  } sink;
  NodeCore reference(&sink);
  std::string e;
  ASSERT_TRUE(reference.Start(cfg, &e)) << e;
  SimSourceOptions so;
  so.seed = 11;
  so.speed = 0.5;
  SimSource src(cfg, {1}, so);
  const int kRevs = 20;
  uint64_t sent = 0;
  std::vector<int64_t> sweeps;
  for (int k = 0; k < kRevs; ++k) {
    RateBatch b;
    b.transmitter_id = 1;
    b.samples = src.GyroOfNext(0, GyroSimOptions());  // 200 Hz, 0.002 rad/s
    const SimRevolution r = src.Next(0);
    sent += b.samples.size();
    peer.WriteRate(b);
    reference.OnRate(b);
    bool seen = false;
    for (int i = 0; i < 500 && !seen; ++i) {
      seen = node.core->health().Snapshot().rate_samples_in >= sent;
      if (!seen) std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    ASSERT_TRUE(seen) << "revolution " << k << ": the node did not get its gyro samples";
    const TimingSample s = ToSample(r);
    peer.Write(s);
    reference.OnTiming(s);
    ASSERT_TRUE(reference.WaitIdle(std::chrono::seconds(10)));  // offline pace: its queue never drops
    ASSERT_TRUE(peer.WaitPose(1, r.sweep)) << "revolution " << k;
    sweeps.push_back(r.sweep);
  }
  ASSERT_TRUE(reference.WaitIdle(std::chrono::seconds(10)));
  std::lock_guard<std::mutex> l(peer.rx.m);
  ASSERT_EQ(sink.poses.size(), static_cast<size_t>(kRevs));
  int ok = 0;
  for (int k = 0; k < kRevs; ++k) {
    const msg::Pose& p = peer.rx.poses.at({1, sweeps[static_cast<size_t>(k)]});
    const PoseOut& want = sink.poses[static_cast<size_t>(k)];
    ASSERT_EQ(static_cast<int>(p.status()), static_cast<int>(want.status)) << "revolution " << k << " " << p.message();
    if (!HasPose(want.status)) continue;
    ok += want.status == SolveStatus::OK;
    EXPECT_EQ(p.position().x(), want.pose.T.x()) << "revolution " << k;
    EXPECT_EQ(p.position().y(), want.pose.T.y()) << "revolution " << k;
    EXPECT_EQ(p.position().z(), want.pose.T.z()) << "revolution " << k;
    for (int i = 0; i < 36; ++i) EXPECT_EQ(p.covariance()[static_cast<size_t>(i)], want.covariance(i / 6, i % 6));
  }
  EXPECT_GE(ok, kRevs - kTrackStart - 1);
  const auto h = node.core->health().Snapshot();
  ASSERT_TRUE(h.Find(1));
  EXPECT_EQ(h.Find(1)->rate_samples_used, sent);
  EXPECT_EQ(h.Find(1)->rate_samples_rejected + h.Find(1)->rate_samples_late + h.Find(1)->rate_samples_unused, 0u);
  reference.Stop();
}

// Limits that speak: a configuration with more transmitters than
// a QoS profile's max_instances is refused by name (lps_node checks it at
// start and before a reload), instead of DDS dropping the extra ones.
TEST(NodeDds, TransmittersBeyondTheQosInstanceLimitAreNamed) {
  std::string e0;
  std::ifstream in(std::string(LPS_SOURCE_DIR) + "/config/lps_qos.xml");
  std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string tag = "<data_writer profile_name=\"lps_pose_writer\">";
  const size_t at = xml.find(tag);
  ASSERT_NE(at, std::string::npos);
  const size_t lim = xml.find("<max_instances>2048</max_instances>", at);
  ASSERT_NE(lim, std::string::npos);
  xml.replace(lim, std::string("<max_instances>2048</max_instances>").size(), "<max_instances>2</max_instances>");
  // Its own profile names: Fast DDS loads a profiles file once per process.
  for (const char* name : {"lps_pose_writer", "lps_participant"}) {
    for (size_t p = xml.find(std::string("\"") + name + "\""); p != std::string::npos;
         p = xml.find(std::string("\"") + name + "\"", p + 1))
      xml.replace(p + 1, std::strlen(name), std::string(name) + "_limit2");
  }
  const std::string path = ::testing::TempDir() + "/lps_qos_limit2.xml";
  std::ofstream(path) << xml;
  NodeOptions opt = ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, kDomainBase + 9)));
  ASSERT_TRUE(LoadQosProfiles(opt.qos_file, &e0)) << e0;  // config/lps_qos.xml
  // Its library settings took effect: no intra-process delivery (the file says why).
  EXPECT_EQ(eprosima::fastrtps::xmlparser::XMLProfileManager::library_settings().intraprocess_delivery,
            eprosima::fastrtps::INTRAPROCESS_OFF);
  opt.qos_file = path;
  opt.profiles.pose_writer = "lps_pose_writer_limit2";
  opt.profiles.participant = "lps_participant_limit2";
  std::string e;
  auto node = DdsNode::Create(opt, &e);
  ASSERT_TRUE(node) << e;
  EXPECT_EQ(node->LimitsError(2), "");
  const std::string err = node->LimitsError(3);
  EXPECT_NE(err.find("3 transmitters configured"), std::string::npos) << err;
  EXPECT_NE(err.find("pose writer's QoS profile 'lps_pose_writer_limit2'"), std::string::npos) << err;
  EXPECT_NE(err.find("allows 2 instances"), std::string::npos) << err;
}

// A shard node (node.shard: transmitter 1 of the configured 1 and 2): the
// other shard's transmitter 2 is dropped in DDS and counted as outside the
// shard, not as unknown; an id configured nowhere (9) is unknown here as on
// any node: counted in rejected_unknown_transmitter and named.
TEST(NodeDds, AnIdConfiguredNowhereIsUnknownOnAShardNodeAndAnotherShardsIsNot) {
  Config cfg = Cfg(Yaml(kChainA, kChainB, kDomainBase + 10) + "  shard:\n    ids: [1]\n");
  NodeOptions opt = ParseNodeOptions(cfg);
  const std::vector<int> elsewhere = ApplyShard(&opt, &cfg);
  ASSERT_EQ(elsewhere, std::vector<int>({2}));
  EXPECT_TRUE(opt.shard.ServedElsewhere(2));
  EXPECT_FALSE(opt.shard.ServedElsewhere(9));
  std::string e;
  auto dds = DdsNode::Create(opt, &e);
  ASSERT_TRUE(dds) << e;
  auto core = std::make_unique<NodeCore>(dds.get());
  ASSERT_TRUE(core->Start(cfg, &e)) << e;
  ASSERT_TRUE(dds->StartInput(core.get(), &e)) << e;
  {
    ExtraWriter w(opt, 16);
    ASSERT_TRUE(w.WaitMatched());
    SimSource proto(Cfg(Yaml(kChainA, kChainB, kDomainBase + 10)), {1}, Static());
    TimingSample s = ToSample(proto.Next(0));
    const int kEach = 5;
    for (int k = 0; k < kEach; ++k) {
      s.sweep = k;
      s.transmitter_id = 2;
      ASSERT_TRUE(w.Write(s));
      s.transmitter_id = 9;
      ASSERT_TRUE(w.Write(s));
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    bool done = false;
    for (int i = 0; i < 300 && !done; ++i) {
      done = dds->OutsideShard() >= kEach && core->health().Snapshot().rejected_unknown_transmitter >= kEach;
      if (!done) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    EXPECT_EQ(dds->OutsideShard(), static_cast<uint64_t>(kEach));
    const auto h = core->health().Snapshot();
    EXPECT_EQ(h.rejected_unknown_transmitter, static_cast<uint64_t>(kEach));
    EXPECT_EQ(h.last_unknown_transmitter, 9);
    EXPECT_EQ(h.samples_in, 0u);
  }
  dds->StopInput();
  core->Stop();
}

}  // namespace
}  // namespace lps::node
