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
//
// Hat, Exp and ExpRotate also come templated on the scalar type (double or
// ceres::Jet, for automatic derivatives), written out in Rodrigues' form with
// a series near the identity so that derivatives stay finite at phi = 0. For
// an Eigen::Vector3d argument the double functions above them are chosen
// (the templated ones for T = double only when named explicitly, Exp<double>);
// the templates deduce T from Eigen::Matrix<T, 3, 1> arguments, so pass
// evaluated vectors, not expressions.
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

// Templated on the scalar type T (double or ceres::Jet).

// [v]x for any scalar type.
template <class T>
Eigen::Matrix<T, 3, 3> Hat(const Eigen::Matrix<T, 3, 1>& v) {
  Eigen::Matrix<T, 3, 3> m;
  m << T(0.0), -v.z(), v.y(), v.z(), T(0.0), -v.x(), -v.y(), v.x(), T(0.0);
  return m;
}

// The coefficients of Rodrigues' formula Exp([phi]x) = I + a1 K + a2 K^2 and
// of the left Jacobian J_l(phi) = I + a2 K + a3 K^2 (K = [phi]x, t = |phi|):
//   a1 = sin(t) / t,  a2 = (1 - cos(t)) / t^2 = 2 sin^2(t/2) / t^2,  a3 = (t - sin(t)) / t^3,
// with a2 from the half angle (no cancellation in 1 - cos t). Below
// t^2 = 1e-8 (|phi| < 1e-4) their Taylor series to t^2, whose truncation
// error is below 1e-17 and whose derivatives stay finite at phi = 0 (the
// closed forms divide by t = sqrt(t^2), whose derivative is infinite there).
template <class T>
struct RodriguesCoeffs {
  T a1, a2, a3;
  explicit RodriguesCoeffs(const Eigen::Matrix<T, 3, 1>& phi) {
    using std::cos;
    using std::sin;
    using std::sqrt;
    const T t2 = phi.squaredNorm();
    if (t2 < T(1e-8)) {
      a1 = 1.0 - t2 / 6.0;
      a2 = 0.5 - t2 / 24.0;
      a3 = 1.0 / 6.0 - t2 / 120.0;
      return;
    }
    const T t = sqrt(t2), it = 1.0 / t, h = sin(0.5 * t), c = cos(0.5 * t);
    const T s = 2.0 * h * c;  // sin t
    a1 = s * it;
    a2 = 2.0 * h * h * it * it;
    a3 = (t - s) * it * it * it;
  }
};

// The rotation by |phi| about phi / |phi| for any scalar type:
// I + a1 K + a2 K^2 (RodriguesCoeffs), the identity at phi = 0.
template <class T>
Eigen::Matrix<T, 3, 3> Exp(const Eigen::Matrix<T, 3, 1>& phi) {
  const RodriguesCoeffs<T> c(phi);
  const Eigen::Matrix<T, 3, 3> K = Hat<T>(phi);
  return Eigen::Matrix<T, 3, 3>::Identity() + c.a1 * K + c.a2 * (K * K);
}

// Exp([phi]x) y = y + a1 phi x y + a2 phi x (phi x y), without forming the
// matrix; c = RodriguesCoeffs(phi), when the caller needs them as well.
template <class T>
Eigen::Matrix<T, 3, 1> ExpRotate(const Eigen::Matrix<T, 3, 1>& phi, const RodriguesCoeffs<T>& c,
                                 const Eigen::Matrix<T, 3, 1>& y) {
  const Eigen::Matrix<T, 3, 1> k = phi.cross(y);
  return y + c.a1 * k + c.a2 * phi.cross(k);
}
template <class T>
Eigen::Matrix<T, 3, 1> ExpRotate(const Eigen::Matrix<T, 3, 1>& phi, const Eigen::Matrix<T, 3, 1>& y) {
  return ExpRotate(phi, RodriguesCoeffs<T>(phi), y);
}

// Exp([phi]x)^T u = Exp(-[phi]x) u = u - a1 phi x u + a2 phi x (phi x u).
template <class T>
Eigen::Matrix<T, 3, 1> ExpRotateInverse(const Eigen::Matrix<T, 3, 1>& phi, const RodriguesCoeffs<T>& c,
                                        const Eigen::Matrix<T, 3, 1>& u) {
  const Eigen::Matrix<T, 3, 1> k = phi.cross(u);
  return u - c.a1 * k + c.a2 * phi.cross(k);
}

}  // namespace lps::so3
