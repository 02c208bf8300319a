#include "ml_refine.h"

#include <lps/model.h>
#include <lps/solver_plugin.h>

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Cholesky>

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <type_traits>

namespace lps {

namespace {

constexpr int kMaxObs = kMaxReceivers;  // ValidateInput refuses more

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

// ---------------------------------------------------------------------------
// Native backend: Ceres' Levenberg-Marquardt trust-region loop
// (TrustRegionMinimizer + LevenbergMarquardtStrategy, Ceres 2.1, default
// options) on fixed-size Eigen matrices, without Ceres' per-Solve
// preprocessing, program building and heap allocations.
//
// Tangent (D = 6, 7 or 10 by mode): [r (3), dT (3)] + [dw_z] + [dv (3)], r
// the rotation vector of a left perturbation C0 -> Exp([r]x) C0, i.e. the
// quaternion update q -> q_r * q with q_r = (cos |r|/2, sin |r|/2 r/|r|).
// That is Ceres' EigenQuaternionManifold with its tangent delta = r / 2, so
// the steps and the convergence tests (which Ceres evaluates in the ambient
// coordinates x, y, z, w of the quaternion) are the same as the Ceres
// backend's. The robust loss acts on each receiver's 2-residual block
// s = |f|^2, cost 0.5 sum rho(s); Ceres' residual/Jacobian correction reduces
// to IRLS weights rho'(s) for Huber and Cauchy (rho'' <= 0), applied as such.
// Two additions, both about the cost's rounding noise (NativeLm::NoiseFloor):
// without a robust loss the loop also stops once even the Gauss-Newton step
// cannot lower the cost by more than that noise, and after convergence
// Gauss-Newton steps below the noise take it to the stationary point
// (NativeLm::Polish).
namespace {

struct NativeState {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Vec3 p = Vec3::Zero(), w = Vec3::Zero(), v = Vec3::Zero();
};

// Ceres' EigenQuaternionManifold::Plus (delta = half the rotation vector).
Eigen::Quaterniond QuaternionPlus(const Eigen::Quaterniond& x, const Vec3& delta) {
  const double nd = delta.norm();
  if (nd == 0.0) return x;
  const double k = std::sin(nd) / nd;
  const Eigen::Quaterniond dq(std::cos(nd), k * delta.x(), k * delta.y(), k * delta.z());
  return dq * x;
}

// Rodrigues coefficients of Exp([phi]x) = I + a1 K + a2 K^2 and of the left
// Jacobian J_l(phi) = I + a2 K + a3 K^2 (K = [phi]x), series near 0.
struct So3Coeffs {
  double a1 = 1, a2 = 0.5, a3 = 1.0 / 6.0;
  explicit So3Coeffs(const Vec3& phi) {
    const double t2 = phi.squaredNorm();
    if (t2 < 1e-8) {  // |phi| < 1e-4: truncation error < 1e-17
      a1 = 1 - t2 / 6;
      a2 = 0.5 - t2 / 24;
      a3 = 1.0 / 6.0 - t2 / 120;
      return;
    }
    const double t = std::sqrt(t2), it = 1.0 / t, h = std::sin(0.5 * t), c = std::cos(0.5 * t);
    const double s = 2 * h * c;  // sin t
    a1 = s * it;
    a2 = 2 * h * h * it * it;  // (1 - cos t) / t^2 without cancellation
    a3 = (t - s) * it * it * it;
  }
};
// Exp([phi]x) y.
inline Vec3 RotateBy(const Vec3& phi, const So3Coeffs& c, const Vec3& y) {
  const Vec3 k = phi.cross(y);
  return y + c.a1 * k + c.a2 * phi.cross(k);
}
// Exp([phi]x)^T u = Exp(-[phi]x) u.
inline Vec3 RotateByInverse(const Vec3& phi, const So3Coeffs& c, const Vec3& u) {
  const Vec3 k = phi.cross(u);
  return u - c.a1 * k + c.a2 * phi.cross(k);
}

// HitAngleExtended and its gradient with respect to the body point, sharing
// the intermediate terms (same formulas as HitAngleExtended /
// HitAngleExtendedGradient / lps::HitAngleGradient).
inline double HitAngleAndGradient(const Plane& pl, const Vec3& pb, Vec3* grad) {
  const double a = pl.n.x(), b = pl.n.y(), c = pl.n.z();
  const double A = a * pb.x() + b * pb.y();
  const double B = a * pb.y() - b * pb.x();
  const double rho2 = A * A + B * B;
  const double ir = 1.0 / std::sqrt(rho2), ir2 = ir * ir;  // 1 / rho, 1 / rho^2
  const double k = c * pb.z() + pl.d;
  const double w = -k * ir;
  // dpsi = (A dB - B dA) / rho^2, drho = (A dA + B dB) / rho, dA = (a, b, 0), dB = (-b, a, 0).
  const Vec3 dpsi((-A * b - B * a) * ir2, (A * a - B * b) * ir2, 0.0);
  const Vec3 drho((A * a - B * b) * ir, (A * b + B * a) * ir, 0.0);
  const Vec3 dw = Vec3(0, 0, -c * ir) + (k * ir2) * drho;
  const double psi = std::atan2(B, A);
  if (w > -kEdge && w < kEdge) {
    *grad = dpsi + dw / std::sqrt(std::max(1e-300, 1.0 - w * w));
    return psi - std::acos(w);
  }
  const double s = w > 0.0 ? 1.0 : -1.0;
  *grad = dpsi + dw * kAcosSlope;
  return psi - (kAcosEdge[s > 0 ? 0 : 1] - (w - s * kEdge) * kAcosSlope);
}

inline void EvalLoss(MlRefine::Loss loss, double a, double s, double* rho, double* drho) {
  switch (loss) {
    case MlRefine::Loss::kHuber: {  // ceres::HuberLoss(a)
      const double b = a * a;
      if (s > b) {
        const double r = std::sqrt(s);
        *rho = 2 * a * r - b;
        *drho = std::max(std::numeric_limits<double>::min(), a / r);
      } else {
        *rho = s;
        *drho = 1;
      }
      return;
    }
    case MlRefine::Loss::kCauchy: {  // ceres::CauchyLoss(a)
      const double b = a * a, sum = 1 + s / b;
      *rho = b * std::log(sum);
      *drho = std::max(std::numeric_limits<double>::min(), 1 / sum);
      return;
    }
    case MlRefine::Loss::kNone:
      break;
  }
  *rho = s;
  *drho = 1;
}

struct NativeSummary {
  enum Termination { kConvergence, kNoConvergence, kFailure } termination = kFailure;
  double final_cost = 0;
  int iterations = 0;  // as Ceres' Summary::iterations.size(): iteration 0 included
  const char* message = "";
};

template <int D>
class NativeLm {
 public:
  using VecD = Eigen::Matrix<double, D, 1>;
  using MatD = Eigen::Matrix<double, D, D>;
  static constexpr int kJet = 13;  // ambient q, p, w, v (automatic derivatives)

  NativeLm(const Context& ctx, const Slot* slots, int n, const MlRefine::Options& o)
      : ctx_(ctx), slots_(slots), n_(n), o_(o) {}

  // Minimises from *x; *x is the last accepted point on return.
  NativeSummary Minimize(NativeState* x) {
    NativeSummary sum;
    // Ceres' constants (Solver::Options defaults).
    constexpr double kMinDiagonal = 1e-6, kMaxDiagonal = 1e32, kMaxRadius = 1e16, kMinRadius = 1e-32,
                     kMinRelativeDecrease = 1e-3;
    constexpr int kMaxInvalidSteps = 5;
    double radius = 1e4, decrease_factor = 2;
    bool reuse_diagonal = false;
    int invalid_steps = 0;
    double x_norm = -1;  // as Ceres: unset until the first successful step
    Eval cur;
    if (!Evaluate(*x, &cur)) {
      sum.termination = NativeSummary::kFailure;
      sum.message = "Residual and Jacobian evaluation failed.";
      sum.final_cost = cur.cost;
      sum.iterations = 0;
      return sum;
    }
    // Jacobi scaling from the Jacobian at the start: 1 / (1 + column norm).
    VecD scale;
    for (int i = 0; i < D; ++i) scale[i] = 1.0 / (1.0 + std::sqrt(cur.H(i, i)));
    VecD diagonal = VecD::Zero();
    int iteration = 0;
    bool successful = true;
    sum.iterations = 1;
    double gmax = GradientMaxNorm(*x, cur.g);
    while (true) {
      // FinalizeIterationAndCheckIfMinimizerCanContinue.
      if (iteration >= o_.max_iterations) {
        sum.termination = NativeSummary::kNoConvergence;
        sum.message = "Maximum number of iterations reached.";
        break;
      }
      if (successful && gmax <= o_.gradient_tolerance) {
        sum.termination = NativeSummary::kConvergence;
        sum.message = "Gradient tolerance reached.";
        break;
      }
      if (radius <= kMinRadius) {
        sum.termination = NativeSummary::kConvergence;
        sum.message = "Minimum trust region radius reached.";
        break;
      }
      ++iteration;
      successful = false;
      // LevenbergMarquardtStrategy::ComputeStep on the scaled Jacobian J S:
      // (S H S + diag / radius) y = -S g, delta = S y.
      const MatD Hs = scale.asDiagonal() * cur.H * scale.asDiagonal();
      if (!reuse_diagonal) diagonal = Hs.diagonal().cwiseMax(kMinDiagonal).cwiseMin(kMaxDiagonal);
      reuse_diagonal = true;
      MatD A = Hs;
      A.diagonal() += diagonal / radius;
      const Eigen::LLT<MatD> llt(A);
      VecD delta = VecD::Zero();
      bool valid = false;
      double model_cost_change = 0;
      if (llt.info() == Eigen::Success) {
        const VecD y = llt.solve(-(scale.cwiseProduct(cur.g)));
        delta = scale.cwiseProduct(y);
        // -(J delta) . (f + J delta / 2)
        model_cost_change = -(cur.g.dot(delta) + 0.5 * delta.dot(cur.H * delta));
        valid = delta.allFinite() && model_cost_change > 0.0;
      }
      if (!valid) {
        if (++invalid_steps >= kMaxInvalidSteps) {
          sum.termination = NativeSummary::kFailure;
          sum.message = "Number of consecutive invalid steps more than max_num_consecutive_invalid_steps: 5";
          sum.final_cost = cur.cost;
          return sum;
        }
        radius /= decrease_factor;  // StepIsInvalid = StepRejected
        decrease_factor *= 2;
        ++sum.iterations;
        continue;
      }
      invalid_steps = 0;
      // Beyond Ceres: when even the undamped step cannot decrease the cost by
      // more than its rounding noise (NoiseFloor), the cost cannot tell the
      // remaining steps apart (Ceres spends ~3.7 of its ~9.5 iterations on
      // the bench there): converged, and Polish takes the Gauss-Newton
      // steps. Without a robust loss only: there the Gauss-Newton model is
      // the Hessian but for the residual-curvature term (measured
      // convergence ~50x per step), while the IRLS weights of huber / cauchy
      // overstate the curvature along an outlier (linear convergence,
      // sometimes slow), so a small IRLS step does not mean the optimum is
      // near.
      if (o_.loss == MlRefine::Loss::kNone && model_cost_change <= NoiseFloor(cur)) {
        VecD gn;
        double gn_decrease;
        if (GaussNewton(scale, cur, &gn, &gn_decrease) && gn_decrease <= NoiseFloor(cur)) {
          sum.termination = NativeSummary::kConvergence;
          sum.message = "Cost change below its rounding noise.";
          break;
        }
      }
      NativeState cand;
      Plus(*x, delta, &cand);
      Eval next;
      const bool evaluated = Evaluate(cand, &next);
      const double cand_cost = evaluated ? next.cost : std::numeric_limits<double>::max();
      // ParameterToleranceReached: the step in the ambient space.
      const double step_norm = AmbientDistance(*x, cand);
      if (step_norm <= o_.parameter_tolerance * (x_norm + o_.parameter_tolerance)) {
        sum.termination = NativeSummary::kConvergence;
        sum.message = "Parameter tolerance reached.";
        break;
      }
      // FunctionToleranceReached.
      if (std::fabs(cur.cost - cand_cost) <= o_.function_tolerance * cur.cost) {
        sum.termination = NativeSummary::kConvergence;
        sum.message = "Function tolerance reached.";
        break;
      }
      const double relative_decrease = (cur.cost - cand_cost) / model_cost_change;
      if (evaluated && relative_decrease > kMinRelativeDecrease) {
        *x = cand;
        x_norm = AmbientNorm(*x);
        cur = next;
        gmax = GradientMaxNorm(*x, cur.g);
        successful = true;
        const double t = 2 * relative_decrease - 1;
        radius = std::min(kMaxRadius, radius / std::max(1.0 / 3.0, 1.0 - t * t * t));
        decrease_factor = 2;
        reuse_diagonal = false;
      } else {
        radius /= decrease_factor;
        decrease_factor *= 2;
      }
      ++sum.iterations;
    }
    if (sum.termination == NativeSummary::kConvergence) Polish(scale, x, &cur);
    sum.final_cost = cur.cost;
    return sum;
  }

 private:
  struct Eval {
    double cost = 0;   // 0.5 sum rho(|f_i|^2)
    MatD H;            // sum rho'_i J_i^T J_i
    VecD g;            // sum rho'_i J_i^T f_i
    double noise = 0;  // sum rho'_i |f_i|_1: the cost's sensitivity to rounding of the residuals
  };

  // The cost's rounding noise at e. Each residual is a difference of angles
  // of order pi, good to a few ulps (~4e-15 rad, ~4e-10 in units of sigma),
  // so the cost 0.5 sum rho(|f|^2) is uncertain by up to ~4e-15 / sigma x
  // sum rho' |f|_1: ~1e-9 on 2" data, where the optimum's basin is ~1e-9 deep
  // 1e-7 m away from it. Ceres cannot measure progress below that: its steps
  // are accepted or rejected by chance until a tolerance test fires, anywhere
  // within ~1e-8 - 1e-7 m of the optimum (measured between analytic and
  // automatic derivatives on noisy data). The gradient resolves the optimum
  // far better; see Minimize and Polish.
  double NoiseFloor(const Eval& e) const {
    constexpr double kAngleRounding = 4e-15;  // rad
    return kAngleRounding * ctx_.inv_sigma * e.noise;
  }
  // The undamped (Gauss-Newton) step at e and its predicted decrease; false
  // when H is singular or the step not finite.
  bool GaussNewton(const VecD& scale, const Eval& e, VecD* delta, double* predicted) const {
    const MatD Hs = scale.asDiagonal() * e.H * scale.asDiagonal();
    const Eigen::LLT<MatD> llt(Hs);
    if (llt.info() != Eigen::Success) return false;
    *delta = scale.cwiseProduct(llt.solve(-(scale.cwiseProduct(e.g))));
    *predicted = -(e.g.dot(*delta) + 0.5 * delta->dot(e.H * *delta));
    return delta->allFinite();
  }

  // After convergence: Gauss-Newton steps while their predicted decrease is
  // below the noise floor (and above 1e-10 of it: nothing left to gain) and
  // the cost does not rise above it, at most kMaxPolish (Gauss-Newton
  // converges linearly on non-zero residuals, measured ~50x per step): the
  // stationary point to ~1e-12 m. Not counted as iterations.
  void Polish(const VecD& scale, NativeState* x, Eval* cur) const {
    constexpr int kMaxPolish = 3;
    for (int k = 0; k < kMaxPolish; ++k) {
      const double floor = NoiseFloor(*cur);
      VecD delta;
      double predicted;
      if (!GaussNewton(scale, *cur, &delta, &predicted) || !(predicted >= 1e-10 * floor && predicted <= floor)) return;
      NativeState cand;
      Plus(*x, delta, &cand);
      Eval next;
      if (!Evaluate(cand, &next) || next.cost > cur->cost + floor) return;
      *x = cand;
      *cur = next;
    }
  }

  static constexpr bool kYawRate = D >= 7;
  static constexpr bool kVelocity = D >= 10;

  void Plus(const NativeState& x, const VecD& d, NativeState* out) const {
    *out = x;  // the blocks held constant
    out->q = QuaternionPlus(x.q, 0.5 * d.template head<3>());
    out->p = x.p + d.template segment<3>(3);
    if constexpr (kYawRate) out->w.z() = x.w.z() + d[6];
    if constexpr (kVelocity) out->v = x.v + d.template segment<3>(7);
  }
  // Norms over the ambient parameters Ceres optimises (the quaternion's
  // coefficients, T, and the w / v blocks when they are free).
  static double AmbientNorm(const NativeState& x) {
    double s = x.q.coeffs().squaredNorm() + x.p.squaredNorm();
    if constexpr (kYawRate) s += x.w.squaredNorm();
    if constexpr (kVelocity) s += x.v.squaredNorm();
    return std::sqrt(s);
  }
  static double AmbientDistance(const NativeState& a, const NativeState& b) {
    double s = (a.q.coeffs() - b.q.coeffs()).squaredNorm() + (a.p - b.p).squaredNorm();
    if constexpr (kYawRate) s += (a.w - b.w).squaredNorm();
    if constexpr (kVelocity) s += (a.v - b.v).squaredNorm();
    return std::sqrt(s);
  }
  // Ceres: |x - Plus(x, -gradient)|_inf, the gradient in Ceres' tangent
  // (d cost / d delta = 2 d cost / d r for the quaternion).
  static double GradientMaxNorm(const NativeState& x, const VecD& g) {
    const Eigen::Quaterniond qm = QuaternionPlus(x.q, -2.0 * g.template head<3>());
    double m = (x.q.coeffs() - qm.coeffs()).cwiseAbs().maxCoeff();
    m = std::max(m, g.template tail<D - 3>().cwiseAbs().maxCoeff());
    return m;
  }

  bool Evaluate(const NativeState& x, Eval* e) const {
    e->cost = 0;
    e->noise = 0;
    e->H.setZero();
    e->g.setZero();
    const Mat3 C = x.q.toRotationMatrix();
    Eigen::Matrix<double, 2, D> J;
    double f[2];
    for (int i = 0; i < n_; ++i) {
      if (o_.analytic) {
        Analytic(C, x, slots_[i], f, &J);
      } else {
        Automatic(x, slots_[i], f, &J);
      }
      const double s = f[0] * f[0] + f[1] * f[1];
      double rho, drho;
      EvalLoss(o_.loss, o_.loss_scale, s, &rho, &drho);
      e->cost += 0.5 * rho;
      e->noise += drho * (std::fabs(f[0]) + std::fabs(f[1]));
      const Eigen::Vector2d fv(f[0], f[1]);
      const Eigen::Matrix<double, 2, D> wJ = drho * J;
      e->H.noalias() += wJ.transpose().lazyProduct(J);
      e->g.noalias() += wJ.transpose() * fv;
    }
    return std::isfinite(e->cost) && e->H.allFinite() && e->g.allFinite();
  }

  // Residuals of one receiver and their Jacobian in the tangent, from the
  // analytic derivatives (the same model as HitAnalytic).
  void Analytic(const Mat3& C, const NativeState& x, const Slot& sl, double* f, Eigen::Matrix<double, 2, D>* J) const {
    for (int m = 0; m < 2; ++m) {
      const double tm = sl.t[m];
      const Vec3 y = sl.L - x.p - x.v * tm;
      const Vec3 phi = -x.w * tm;  // y2 = Exp([phi]x) y
      const bool rotating = phi.squaredNorm() > 0;
      const So3Coeffs co(phi);
      const Vec3 y2 = rotating ? RotateBy(phi, co, y) : y;
      const Vec3 pb = C.transpose() * y2;
      Vec3 grad;
      const double th = HitAngleAndGradient(ctx_.planes[m], pb, &grad);
      f[m] = WrapPi(sl.theta[m] - th) * ctx_.inv_sigma;
      // d f / d y2 (N axes): -C grad / sigma.
      const Vec3 u = -(C * grad) * ctx_.inv_sigma;
      const Vec3 ur = u.cross(y2);  // d f / d r: u^T [y2]x
      const Vec3 uy = rotating ? RotateByInverse(phi, co, u) : u;  // d f / d y
      J->template block<1, 3>(m, 0) = ur.transpose();
      J->template block<1, 3>(m, 3) = -uy.transpose();
      if constexpr (kYawRate) {
        // d y2 / d w = t [y2]x J_l(phi): column z, J_l(phi) e_z = e_z + a2 phi x e_z + a3 phi x (phi x e_z).
        const Vec3 k = phi.cross(Vec3::UnitZ());
        const Vec3 jz = Vec3::UnitZ() + co.a2 * k + co.a3 * phi.cross(k);
        (*J)(m, 6) = tm * ur.dot(jz);
      }
      if constexpr (kVelocity) J->template block<1, 3>(m, 7) = -tm * uy.transpose();
    }
  }

  // The same from automatic derivatives of HitFunctor (ceres::Jet over the
  // ambient parameters, mapped to the tangent through the quaternion's Plus
  // Jacobian).
  void Automatic(const NativeState& x, const Slot& sl, double* f, Eigen::Matrix<double, 2, D>* J) const {
    using Jet = ceres::Jet<double, kJet>;
    Jet q[4], p[3], w[3], v[3], res[2];
    for (int k = 0; k < 4; ++k) q[k] = Jet(x.q.coeffs()[k], k);
    for (int k = 0; k < 3; ++k) {
      p[k] = Jet(x.p[k], 4 + k);
      w[k] = Jet(x.w[k], 7 + k);
      v[k] = Jet(x.v[k], 10 + k);
    }
    HitFunctor{&ctx_, &sl}(q, p, w, v, res);
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
    quat_manifold_.PlusJacobian(x.q.coeffs().data(), P.data());
    for (int m = 0; m < 2; ++m) {
      f[m] = res[m].a;
      const auto& d = res[m].v;
      J->template block<1, 3>(m, 0) = 0.5 * d.template head<4>().transpose() * P;  // delta = r / 2
      J->template block<1, 3>(m, 3) = d.template segment<3>(4).transpose();
      if constexpr (kYawRate) (*J)(m, 6) = d[9];
      if constexpr (kVelocity) J->template block<1, 3>(m, 7) = d.template segment<3>(10).transpose();
    }
  }

  const Context& ctx_;
  const Slot* slots_;
  int n_;
  const MlRefine::Options& o_;
  ceres::EigenQuaternionManifold quat_manifold_;
};

}  // namespace

struct MlRefine::Impl {
  Context ctx;
  Slot slots[kMaxObs];
  double q[4] = {0, 0, 0, 1};
  double p[3] = {0, 0, 0};
  double w[3] = {0, 0, 0};
  double v[3] = {0, 0, 0};
  // Ceres backend only.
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

  // One minimisation from the state in q, p, w, v (updated in place).
  NativeSummary Run(const MlRefine::Options& o, int mode, int n, std::string* ceres_message) {
    if (o.backend == Backend::kCeres) {
      ceres::Solver::Summary summary;
      ceres::Solve(solver_options, Get(mode, n, o.analytic), &summary);
      NativeSummary s;
      s.termination = summary.termination_type == ceres::CONVERGENCE      ? NativeSummary::kConvergence
                      : summary.termination_type == ceres::NO_CONVERGENCE ? NativeSummary::kNoConvergence
                                                                          : NativeSummary::kFailure;
      s.final_cost = summary.final_cost;
      s.iterations = static_cast<int>(summary.iterations.size());
      *ceres_message = summary.message;
      s.message = ceres_message->c_str();
      return s;
    }
    NativeState x;
    x.q = Eigen::Quaterniond(q[3], q[0], q[1], q[2]);
    x.p = Vec3(p[0], p[1], p[2]);
    x.w = Vec3(w[0], w[1], w[2]);
    x.v = Vec3(v[0], v[1], v[2]);
    NativeSummary s;
    switch (mode) {
      case 0: s = NativeLm<6>(ctx, slots, n, o).Minimize(&x); break;
      case 1: s = NativeLm<7>(ctx, slots, n, o).Minimize(&x); break;
      default: s = NativeLm<10>(ctx, slots, n, o).Minimize(&x); break;
    }
    Eigen::Map<Eigen::Quaterniond>(this->q) = x.q;
    for (int k = 0; k < 3; ++k) {
      p[k] = x.p[k];
      w[k] = x.w[k];
      v[k] = x.v[k];
    }
    return s;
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

namespace {

// Row m of lps::HitAngleJacobian (the same arithmetic, one plane).
Eigen::Matrix<double, 1, 6> HitAngleJacobianRow(const Plane& pl, const Pose& pose, const Vec3& L) {
  const Vec3 r = L - pose.T;
  const Vec3 pb = pose.C.transpose() * r;
  Eigen::Matrix<double, 3, 6> dP;
  dP.leftCols<3>() = -pose.C.transpose();
  dP.rightCols<3>() = pose.C.transpose() * Skew(r);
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
  std::string ceres_message;  // Ceres backend only (the native messages are literals)
  NativeSummary summary = im.Run(opt_, joint ? 1 : 0, n, &ceres_message);
  out->iterations = summary.iterations;
  // final_cost = 0.5 sum (r / sigma)^2 over 2n residuals.
  if (can_bootstrap && std::isfinite(summary.final_cost) &&
      std::sqrt(summary.final_cost / n) > opt_.bootstrap_residual_sigma) {
    bootstrap = joint = true;
    init();
    summary = im.Run(opt_, 2, n, &ceres_message);
    out->iterations += summary.iterations;
  }
  const Eigen::Quaterniond q = Eigen::Map<const Eigen::Quaterniond>(im.q).normalized();
  out->pose.C = q.toRotationMatrix();
  out->pose.T = Vec3(im.p[0], im.p[1], im.p[2]);
  if (summary.termination != NativeSummary::kConvergence || !std::isfinite(summary.final_cost) ||
      !out->pose.C.allFinite() || !out->pose.T.allFinite() || !std::isfinite(im.w[2])) {
    char buf[240];
    std::snprintf(buf, sizeof buf, "ml_refine: %s %s after %d iterations (cost %g): %.80s",
                  opt_.backend == Backend::kCeres ? "Ceres" : "native LM",
                  summary.termination == NativeSummary::kNoConvergence ? "reached the iteration limit" : "failed",
                  out->iterations, summary.final_cost, summary.message);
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
    for (int i = 0; i < n; ++i) {
      for (int m = 0; m < 2; ++m) {
        const double tm = im.slots[i].t[m];
        const Pose pm = Propagate(out->pose, tw, tm);
        const Eigen::Matrix<double, 1, 6> j6 = HitAngleJacobianRow(in.calib->planes[m], pm, in.obs[i].landmark);
        Eigen::Matrix<double, 1, 7> j;
        j.head<3>() = j6.head<3>();
        const Vec3 phi = tw.w * tm;
        j.segment<3>(3) = j6.tail<3>() * ExpSO3(phi);
        j(6) = (j6.tail<3>() * LeftJacobian(phi) * Vec3::UnitZ())(0) * tm;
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
