// example_hold: a template for an out-of-tree LPS solver plugin.
//
// It "solves" by holding the prior pose (the previous chain stage's, or the
// tracked one) and reporting how well that pose explains this revolution's hit
// angles (under the tracked twist when the pipeline gives one): status OK when the RMS of the wrapped hit-angle residuals is at most
// max_residual_rad, else HIGH_RESIDUAL (the pose is kept but flagged: never a
// silent wrong pose). Put it after a real solver, e.g.
//   lps_solve --solver 'closed_form_3pt>ml_refine>example_hold' ...
// It shows the pieces every plugin has: a Ceres-style Options struct with
// defaults and IsValid, Create validating the options (unknown keys are
// errors), ValidateInput / FinalizeResult from lps::core, the declared needs,
// and the one registration line.
#include <lps/solver.h>
#include <lps/solver_plugin.h>

#include <cmath>
#include <memory>
#include <string>

namespace example {

class Hold final : public lps::Solver {
 public:
  struct Options {
    double max_residual_rad = 1e-4;  // ~20 arc-seconds

    bool IsValid(std::string* error) const {
      if (!(max_residual_rad > 0) || !std::isfinite(max_residual_rad)) {
        *error = "example_hold: max_residual_rad must be finite and > 0, got " + std::to_string(max_residual_rad);
        return false;
      }
      return true;
    }
  };

  static std::unique_ptr<Hold> Create(const lps::SolverOptions& o, std::string* error) {
    Options opt;
    if (!o.Get("max_residual_rad", &opt.max_residual_rad, error) || !o.CheckAllUsed(error) || !opt.IsValid(error))
      return nullptr;
    return std::make_unique<Hold>(opt);
  }

  explicit Hold(const Options& o) : options_(o) {}
  const char* name() const override { return "example_hold"; }

  lps::SolveStatus Solve(const lps::SolveInput& in, lps::SolveResult* out) override {
    if (!lps::ValidateInput(in, out)) return out->status;
    if (!in.prior) {
      out->Fail(lps::SolveStatus::INVALID_INPUT, "example_hold needs a prior (put it after another stage)");
      return out->status;
    }
    if (in.num_obs < 3) {
      out->Fail(lps::SolveStatus::INSUFFICIENT_RECEIVERS, "example_hold needs >= 3 receivers");
      return out->status;
    }
    out->status = lps::SolveStatus::OK;
    out->message.clear();
    out->pose = *in.prior;
    out->iterations = 0;
    // The hits at their own instants under the tracked motion when there is
    // one (as the motion-aware stages before it model them), else frozen.
    lps::FinalizeResult(in, out, in.twist);
    if (out->rms_residual_rad > options_.max_residual_rad)
      out->Fail(lps::SolveStatus::HIGH_RESIDUAL, "example_hold: the prior misses the hits by more than max_residual_rad");
    return out->status;
  }

 private:
  Options options_;
};

}  // namespace example

LPS_REGISTER_SOLVER(example_hold, "example out-of-tree plugin: holds the prior pose and scores it on the hits",
                    example::Hold, .needs_prior = true, .min_receivers = 3)
