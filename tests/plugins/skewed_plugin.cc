// Test-only plugins (tests/plugin_boundary_test.cpp, never installed, built into
// lib/lps/test_plugins/) that the host must refuse. One source, one variant
// per build (define one of LPS_TEST_SKEW_CXX11_ABI0, _EIGEN_ALIGN, _ABI_VERSION, _V1):
//
//   cxx11_abi0    the ordinary registration macro, compiled with
//                 -D_GLIBCXX_USE_CXX11_ABI=0: std::string (and so SolverOptions,
//                 SolveResult) really has another layout.
//   eigen_align   the ordinary macro, compiled with
//                 -DEIGEN_MAX_STATIC_ALIGN_BYTES=32 (what -mavx does to Eigen):
//                 alignof(Mat6) and the layout of SolveResult change.
//   abi_version   a hand-written descriptor claiming ABI version 99.
//   v1            the ABI 1 entry point lps_solver_plugin_v1 only.
//
// The solver itself is never created (the host refuses it first); it does
// nothing.
#include <lps/solver_plugin.h>

namespace {

class TestSkewed final : public lps::Solver {
 public:
  static std::unique_ptr<TestSkewed> Create(const lps::SolverOptions&, std::string*) {
    return std::make_unique<TestSkewed>();
  }
  const char* name() const override { return "test_skewed"; }
  lps::SolveStatus Solve(const lps::SolveInput&, lps::SolveResult* out) override {
    out->status = lps::SolveStatus::INTERNAL_ERROR;
    return out->status;
  }
};

}  // namespace

#if defined(LPS_TEST_SKEW_CXX11_ABI0) || defined(LPS_TEST_SKEW_EIGEN_ALIGN)

LPS_REGISTER_SOLVER(test_skewed, "test only: built with another layout of the boundary types", TestSkewed)

#elif defined(LPS_TEST_SKEW_ABI_VERSION)

extern "C" __attribute__((visibility("default"))) const lps::SolverPlugin* lps_solver_plugin() {
  static const lps::SolverPlugin plugin{
      99,  // a future ABI
      static_cast<uint32_t>(sizeof(lps::SolverPlugin)),
      "test_skewed",
      "test only: claims plugin ABI 99",
      lps::SolverNeeds{},
      lps::plugin_abi::kThisBuild,
      [](const lps::SolverOptions& o, std::string* e) -> lps::Solver* { return TestSkewed::Create(o, e).release(); }};
  return &plugin;
}

#elif defined(LPS_TEST_SKEW_V1)

// The ABI 1 descriptor, as lps 0.1's solver_plugin.h declared it.
struct SolverPluginV1 {
  uint32_t abi_version;
  const char* name;
  const char* description;
  lps::Solver* (*create)(const lps::SolverOptions& options, std::string* error);
};

extern "C" __attribute__((visibility("default"))) const SolverPluginV1* lps_solver_plugin_v1() {
  static const SolverPluginV1 plugin{
      1, "test_skewed", "test only: an ABI 1 plugin",
      [](const lps::SolverOptions& o, std::string* e) -> lps::Solver* { return TestSkewed::Create(o, e).release(); }};
  return &plugin;
}

#else
#error "define one LPS_TEST_SKEW_* variant"
#endif
