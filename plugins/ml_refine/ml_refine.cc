#include "ml_refine.h"

#include <lps/model.h>
#include <lps/solver_plugin.h>

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Cholesky>

#include <array>
#include <cmath>
#include <cstdio>
#include <type_traits>

namespace lps {

namespace {

constexpr int kMaxObs = 64;

template <typename T>
double ScalarPart(const T& x) {
  if constexpr (std::is_same_v<T, double>) {
    return x;
  } else {
    return x.a;
  }
}

// Adds 2 pi k so that the value part lies in (-pi, pi]; derivatives unchanged.
template <typename T>
T WrapResidual(const T& r) {
  const double a = ScalarPart(r);
  const double w = WrapPi(a);
  return r + T(w - a);
}

Mat3 Skew(const Vec3& v) {
  Mat3 m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Left Jacobian of SO(3): Exp(phi + d) ~ Exp([J_l(phi) d]x) Exp(phi).
Mat3 LeftJacobian(const Vec3& phi) {
  const double a2 = phi.squaredNorm();
  const Mat3 K = Skew(phi);
  if (a2 < 1e-12) return Mat3::Identity() + 0.5 * K + K * K / 6.0;
  const double a = std::sqrt(a2);
  return Mat3::Identity() + (1 - std::cos(a)) / a2 * K + (a - std::sin(a)) / (a2 * a) * K * K;
}

Mat3 ExpSO3(const Vec3& phi) {
  const double a = phi.norm();
  return a > 0 ? Eigen::AngleAxisd(a, phi / a).toRotationMatrix() : Mat3::Identity();
}

// lps::HitAngleT, continued beyond the fan's reach (|c z + d| >= rho) with
// acos held at its boundary value (0 or pi, continuous there) so that a start
// near the edge of reach still evaluates; the solution is checked to be within
// reach afterwards.
constexpr double kEdge = 1.0 - 1e-9;
const double kAcosEdge[2] = {std::acos(kEdge), std::acos(-kEdge)};
const double kAcosSlope = 1.0 / std::sqrt(1.0 - kEdge * kEdge);

template <typename T>
T HitAngleExtended(const Plane& pl, const T& x, const T& y, const T& z) {
  using std::acos;
  using std::atan2;
  using std::sqrt;
  const T A = pl.n.x() * x + pl.n.y() * y;
  const T B = pl.n.x() * y - pl.n.y() * x;
  const T rho = sqrt(A * A + B * B);
  const T w = -(pl.n.z() * z + pl.d) / rho;
  if (w > T(-kEdge) && w < T(kEdge)) return atan2(B, A) - acos(w);
  // Linear continuation from +-kEdge (finite slope, so the cost still points
  // back into reach).
  const double s = w > T(0.0) ? 1.0 : -1.0;
  return atan2(B, A) - (T(kAcosEdge[s > 0 ? 0 : 1]) - (w - T(s * kEdge)) * T(kAcosSlope));
}

// Gradient of HitAngleExtended with respect to the body point.
Eigen::RowVector3d HitAngleExtendedGradient(const Plane& pl, const Vec3& p) {
  const double a = pl.n.x(), b = pl.n.y();
  const double A = a * p.x() + b * p.y();
  const double B = a * p.y() - b * p.x();
  const double rho = std::hypot(A, B);
  const double w = -(pl.n.z() * p.z() + pl.d) / rho;
  if (w > -kEdge && w < kEdge) return HitAngleGradient(pl, p);
  const double rho2 = rho * rho;
  const double k = pl.n.z() * p.z() + pl.d;
  const Eigen::RowVector3d dA(a, b, 0), dB(-b, a, 0);
  const Eigen::RowVector3d dpsi = (A * dB - B * dA) / rho2;
  const Eigen::RowVector3d drho = (A * dA + B * dB) / rho;
  const Eigen::RowVector3d dw = -Eigen::RowVector3d(0, 0, pl.n.z()) / rho + (k / rho2) * drho;
  return dpsi + dw * kAcosSlope;
}

}  // namespace

// Per-solve data the cost functions read (stable addresses inside Impl).
struct Context {
  Plane planes[2];
  Vec3 v = Vec3::Zero();  // linear velocity over the revolution (N), m/s
  double inv_sigma = 1.0;
};
struct Slot {
  Vec3 L = Vec3::Zero();
  double theta[2] = {0, 0};
  double t[2] = {0, 0};  // seconds after the strobe
};

namespace {

// Residuals of one receiver's two hits, parameters: quaternion (Eigen order
// x y z w) of C0, translation T0, angular velocity w (N axes).
struct HitFunctor {
  const Context* ctx;
  const Slot* slot;
  template <typename T>
  bool operator()(const T* q, const T* p, const T* w, const T* v, T* res) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Q(q);
    for (int m = 0; m < 2; ++m) {
      const T tm(slot->t[m]);
      T y[3], phi[3], y2[3];
      for (int k = 0; k < 3; ++k) {
        y[k] = T(slot->L[k]) - p[k] - v[k] * tm;
        phi[k] = -w[k] * tm;
      }
      ceres::AngleAxisRotatePoint(phi, y, y2);
      const Eigen::Matrix<T, 3, 1> pb = Q.conjugate() * Eigen::Matrix<T, 3, 1>(y2[0], y2[1], y2[2]);
      const T th = HitAngleExtended(ctx->planes[m], pb.x(), pb.y(), pb.z());
      res[m] = WrapResidual(T(slot->theta[m]) - th) * T(ctx->inv_sigma);
    }
    return true;
  }
};

// The same residuals with analytic Jacobians (lps::HitAngleGradient).
class HitAnalytic final : public ceres::SizedCostFunction<2, 4, 3, 3, 3> {
 public:
  HitAnalytic(const Context* ctx, const Slot* slot) : ctx_(ctx), slot_(slot) {}
  bool Evaluate(double const* const* params, double* res, double** jac) const override {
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
      const Mat3 Rt = ExpSO3(phi);  // Exp(-[w t]x)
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
        const Eigen::RowVector3d jt = 2.0 * g * Ct * Skew(y2);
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
        J.row(m) = g * Ct * (tm * Skew(y2) * LeftJacobian(phi));
      }
      if (jac[3]) {
        Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> J(jac[3]);
        J.row(m) = -g * Ct * Rt * tm;
      }
    }
    return true;
  }

 private:
  const Context* ctx_;
  const Slot* slot_;
  ceres::EigenQuaternionManifold manifold_;
};

}  // namespace

struct MlRefine::Impl {
  Context ctx;
  Slot slots[kMaxObs];
  double q[4] = {0, 0, 0, 1};
  double p[3] = {0, 0, 0};
  double w[3] = {0, 0, 0};
  double v[3] = {0, 0, 0};
  ceres::EigenQuaternionManifold quat_manifold;
  ceres::SubsetManifold yaw_only{3, {0, 1}};
  std::unique_ptr<ceres::LossFunction> loss;
  // Problems cached by (mode, number of receivers): the residual blocks read
  // the slots, so a cached problem is reused for every revolution of that size.
  // Modes: 0 twist fixed, 1 yaw rate free, 2 yaw rate and velocity free.
  std::unique_ptr<ceres::Problem> problems[3][kMaxObs + 1];
  ceres::Solver::Options solver_options;

  ceres::Problem* Get(int mode, int n, bool analytic) {
    auto& pr = problems[mode][n];
    if (pr) return pr.get();
    ceres::Problem::Options po;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    pr = std::make_unique<ceres::Problem>(po);
    for (int i = 0; i < n; ++i) {
      ceres::CostFunction* cf;
      if (analytic) {
        cf = new HitAnalytic(&ctx, &slots[i]);
      } else {
        cf = new ceres::AutoDiffCostFunction<HitFunctor, 2, 4, 3, 3, 3>(new HitFunctor{&ctx, &slots[i]});
      }
      pr->AddResidualBlock(cf, loss.get(), q, p, w, v);
    }
    pr->SetManifold(q, &quat_manifold);
    if (mode >= 1) {
      pr->SetManifold(w, &yaw_only);
    } else {
      pr->SetParameterBlockConstant(w);
    }
    if (mode < 2) pr->SetParameterBlockConstant(v);
    return pr.get();
  }
};

bool MlRefine::Options::IsValid(std::string* error) const {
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
  std::string motion = "history", loss = "none", deriv = "analytic";
  if (!so.GetChoice("motion", {"none", "history", "joint"}, &motion, error) ||
      !so.Get("joint_min_receivers", &o.joint_min_receivers, error) ||
      !so.Get("bootstrap_min_receivers", &o.bootstrap_min_receivers, error) ||
      !so.Get("bootstrap_residual_sigma", &o.bootstrap_residual_sigma, error) ||
      !so.GetChoice("derivatives", {"auto", "analytic"}, &deriv, error) ||
      !so.GetChoice("loss", {"none", "huber", "cauchy"}, &loss, error) || !so.Get("loss_scale", &o.loss_scale, error) ||
      !so.Get("max_iterations", &o.max_iterations, error) ||
      !so.Get("function_tolerance", &o.function_tolerance, error) ||
      !so.Get("gradient_tolerance", &o.gradient_tolerance, error) ||
      !so.Get("parameter_tolerance", &o.parameter_tolerance, error) || !so.CheckAllUsed(error))
    return nullptr;
  o.motion = motion == "none" ? Motion::kNone : motion == "joint" ? Motion::kJoint : Motion::kHistory;
  o.loss = loss == "huber" ? Loss::kHuber : loss == "cauchy" ? Loss::kCauchy : Loss::kNone;
  o.analytic = deriv == "analytic";
  std::string e;
  if (!o.IsValid(&e)) {
    *error = so.Describe("") + ": " + e;
    return nullptr;
  }
  return std::make_unique<MlRefine>(o);
}

MlRefine::MlRefine(const Options& o) : opt_(o), impl_(std::make_unique<Impl>()) {
  if (o.loss == Loss::kHuber) impl_->loss = std::make_unique<ceres::HuberLoss>(o.loss_scale);
  if (o.loss == Loss::kCauchy) impl_->loss = std::make_unique<ceres::CauchyLoss>(o.loss_scale);
  ceres::Solver::Options& so = impl_->solver_options;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = o.max_iterations;
  so.function_tolerance = o.function_tolerance;
  so.gradient_tolerance = o.gradient_tolerance;
  so.parameter_tolerance = o.parameter_tolerance;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  so.num_threads = 1;
}

MlRefine::~MlRefine() = default;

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
    Slot& s = im.slots[i];
    s.L = in.obs[i].landmark;
    for (int m = 0; m < 2; ++m) {
      s.theta[m] = in.obs[i].theta[m];
      s.t[m] = use_twist ? in.obs[i].theta[m] / omega : 0.0;
    }
  }
  auto init = [&]() {
    const Eigen::Quaterniond q0(in.prior->C);
    Eigen::Map<Eigen::Quaterniond>(im.q) = q0.normalized();
    for (int k = 0; k < 3; ++k) {
      im.p[k] = in.prior->T[k];
      im.w[k] = tw.w[k];
      im.v[k] = tw.v[k];
    }
  };
  init();
  ceres::Solver::Summary summary;
  ceres::Solve(im.solver_options, im.Get(joint ? 1 : 0, n, opt_.analytic), &summary);
  out->iterations = static_cast<int>(summary.iterations.size());
  // final_cost = 0.5 sum (r / sigma)^2 over 2n residuals.
  if (can_bootstrap && std::isfinite(summary.final_cost) &&
      std::sqrt(summary.final_cost / n) > opt_.bootstrap_residual_sigma) {
    bootstrap = joint = true;
    init();
    ceres::Solve(im.solver_options, im.Get(2, n, opt_.analytic), &summary);
    out->iterations += static_cast<int>(summary.iterations.size());
  }
  const Eigen::Quaterniond q = Eigen::Map<const Eigen::Quaterniond>(im.q).normalized();
  out->pose.C = q.toRotationMatrix();
  out->pose.T = Vec3(im.p[0], im.p[1], im.p[2]);
  if (summary.termination_type != ceres::CONVERGENCE || !std::isfinite(summary.final_cost) ||
      !out->pose.C.allFinite() || !out->pose.T.allFinite() || !std::isfinite(im.w[2])) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "ml_refine: Ceres %s after %d iterations (cost %g): %.80s",
                  summary.termination_type == ceres::NO_CONVERGENCE ? "reached the iteration limit" : "failed",
                  out->iterations, summary.final_cost, summary.message.c_str());
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return out->status;
  }

  if (joint) tw.w.z() = im.w[2];
  if (bootstrap) tw.v = Vec3(im.v[0], im.v[1], im.v[2]);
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
    const int dim = joint ? 7 : 6;
    for (int i = 0; i < n; ++i) {
      for (int m = 0; m < 2; ++m) {
        const double tm = im.slots[i].t[m];
        const Pose pm = Propagate(out->pose, tw, tm);
        const Eigen::Matrix<double, 1, 6> j6 = HitAngleJacobian(*in.calib, pm, in.obs[i].landmark).row(m);
        Eigen::Matrix<double, 1, 7> j;
        j.head<3>() = j6.head<3>();
        const Vec3 phi = tw.w * tm;
        j.segment<3>(3) = j6.tail<3>() * ExpSO3(phi);
        j(6) = (j6.tail<3>() * LeftJacobian(phi) * Vec3::UnitZ())(0) * tm;
        info.noalias() += j.transpose() * j;
      }
    }
    Eigen::LDLT<Eigen::MatrixXd> ldlt(info.topLeftCorner(dim, dim));
    const Eigen::VectorXd dia = ldlt.vectorD();
    out->has_covariance = ldlt.info() == Eigen::Success && ldlt.isPositive() && dia.minCoeff() > 1e-12 * dia.maxCoeff();
    if (out->has_covariance) {
      const Eigen::MatrixXd cov = ldlt.solve(Eigen::MatrixXd::Identity(dim, dim));
      out->covariance = cov.topLeftCorner<6, 6>() * (in.calib->sigma * in.calib->sigma);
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

LPS_REGISTER_SOLVER(ml_refine, "maximum-likelihood refinement on the hit angles, SO(3) x R^3, motion-aware", MlRefine)

}  // namespace lps
