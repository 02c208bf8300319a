#include "ceres_backend.h"

namespace lps::ml_refine {

bool HitAnalytic::Evaluate(double const* const* params, double* res, double** jac) const {
  const Eigen::Map<const Eigen::Quaterniond> Q(params[0]);
  const Eigen::Map<const Vec3> p(params[1]);
  const Eigen::Map<const Vec3> w(params[2]);
  const Eigen::Map<const Vec3> v(params[3]);
  const Mat3 Ct = Q.toRotationMatrix().transpose();
  Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
  if (jac && jac[0]) manifold_.PlusJacobian(params[0], P.data());
  for (int m = 0; m < 2; ++m) {
    const double tm = slot_->t[m];
    const Vec3 y = slot_->L - p - v * tm;
    const Vec3 phi = -w * tm;
    const Mat3 Rt = so3::Exp(phi);  // Exp(-[w t]x)
    const Vec3 y2 = Rt * y;
    const Vec3 pb = Ct * y2;
    const double th = HitAngleExtended(ctx_->planes[m], pb.x(), pb.y(), pb.z());
    res[m] = WrapPi(slot_->theta[m] - th) * ctx_->inv_sigma;
    if (!jac) continue;
    // d res / d pb = -g / sigma.
    const Eigen::RowVector3d g = -HitAngleExtendedGradient(ctx_->planes[m], pb) * ctx_->inv_sigma;
    if (jac[0]) {
      // Left perturbation C0 -> Exp([r]x) C0: d pb / d r = C0^T [y2]x. The
      // manifold's tangent delta is half the rotation vector (q_delta =
      // (cos|d|, sin|d| d/|d|)), and its Plus Jacobian P has orthonormal
      // columns, so the ambient Jacobian J_t P^T gives back J_t through P.
      const Eigen::RowVector3d jt = 2.0 * g * Ct * so3::Hat(y2);
      Eigen::Map<Eigen::Matrix<double, 2, 4, Eigen::RowMajor>> J(jac[0]);
      J.row(m) = jt * P.transpose();
    }
    if (jac[1]) {
      Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> J(jac[1]);
      J.row(m) = -g * Ct * Rt;
    }
    if (jac[2]) {
      // y2 = Exp([phi]x) y, phi = -w t: d y2 / d w = t [y2]x J_l(phi).
      Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> J(jac[2]);
      J.row(m) = g * Ct * (tm * so3::Hat(y2) * so3::LeftJacobian(phi));
    }
    if (jac[3]) {
      Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> J(jac[3]);
      J.row(m) = -g * Ct * Rt * tm;
    }
  }
  return true;
}

CeresBackend::CeresBackend(const MlRefine::Options& o, const Context* ctx, const Slot* slots)
    : analytic_(o.analytic), ctx_(ctx), slots_(slots) {
  if (o.loss == MlRefine::Loss::kHuber) loss_ = std::make_unique<ceres::HuberLoss>(o.loss_scale);
  if (o.loss == MlRefine::Loss::kCauchy) loss_ = std::make_unique<ceres::CauchyLoss>(o.loss_scale);
  ceres::Solver::Options& so = solver_options_;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = o.max_iterations;
  so.function_tolerance = o.function_tolerance;
  so.gradient_tolerance = o.gradient_tolerance;
  so.parameter_tolerance = o.parameter_tolerance;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  so.num_threads = 1;
}

CeresBackend::~CeresBackend() = default;

ceres::Problem* CeresBackend::Get(int mode, int n) {
  auto& pr = problems_[mode][n];
  if (pr) return pr.get();
  ceres::Problem::Options po;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  pr = std::make_unique<ceres::Problem>(po);
  for (int i = 0; i < n; ++i) {
    ceres::CostFunction* cf;
    if (analytic_) {
      cf = new HitAnalytic(ctx_, &slots_[i]);
    } else {
      cf = new ceres::AutoDiffCostFunction<HitFunctor, 2, 4, 3, 3, 3>(new HitFunctor{ctx_, &slots_[i]});
    }
    pr->AddResidualBlock(cf, loss_.get(), q_, p_, w_, v_);
  }
  pr->SetManifold(q_, &quat_manifold_);
  if (mode >= 1) {
    pr->SetManifold(w_, &yaw_only_);
  } else {
    pr->SetParameterBlockConstant(w_);
  }
  if (mode < 2) pr->SetParameterBlockConstant(v_);
  return pr.get();
}

RunSummary CeresBackend::Run(Mode mode, int n, State* x) {
  Eigen::Map<Eigen::Quaterniond>(this->q_) = x->q;  // this->: not a declaration of q_
  for (int k = 0; k < 3; ++k) {
    p_[k] = x->p[k];
    w_[k] = x->w[k];
    v_[k] = x->v[k];
  }
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options_, Get(static_cast<int>(mode), n), &summary);
  x->q = Eigen::Quaterniond(q_[3], q_[0], q_[1], q_[2]);
  x->p = Vec3(p_[0], p_[1], p_[2]);
  x->w = Vec3(w_[0], w_[1], w_[2]);
  x->v = Vec3(v_[0], v_[1], v_[2]);
  RunSummary s;
  using T = TinyLmSummary::Termination;
  s.termination = summary.termination_type == ceres::CONVERGENCE      ? T::kConvergence
                  : summary.termination_type == ceres::NO_CONVERGENCE ? T::kNoConvergence
                                                                      : T::kFailure;
  s.final_cost = summary.final_cost;
  s.iterations = static_cast<int>(summary.iterations.size());
  message_ = summary.message;
  s.message = message_.c_str();
  return s;
}

}  // namespace lps::ml_refine
