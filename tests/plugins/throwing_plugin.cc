// Test-only plugin (tests/plugin_boundary_test.cpp, never installed, built into
// lib/lps/test_plugins/): a solver that throws on request, to exercise the
// host's exception guard (lps::GuardedSolver).
//
// Solve: the number of observations selects the behaviour (so that any valid
// input can trigger it, also through lps::Pipeline):
//   5          throws std::runtime_error("test_throwing: deliberate failure in Solve")
//   4          throws an int (not derived from std::exception)
//   otherwise  status OK, the identity pose, receivers_used = num_obs
// Create: option throw_in_create=true throws std::logic_error; unknown
// options are errors, as for every solver.
#include <lps/solver_plugin.h>

#include <stdexcept>

namespace {

class TestThrowing final : public lps::Solver {
 public:
  static std::unique_ptr<TestThrowing> Create(const lps::SolverOptions& o, std::string* error) {
    bool throw_in_create = false;
    if (!o.Get("throw_in_create", &throw_in_create, error) || !o.CheckAllUsed(error)) return nullptr;
    if (throw_in_create) throw std::logic_error("test_throwing: deliberate failure in create");
    return std::make_unique<TestThrowing>();
  }

  const char* name() const override { return "test_throwing"; }

  lps::SolveStatus Solve(const lps::SolveInput& in, lps::SolveResult* out) override {
    if (in.num_obs == 5) throw std::runtime_error("test_throwing: deliberate failure in Solve");
    if (in.num_obs == 4) throw 42;
    out->status = lps::SolveStatus::OK;
    out->message.clear();
    out->pose = lps::Pose();
    out->receivers_used = in.num_obs;
    return out->status;
  }
};

}  // namespace

LPS_REGISTER_SOLVER(test_throwing, "test only: throws from Solve or create on request", TestThrowing)
