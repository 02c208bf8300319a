// ml_refine's Ceres backend (backend: ceres): ceres::Solve on cached
// ceres::Problems (DENSE_QR, the quaternion on ceres::EigenQuaternionManifold),
// analytic (HitAnalytic) or automatic (HitFunctor) derivatives.
#pragma once

#include "hit_model.h"

#include <ceres/ceres.h>

#include <memory>
#include <string>

namespace lps::ml_refine {

// The residuals of hit_model.h with analytic Jacobians (lps::HitAngleGradient),
// parameters as HitFunctor's.
class HitAnalytic final : public ceres::SizedCostFunction<2, 4, 3, 3, 3> {
 public:
  HitAnalytic(const Context* ctx, const Slot* slot) : ctx_(ctx), slot_(slot) {}
  bool Evaluate(double const* const* params, double* res, double** jac) const override;

 private:
  const Context* ctx_;
  const Slot* slot_;
  ceres::EigenQuaternionManifold manifold_;
};

class CeresBackend {
 public:
  // ctx and slots (kMaxObs of them) must outlive the backend: the cached
  // problems' residual blocks read them.
  CeresBackend(const MlRefine::Options& o, const Context* ctx, const Slot* slots);
  ~CeresBackend();
  CeresBackend(const CeresBackend&) = delete;
  CeresBackend& operator=(const CeresBackend&) = delete;

  // One minimisation over the first n slots from *x (updated). The summary's
  // message points into this backend (valid until the next Run).
  RunSummary Run(Mode mode, int n, State* x);

 private:
  ceres::Problem* Get(int mode, int n);

  bool analytic_;
  const Context* ctx_;
  const Slot* slots_;
  // The parameter blocks (stable addresses: the problems point at them).
  double q_[4] = {0, 0, 0, 1};
  double p_[3] = {0, 0, 0};
  double w_[3] = {0, 0, 0};
  double v_[3] = {0, 0, 0};
  ceres::EigenQuaternionManifold quat_manifold_;
  ceres::SubsetManifold yaw_only_{3, {0, 1}};
  std::unique_ptr<ceres::LossFunction> loss_;
  // Problems cached by (mode, number of receivers): the residual blocks read
  // the slots, so a cached problem is reused for every revolution of that size.
  std::unique_ptr<ceres::Problem> problems_[3][kMaxObs + 1];
  ceres::Solver::Options solver_options_;
  std::string message_;
};

}  // namespace lps::ml_refine
