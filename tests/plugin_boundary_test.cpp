// The plugin boundary: the exception guard, the ABI check of the
// descriptor, and the solvers' declared needs.
//
// Test-only plugins (tests/plugins/, built into LPS_TEST_PLUGIN_DIR, never
// into the plugin directory nor installed):
//   throwing/liblps_solver_test_throwing.so throws from Solve / create on request
//   liblps_solver_test_skew_cxx11_abi0.so  built with _GLIBCXX_USE_CXX11_ABI=0
//   liblps_solver_test_skew_eigen_align.so built with EIGEN_MAX_STATIC_ALIGN_BYTES=32
//   liblps_solver_test_skew_abi_version.so descriptor claiming ABI 99
//   liblps_solver_test_skew_v1.so          the ABI 1 entry point only
#include "test_util.h"

#include <algorithm>
#include <cstring>

namespace lps {
namespace {

std::string TestPlugin(const std::string& name) {
  return std::string(name == "test_throwing" ? LPS_THROWING_PLUGIN_DIR : LPS_TEST_PLUGIN_DIR) + "/liblps_solver_" +
         name + ".so";
}

PluginHost& ThrowingHost() {
  static PluginHost host = [] {
    PluginHost h;
    std::string e;
    EXPECT_TRUE(h.LoadFile(TestPlugin("test_throwing"), &e)) << e;
    return h;
  }();
  return host;
}

SolveInput InputWith(const std::vector<Observation>& obs, int n) {
  SolveInput in;
  in.calib = &test::RefCal();
  in.landmarks = &test::RefMap();
  in.obs = obs.data();
  in.num_obs = n;
  in.omega = test::RefCal().omega;
  return in;
}

bool Contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// ---------------------------------------------------------------- exception guard

TEST(PluginBoundary, ExceptionFromSolveBecomesInternalErrorAndIsCounted) {
  PluginHost& host = ThrowingHost();
  std::string e;
  auto solver = host.Create("test_throwing", SolverOptions("test_throwing"), &e);
  ASSERT_TRUE(solver) << e;
  auto* guarded = dynamic_cast<GuardedSolver*>(solver.get());
  ASSERT_NE(guarded, nullptr);
  EXPECT_STREQ(solver->name(), "test_throwing");

  const auto obs = test::ObservationsAt(Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1)));
  ASSERT_GE(obs.size(), 6u);
  const uint64_t host_before = host.exceptions();
  const uint64_t process_before = PluginHost::ProcessExceptions();

  SolveResult r;
  EXPECT_EQ(solver->Solve(InputWith(obs, 6), &r), SolveStatus::OK);

  r.has_covariance = true;
  EXPECT_EQ(solver->Solve(InputWith(obs, 5), &r), SolveStatus::INTERNAL_ERROR);
  EXPECT_EQ(r.status, SolveStatus::INTERNAL_ERROR);
  EXPECT_EQ(r.message, "solver 'test_throwing' threw: test_throwing: deliberate failure in Solve");
  EXPECT_FALSE(r.has_covariance);
  EXPECT_EQ(guarded->exceptions(), 1u);
  EXPECT_EQ(host.exceptions("test_throwing"), host_before + 1);
  EXPECT_EQ(host.exceptions(), host_before + 1);
  EXPECT_EQ(PluginHost::ProcessExceptions(), process_before + 1);

  // The next call works.
  EXPECT_EQ(solver->Solve(InputWith(obs, 6), &r), SolveStatus::OK) << r.message;
  EXPECT_EQ(r.receivers_used, 6);
  EXPECT_EQ(guarded->exceptions(), 1u);

  // Not a std::exception.
  EXPECT_EQ(solver->Solve(InputWith(obs, 4), &r), SolveStatus::INTERNAL_ERROR);
  EXPECT_TRUE(Contains(r.message, "not derived from std::exception")) << r.message;
  EXPECT_EQ(guarded->exceptions(), 2u);
  EXPECT_EQ(host.exceptions("test_throwing"), host_before + 2);
  EXPECT_EQ(PluginHost::ProcessExceptions(), process_before + 2);
  EXPECT_EQ(solver->Solve(InputWith(obs, 6), &r), SolveStatus::OK) << r.message;
}

TEST(PluginBoundary, ExceptionFromCreateIsAnErrorAndIsCounted) {
  PluginHost& host = ThrowingHost();
  const uint64_t before = host.exceptions("test_throwing");
  SolverOptions o("test_throwing");
  o.Set("throw_in_create", "true");
  std::string e;
  EXPECT_FALSE(host.Create("test_throwing", o, &e));
  EXPECT_EQ(e, "solver 'test_throwing' threw while being created: test_throwing: deliberate failure in create");
  EXPECT_EQ(host.exceptions("test_throwing"), before + 1);
  // A plain option error is not an exception.
  SolverOptions bad("test_throwing");
  bad.Set("no_such_option", "1");
  EXPECT_FALSE(host.Create("test_throwing", bad, &e));
  EXPECT_TRUE(Contains(e, "no_such_option")) << e;
  EXPECT_EQ(host.exceptions("test_throwing"), before + 1);
}

TEST(PluginBoundary, PipelineKeepsServingAfterAThrowingStage) {
  Config cfg = test::ReferenceConfig();
  cfg.transmitters[0].chain = {"test_throwing"};
  cfg.transmitters[0].solver_options.clear();  // options of solvers this host does not have
  cfg.tracking.estimator = TrackingOptions::Estimator::kChain;  // the chain's stage statuses, one per revolution
  std::string e;
  auto p = Pipeline::Create(ThrowingHost(), cfg.transmitters[0], cfg, &e);
  ASSERT_TRUE(p) << e;
  const auto obs = test::ObservationsAt(Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1)));
  SolveResult r;
  std::string stages;
  const double omega = test::RefCal().omega;
  EXPECT_EQ(p->Solve(obs.data(), 5, omega, 0.0, &r, &stages), SolveStatus::INTERNAL_ERROR);
  EXPECT_TRUE(Contains(r.message, "deliberate failure in Solve")) << r.message;
  EXPECT_EQ(p->Solve(obs.data(), 6, omega, 1.0 / 30, &r, &stages), SolveStatus::OK) << r.message;
}

TEST(PluginBoundary, RealSolversAreGuarded) {
  auto s = test::MakeSolver("closed_form_3pt");
  ASSERT_TRUE(s);
  EXPECT_NE(dynamic_cast<GuardedSolver*>(s.get()), nullptr);
  EXPECT_STREQ(s->name(), "closed_form_3pt");
}

// ---------------------------------------------------------------- ABI check

TEST(PluginBoundary, PluginBuiltWithOtherStringAbiIsRefused) {
  PluginHost host;
  std::string e;
  const std::string path = TestPlugin("test_skew_cxx11_abi0");
  EXPECT_FALSE(host.LoadFile(path, &e));
  EXPECT_TRUE(Contains(e, path)) << e;
  EXPECT_TRUE(Contains(e, "refused")) << e;
#if !defined(_GLIBCXX_USE_CXX11_ABI) || !_GLIBCXX_USE_CXX11_ABI
  GTEST_SKIP() << "the host itself uses the pre-C++11 std::string";
#endif
  EXPECT_TRUE(Contains(e, "_GLIBCXX_USE_CXX11_ABI 0, host 1")) << e;
  EXPECT_TRUE(Contains(e, "sizeof(std::string) 8, host " + std::to_string(sizeof(std::string)))) << e;
  EXPECT_TRUE(Contains(e, "sizeof(lps::SolveResult)")) << e;
  EXPECT_TRUE(Contains(e, "sizeof(lps::SolverOptions)")) << e;
  EXPECT_EQ(host.Available().size(), 0u);
}

TEST(PluginBoundary, PluginBuiltWithOtherEigenAlignmentIsRefused) {
  PluginHost host;
  std::string e;
  if (EIGEN_MAX_STATIC_ALIGN_BYTES == 32) GTEST_SKIP() << "the host itself has Eigen's AVX alignment";
  EXPECT_FALSE(host.LoadFile(TestPlugin("test_skew_eigen_align"), &e));
  const std::string h = std::to_string(EIGEN_MAX_STATIC_ALIGN_BYTES);
  EXPECT_TRUE(Contains(e, "EIGEN_MAX_STATIC_ALIGN_BYTES 32, host " + h)) << e;
  EXPECT_TRUE(Contains(e, "alignof(lps::Mat6) 32, host " + std::to_string(alignof(Mat6)))) << e;
  EXPECT_TRUE(Contains(e, "lps::SolveResult")) << e;
}

TEST(PluginBoundary, PluginWithOtherAbiVersionIsRefused) {
  PluginHost host;
  std::string e;
  EXPECT_FALSE(host.LoadFile(TestPlugin("test_skew_abi_version"), &e));
  EXPECT_TRUE(Contains(e, "plugin ABI version 99, host " + std::to_string(kSolverAbiVersion))) << e;
  EXPECT_FALSE(host.LoadFile(TestPlugin("test_skew_v1"), &e));
  EXPECT_TRUE(Contains(e, "plugin ABI 1")) << e;
  EXPECT_TRUE(Contains(e, "rebuild")) << e;
}

TEST(PluginBoundary, DirectoryLoadKeepsGoodPluginsAndListsRefusedOnes) {
  PluginHost host;
  std::string e;
  EXPECT_FALSE(host.LoadDirectory(LPS_TEST_PLUGIN_DIR, &e));
  EXPECT_TRUE(Contains(e, "refused")) << e;
  EXPECT_TRUE(host.LoadFile(TestPlugin("test_throwing"), &e)) << e;  // the others do not stop it
  EXPECT_EQ(host.AvailableList(), "test_throwing");
  EXPECT_EQ(host.errors().size(), 4u);
  for (const auto& x : host.errors()) EXPECT_TRUE(Contains(x, "test_skew_")) << x;
}

TEST(PluginBoundary, CheckBuildNamesEachDifference) {
  const SolverPlugin* real = test::Plugins().Find("closed_form_3pt");
  ASSERT_NE(real, nullptr);
  EXPECT_EQ(PluginHost::CheckBuild(*real), "");

  SolverPlugin p = *real;
  std::vector<PluginTypeLayout> layouts(p.build.layouts, p.build.layouts + p.build.num_layouts);
  for (auto& l : layouts)
    if (std::strcmp(l.name, "lps::Pose") == 0) l.size += 8;
  layouts.erase(std::remove_if(layouts.begin(), layouts.end(),
                               [](const PluginTypeLayout& l) { return std::strcmp(l.name, "lps::Twist") == 0; }),
                layouts.end());
  p.build.layouts = layouts.data();
  p.build.num_layouts = static_cast<uint32_t>(layouts.size());
  p.build.compiler_id = "msvc";
  p.build.eigen_version = 30300;
  p.build.stdlib_debug = 1;
  const std::string d = PluginHost::CheckBuild(p);
  EXPECT_TRUE(Contains(d, "compiler msvc")) << d;
  EXPECT_TRUE(Contains(d, "Eigen 3.3.0, host 3.4.")) << d;
  EXPECT_TRUE(Contains(d, "_GLIBCXX_DEBUG 1, host 0")) << d;
  EXPECT_TRUE(Contains(d, "sizeof(lps::Pose) " + std::to_string(sizeof(Pose) + 8) + ", host " +
                              std::to_string(sizeof(Pose))))
      << d;
  EXPECT_TRUE(Contains(d, "no layout of lps::Twist")) << d;

  // Minor compiler versions and the C++ standard are informational.
  SolverPlugin q = *real;
  q.build.compiler_version += 1;
  q.build.cplusplus = 201703;
  EXPECT_EQ(PluginHost::CheckBuild(q), "");

  SolverPlugin r = *real;
  r.descriptor_size += 8;
  EXPECT_TRUE(Contains(PluginHost::CheckBuild(r), "descriptor size")) << PluginHost::CheckBuild(r);
}

TEST(PluginBoundary, DescriptorRecordsThisToolchain) {
  const SolverPlugin* p = test::Plugins().Find("closed_form_3pt");
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->abi_version, kSolverAbiVersion);
  EXPECT_EQ(p->descriptor_size, sizeof(SolverPlugin));
#if defined(__clang__)
  EXPECT_STREQ(p->build.compiler_id, "clang");
  EXPECT_EQ(p->build.compiler_major, static_cast<uint32_t>(__clang_major__));
#elif defined(__GNUC__)
  EXPECT_STREQ(p->build.compiler_id, "gcc");
  EXPECT_EQ(p->build.compiler_major, static_cast<uint32_t>(__GNUC__));
#endif
#if defined(_GLIBCXX_RELEASE)
  EXPECT_STREQ(p->build.stdlib, "libstdc++");
  EXPECT_EQ(p->build.stdlib_version, static_cast<uint32_t>(_GLIBCXX_RELEASE));
  EXPECT_EQ(p->build.cxx11_abi, _GLIBCXX_USE_CXX11_ABI);
#endif
  EXPECT_EQ(p->build.eigen_version,
            static_cast<uint32_t>(EIGEN_WORLD_VERSION * 10000 + EIGEN_MAJOR_VERSION * 100 + EIGEN_MINOR_VERSION));
  bool found = false;
  for (uint32_t i = 0; i < p->build.num_layouts; ++i)
    if (std::strcmp(p->build.layouts[i].name, "lps::SolveResult") == 0) {
      found = true;
      EXPECT_EQ(p->build.layouts[i].size, sizeof(SolveResult));
      EXPECT_EQ(p->build.layouts[i].align, alignof(SolveResult));
    }
  EXPECT_TRUE(found);
  // The layouts live in the plugin, not in the host (internal linkage).
  EXPECT_NE(p->build.layouts, plugin_abi::kThisBuild.layouts);
  EXPECT_FALSE(PluginHost::DescribeBuild(p->build).empty());
}

// ---------------------------------------------------------------- needs

TEST(PluginBoundary, PluginsDeclareTheirNeeds) {
  const PluginHost& h = test::Plugins();
  struct Want {
    const char* name;
    bool prior, planar;
    int min_receivers;
  };
  for (const Want& w : {Want{"closed_form_3pt", false, false, 3}, Want{"linear_lsq", false, false, 4},
                        Want{"penalty_lm", false, false, 3}, Want{"ipopt_so3", false, false, 3},
                        Want{"ml_refine", true, false, 3}, Want{"bearing_svd", false, true, 3}}) {
    const SolverNeeds* n = h.Needs(w.name);
    ASSERT_NE(n, nullptr) << w.name;
    EXPECT_EQ(n->needs_prior, w.prior) << w.name;
    EXPECT_EQ(n->planar_only, w.planar) << w.name;
    EXPECT_EQ(n->min_receivers, w.min_receivers) << w.name;
  }
  EXPECT_EQ(h.NeedsString("ml_refine"), "needs a prior, >= 3 receivers");
  EXPECT_EQ(h.NeedsString("bearing_svd"), "planar only, >= 3 receivers");
  EXPECT_EQ(h.NeedsString("linear_lsq"), ">= 4 receivers");
  EXPECT_EQ(h.Needs("nope"), nullptr);
  EXPECT_EQ(h.NeedsString("nope"), "");
}

// The declared needs hold: below min_receivers a solver answers
// INSUFFICIENT_RECEIVERS; a solver that needs a prior answers INVALID_INPUT
// without one and solves with one.
TEST(PluginBoundary, DeclaredNeedsMatchBehaviour) {
  const Pose truth = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1));
  const auto obs = test::ObservationsAt(truth);
  for (const std::string& name : test::Plugins().Available()) {
    const SolverNeeds& n = *test::Plugins().Needs(name);
    if (n.planar_only) continue;  // bearing_svd: its own tests (planar calibration)
    auto s = test::MakeSolver(name);
    ASSERT_TRUE(s) << name;
    SolveInput in = InputWith(obs, n.min_receivers - 1);
    in.prior = &truth;
    SolveResult r;
    EXPECT_EQ(s->Solve(in, &r), SolveStatus::INSUFFICIENT_RECEIVERS) << name << ": " << r.message;
    in.num_obs = static_cast<int>(obs.size());
    EXPECT_TRUE(HasPose(s->Solve(in, &r))) << name << ": " << r.message;
    in.prior = nullptr;
    const SolveStatus without = s->Solve(in, &r);
    if (n.needs_prior)
      EXPECT_EQ(without, SolveStatus::INVALID_INPUT) << name;
    else
      EXPECT_TRUE(HasPose(without)) << name << ": " << r.message;
  }
}

}  // namespace
}  // namespace lps
