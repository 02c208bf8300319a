// ml_refine: the plugin (options, Solve, covariance). The measurement model
// is in hit_model.h, the backends in native_backend.cc (lps::TinyLm) and
// ceres_backend.cc (ceres::Solve).
#include "ml_refine.h"

#include "ceres_backend.h"
#include "hit_model.h"

#include <lps/model.h>
#include <lps/solver_plugin.h>

#include <Eigen/Cholesky>

#include <cmath>
#include <cstdio>
#include <string>

namespace lps {

using ml_refine::kMaxObs;

struct MlRefine::Impl {
  ml_refine::Context ctx;
  ml_refine::Slot slots[kMaxObs];
  ml_refine::State x;
  std::unique_ptr<ml_refine::CeresBackend> ceres;  // backend: ceres only

  // One minimisation from x (updated in place).
  ml_refine::RunSummary Run(const MlRefine::Options& o, ml_refine::Mode mode, int n) {
    if (ceres) return ceres->Run(mode, n, &x);
    return ml_refine::SolveNative(mode, ctx, slots, n, o, &x);
  }
};

const char* MlRefine::BackendName(Backend b) {
  switch (b) {
    case Backend::kNative: return "native";
    case Backend::kCeres: return "ceres";
  }
  return nullptr;
}

bool MlRefine::ParseBackend(const std::string& name, Backend* out) {
  for (Backend b : {Backend::kNative, Backend::kCeres}) {
    if (name == BackendName(b)) {
      *out = b;
      return true;
    }
  }
  return false;
}

bool MlRefine::Options::IsValid(std::string* error) const {
  if (!BackendName(backend)) {
    return *error = "backend must be native or ceres, got value " + std::to_string(static_cast<int>(backend)), false;
  }
  if (joint_min_receivers < 4) return *error = "joint_min_receivers must be >= 4", false;
  if (bootstrap_min_receivers < 6) return *error = "bootstrap_min_receivers must be >= 6", false;
  if (!(bootstrap_residual_sigma > 0)) return *error = "bootstrap_residual_sigma must be > 0", false;
  if (!(loss_scale > 0)) return *error = "loss_scale must be > 0 (units of sigma)", false;
  if (max_iterations < 1) return *error = "max_iterations must be >= 1", false;
  if (!(function_tolerance > 0) || !(gradient_tolerance > 0) || !(parameter_tolerance > 0))
    return *error = "tolerances must be > 0", false;
  return true;
}

std::unique_ptr<MlRefine> MlRefine::Create(const SolverOptions& so, std::string* error) {
  Options o;
  std::string motion = "history", loss = "none", deriv = "analytic", backend = BackendName(o.backend);
  if (!so.GetChoice("motion", {"none", "history", "joint"}, &motion, error) ||
      !so.Get("joint_min_receivers", &o.joint_min_receivers, error) ||
      !so.Get("bootstrap_min_receivers", &o.bootstrap_min_receivers, error) ||
      !so.Get("bootstrap_residual_sigma", &o.bootstrap_residual_sigma, error) ||
      !so.GetChoice("derivatives", {"auto", "analytic"}, &deriv, error) ||
      !so.GetChoice("loss", {"none", "huber", "cauchy"}, &loss, error) || !so.Get("loss_scale", &o.loss_scale, error) ||
      !so.Get("max_iterations", &o.max_iterations, error) ||
      !so.Get("function_tolerance", &o.function_tolerance, error) ||
      !so.Get("gradient_tolerance", &o.gradient_tolerance, error) ||
      !so.Get("parameter_tolerance", &o.parameter_tolerance, error) ||
      !so.GetChoice("backend", {BackendName(Backend::kNative), BackendName(Backend::kCeres)}, &backend, error) ||
      !so.CheckAllUsed(error))
    return nullptr;
  o.motion = motion == "none" ? Motion::kNone : motion == "joint" ? Motion::kJoint : Motion::kHistory;
  o.loss = loss == "huber" ? Loss::kHuber : loss == "cauchy" ? Loss::kCauchy : Loss::kNone;
  o.analytic = deriv == "analytic";
  ParseBackend(backend, &o.backend);  // one of the choices above
  std::string e;
  if (!o.IsValid(&e)) {
    *error = so.Describe("") + ": " + e;
    return nullptr;
  }
  return std::make_unique<MlRefine>(o);
}

MlRefine::MlRefine(const Options& o) : opt_(o), impl_(std::make_unique<Impl>()) {
  if (o.backend == Backend::kCeres)
    impl_->ceres = std::make_unique<ml_refine::CeresBackend>(o, &impl_->ctx, impl_->slots);
}

MlRefine::~MlRefine() = default;

namespace {

// Row m of lps::HitAngleJacobian (the same arithmetic, one plane).
Eigen::Matrix<double, 1, 6> HitAngleJacobianRow(const Plane& pl, const Pose& pose, const Vec3& L) {
  const Vec3 r = L - pose.T;
  const Vec3 pb = pose.C.transpose() * r;
  Eigen::Matrix<double, 3, 6> dP;
  dP.leftCols<3>() = -pose.C.transpose();
  dP.rightCols<3>() = pose.C.transpose() * so3::Hat(r);
  return HitAngleGradient(pl, pb) * dP;
}

// Pose block of the inverse of the information matrix (dim 6 or 7, fixed
// size: no heap allocation); false when it is singular.
template <int N>
bool PoseBlockOfInverse(const Eigen::Matrix<double, 7, 7>& info, Mat6* cov) {
  const Eigen::LDLT<Eigen::Matrix<double, N, N>> ldlt(info.topLeftCorner<N, N>());
  const Eigen::Matrix<double, N, 1> dia = ldlt.vectorD();
  if (!(ldlt.info() == Eigen::Success && ldlt.isPositive() && dia.minCoeff() > 1e-12 * dia.maxCoeff())) return false;
  const Eigen::Matrix<double, N, N> inv = ldlt.solve(Eigen::Matrix<double, N, N>::Identity());
  *cov = inv.template topLeftCorner<6, 6>();
  return true;
}

}  // namespace

SolveStatus MlRefine::Solve(const SolveInput& in, SolveResult* out) {
  out->iterations = 0;
  out->candidates = 0;
  out->has_twist = false;
  if (!ValidateInput(in, out)) return out->status;
  if (in.num_obs < 3) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "ml_refine needs 3 receivers, got %d", in.num_obs);
    out->Fail(SolveStatus::INSUFFICIENT_RECEIVERS, buf);
    return out->status;
  }
  if (in.num_obs > kMaxObs) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "ml_refine handles at most %d receivers, got %d", kMaxObs, in.num_obs);
    out->Fail(SolveStatus::INVALID_INPUT, buf);
    return out->status;
  }
  if (!in.prior) {
    out->Fail(SolveStatus::INVALID_INPUT,
              "ml_refine needs a starting pose: it must follow another stage in the chain (e.g. "
              "closed_form_3pt>ml_refine) or have a tracked prior");
    return out->status;
  }
  if (!in.prior->C.allFinite() || !in.prior->T.allFinite()) {
    out->Fail(SolveStatus::INVALID_INPUT, "ml_refine: the starting pose is not finite");
    return out->status;
  }
  const double omega = in.omega > 0 ? in.omega : in.calib->omega;
  if (!(omega > 0) || !std::isfinite(omega)) {
    out->Fail(SolveStatus::INVALID_INPUT, "ml_refine: rotor speed omega is not positive");
    return out->status;
  }
  if (!(in.calib->sigma > 0)) {
    out->Fail(SolveStatus::INVALID_INPUT, "ml_refine: calibration sigma must be > 0");
    return out->status;
  }

  const int n = in.num_obs;
  const bool use_twist = opt_.motion != Motion::kNone;
  bool joint = opt_.motion == Motion::kJoint && n >= opt_.joint_min_receivers;
  // Start-up of a moving transmitter: no twist from tracking yet. When the
  // frozen (or yaw-rate-only) solve does not fit (residual RMS above
  // bootstrap_residual_sigma), the velocity and the yaw rate are estimated
  // with the pose (10 unknowns from 2n >= 12 angles) so that tracking can start.
  const bool can_bootstrap = use_twist && !in.twist && n >= opt_.bootstrap_min_receivers;
  bool bootstrap = false;
  Impl& im = *impl_;
  im.ctx.planes[0] = in.calib->planes[0];
  im.ctx.planes[1] = in.calib->planes[1];
  im.ctx.inv_sigma = 1.0 / in.calib->sigma;
  Twist tw;
  if (use_twist && in.twist) tw = *in.twist;
  im.ctx.v = tw.v;
  for (int i = 0; i < n; ++i) {
    ml_refine::Slot& s = im.slots[i];
    s.L = in.obs[i].landmark;
    for (int m = 0; m < 2; ++m) {
      s.theta[m] = in.obs[i].theta[m];
      s.t[m] = use_twist ? in.obs[i].theta[m] / omega : 0.0;
    }
  }
  auto init = [&]() {
    const Eigen::Quaterniond q0(in.prior->C);
    im.x.q = q0.normalized();
    im.x.p = in.prior->T;
    im.x.w = tw.w;
    im.x.v = tw.v;
  };
  init();
  using Mode = ml_refine::Mode;
  ml_refine::RunSummary summary = im.Run(opt_, joint ? Mode::kYawRate : Mode::kPose, n);
  out->iterations = summary.iterations;
  // final_cost = 0.5 sum (r / sigma)^2 over 2n residuals.
  if (can_bootstrap && std::isfinite(summary.final_cost) &&
      std::sqrt(summary.final_cost / n) > opt_.bootstrap_residual_sigma) {
    bootstrap = joint = true;
    init();
    summary = im.Run(opt_, Mode::kYawRateAndVelocity, n);
    out->iterations += summary.iterations;
  }
  using Termination = TinyLmSummary::Termination;
  const Eigen::Quaterniond q = im.x.q.normalized();
  out->pose.C = q.toRotationMatrix();
  out->pose.T = im.x.p;
  if (summary.termination != Termination::kConvergence || !std::isfinite(summary.final_cost) ||
      !out->pose.C.allFinite() || !out->pose.T.allFinite() || !std::isfinite(im.x.w.z())) {
    char buf[240];
    std::snprintf(buf, sizeof buf, "ml_refine: %s %s after %d iterations (cost %g): %.80s",
                  opt_.backend == Backend::kCeres ? "Ceres" : "native LM",
                  summary.termination == Termination::kNoConvergence ? "reached the iteration limit" : "failed",
                  out->iterations, summary.final_cost, summary.message);
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return out->status;
  }

  if (joint) tw.w.z() = im.x.w.z();
  if (bootstrap) tw.v = im.x.v;
  for (int i = 0; i < n; ++i) {
    for (int m = 0; m < 2; ++m) {
      const Pose pm = use_twist ? Propagate(out->pose, tw, im.slots[i].t[m]) : out->pose;
      const Vec3 pb = pm.ToBody(in.obs[i].landmark);
      double th;
      if (!HitAngleT(in.calib->planes[m], pb.x(), pb.y(), pb.z(), &th)) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "ml_refine: converged to a pose where receiver %d is out of plane %d's reach",
                      in.obs[i].receiver_id, m + 1);
        out->Fail(SolveStatus::NOT_CONVERGED, buf);
        return out->status;
      }
    }
  }
  SolveInput fin = in;
  fin.omega = omega;
  FinalizeResult(fin, out, use_twist ? &tw : nullptr);
  if (use_twist) {
    // Covariance of the motion model: rows at each hit's own pose; with the
    // yaw rate estimated, the pose block of the 7 x 7 inverse (marginalised).
    Eigen::Matrix<double, 7, 7> info = Eigen::Matrix<double, 7, 7>::Zero();
    for (int i = 0; i < n; ++i) {
      for (int m = 0; m < 2; ++m) {
        const double tm = im.slots[i].t[m];
        const Pose pm = Propagate(out->pose, tw, tm);
        const Eigen::Matrix<double, 1, 6> j6 = HitAngleJacobianRow(in.calib->planes[m], pm, in.obs[i].landmark);
        Eigen::Matrix<double, 1, 7> j;
        j.head<3>() = j6.head<3>();
        const Vec3 phi = tw.w * tm;
        j.segment<3>(3) = j6.tail<3>() * so3::Exp(phi);
        j(6) = (j6.tail<3>() * so3::LeftJacobian(phi) * Vec3::UnitZ())(0) * tm;
        info.noalias() += j.transpose() * j;
      }
    }
    Mat6 cov;
    out->has_covariance = joint ? PoseBlockOfInverse<7>(info, &cov) : PoseBlockOfInverse<6>(info, &cov);
    if (out->has_covariance) {
      out->covariance = cov * (in.calib->sigma * in.calib->sigma);
    } else {
      out->covariance.setZero();
    }
  }
  if (!out->has_covariance) {
    out->Fail(SolveStatus::DEGENERATE_GEOMETRY,
              "ml_refine: the hit angles do not determine the pose (singular information matrix)");
    return out->status;
  }
  if (joint) {
    out->has_twist = true;
    out->twist = tw;
  }
  out->status = SolveStatus::OK;
  out->message.clear();
  return out->status;
}

LPS_REGISTER_SOLVER(ml_refine, "maximum-likelihood refinement on the hit angles, SO(3) x R^3, motion-aware", MlRefine,
                    .needs_prior = true, .min_receivers = 3)

}  // namespace lps
