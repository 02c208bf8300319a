// ml_refine's measurement model: the hit-angle residuals of one receiver
// (two planes) under a constant twist over the revolution, the helpers of
// SO(3) they need, and the robust losses. Shared by the native backend
// (native_backend.cc, lps::TinyLm) and the Ceres backend (ceres_backend.cc).
#pragma once

#include "ml_refine.h"

#include <lps/so3.h>
#include <lps/model.h>
#include <lps/tiny_lm.h>

#include <ceres/jet.h>
#include <ceres/rotation.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <type_traits>

namespace lps::ml_refine {

inline constexpr int kMaxObs = kMaxReceivers;  // ValidateInput refuses more

// Per-solve data the residuals read (stable addresses inside MlRefine::Impl).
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

// SO(3): lps/so3.h (one convention: left perturbation about the N axes).

// lps::HitAngleT, continued beyond the fan's reach (|c z + d| >= rho) with
// acos held at its boundary value (0 or pi, continuous there) so that a start
// near the edge of reach still evaluates; the solution is checked to be within
// reach afterwards.
inline constexpr double kEdge = 1.0 - 1e-9;
inline const double kAcosEdge[2] = {std::acos(kEdge), std::acos(-kEdge)};
inline const double kAcosSlope = 1.0 / std::sqrt(1.0 - kEdge * kEdge);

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
inline Eigen::RowVector3d HitAngleExtendedGradient(const Plane& pl, const Vec3& p) {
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

// Residuals of one receiver's two hits, parameters: quaternion (Eigen order
// x y z w) of C0, translation T0, angular velocity w (N axes), velocity v.
// Templated for ceres::Jet (automatic derivatives, both backends).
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

// Ceres' EigenQuaternionManifold::Plus (delta = half the rotation vector).
inline Eigen::Quaterniond QuaternionPlus(const Eigen::Quaterniond& x, const Vec3& delta) {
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

// rho(s) and rho'(s) of a receiver's 2-residual block, s = |f|^2 (as
// ceres::HuberLoss(a) / ceres::CauchyLoss(a)).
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

// The state the backends minimise over: C0 (as a quaternion), T0 and the twist.
struct State {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Vec3 p = Vec3::Zero(), w = Vec3::Zero(), v = Vec3::Zero();
};

// Which unknowns are free: 0 the pose (twist fixed), 1 and the yaw rate w_z,
// 2 and the velocity too (bootstrap).
enum class Mode { kPose = 0, kYawRate = 1, kYawRateAndVelocity = 2 };

// What a backend's minimisation reports (lps::TinyLmSummary; the Ceres
// backend maps ceres::Solver::Summary onto it, its message into *storage).
struct RunSummary {
  TinyLmSummary::Termination termination = TinyLmSummary::Termination::kFailure;
  double final_cost = 0;
  int iterations = 0;  // as Ceres' Summary::iterations.size(): iteration 0 included
  const char* message = "";
};

// The native backend (native_backend.cc): one lps::TinyLm minimisation from *x.
RunSummary SolveNative(Mode mode, const Context& ctx, const Slot* slots, int n, const MlRefine::Options& o, State* x);

}  // namespace lps::ml_refine
