// The plugin boundary at the node: a plugin whose Solve
// throws yields an INTERNAL_ERROR pose with the message, and the node keeps
// serving, in both dispatch modes (inline: the exception would otherwise
// unwind into the DDS listener; worker: it would end the worker thread), and
// Stop returns. Uses the test-only plugin test_throwing
// (tests/plugins/throwing_plugin.cc), which throws when a revolution has
// exactly 5 receivers (4: a non-std exception).
#include <lps_node/node_core.h>
#include <lps_node/sim_source.h>

#include "test_util.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <mutex>

namespace lps::node {
namespace {

class Collector : public PoseSink {
 public:
  void Publish(const PoseOut& p) override {
    std::lock_guard<std::mutex> l(m_);
    poses_.push_back(p);
  }
  std::vector<PoseOut> poses() {
    std::lock_guard<std::mutex> l(m_);
    return poses_;
  }

 private:
  std::mutex m_;
  std::vector<PoseOut> poses_;
};

std::string Yaml(const std::string& dispatch) {
  // estimator chain: the throwing stage's status reaches each pose directly.
  return "plugin_dir: " + std::string(LPS_THROWING_PLUGIN_DIR) + R"(
tracking:
  estimator: chain
transmitters:
  - id: 1
    rev_per_s: 30
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    chain: [test_throwing]
landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
  - {id: 4, x: 4.724948, y: 4.671676, z: 2.144130}
  - {id: 5, x: 4.719113, y: 5.831355, z: 2.150470}
  - {id: 6, x: 6.604870, y: 6.478240, z: 1.601700}
node:
  dispatch: )" + dispatch + "\n  timing_deadline_s: 0\n  prewarm_lead_s: 0\n";  // no twin solves: exact counts
}

class ThrowingPluginAtTheNode : public ::testing::TestWithParam<std::string> {};
INSTANTIATE_TEST_SUITE_P(Dispatch, ThrowingPluginAtTheNode, ::testing::Values("worker", "inline"),
                         [](const auto& info) { return info.param; });

TEST_P(ThrowingPluginAtTheNode, YieldsInternalErrorAndKeepsServing) {
  const Config cfg = ParseConfig(Yaml(GetParam()), std::string(LPS_SOURCE_DIR) + "/config/test.yaml");
  Collector sink;
  NodeCore core(&sink);
  // The throwing plugin lives in a test-only directory: allowed as lps_node
  // --allow-plugin-dir would.
  core.AllowConfiguredPluginDir(true);
  std::string e;
  ASSERT_TRUE(core.Start(cfg, &e)) << e;
  SimSourceOptions so;
  so.speed = 0;
  so.weave_deg = 0;
  SimSource src(cfg, {1}, so);
  const uint64_t before = PluginHost::ProcessExceptions();
  // 12 revolutions: every third loses receivers down to 5 (the plugin throws
  // std::runtime_error), the one after that down to 4 (it throws an int).
  std::vector<SolveStatus> want;
  for (int k = 0; k < 12; ++k) {
    SimRevolution r = src.Next(0);
    ASSERT_EQ(r.hits.size(), 6u);
    TimingSample s;
    s.transmitter_id = r.transmitter_id;
    s.sweep = r.sweep;
    s.hits = r.hits;
    if (k % 3 == 1) s.hits.resize(5);
    if (k % 3 == 2 && k % 2 == 0) s.hits.resize(4);
    want.push_back(s.hits.size() == 6 ? SolveStatus::OK : SolveStatus::INTERNAL_ERROR);
    core.OnTiming(s);
    ASSERT_TRUE(core.WaitIdle(std::chrono::seconds(10)));
  }
  core.Stop();  // returns: nothing was left half-done by an exception
  const auto poses = sink.poses();
  ASSERT_EQ(poses.size(), want.size());
  int errors = 0;
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ(poses[i].status, want[i]) << i << ": " << poses[i].message;
    if (want[i] == SolveStatus::INTERNAL_ERROR) {
      ++errors;
      EXPECT_NE(poses[i].message.find("solver 'test_throwing' threw"), std::string::npos) << poses[i].message;
    }
  }
  EXPECT_EQ(errors, 6);
  EXPECT_EQ(PluginHost::ProcessExceptions(), before + 6);
  const auto h = core.health().Snapshot();
  EXPECT_EQ(h.Find(1)->poses(SolveStatus::INTERNAL_ERROR), 6u);
  EXPECT_EQ(h.Find(1)->poses(SolveStatus::OK), 6u);
}

}  // namespace
}  // namespace lps::node
