// ml_refine's measurement model: the hit-angle residuals of one receiver
// (two planes) under a constant twist over the revolution, and the robust
// losses. Shared by the native backend (native_backend.cc, lps::TinyLm) and
// the Ceres backend (ceres_backend.cc). The hit angle, its continuation beyond
// the fan's reach, its gradients and the residual wrap are lps/hit_model.h;
// SO(3) (one convention: left perturbation about the N axes) is lps/so3.h.
#pragma once

#include "ml_refine.h"

#include <lps/hit_model.h>
#include <lps/model.h>
#include <lps/so3.h>
#include <lps/tiny_lm.h>

#include <ceres/jet.h>
#include <ceres/rotation.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>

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
