// Unit tests of the node's non-DDS classes: node options parsing,
// sample validation, health counters, dispatch (bounded queues, stale drops),
// NodeCore (rejections, chain swap on reload, invalid reload kept out).
#include <lps_node/dispatcher.h>
#include <lps_node/node_core.h>
#include <lps_node/sim_source.h>

#include "sanitizer_build.h"
#include "test_util.h"

#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <limits>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <thread>

namespace lps::node {
namespace {

const char* kPlanes = R"(
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
)";

std::string Yaml(const std::string& chain1, const std::string& chain2, const std::string& node = "",
                 const std::string& estimator = "chain") {
  // Most dispatcher tests count poses per revolution as the single-revolution
  // chain gives them (OK from the first revolution, independent revolutions):
  // estimator chain. (With the default tracker the first two revolutions of a
  // track are not OK.) The tracker tests pass estimator "tracker".
  std::string y = "plugin_dir: " + std::string(LPS_PLUGIN_DIR) + "\ntracking:\n  estimator: " + estimator +
                  "\ntransmitters:\n";
  y += "  - id: 1\n    rev_per_s: 30\n" + std::string(kPlanes) + "    chain: " + chain1 + "\n";
  y += "  - id: 2\n    rev_per_s: 30\n" + std::string(kPlanes) + "    chain: " + chain2 + "\n";
  y += R"(landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
  - {id: 4, x: 4.724948, y: 4.671676, z: 2.144130}
  - {id: 5, x: 4.719113, y: 5.831355, z: 2.150470}
  - {id: 6, x: 6.604870, y: 6.478240, z: 1.601700}
)";
  y += node;
  return y;
}

// Chains that solve every revolution of these tests (the closed form alone is
// a seed: it flags most poses HIGH_RESIDUAL).
const std::string kChainA = "[closed_form_3pt, ml_refine]";
const std::string kChainB = "[linear_lsq, ml_refine]";
const std::string kChainC = "[penalty_lm, ml_refine]";

// A transmitter standing still (no motion within a revolution): every chain solves it.
SimSourceOptions Static() {
  SimSourceOptions o;
  o.speed = 0;
  o.weave_deg = 0;
  return o;
}

Config Cfg(const std::string& text) { return ParseConfig(text, std::string(LPS_SOURCE_DIR) + "/config/test.yaml"); }

class Collector : public PoseSink {
 public:
  void Publish(const PoseOut& p) override {
    std::unique_lock<std::mutex> l(m_);
    ++entered_;
    cv_.notify_all();
    gate_cv_.wait(l, [this] { return open_; });
    poses_.push_back(p);
    cv_.notify_all();
  }
  std::vector<PoseOut> poses() {
    std::lock_guard<std::mutex> l(m_);
    return poses_;
  }
  bool WaitFor(size_t n) {
    std::unique_lock<std::mutex> l(m_);
    return cv_.wait_for(l, std::chrono::seconds(10), [&] { return poses_.size() >= n; });
  }
  bool WaitEntered(size_t n) {
    std::unique_lock<std::mutex> l(m_);
    return cv_.wait_for(l, std::chrono::seconds(10), [&] { return entered_ >= n; });
  }
  void SetOpen(bool open) {
    std::lock_guard<std::mutex> l(m_);
    open_ = open;
    gate_cv_.notify_all();
  }

 private:
  std::mutex m_;
  std::condition_variable cv_, gate_cv_;
  bool open_ = true;
  size_t entered_ = 0;
  std::vector<PoseOut> poses_;
};

TimingSample ToSample(const SimRevolution& r) {
  TimingSample s;
  s.transmitter_id = r.transmitter_id;
  s.sweep = r.sweep;
  s.hits = r.hits;
  return s;
}

// ---------------------------------------------------------------- survey monitoring
// Survey monitoring through NodeCore (inline dispatch, offline): a receiver
// moved by 0.5 mm 10 s into the run is flagged in health with
// its displacement and excluded; a reload that changes the survey clears it;
// an unchanged reload keeps it.
TEST(NodeCoreSurvey, FlaggedReceiverInHealthUntilTheSurveyIsRefreshed) {
  const std::string node = "node:\n  dispatch: inline\n  timing_deadline_s: 0\n  max_rate_factor: 0\n";  // offline: faster than real time
  const std::string mon = "monitoring:\n  action: exclude\n";
  const Config cfg = Cfg(Yaml(kChainA, kChainB, node + mon, "tracker"));
  LandmarkMap moved;
  for (Landmark l : cfg.landmarks.all()) {
    if (l.id == 2) l.p += Vec3(0.344e-3, 0.277e-3, 0.234e-3);
    moved.Add(l);
  }
  Collector sink;
  NodeCore core(&sink);
  std::string err;
  ASSERT_TRUE(core.Start(cfg, &err)) << err;
  SimOptions so;
  so.seed = 3;
  Simulator before(cfg.transmitters[0].calib, cfg.landmarks, so);
  so.seed = 4;
  Simulator sim(cfg.transmitters[0].calib, moved, so);
  CircleWeave path;
  const int64_t period = static_cast<int64_t>(std::llround(PeriodNs(cfg.transmitters[0].calib.omega)));
  int k = 0;
  auto run = [&](int n) {
    for (int i = 0; i < n; ++i, ++k) {
      const double t = k * period * 1e-9;
      Simulator& src = k < 30 * 10 ? before : sim;  // moved 10 s into the run
      core.OnTiming(ToSample(src.Revolution(k, 1700000000000000000LL + k * period, [&](double dt) { return path(t + dt); })));
    }
  };
  run(30 * 25);
  HealthSnapshot h = core.health().Snapshot();
  std::printf("poses %llu, OK %llu\n", static_cast<unsigned long long>(h.Find(1)->poses_out),
              static_cast<unsigned long long>(h.Find(1)->poses(SolveStatus::OK)));
  ASSERT_EQ(h.FlaggedReceivers().size(), 1u);
  const SurveyFlagSnapshot f = h.FlaggedReceivers()[0];
  EXPECT_EQ(f.transmitter_id, 1);
  EXPECT_EQ(f.receiver_id, 2);
  EXPECT_TRUE(f.measured);
  EXPECT_LT((f.displacement - Vec3(0.344e-3, 0.277e-3, 0.234e-3)).norm(), 0.2e-3);
  EXPECT_TRUE(f.excluded);
  EXPECT_GT(f.statistic, f.threshold);
  EXPECT_GT(f.sweep, 0);
  EXPECT_GE(h.survey_flags, 1u);
  EXPECT_TRUE(h.Find(2)->flagged_receivers.empty());
  std::printf("flagged receiver %d, displacement (%.3f %.3f %.3f) mm, measured %d, %zu alternative(s)%s\n",
              f.receiver_id, 1e3 * f.displacement.x(), 1e3 * f.displacement.y(), 1e3 * f.displacement.z(), f.measured,
              f.alternatives.size(), f.ambiguous ? ", ambiguous" : "");
  EXPECT_LE(f.alternatives.size(), static_cast<size_t>(SurveyFlag::kMaxAlternatives));
  for (int a : f.alternatives) EXPECT_TRUE(a != 2 && cfg.landmarks.Find(a)) << a;
  // After the flag, the poses leave it out.
  const auto poses = sink.poses();
  ASSERT_GT(poses.size(), 100u);
  EXPECT_EQ(poses.back().receivers_used, 5);
  // An unchanged reload keeps the pipeline, and the flag.
  ASSERT_TRUE(core.Reload(cfg, &err)) << err;
  EXPECT_EQ(core.health().Snapshot().FlaggedReceivers().size(), 1u);
  // The refreshed survey (receiver 2 where it is now): cleared.
  Config fixed = cfg;
  fixed.landmarks = moved;
  fixed.transmitters[0].fingerprint += "\nsurvey refreshed";
  fixed.transmitters[1].fingerprint += "\nsurvey refreshed";
  ASSERT_TRUE(core.Reload(fixed, &err)) << err;
  EXPECT_TRUE(core.health().Snapshot().FlaggedReceivers().empty());
  run(30 * 10);
  EXPECT_TRUE(core.health().Snapshot().FlaggedReceivers().empty());
  EXPECT_EQ(sink.poses().back().receivers_used, 6);
  core.Stop();
}

// ---------------------------------------------------------------- options
TEST(NodeOptions, DefaultsAndQosFileBesideTheYaml) {
  const NodeOptions o = ParseNodeOptions(Cfg(Yaml(kChainA, kChainB)));
  EXPECT_EQ(o.TimingTopic(), "lps/timing");
  EXPECT_EQ(o.PoseTopic(), "lps/pose");
  EXPECT_EQ(o.queue_depth, 2);
  EXPECT_DOUBLE_EQ(o.timing_deadline_s, 0.05);
  EXPECT_DOUBLE_EQ(o.prewarm_lead_s, 0.001);
  EXPECT_EQ(o.qos_file, std::string(LPS_SOURCE_DIR) + "/config/lps_qos.xml");
}

TEST(NodeOptions, ParsesTheSection) {
  const NodeOptions o = ParseNodeOptions(Cfg(Yaml(kChainA, kChainB,
                                                  "node:\n  domain_id: 17\n  topic_prefix: rt/lps/\n"
                                                  "  qos_file: lps_qos.xml\n  queue_depth: 5\n  max_hits: 8\n"
                                                  "  dispatch: inline\n  timing_deadline_s: 0\n")));
  EXPECT_EQ(o.domain_id, 17);
  EXPECT_STREQ(DispatchModeName(o.dispatch), "inline");
  EXPECT_EQ(o.HealthTopic(), "rt/lps/health");
  EXPECT_EQ(o.queue_depth, 5);
  EXPECT_EQ(o.max_hits, 8);
  EXPECT_DOUBLE_EQ(o.timing_deadline_s, 0);
  const NodeOptions p = ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, "node:\n  dispatch: pool\n  pool_threads: 3\n")));
  EXPECT_EQ(p.dispatch, DispatchMode::POOL);
  EXPECT_EQ(p.pool_threads, 3);
  EXPECT_EQ(ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, ""))).pool_threads, 0);  // two per core
  EXPECT_THROW(ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, "node:\n  pool_threads: -1\n"))), ConfigError);
}

TEST(NodeOptions, ErrorsNameFileLineAndField) {
  const std::string y = Yaml(kChainA, kChainB, "node:\n  domain_id: 1\n  queue_dept: 3\n");
  const int line = static_cast<int>(std::count(y.begin(), y.end(), '\n'));  // the last line
  try {
    ParseNodeOptions(Cfg(y));
    FAIL() << "accepted an unknown key";
  } catch (const ConfigError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("test.yaml:" + std::to_string(line) + ": node.queue_dept: unknown key"), std::string::npos) << w;
  }
  EXPECT_THROW(ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, "node:\n  queue_depth: 0\n"))),
               ConfigError);
  EXPECT_THROW(ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, "node:\n  qos_file: nope.xml\n"))),
               ConfigError);
  EXPECT_THROW(ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, "node:\n  log_level: loud\n"))),
               ConfigError);
  try {
    ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, "node:\n  timing_deadline_s: -1\n")));
    FAIL() << "accepted a negative timing deadline";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("node.timing_deadline_s"), std::string::npos) << e.what();
  }
  try {
    ParseNodeOptions(Cfg(Yaml(kChainA, kChainB, "node:\n  dispatch: threads\n")));
    FAIL() << "accepted an unknown dispatch mode";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("node.dispatch: unknown mode 'threads' (worker, inline, pool)"), std::string::npos)
        << e.what();
  }
}

// ---------------------------------------------------------------- shards and standby
std::string ErrorOf(const std::string& node) {
  try {
    Config c = Cfg(Yaml(kChainA, kChainB, node));
    NodeOptions o = ParseNodeOptions(c);
    ApplyShard(&o, &c);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(NodeOptions, ShardIdsAndRanges) {
  Config c = Cfg(Yaml(kChainA, kChainB, "node:\n  shard:\n    ids: [2, 7]\n    ranges: [[10, 20], [30, 30]]\n"));
  NodeOptions o = ParseNodeOptions(c);
  ASSERT_TRUE(o.shard.enabled);
  EXPECT_TRUE(o.shard.Contains(2));
  EXPECT_TRUE(o.shard.Contains(7));
  EXPECT_TRUE(o.shard.Contains(10));
  EXPECT_TRUE(o.shard.Contains(20));
  EXPECT_TRUE(o.shard.Contains(30));
  EXPECT_FALSE(o.shard.Contains(1));
  EXPECT_FALSE(o.shard.Contains(21));
  EXPECT_EQ(o.shard.Describe(), "ids [2, 7], ranges [10-20, 30-30]");
  const std::vector<int> out = ApplyShard(&o, &c);
  EXPECT_EQ(out, std::vector<int>({1}));
  ASSERT_EQ(c.transmitters.size(), 1u);
  EXPECT_EQ(c.transmitters[0].calib.id, 2);
  // Without a shard every transmitter stays.
  Config all = Cfg(Yaml(kChainA, kChainB));
  NodeOptions none = ParseNodeOptions(all);
  EXPECT_FALSE(none.shard.enabled);
  EXPECT_TRUE(ApplyShard(&none, &all).empty());
  EXPECT_EQ(all.transmitters.size(), 2u);
}

TEST(NodeOptions, ShardErrorsNameTheField) {
  EXPECT_NE(ErrorOf("node:\n  shard: {}\n").find("node.shard: needs ids"), std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  shard: {idz: [1]}\n").find("node.shard.idz: unknown key"), std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  shard: {ids: 1}\n").find("node.shard.ids: expected a list"), std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  shard: {ids: [1, 1]}\n").find("node.shard.ids[1]: transmitter 1 listed twice"),
            std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  shard: {ids: [x]}\n").find("node.shard.ids[0]: expected an integer"), std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  shard: {ranges: [[5, 1]]}\n").find("node.shard.ranges[0]: first 5 is above last 1"),
            std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  shard: {ranges: [[1, 2, 3]]}\n").find("node.shard.ranges[0]: expected [first, last]"),
            std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  shard: {ranges: [[1, 5], [5, 9]]}\n").find("node.shard.ranges[1]: overlaps shard.ranges[0]"),
            std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  shard: {ranges: [[-1, 5]]}\n").find("node.shard.ranges[0][0]: must be in"),
            std::string::npos);
  const std::string none = ErrorOf("node:\n  shard: {ids: [9]}\n");
  EXPECT_NE(none.find("node.shard: ids [9] matches none of the 2 configured transmitters"), std::string::npos) << none;
  EXPECT_EQ(ErrorOf("node:\n  shard: {ids: [1]}\n"), "");
}

TEST(NodeOptions, StandbyChoosesTheExclusiveProfiles) {
  const NodeOptions plain = ParseNodeOptions(Cfg(Yaml(kChainA, kChainB)));
  EXPECT_FALSE(plain.standby.enabled);
  EXPECT_EQ(plain.PoseWriterProfile(), "lps_pose_writer");
  EXPECT_EQ(plain.PoseReaderProfile(), "lps_pose_reader");
  const NodeOptions o = ParseNodeOptions(
      Cfg(Yaml(kChainA, kChainB, "node:\n  standby: {ownership_strength: 20, liveliness_lease_s: 0.08}\n")));
  EXPECT_TRUE(o.standby.enabled);
  EXPECT_EQ(o.standby.ownership_strength, 20);
  EXPECT_DOUBLE_EQ(o.standby.liveliness_lease_s, 0.08);
  EXPECT_EQ(o.PoseWriterProfile(), "lps_pose_writer_exclusive");
  EXPECT_EQ(o.PoseReaderProfile(), "lps_pose_reader_exclusive");
  EXPECT_NE(ErrorOf("node:\n  standby: {}\n").find("node.standby.ownership_strength: required"), std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  standby: {ownership_strength: -1}\n").find("node.standby.ownership_strength: must be in"),
            std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  standby: {ownership_strength: 1, liveliness_lease_s: 0}\n")
                .find("node.standby.liveliness_lease_s: must be in"),
            std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  standby: {ownership_strength: 1, role: primary}\n").find("node.standby.role: unknown key"),
            std::string::npos);
  EXPECT_NE(ErrorOf("node:\n  ros2: {}\n  standby: {ownership_strength: 1}\n")
                .find("node.standby: cannot be combined with node.ros2"),
            std::string::npos);
}

TEST(NodeCoreShard, ServesOnlyItsShard) {
  Collector sink;
  NodeCore core(&sink);
  std::string err;
  ASSERT_TRUE(core.Start(Cfg(Yaml(kChainA, kChainB, "node:\n  shard: {ranges: [[2, 100]]}\n")), &err)) << err;
  EXPECT_FALSE(core.KnowsTransmitter(1));
  EXPECT_TRUE(core.KnowsTransmitter(2));
  // A reload keeps the running shard (a new one needs a restart).
  ASSERT_TRUE(core.Reload(Cfg(Yaml(kChainA, kChainB, "node:\n  shard: {ids: [1]}\n")), &err)) << err;
  EXPECT_FALSE(core.KnowsTransmitter(1));
  EXPECT_TRUE(core.KnowsTransmitter(2));
  core.Stop();
}

// ---------------------------------------------------------------- validator
class ValidatorTest : public ::testing::Test {
 protected:
  ValidatorTest() : cfg_(Cfg(Yaml(kChainA, kChainB))), v_(cfg_, ValidatorLimits()) {
    SimSource src(cfg_, {1}, Static());
    good_ = ToSample(src.Next(0));
  }
  RejectReason Check(const TimingSample& s) {
    why_.clear();
    return v_.Check(s, &why_);
  }
  Config cfg_;
  SampleValidator v_;
  TimingSample good_;
  std::string why_;
};

TEST_F(ValidatorTest, AcceptsASimulatedRevolution) {
  ASSERT_GE(good_.hits.size(), 4u);
  EXPECT_EQ(Check(good_), RejectReason::NONE) << why_;
}

TEST_F(ValidatorTest, AcceptsAHitCarriedAcrossTheStrobe) {
  // Motion can carry one plane's hit of a receiver into the same revolution
  // twice (hits across the strobe): the receiver then appears in two rows that
  // share the strobe and the other plane's time. That is normal, not a
  // duplicate; the whole revolution must not be rejected for it.
  TimingSample s = good_;
  TimingHit again = s.hits[0];
  again.t1 += 1000;  // plane 1 once more, 1 us later; plane 2's time repeated
  s.hits.push_back(again);
  EXPECT_EQ(Check(s), RejectReason::NONE) << why_;
}

TEST_F(ValidatorTest, RejectsEachKindWithAMessage) {
  const double period = PeriodNs(60 * kPi);
  struct Case {
    const char* name;
    std::function<void(TimingSample&)> edit;
    RejectReason want;
  };
  const std::vector<Case> cases = {
      {"unknown transmitter", [](TimingSample& s) { s.transmitter_id = 99; }, RejectReason::UNKNOWN_TRANSMITTER},
      {"unknown receiver", [](TimingSample& s) { s.hits[1].receiver_id = 42; }, RejectReason::UNKNOWN_RECEIVER},
      {"duplicate receiver", [](TimingSample& s) { s.hits[2].receiver_id = s.hits[0].receiver_id; },
       RejectReason::DUPLICATE_RECEIVER},
      {"t1 before t0", [](TimingSample& s) { s.hits[0].t1 = s.hits[0].t0 - 1; }, RejectReason::TIME_OUT_OF_RANGE},
      {"t2 a period after t0",
       [&](TimingSample& s) { s.hits[1].t2 = s.hits[1].t0 + static_cast<int64_t>(std::ceil(period)); },
       RejectReason::TIME_OUT_OF_RANGE},
      {"zero t0", [](TimingSample& s) { s.hits[0].t0 = 0; }, RejectReason::BAD_TIMESTAMP},
      {"absurd t1", [](TimingSample& s) { s.hits[0].t1 = 5000000000000000000LL; }, RejectReason::BAD_TIMESTAMP},
      {"strobes disagree", [](TimingSample& s) { for (auto* t : {&s.hits[1].t0, &s.hits[1].t1, &s.hits[1].t2}) *t += 5000; },
       RejectReason::BAD_TIMESTAMP},
      {"too many hits", [](TimingSample& s) { s.hits.resize(65, s.hits[0]); }, RejectReason::TOO_MANY_HITS},
      {"receiver repeated with the same times", [](TimingSample& s) { s.hits.push_back(s.hits[0]); },
       RejectReason::DUPLICATE_RECEIVER},
      {"receiver three times",
       [](TimingSample& s) {
         TimingHit a = s.hits[0], b = s.hits[0];
         a.t1 += 1000;
         b.t1 += 2000;
         s.hits.push_back(a);
         s.hits.push_back(b);
       },
       RejectReason::DUPLICATE_RECEIVER},
  };
  for (const auto& c : cases) {
    TimingSample s = good_;
    c.edit(s);
    EXPECT_EQ(Check(s), c.want) << c.name << ": " << why_;
    EXPECT_NE(why_.find(ToString(c.want)), std::string::npos) << c.name << ": " << why_;
    EXPECT_GT(why_.size(), std::string(ToString(c.want)).size() + 10) << c.name;
  }
}

// ---------------------------------------------------------------- health
TEST(Health, CountsAndPercentiles) {
  HealthRegistry h("n");
  h.SetTransmitter(1, "a");
  h.SetTransmitter(2, "b");
  for (int i = 1; i <= 100; ++i) {
    EXPECT_EQ(h.OnSample(1, i + (i > 50 ? 2 : 0)), i == 51 ? 2u : 0u);  // sweeps 51, 52 never arrive
    h.OnPose(1, SolveStatus::OK, i * 1000, true);
  }
  h.OnSample(2, 7);
  h.OnSample(2, 3);  // restarted transmitter: no gap counted
  h.OnReject(2, RejectReason::DUPLICATE_RECEIVER, "dup");
  h.OnPose(2, SolveStatus::INVALID_INPUT, 0, false);
  h.OnReject(7, RejectReason::UNKNOWN_TRANSMITTER, "who");
  h.OnDropped(1, 3);
  h.OnRequestedDeadlineMissed(2, 4);
  h.OnOfferedDeadlineMissed(2, 1);
  const HealthSnapshot s = h.Snapshot();
  EXPECT_EQ(s.samples_in, 102u);
  EXPECT_EQ(s.sweeps_missed, 2u);
  EXPECT_EQ(s.rejected, 2u);
  EXPECT_EQ(s.rejected_unknown_transmitter, 1u);
  const auto* t1 = s.Find(1);
  const auto* t2 = s.Find(2);
  ASSERT_TRUE(t1 && t2);
  EXPECT_EQ(t1->poses(SolveStatus::OK), 100u);
  EXPECT_EQ(t1->dropped_stale, 3u);
  EXPECT_EQ(t1->sweeps_missed, 2u);
  EXPECT_EQ(t2->sweeps_missed, 0u);
  EXPECT_EQ(t1->solve_ns_max, 100000);
  EXPECT_NEAR(t1->solve_ns_p50, 50000, 1000);
  EXPECT_NEAR(t1->solve_ns_p99, 99000, 1000);
  EXPECT_EQ(t2->rejected_for(RejectReason::DUPLICATE_RECEIVER), 1u);
  EXPECT_EQ(t2->poses(SolveStatus::INVALID_INPUT), 1u);
  EXPECT_EQ(t2->requested_deadline_missed, 4u);
  EXPECT_EQ(t2->offered_deadline_missed, 1u);
  EXPECT_EQ(t2->solve_ns_max, 0);  // no solve ran
  EXPECT_EQ(t2->last_reject, "dup");
}

// ---------------------------------------------------------------- dispatcher
// The node's own timing deadline (node.timing_deadline_s): one miss per whole
// period without a sample, counted once, restarted by every sample; the next
// check time is the earliest deadline that could pass.
TEST(Health, TimingDeadlinesCountWholeSilentPeriodsOnce) {
  HealthRegistry h;
  h.SetTransmitter(1, "a");
  h.SetTransmitter(2, "b");
  constexpr int64_t ms = 1'000'000, P = 50 * ms;
  std::vector<std::pair<int, uint64_t>> missed;
  EXPECT_EQ(h.CheckTimingDeadlines(0, P, &missed), -1);  // nothing received yet: nothing to miss
  h.OnSample(1, 0, nullptr, 1000 * ms);
  h.OnSample(2, 0, nullptr, 1010 * ms);
  h.OnSample(9, 0, nullptr, 1010 * ms);  // not configured: not watched
  EXPECT_EQ(h.CheckTimingDeadlines(1049 * ms, P, &missed), 1050 * ms);
  EXPECT_TRUE(missed.empty());
  // 1: 2 whole periods silent (1000 -> 1120 ms); 2: 2 as well (1010 -> 1120).
  EXPECT_EQ(h.CheckTimingDeadlines(1120 * ms, P, &missed), 1150 * ms);
  EXPECT_EQ(missed, (std::vector<std::pair<int, uint64_t>>{{1, 2}, {2, 2}}));
  missed.clear();
  EXPECT_EQ(h.CheckTimingDeadlines(1125 * ms, P, &missed), 1150 * ms);  // already counted
  EXPECT_TRUE(missed.empty());
  h.OnSample(1, 1, nullptr, 1130 * ms);  // restarts 1's deadline
  EXPECT_EQ(h.CheckTimingDeadlines(1161 * ms, P, &missed), 1180 * ms);
  EXPECT_EQ(missed, (std::vector<std::pair<int, uint64_t>>{{2, 3}}));
  missed.clear();
  h.OnSample(2, 1, nullptr, 1170 * ms);
  h.OnSample(1, 2, nullptr);  // no arrival time: the deadline is not restarted
  EXPECT_EQ(h.CheckTimingDeadlines(1185 * ms, P, &missed), 1220 * ms);
  EXPECT_EQ(missed, (std::vector<std::pair<int, uint64_t>>{{1, 3}}));
  const HealthSnapshot s = h.Snapshot();
  EXPECT_EQ(s.Find(1)->requested_deadline_missed, 3u);
  EXPECT_EQ(s.Find(2)->requested_deadline_missed, 3u);
  EXPECT_EQ(s.requested_deadline_missed, 6u);
  EXPECT_EQ(h.CheckTimingDeadlines(1185 * ms, 0, &missed), -1);  // period 0: off
}

TEST(Dispatcher, DropsStaleRevolutionsWhenBehindAndKeepsOrder) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB));
  Collector sink;
  HealthRegistry health;
  health.SetTransmitter(1, "closed_form_3pt");
  Dispatcher d(&sink, &health, 2, 64);
  std::string e;
  auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  ASSERT_TRUE(p) << e;
  d.SetPipeline(std::move(p));
  SimSource src(cfg, {1}, Static());
  sink.SetOpen(false);  // the worker blocks publishing its first pose: it has "fallen behind"
  ASSERT_TRUE(d.Submit(ToSample(src.Next(0))));
  // The worker takes sweep 0 off the queue and blocks in Publish (the queue is empty again).
  ASSERT_TRUE(sink.WaitEntered(1));
  for (int k = 1; k <= 5; ++k) ASSERT_TRUE(d.Submit(ToSample(src.Next(0))));
  EXPECT_EQ(health.Snapshot().Find(1)->dropped_stale, 3u);  // 5 queued into 2 slots
  sink.SetOpen(true);
  ASSERT_TRUE(d.WaitIdle(std::chrono::seconds(10)));
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), 3u);
  EXPECT_EQ(poses[0].sweep, 0);
  EXPECT_EQ(poses[1].sweep, 4);  // the newest two survive
  EXPECT_EQ(poses[2].sweep, 5);
  for (const auto& q : poses) EXPECT_EQ(q.status, SolveStatus::OK) << q.message;
  EXPECT_FALSE(d.Submit([] { TimingSample s; s.transmitter_id = 3; return s; }()));
}

// POOL: a few threads serve many transmitters. Every revolution gets exactly
// one pose, each transmitter's in sweep order (one pool thread at a time per
// transmitter), from two submitting threads; a transmitter that is blocked in
// its solve does not block the others; Remove and Stop with work queued.
TEST(Dispatcher, PoolServesManyTransmittersInOrderWithFewThreads) {
  const Config base = Cfg(Yaml(kChainA, kChainB));
  Collector sink;
  HealthRegistry health;
  constexpr int kTx = 40, kRevs = 10;
  Dispatcher d(&sink, &health, kRevs + 2, 64, DispatchMode::POOL, 0, 0, 2);
  EXPECT_EQ(d.pool_threads(), 2);
  std::string e;
  std::vector<std::unique_ptr<SimSource>> src;
  for (int id = 1; id <= kTx; ++id) {
    TransmitterConfig tx = base.transmitters[0];
    tx.calib.id = id;
    health.SetTransmitter(id, "closed_form_3pt>ml_refine");
    auto p = Pipeline::Create(test::Plugins(), tx, base, &e);
    ASSERT_TRUE(p) << e;
    d.SetPipeline(std::move(p));
    Config c = base;
    c.transmitters[0] = tx;
    src.push_back(std::make_unique<SimSource>(c, std::vector<int>{id}, Static()));
  }
  std::vector<TimingSample> a, b;
  for (int k = 0; k < kRevs; ++k)
    for (int id = 1; id <= kTx; ++id) (id % 2 ? a : b).push_back(ToSample(src[static_cast<size_t>(id - 1)]->Next(0)));
  std::thread t1([&] { for (const auto& s : a) EXPECT_TRUE(d.Submit(s)); });
  std::thread t2([&] { for (const auto& s : b) EXPECT_TRUE(d.Submit(s)); });
  t1.join();
  t2.join();
  ASSERT_TRUE(d.WaitIdle(std::chrono::seconds(30)));
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), static_cast<size_t>(kTx * kRevs));
  std::map<int, int64_t> last;
  std::map<int, int> n;
  for (const auto& q : poses) {
    EXPECT_EQ(q.status, SolveStatus::OK) << "tx " << q.transmitter_id << " sweep " << q.sweep << ": " << q.message;
    auto it = last.find(q.transmitter_id);
    if (it != last.end()) {
      EXPECT_GT(q.sweep, it->second) << "tx " << q.transmitter_id << " out of order";
    }
    last[q.transmitter_id] = q.sweep;
    ++n[q.transmitter_id];
  }
  for (int id = 1; id <= kTx; ++id) EXPECT_EQ(n[id], kRevs) << "tx " << id;
  for (int id = 1; id <= kTx; ++id) EXPECT_EQ(health.Snapshot().Find(id)->dropped_stale, 0u);

  // Two transmitters are solved at once, on the two pool threads: both are
  // inside Publish together while the sink holds them.
  sink.SetOpen(false);
  ASSERT_TRUE(d.Submit(ToSample(src[0]->Next(0))));
  ASSERT_TRUE(d.Submit(ToSample(src[1]->Next(0))));
  EXPECT_TRUE(sink.WaitEntered(poses.size() + 2)) << "the second transmitter waited for the first";
  sink.SetOpen(true);
  ASSERT_TRUE(d.WaitIdle(std::chrono::seconds(10)));
  EXPECT_EQ(sink.poses().size(), poses.size() + 2);
  // Remove with revolutions queued, then Stop with more queued: no hang, no crash.
  for (int id = 1; id <= kTx; ++id) d.Submit(ToSample(src[static_cast<size_t>(id - 1)]->Next(0)));
  d.Remove(3);
  EXPECT_FALSE(d.Has(3));
  EXPECT_FALSE(d.Submit(ToSample(src[2]->Next(0))));
  for (int id = 1; id <= kTx; ++id)
    if (id != 3) d.Submit(ToSample(src[static_cast<size_t>(id - 1)]->Next(0)));
  d.Stop();
  EXPECT_FALSE(d.Submit(ToSample(src[0]->Next(0))));
}

// node.prewarm_lead_s: the twin pipeline runs between revolutions (counted:
// the warmer thread inline, the worker itself in worker mode), and the
// published poses are exactly those of a dispatcher without pre-warming fed
// the same samples.
class PrewarmTest : public ::testing::TestWithParam<DispatchMode> {};

TEST_P(PrewarmTest, RunsTheTwinBetweenRevolutionsAndChangesNoPose) {
  const DispatchMode mode = GetParam();
  const Config cfg = Cfg(Yaml(kChainA, kChainB));
  Collector warm_sink, cold_sink;
  HealthRegistry health;
  health.SetTransmitter(1, "closed_form_3pt>ml_refine");
  // Queues as deep as the test (32): on a loaded machine under a sanitizer a
  // solve can stall past two revolutions, and a dropped revolution (counted,
  // another test's subject) would make the two dispatchers' poses differ.
  Dispatcher warm(&warm_sink, &health, 32, 64, mode, 0.005);
  Dispatcher cold(&cold_sink, &health, 32, 64, mode);
  EXPECT_TRUE(warm.prewarming());
  EXPECT_FALSE(cold.prewarming());
  std::string e;
  auto p1 = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  auto twin = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  auto p2 = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  ASSERT_TRUE(p1 && twin && p2) << e;
  warm.SetPipeline(std::move(p1), std::move(twin));
  cold.SetPipeline(std::move(p2));
  SimSourceOptions so;  // moving: the twin's tracking follows the real pipeline's
  so.seed = 11;
  SimSource src(cfg, {1}, so);
  constexpr int kRevs = 12;
  const auto period = std::chrono::duration<double>(1.0 / 30);
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < kRevs; ++k) {
    std::this_thread::sleep_until(start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(k * period));
    const TimingSample s = ToSample(src.Next(0));
    ASSERT_TRUE(warm.Submit(s));
    ASSERT_TRUE(cold.Submit(s));
  }
  ASSERT_TRUE(warm.WaitIdle(std::chrono::seconds(10)));
  ASSERT_TRUE(cold.WaitIdle(std::chrono::seconds(10)));
  // One warm-up is due 5 ms before each of revolutions 1..11. Inline, the
  // warmer polls every 100 ms before the first sample and may find the first
  // ~3 overdue; a loaded machine may make it late for a few more (skipped).
  // Under a sanitizer each warm-up solve is several times slower (ASan and
  // TSan on a loaded 2-core machine: 3 of 11 in time), so there at least one
  // must run; the poses' equality below is asserted the same in every build.
  EXPECT_GE(warm.prewarm_solves(), test::kSanitizerBuild ? 1u : 5u);
  EXPECT_LE(warm.prewarm_solves(), static_cast<uint64_t>(kRevs - 1));
  const auto a = warm_sink.poses(), b = cold_sink.poses();
  ASSERT_EQ(a.size(), static_cast<size_t>(kRevs));
  ASSERT_EQ(b.size(), a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_TRUE(HasPose(a[i].status)) << a[i].message;  // OK, or HIGH_RESIDUAL on a few moving revolutions
    EXPECT_EQ(a[i].sweep, b[i].sweep);
    EXPECT_EQ(a[i].status, b[i].status);
    EXPECT_EQ(a[i].pose.T, b[i].pose.T) << i;
    EXPECT_EQ(a[i].pose.C, b[i].pose.C) << i;
    EXPECT_EQ(a[i].chain, b[i].chain) << i;
  }
  warm.Remove(1);  // while warming up may be running
  EXPECT_FALSE(warm.Submit(ToSample(src.Next(0))));
}

// The same with the default estimator, the tracker: the twin runs
// its own tracker one revolution behind the real one. Mid-stream the
// pipeline and its twin are replaced (a reload): the track restarts, the
// first OK pose after the switch comes within 3 revolutions, no OK pose is
// off by more than 1 cm, and the poses are exactly those of a dispatcher
// without pre-warming given the same samples and the same switch.
TEST_P(PrewarmTest, TrackerTwinFollowsAndAReloadGivesNoWrongPose) {
  const DispatchMode mode = GetParam();
  const Config cfg = Cfg(Yaml(kChainA, kChainB, "", "tracker"));
  Collector warm_sink, cold_sink;
  HealthRegistry health;
  health.SetTransmitter(1, "closed_form_3pt>ml_refine");
  // Queues as deep as the test (32): on a loaded machine under a sanitizer a
  // solve can stall past two revolutions, and a dropped revolution (counted,
  // another test's subject) would make the two dispatchers' poses differ.
  Dispatcher warm(&warm_sink, &health, 32, 64, mode, 0.005);
  Dispatcher cold(&cold_sink, &health, 32, 64, mode);
  auto install = [&] {
    std::string e;
    auto p1 = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
    auto twin = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
    auto p2 = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
    ASSERT_TRUE(p1 && twin && p2) << e;
    warm.SetPipeline(std::move(p1), std::move(twin));
    cold.SetPipeline(std::move(p2));
  };
  install();
  SimSourceOptions so;  // moving, 0.5 m/s: the twin's track must follow it
  so.seed = 12;
  so.speed = 0.5;
  SimSource src(cfg, {1}, so);
  constexpr int kRevs = 24, kSwitch = 12;
  std::map<int64_t, SimRevolution> truth;
  const auto period = std::chrono::duration<double>(1.0 / 30);
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < kRevs; ++k) {
    std::this_thread::sleep_until(start + std::chrono::duration_cast<std::chrono::steady_clock::duration>(k * period));
    if (k == kSwitch) {
      ASSERT_TRUE(warm.WaitIdle(std::chrono::seconds(10)));  // the switch lands between the same two revolutions
      ASSERT_TRUE(cold.WaitIdle(std::chrono::seconds(10)));
      install();
    }
    const SimRevolution r = src.Next(0);
    truth[r.sweep] = r;
    const TimingSample s = ToSample(r);
    ASSERT_TRUE(warm.Submit(s));
    ASSERT_TRUE(cold.Submit(s));
  }
  ASSERT_TRUE(warm.WaitIdle(std::chrono::seconds(10)));
  ASSERT_TRUE(cold.WaitIdle(std::chrono::seconds(10)));
  EXPECT_GE(warm.prewarm_solves(), 5u);
  const auto a = warm_sink.poses(), b = cold_sink.poses();
  ASSERT_EQ(a.size(), static_cast<size_t>(kRevs));
  ASSERT_EQ(b.size(), a.size());
  int first_ok_after_switch = -1, ok = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].sweep, b[i].sweep);
    EXPECT_EQ(a[i].status, b[i].status) << i;
    EXPECT_EQ(a[i].pose.T, b[i].pose.T) << i;
    EXPECT_EQ(a[i].pose.C, b[i].pose.C) << i;
    EXPECT_EQ(a[i].chain, b[i].chain) << i;
    EXPECT_NE(a[i].chain.find("tracker"), std::string::npos) << a[i].chain;
    if (a[i].status != SolveStatus::OK) continue;
    ++ok;
    const SimRevolution& r = truth.at(a[i].sweep);
    EXPECT_LT((a[i].pose.T - r.truth.T).norm(), 0.01) << "sweep " << a[i].sweep;
    EXPECT_LT(RotationDistance(a[i].pose.C, r.truth.C), 0.01) << "sweep " << a[i].sweep;
    if (static_cast<int>(i) >= kSwitch && first_ok_after_switch < 0) first_ok_after_switch = static_cast<int>(i) - kSwitch;
  }
  EXPECT_GE(first_ok_after_switch, 0);
  EXPECT_LE(first_ok_after_switch, 2) << "the first OK pose comes within 3 revolutions of the switch";
  EXPECT_GE(ok, kRevs - 2 * 3);  // at most the first 3 of each track are not OK
  warm.Remove(1);
}

INSTANTIATE_TEST_SUITE_P(Dispatch, PrewarmTest,
                         ::testing::Values(DispatchMode::INLINE, DispatchMode::WORKER, DispatchMode::POOL),
                         [](const ::testing::TestParamInfo<DispatchMode>& i) {
                           return std::string(DispatchModeName(i.param));
                         });

TEST(Dispatcher, InlineSolvesBeforeSubmitReturnsAndSerialisesConcurrentCallers) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB));
  Collector sink;
  HealthRegistry health;
  health.SetTransmitter(1, "closed_form_3pt>ml_refine");
  Dispatcher d(&sink, &health, 2, 64, DispatchMode::INLINE);
  std::string e;
  auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  ASSERT_TRUE(p) << e;
  d.SetPipeline(std::move(p));
  SimSource src(cfg, {1}, Static());
  ASSERT_TRUE(d.Submit(ToSample(src.Next(0))));
  ASSERT_EQ(sink.poses().size(), 1u);  // published in the caller's thread, before Submit returned
  EXPECT_EQ(sink.poses()[0].status, SolveStatus::OK) << sink.poses()[0].message;
  // Two "DDS receive threads" delivering the same transmitter: processed one at
  // a time (the pipeline's tracking is not thread-safe), nothing dropped.
  std::vector<TimingSample> a, b;
  for (int k = 0; k < 20; ++k) (k % 2 ? a : b).push_back(ToSample(src.Next(0)));
  std::thread t1([&] { for (const auto& s : a) d.Submit(s); });
  std::thread t2([&] { for (const auto& s : b) d.Submit(s); });
  t1.join();
  t2.join();
  ASSERT_TRUE(d.WaitIdle(std::chrono::seconds(1)));
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), 21u);
  for (const auto& q : poses) EXPECT_NE(q.status, SolveStatus::INTERNAL_ERROR) << q.message;
  EXPECT_EQ(health.Snapshot().Find(1)->dropped_stale, 0u);
  EXPECT_FALSE(d.Submit([] { TimingSample s; s.transmitter_id = 3; return s; }()));
  d.Remove(1);
  EXPECT_FALSE(d.Submit(ToSample(src.Next(0))));
}

// ---------------------------------------------------------------- node core
// NodeCore over both dispatch modes (node.dispatch).
class NodeCoreTest : public ::testing::TestWithParam<std::string> {
 protected:
  std::string Y(const std::string& c1, const std::string& c2) const {
    // Offline pace (as fast as each solve): no flood guard.
    return Yaml(c1, c2, "node:\n  dispatch: " + GetParam() + "\n  max_rate_factor: 0\n");
  }
};
INSTANTIATE_TEST_SUITE_P(Dispatch, NodeCoreTest, ::testing::Values("worker", "inline", "pool"),
                         [](const auto& info) { return info.param; });

TEST_P(NodeCoreTest, SolvesRejectsAndIsolatesTransmitters) {
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  ASSERT_TRUE(core.Start(Cfg(Y(kChainA, kChainB)), &e)) << e;
  EXPECT_EQ(DispatchModeName(core.options().dispatch), GetParam());
  SimSource src(Cfg(Yaml(kChainA, kChainB)), {}, Static());
  std::map<std::pair<int, int64_t>, SimRevolution> truth;
  int bad = 0;
  for (int k = 0; k < 40; ++k) {
    for (size_t i = 0; i < 2; ++i) {
      SimRevolution r = src.Next(i);
      TimingSample s = ToSample(r);
      if (i == 1 && k % 4 == 1) {  // every fourth revolution of transmitter 2 is broken
        s.hits[0].receiver_id = s.hits[1].receiver_id;
        ++bad;
      }
      truth[{r.transmitter_id, r.sweep}] = r;
      core.OnTiming(s);
      ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));  // offline pace: no drops
    }
  }
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), 80u);
  int ok1 = 0, ok2 = 0, invalid2 = 0;
  for (const auto& p : poses) {
    const auto& r = truth.at({p.transmitter_id, p.sweep});
    if (p.status == SolveStatus::INVALID_INPUT) {
      EXPECT_EQ(p.transmitter_id, 2);
      EXPECT_NE(p.message.find("DUPLICATE_RECEIVER"), std::string::npos) << p.message;
      ++invalid2;
      continue;
    }
    ASSERT_EQ(p.status, SolveStatus::OK) << p.message;
    EXPECT_LT((p.pose.T - r.truth.T).norm(), 0.01);  // static: sub-mm to mm
    (p.transmitter_id == 1 ? ok1 : ok2)++;
  }
  EXPECT_EQ(ok1, 40);
  EXPECT_EQ(invalid2, bad);
  EXPECT_EQ(ok2, 40 - bad);
  const auto h = core.health().Snapshot();
  EXPECT_EQ(h.Find(2)->rejected_for(RejectReason::DUPLICATE_RECEIVER), static_cast<uint64_t>(bad));
  EXPECT_EQ(h.Find(1)->rejected, 0u);
  EXPECT_EQ(h.Find(1)->poses(SolveStatus::OK), 40u);
}

TEST_P(NodeCoreTest, ChainSwapTakesEffectOnTheNextRevolutionAndBadReloadsKeepTheOldChain) {
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  const std::string second = kChainC;
  ASSERT_TRUE(core.Start(Cfg(Y(kChainA, kChainB)), &e)) << e;
  SimSource src(Cfg(Yaml(kChainA, kChainB)), {}, Static());
  auto feed = [&](int n) {
    for (int k = 0; k < n; ++k)
      for (size_t i = 0; i < 2; ++i) {
        core.OnTiming(ToSample(src.Next(i)));
        ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));  // offline pace: no drops
      }
  };
  feed(5);
  ASSERT_TRUE(core.Reload(Cfg(Y(kChainA, second)), &e)) << e;
  const std::string want = "penalty_lm>ml_refine";
  EXPECT_EQ(core.ChainOf(2), want);
  feed(5);
  // Invalid: an unknown solver; a syntax error in the file. Both rejected, old chain kept.
  EXPECT_FALSE(core.Reload(Cfg(Y(kChainA, "[no_such_solver]")), &e));
  EXPECT_NE(e.find("no_such_solver"), std::string::npos) << e;
  const std::string path = ::testing::TempDir() + "/node_core_bad.yaml";
  std::ofstream(path) << "transmitters: [\n";
  EXPECT_FALSE(core.Reload(path, &e));
  EXPECT_NE(e.find("node_core_bad.yaml"), std::string::npos) << e;
  EXPECT_EQ(core.ChainOf(2), want);
  feed(5);
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), 30u);
  for (const auto& p : poses) {
    ASSERT_EQ(p.status, SolveStatus::OK) << p.message;
    if (p.transmitter_id == 1)
      EXPECT_EQ(p.chain, "closed_form_3pt>ml_refine") << "sweep " << p.sweep;
    else if (p.sweep < 5)
      EXPECT_EQ(p.chain, "linear_lsq>ml_refine") << "tx 2 sweep " << p.sweep;
    else
      EXPECT_EQ(p.chain, want) << "tx 2 sweep " << p.sweep;  // from sweep 5, the first after the reload
  }
  const auto h = core.health().Snapshot();
  EXPECT_EQ(h.reloads_ok, 1u);
  EXPECT_EQ(h.reloads_failed, 2u);
  EXPECT_EQ(h.Find(2)->chain, want);
}

// ---------------------------------------------------------------- hostile input
// Sweep numbers come from the wire: repeated, backwards and jumping sweeps
// are counted apart, over the whole int64 range, without overflow (UBSan
// found INT64_MAX overflowing here) and without adding a jump to sweeps_missed.
TEST(Health, SweepNumbersAreValidatedWithoutOverflow) {
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max(), kMin = std::numeric_limits<int64_t>::min();
  HealthRegistry h;
  h.SetTransmitter(1, "a");
  EXPECT_EQ(h.OnSample(1, 10), 0u);
  EXPECT_EQ(h.OnSample(1, 13), 2u);    // 11, 12 lost
  EXPECT_EQ(h.OnSample(1, 13), 0u);    // repeated
  EXPECT_EQ(h.OnSample(1, 5), 0u);     // backwards (restart)
  EXPECT_EQ(h.OnSample(1, 1000000), 0u);  // a jump of ~1e6: not 999 994 lost revolutions
  EXPECT_EQ(h.OnSample(1, kMax), 0u);  // jump to INT64_MAX
  EXPECT_EQ(h.OnSample(1, kMax), 0u);  // repeated at INT64_MAX
  EXPECT_EQ(h.OnSample(1, kMin), 0u);  // backwards to INT64_MIN
  EXPECT_EQ(h.OnSample(1, kMax), 0u);  // INT64_MIN -> INT64_MAX: 2^64 - 1 apart, exact
  EXPECT_EQ(h.OnSample(1, -5), 0u);
  EXPECT_EQ(h.OnSample(1, -2), 2u);    // negative sweeps are numbers like any other
  EXPECT_EQ(h.OnSample(1, -2 + 1 + static_cast<int64_t>(HealthRegistry::kMaxSweepGap)),
            HealthRegistry::kMaxSweepGap);  // the largest gap still counted as lost
  const auto s = h.Snapshot();
  const auto* t = s.Find(1);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->sweeps_missed, 4u + HealthRegistry::kMaxSweepGap);
  EXPECT_EQ(s.sweeps_missed, t->sweeps_missed);
  EXPECT_EQ(t->sweeps_repeated, 2u);
  EXPECT_EQ(t->sweeps_backwards, 3u);
  EXPECT_EQ(t->sweep_jumps, 3u);
  EXPECT_EQ(t->samples_in, 12u);
}

// An unconfigured transmitter id gets no pose (a pose would take a pose
// writer instance per id: a storm of ids used all 256); it is counted, with
// the last id, and the configured transmitters are unaffected.
TEST_P(NodeCoreTest, UnknownTransmittersAreCountedNotAnswered) {
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  ASSERT_TRUE(core.Start(Cfg(Y(kChainA, kChainB)), &e)) << e;
  EXPECT_TRUE(core.KnowsTransmitter(1));
  EXPECT_FALSE(core.KnowsTransmitter(3));
  SimSource src(Cfg(Yaml(kChainA, kChainB)), {1}, Static());
  for (int k = 0; k < 20; ++k) {
    TimingSample s = ToSample(src.Next(0));
    core.OnTiming(s);
    for (int j = 0; j < 50; ++j) {  // 1000 distinct unknown ids in all
      s.transmitter_id = 1000 + 50 * k + j;
      core.OnTiming(s);
    }
    ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));
  }
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), 20u);
  for (const auto& p : poses) {
    EXPECT_EQ(p.transmitter_id, 1);
    EXPECT_EQ(p.status, SolveStatus::OK) << p.message;
  }
  const auto h = core.health().Snapshot();
  EXPECT_EQ(h.rejected_unknown_transmitter, 1000u);
  EXPECT_EQ(h.last_unknown_transmitter, 1000 + 50 * 19 + 49);
  EXPECT_EQ(h.transmitters.size(), 2u);  // no health entry per unknown id either
  EXPECT_EQ(h.Find(1)->poses(SolveStatus::OK), 20u);
}

// SIGHUP with any malformed file: Reload returns false with a message naming
// the file (never throws: it aborted lps_node), the running chains stay and
// keep solving.
TEST_P(NodeCoreTest, MalformedReloadsAreRejectedAndKeepTheRunningChains) {
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  ASSERT_TRUE(core.Start(Cfg(Y(kChainA, kChainB)), &e)) << e;
  const std::string good = Y(kChainA, kChainC);
  const std::vector<std::pair<const char*, std::string>> bad = {
      {"node: 5", Yaml(kChainA, kChainC, "node: 5\n")},
      {"node a list", Yaml(kChainA, kChainC, "node: [1, 2]\n")},
      {"map key in node", Yaml(kChainA, kChainC, "node:\n  {a: 1}: 2\n")},
      {"list key in node.profiles", Yaml(kChainA, kChainC, "node:\n  profiles: {[x]: y}\n")},
      {"map key at the top", "{k: v}: 1\n" + good},
      {"huge twist_window", "tracking: {twist_window: 2000000000}\n" + good},
      {"domain_id a map", Yaml(kChainA, kChainC, "node:\n  domain_id: {a: 1}\n")},
      {"health_period_s junk", Yaml(kChainA, kChainC, "node:\n  health_period_s: fast\n")},
      {"queue_depth beyond int64", Yaml(kChainA, kChainC, "node:\n  queue_depth: 99999999999999999999999\n")},
      {"plugin_dir elsewhere", "plugin_dir: /tmp\n" + good.substr(good.find('\n') + 1)},
  };
  const std::string path = ::testing::TempDir() + "/node_core_malformed.yaml";
  SimSource src(Cfg(Yaml(kChainA, kChainB)), {}, Static());
  uint64_t failed = 0;
  for (const auto& [what, yaml] : bad) {
    std::ofstream(path) << yaml;
    bool ok = true;
    try {
      ok = core.Reload(path, &e);
    } catch (const std::exception& x) {
      ADD_FAILURE() << what << ": Reload threw " << x.what();
      continue;
    }
    EXPECT_FALSE(ok) << what;
    EXPECT_NE(e.find("node_core_malformed.yaml"), std::string::npos) << what << ": " << e;
    ++failed;
    EXPECT_EQ(core.ChainOf(2), "linear_lsq>ml_refine") << what;
    for (size_t i = 0; i < 2; ++i) core.OnTiming(ToSample(src.Next(i)));
    ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));
  }
  const auto h = core.health().Snapshot();
  EXPECT_EQ(h.reloads_failed, failed);
  EXPECT_EQ(h.reloads_ok, 0u);
  for (const auto& p : sink.poses()) EXPECT_EQ(p.status, SolveStatus::OK) << p.message;
  EXPECT_EQ(sink.poses().size(), 2 * failed);
}

// node.health_period_s changes on reload are seen through the atomic the
// health thread reads (the reload used to write the option the health thread
// read without synchronisation; TSan is the test of the race itself).
TEST(NodeCore, HealthPeriodIsPublishedToOtherThreadsOnReload) {
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  ASSERT_TRUE(core.Start(Cfg(Yaml(kChainA, kChainB, "node:\n  health_period_s: 0.5\n")), &e)) << e;
  EXPECT_DOUBLE_EQ(core.health_period_s(), 0.5);
  std::atomic<bool> stop{false};
  std::atomic<int> seen_new{0};
  std::thread reader([&] {
    while (!stop) {
      if (core.health_period_s() == 0.25) seen_new = 1;
      (void)core.options().health_period_s;
    }
  });
  ASSERT_TRUE(core.Reload(Cfg(Yaml(kChainA, kChainB, "node:\n  health_period_s: 0.25\n")), &e)) << e;
  for (int i = 0; i < 1000 && !seen_new; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  stop = true;
  reader.join();
  EXPECT_EQ(seen_new.load(), 1);
  EXPECT_DOUBLE_EQ(core.options().health_period_s, 0.25);
}

// Plugins load only from the plugin directory of the build (or install)
// unless the operator allows the configured one (lps_node --allow-plugin-dir).
TEST(NodeCore, PluginDirOutsideTheInstallNeedsTheFlag) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(::testing::TempDir()) / "lps_other_plugins";
  fs::remove_all(dir);
  fs::create_directories(dir);
  for (const auto& de : fs::directory_iterator(LPS_PLUGIN_DIR))
    if (de.path().extension() == ".so") fs::create_symlink(de.path(), dir / de.path().filename());
  std::string y = Yaml(kChainA, kChainB);
  y = "plugin_dir: " + dir.string() + y.substr(y.find('\n'));
  {
    Collector sink;
    NodeCore core(&sink);
    std::string e;
    EXPECT_FALSE(core.Start(Cfg(y), &e));
    EXPECT_NE(e.find("plugin_dir: " + dir.string()), std::string::npos) << e;
    EXPECT_NE(e.find("--allow-plugin-dir"), std::string::npos) << e;
  }
  {
    Collector sink;
    NodeCore core(&sink);
    core.AllowConfiguredPluginDir(true);
    std::string e;
    EXPECT_TRUE(core.Start(Cfg(y), &e)) << e;
  }
  {  // the build's own directory, spelled differently, is the plugin directory
    Collector sink;
    NodeCore core(&sink);
    std::string e;
    std::string y2 = Yaml(kChainA, kChainB);
    y2 = "plugin_dir: " + std::string(LPS_PLUGIN_DIR) + "/../plugins/" + y2.substr(y2.find('\n'));
    EXPECT_TRUE(core.Start(Cfg(y2), &e)) << e;
  }
  fs::remove_all(dir);
}

TEST(NodeCore, MoreTransmittersThanTheInstanceLimitAreAConfigurationError) {
  std::string y = "plugin_dir: " + std::string(LPS_PLUGIN_DIR) + "\ntransmitters:\n";
  for (int id = 1; id <= kMaxTransmitters + 1; ++id)
    y += "  - id: " + std::to_string(id) + "\n    rev_per_s: 30\n" + std::string(kPlanes) + "    chain: " + kChainA + "\n";
  y += "landmarks:\n  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}\n";
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  EXPECT_FALSE(core.Start(Cfg(y), &e));
  EXPECT_NE(e.find(std::to_string(kMaxTransmitters + 1) + " configured, at most " + std::to_string(kMaxTransmitters)),
            std::string::npos)
      << e;
}

// The flood guard (node.max_rate_factor): 200 revolutions of
// transmitter 1 submitted back to back (thousands per second against 30 rev/s)
// pass only as a burst of kRateBurst, the rest are dropped unprocessed and
// counted; transmitter 2, submitted in between, has its own bucket and loses
// nothing. Without the guard (factor 0) every one is processed (or, in worker
// mode, dropped as stale by the bounded queue).
class FloodGuardTest : public ::testing::TestWithParam<DispatchMode> {};

TEST_P(FloodGuardTest, AFloodOnOneTransmitterIsDroppedAndCountedAndSparesTheOthers) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB));
  for (const double factor : {3.0, 0.0}) {
    Collector sink;
    HealthRegistry health;
    health.SetTransmitter(1, "a");
    health.SetTransmitter(2, "b");
    Dispatcher d(&sink, &health, 2, 64, GetParam(), 0, factor);
    for (int i = 0; i < 2; ++i) {
      std::string e;
      auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[static_cast<size_t>(i)], cfg, &e);
      ASSERT_TRUE(p) << e;
      d.SetPipeline(std::move(p));
    }
    SimSource src(cfg, {}, Static());
    int tx2 = 0;
    for (int k = 0; k < 200; ++k) {
      ASSERT_TRUE(d.Submit(ToSample(src.Next(0))));
      if (k % 40 == 0) {
        ASSERT_TRUE(d.Submit(ToSample(src.Next(1))));
        ++tx2;
      }
    }
    ASSERT_TRUE(d.WaitIdle(std::chrono::seconds(10)));
    const auto snap = health.Snapshot();
    const auto* h1 = snap.Find(1);
    const auto* h2 = snap.Find(2);
    ASSERT_TRUE(h1 && h2);
    uint64_t poses1 = 0, poses2 = 0;
    for (const auto& q : sink.poses()) (q.transmitter_id == 1 ? poses1 : poses2)++;
    EXPECT_EQ(poses1 + h1->dropped_over_rate + h1->dropped_stale, 200u) << "every sample accounted for";
    // Transmitter 2 loses nothing to the guard (in worker mode its own queue
    // may drop a stale one: 5 samples within a millisecond).
    EXPECT_EQ(poses2 + h2->dropped_stale, static_cast<uint64_t>(tx2));
    if (GetParam() == DispatchMode::INLINE) {
      EXPECT_EQ(poses2, static_cast<uint64_t>(tx2));
    }
    EXPECT_EQ(h2->dropped_over_rate, 0u);
    if (factor > 0) {
      // The burst, plus what refills meanwhile (3 x 30 Hz of the time the
      // 200 samples take: longer under a sanitizer, several times slower).
      const uint64_t refill = test::kSanitizerBuild ? 24 : 2;
      EXPECT_LE(poses1, static_cast<uint64_t>(Dispatcher::kRateBurst) + refill);
      EXPECT_GE(h1->dropped_over_rate, 200u - static_cast<uint64_t>(Dispatcher::kRateBurst) - refill);
      EXPECT_EQ(snap.dropped_over_rate, h1->dropped_over_rate);
    } else {
      EXPECT_EQ(h1->dropped_over_rate, 0u);
      if (GetParam() == DispatchMode::INLINE) {
        EXPECT_EQ(poses1, 200u);
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Dispatch, FloodGuardTest,
                         ::testing::Values(DispatchMode::INLINE, DispatchMode::WORKER, DispatchMode::POOL),
                         [](const ::testing::TestParamInfo<DispatchMode>& i) {
                           return std::string(DispatchModeName(i.param));
                         });

// A hit the tracker's gate leaves out is counted per pose
// (PoseOut::hits_rejected) and per transmitter in health (hits_rejected,
// revolutions_with_rejected_hits), over both dispatch modes. Two revolutions
// of a moving transmitter get one hit each shifted by 50 us (~32 arcmin at
// 30 rev/s): the tracker leaves it out, the pose stays right.
TEST_P(NodeCoreTest, TrackerCountsAnOutlierHitInThePoseAndInHealth) {
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  const std::string y =
      Yaml(kChainA, kChainB, "node:\n  dispatch: " + GetParam() + "\n  max_rate_factor: 0\n", "tracker");
  ASSERT_TRUE(core.Start(Cfg(y), &e)) << e;
  SimSourceOptions so;
  so.seed = 5;
  SimSource src(Cfg(y), {1}, so);
  std::map<int64_t, SimRevolution> truth;
  const std::set<int64_t> outliers = {8, 14};
  for (int k = 0; k < 20; ++k) {
    SimRevolution r = src.Next(0);
    TimingSample s = ToSample(r);
    if (outliers.count(r.sweep)) {
      TimingHit& h = s.hits[2];
      const int64_t period = static_cast<int64_t>(1e9 / 30);
      h.t1 += (h.t1 - h.t0 < period / 2) ? 50'000 : -50'000;  // stays inside the revolution
    }
    truth[r.sweep] = r;
    core.OnTiming(s);
    ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));  // offline pace: no drops
  }
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), 20u);
  uint64_t sum = 0, revs = 0;
  for (const auto& p : poses) {
    EXPECT_NE(p.chain.find("tracker"), std::string::npos) << p.chain;  // the tracker ran (stages)
    sum += static_cast<uint64_t>(p.hits_rejected);
    revs += p.hits_rejected > 0;
    if (outliers.count(p.sweep)) {
      EXPECT_GE(p.hits_rejected, 1) << "sweep " << p.sweep << " " << p.message;
      EXPECT_EQ(p.status, SolveStatus::OK) << "sweep " << p.sweep << " " << p.message;
    } else {
      EXPECT_EQ(p.hits_rejected, 0) << "sweep " << p.sweep;
    }
    if (p.status == SolveStatus::OK) {
      EXPECT_LT((p.pose.T - truth.at(p.sweep).truth.T).norm(), 0.01) << "sweep " << p.sweep;
    }
    if (p.sweep >= 2) {
      EXPECT_EQ(p.status, SolveStatus::OK) << "sweep " << p.sweep << " " << p.message;
    }
  }
  EXPECT_GE(sum, 2u);
  const auto h = core.health().Snapshot();
  ASSERT_TRUE(h.Find(1));
  EXPECT_EQ(h.Find(1)->hits_rejected, sum);
  EXPECT_EQ(h.Find(1)->revolutions_with_rejected_hits, revs);
  EXPECT_EQ(h.hits_rejected, sum);
  EXPECT_EQ(revs, 2u);
}

// A receiver missing from the transmitter's landmark map at solve time (the
// validator is bypassed here) is UNKNOWN_RECEIVER, not TIME_OUT_OF_RANGE.
TEST(Dispatcher, UnknownReceiverIsCountedAsItsOwnReason) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB));
  Collector sink;
  HealthRegistry health;
  health.SetTransmitter(1, "x");
  Dispatcher d(&sink, &health, 2, 64);
  std::string e;
  auto p = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  ASSERT_TRUE(p) << e;
  d.SetPipeline(std::move(p));
  SimSource src(cfg, {1}, Static());
  TimingSample s = ToSample(src.Next(0));
  s.hits[1].receiver_id = 42;
  ASSERT_TRUE(d.Submit(s));
  TimingSample s2 = ToSample(src.Next(0));
  s2.hits[0].t1 = s2.hits[0].t0 - 1;
  ASSERT_TRUE(d.Submit(s2));
  ASSERT_TRUE(d.WaitIdle(std::chrono::seconds(10)));
  const auto snap = health.Snapshot();  // Find points into it: keep it alive
  const auto* t = snap.Find(1);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->rejected_for(RejectReason::UNKNOWN_RECEIVER), 1u);
  EXPECT_EQ(t->rejected_for(RejectReason::TIME_OUT_OF_RANGE), 1u);
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_NE(poses[0].message.find("UNKNOWN_RECEIVER: receiver 42"), std::string::npos) << poses[0].message;
}

// The gyro in the node: a transmitter's gyro samples (NodeCore::OnRate,
// the <prefix>rate topic) reach its tracker with the revolution they fall in,
// [t0, t0 + one period), exactly as Pipeline::Solve gets them offline
// (lps_solve --gyro): the node's poses equal the offline ones, and differ from
// those of the same revolutions without the gyro. Moving at 0.5 m/s, 200 Hz.
TEST_P(NodeCoreTest, GyroSamplesReachTheTrackerAsOffline) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB,
                              "node:\n  dispatch: " + GetParam() + "\n  max_rate_factor: 0\n  prewarm_lead_s: 0\n",
                              "tracker"));
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  ASSERT_TRUE(core.Start(cfg, &e)) << e;
  const TransmitterConfig& tx = *cfg.FindTransmitter(1);
  auto with = Pipeline::Create(test::Plugins(), tx, cfg, &e);
  auto without = Pipeline::Create(test::Plugins(), tx, cfg, &e);
  ASSERT_TRUE(with && without) << e;
  SimSourceOptions so;
  so.seed = 7;
  so.speed = 0.5;
  SimSource src(cfg, {1}, so);
  OmegaEstimator omega(tx.calib.omega, tx.calib.omega_tolerance);
  std::vector<SolveResult> offline, plain;
  int64_t origin = 0, rates_sent = 0;
  const int kRevs = 40;
  for (int k = 0; k < kRevs; ++k) {
    RateBatch b;
    b.transmitter_id = 1;
    b.samples = src.GyroOfNext(0, GyroSimOptions());  // 200 Hz, 0.002 rad/s
    const SimRevolution r = src.Next(0);
    rates_sent += static_cast<int64_t>(b.samples.size());
    core.OnRate(b);
    core.OnTiming(ToSample(r));
    ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));
    // Offline, as the dispatcher does it (angles, speed, time origin).
    const int64_t t0 = r.hits.at(0).t0;
    const double om = omega.Update(t0);
    if (k == 0) origin = t0;
    std::vector<Observation> obs;
    for (const auto& h : r.hits) {
      Observation o;
      o.receiver_id = h.receiver_id;
      o.landmark = cfg.landmarks.Find(h.receiver_id)->p;
      ASSERT_TRUE(TimingToAngles(h, om, &o.theta[0], &o.theta[1], &e)) << e;
      obs.push_back(o);
    }
    std::vector<RateSample> rs;
    const int64_t t_end = t0 + static_cast<int64_t>(std::llround(kTwoPi / om * 1e9));
    for (const auto& g : b.samples) {
      EXPECT_TRUE(g.t_ns >= t0 && g.t_ns < t_end) << "revolution " << k << ": a gyro sample outside it";
      RateSample x;
      x.t = 1e-9 * static_cast<double>(g.t_ns - t0);
      x.w = g.w;
      rs.push_back(x);
    }
    SolveResult a, c;
    std::string st;
    with->Solve(obs.data(), static_cast<int>(obs.size()), om, 1e-9 * static_cast<double>(t0 - origin), &a, &st,
                rs.data(), static_cast<int>(rs.size()));
    without->Solve(obs.data(), static_cast<int>(obs.size()), om, 1e-9 * static_cast<double>(t0 - origin), &c, &st);
    offline.push_back(a);
    plain.push_back(c);
  }
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), static_cast<size_t>(kRevs));
  int ok = 0, differ = 0;
  for (int k = 0; k < kRevs; ++k) {
    const PoseOut& p = poses[static_cast<size_t>(k)];
    ASSERT_EQ(p.status, offline[static_cast<size_t>(k)].status) << "revolution " << k << " " << p.message;
    if (!HasPose(p.status)) continue;
    ok += p.status == SolveStatus::OK;
    EXPECT_LT((p.pose.T - offline[static_cast<size_t>(k)].pose.T).norm(), 1e-12) << "revolution " << k;
    EXPECT_LT((p.pose.C - offline[static_cast<size_t>(k)].pose.C).norm(), 1e-12) << "revolution " << k;
    EXPECT_LT((p.covariance - offline[static_cast<size_t>(k)].covariance).norm(),
              1e-9 * offline[static_cast<size_t>(k)].covariance.norm())
        << "revolution " << k;
    if (HasPose(plain[static_cast<size_t>(k)].status))
      differ += (p.pose.C - plain[static_cast<size_t>(k)].pose.C).norm() > 1e-9;
  }
  EXPECT_GE(ok, kRevs - 3);
  EXPECT_GE(differ, kRevs / 2) << "the gyro changed too few poses: were the rates used at all?";
  const auto h = core.health().Snapshot();
  const auto* t1 = h.Find(1);
  ASSERT_TRUE(t1);
  EXPECT_EQ(t1->rate_samples_in, static_cast<uint64_t>(rates_sent));
  EXPECT_EQ(t1->rate_samples_used, static_cast<uint64_t>(rates_sent));
  EXPECT_EQ(t1->rate_samples_rejected + t1->rate_samples_late + t1->rate_samples_unused, 0u);
  EXPECT_EQ(h.rate_samples_in, static_cast<uint64_t>(rates_sent));
}

// Every gyro sample is accounted for: invalid ones (not finite, over 100
// rad/s, outside the hub time range, not after the previous one) are
// rejected; one older than the last solved revolution is late; one before the
// first revolution is unused; those of an unconfigured transmitter are
// rejected at node level. in = rejected + used + late + unused.
TEST(NodeCore, GyroSamplesAreCheckedAndEveryOneCounted) {
  const Config cfg = Cfg(Yaml(kChainA, kChainB, "node:\n  dispatch: inline\n  prewarm_lead_s: 0\n", "tracker"));
  Collector sink;
  NodeCore core(&sink);
  std::string e;
  ASSERT_TRUE(core.Start(cfg, &e)) << e;
  SimSource src(cfg, {1}, SimSourceOptions());
  const SimRevolution r0 = src.Next(0), r1 = src.Next(0);
  const int64_t t0 = r0.hits.at(0).t0, ms = 1'000'000;
  const auto rate = [](int64_t t, double w) {
    TimedRate g;
    g.t_ns = t;
    g.w = Vec3(0.01, -0.02, w);
    return g;
  };
  RateBatch unknown;
  unknown.transmitter_id = 9;
  unknown.samples = {rate(t0, 0.1), rate(t0 + ms, 0.1), rate(t0 + 2 * ms, 0.1)};
  core.OnRate(unknown);
  RateBatch b;
  b.transmitter_id = 1;
  b.samples = {rate(t0 - ms, 0.1),                                      // before the first revolution: unused
               rate(t0, std::numeric_limits<double>::quiet_NaN()),      // rejected
               rate(t0 + ms / 2, 200),                                  // rejected: over 100 rad/s
               rate(-5, 0.1),                                           // rejected: hub time range
               rate(t0 + ms, 0.1),                                      // used (revolution 0)
               rate(t0 + ms, 0.1),                                      // rejected: not after the previous one
               rate(t0 + 2 * ms, 0.1)};                                 // used
  core.OnRate(b);
  core.OnTiming(ToSample(r0));
  b.samples = {rate(t0 + 3 * ms, 0.1),                                  // late: revolution 0 is solved
               rate(r1.hits.at(0).t0 + ms, 0.1)};                       // used (revolution 1)
  core.OnRate(b);
  core.OnTiming(ToSample(r1));
  ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));
  const auto h = core.health().Snapshot();
  const auto* t = h.Find(1);
  ASSERT_TRUE(t);
  EXPECT_EQ(t->rate_samples_in, 9u);
  EXPECT_EQ(t->rate_samples_rejected, 4u);
  EXPECT_EQ(t->rate_samples_used, 3u);
  EXPECT_EQ(t->rate_samples_late, 1u);
  EXPECT_EQ(t->rate_samples_unused, 1u);
  EXPECT_EQ(h.rate_samples_in, 12u);
  EXPECT_EQ(h.rate_samples_rejected, 7u);
  EXPECT_EQ(sink.poses().size(), 2u);
}

// A reload keeps the running pipeline (and its track) of every
// transmitter whose configuration did not change (TransmitterConfig::
// fingerprint: comments and layout of the file do not count). Reloading the
// same text mid-stream changes no pose (equal to a node never reloaded);
// reloading with only transmitter 2's chain changed restarts transmitter 2's
// track alone.
TEST(NodeCore, ReloadKeepsTheTracksOfUnchangedTransmitters) {
  const std::string node = "node:\n  dispatch: inline\n  prewarm_lead_s: 0\n";
  const std::string y = Yaml(kChainA, kChainA, node, "tracker");
  const std::string y_commented = "# reloaded, reformatted\n" + y + "\n# end\n";
  const std::string y_changed = Yaml(kChainA, kChainC, node, "tracker");  // transmitter 2 only
  Collector sink, ref_sink;
  NodeCore core(&sink), ref(&ref_sink);
  std::string e;
  ASSERT_TRUE(core.Start(Cfg(y), &e)) << e;
  ASSERT_TRUE(ref.Start(Cfg(y), &e)) << e;
  SimSourceOptions so;
  so.seed = 21;
  so.speed = 0.5;
  SimSource src(Cfg(y), {1, 2}, so);
  constexpr int kRevs = 30, kSame = 10, kChanged = 20;
  for (int k = 0; k < kRevs; ++k) {
    if (k == kSame) {
      ASSERT_TRUE(core.Reload(Cfg(y_commented), &e)) << e;
    }
    if (k == kChanged) {
      ASSERT_TRUE(core.Reload(Cfg(y_changed), &e)) << e;
    }
    for (size_t i = 0; i < 2; ++i) {
      const TimingSample s = ToSample(src.Next(i));
      core.OnTiming(s);
      ref.OnTiming(s);
    }
  }
  ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));
  ASSERT_TRUE(ref.WaitIdle(std::chrono::seconds(10)));
  const auto a = sink.poses(), b = ref_sink.poses();
  ASSERT_EQ(a.size(), 2u * kRevs);
  ASSERT_EQ(b.size(), a.size());
  int tx2_not_ok_after_change = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const int k = static_cast<int>(i / 2);
    ASSERT_EQ(a[i].transmitter_id, b[i].transmitter_id);
    if (k < kChanged || a[i].transmitter_id == 1) {
      // Same pipeline and track as the node never reloaded.
      EXPECT_EQ(a[i].status, b[i].status) << "revolution " << k << " transmitter " << a[i].transmitter_id;
      EXPECT_EQ(a[i].pose.T, b[i].pose.T) << "revolution " << k << " transmitter " << a[i].transmitter_id;
      if (k >= 3) {
        EXPECT_EQ(a[i].status, SolveStatus::OK) << "revolution " << k << " " << a[i].message;
      }
    } else {
      EXPECT_NE(a[i].chain.find("penalty_lm"), std::string::npos) << a[i].chain;  // the new chain from here on
      tx2_not_ok_after_change += a[i].status != SolveStatus::OK;
    }
  }
  EXPECT_GE(tx2_not_ok_after_change, 1) << "transmitter 2's track did not restart with its new chain";
  EXPECT_EQ(core.health().Snapshot().reloads_ok, 2u);
}

}  // namespace
}  // namespace lps::node
