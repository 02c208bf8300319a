// SO(3) on rotation matrices, with one convention for all of LPS.
//
// Rotation vectors are about the fixed navigation (N) axes, and
// perturbations act on the left: C' = Exp(r) C. This is the covariance
// convention of lps/types.h (docs/model.md), the tracker's error state
// (lps/tracker.h), ml_refine's rotation parameterisation
// (plugins/ml_refine) and the NEES error of lps::PoseError,
// r = Log(C_est C_true^T). The functions follow Sophus' SO3 (exp, log, hat,
// left Jacobian) on Eigen's AngleAxis; header-only, no allocation, never
// throw.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace lps::so3 {

// [v]x: Hat(a) b = a x b.
inline Eigen::Matrix3d Hat(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// The rotation by |phi| about phi / |phi| (the identity at 0).
inline Eigen::Matrix3d Exp(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  return a > 0 ? Eigen::AngleAxisd(a, phi / a).toRotationMatrix() : Eigen::Matrix3d::Identity();
}

// The rotation vector of R, |Log(R)| <= pi.
inline Eigen::Vector3d Log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}

// Left Jacobian: Exp(phi + d) ~ Exp(J_l(phi) d) Exp(phi) for small d.
inline Eigen::Matrix3d LeftJacobian(const Eigen::Vector3d& phi) {
  const double a2 = phi.squaredNorm();
  const Eigen::Matrix3d K = Hat(phi);
  if (a2 < 1e-12) return Eigen::Matrix3d::Identity() + 0.5 * K + K * K / 6.0;
  const double a = std::sqrt(a2);
  return Eigen::Matrix3d::Identity() + (1 - std::cos(a)) / a2 * K + (a - std::sin(a)) / (a2 * a) * K * K;
}

}  // namespace lps::so3
