// Basic geometric types shared by every part of LPS.
//
// Conventions (docs/model.md):
//  - Pose: P_n = C * P_b + T. C in SO(3) rotates body to navigation
//    coordinates; T is the body origin in N (metres).
//  - Canonical orientation: the unit quaternion of C (Hamilton, w x y z).
//  - Euler angles as the wMPS paper (eq. 12): yaw psi = atan2(C12, C22),
//    pitch theta = asin(C32), roll gamma = atan2(-C31, C33), so that
//    C = Rz(-psi) * Rx(theta) * Ry(gamma).
//  - Covariance: 6x6 over (x, y, z, rx, ry, rz), position in N then a small
//    rotation about the fixed N axes: C' = Exp([r]x) * C (ROS convention).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <lps/so3.h>
#include <algorithm>
#include <cmath>
#include <cstdint>

namespace lps {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kTwoPi = 2.0 * kPi;
inline constexpr double kArcsec = kPi / (180.0 * 3600.0);
inline constexpr double kDeg = kPi / 180.0;

struct Pose {
  Mat3 C = Mat3::Identity();
  Vec3 T = Vec3::Zero();

  static Pose FromQuaternion(const Eigen::Quaterniond& q, const Vec3& t) {
    Pose p;
    p.C = q.normalized().toRotationMatrix();
    p.T = t;
    return p;
  }
  // Unit quaternion of C with w >= 0 (the sign is a convention; q and -q are the same rotation).
  Eigen::Quaterniond Quaternion() const {
    Eigen::Quaterniond q(C);
    q.normalize();
    if (q.w() < 0) q.coeffs() *= -1.0;
    return q;
  }
  Vec3 ToBody(const Vec3& p_nav) const { return C.transpose() * (p_nav - T); }
  Vec3 ToNav(const Vec3& p_body) const { return C * p_body + T; }
};

// Constant twist over a revolution, in N: T(t) = T0 + v t, C(t) = Exp([w t]x) C0,
// t measured from the revolution's strobe.
struct Twist {
  Vec3 v = Vec3::Zero();  // m/s
  Vec3 w = Vec3::Zero();  // rad/s about the fixed N axes
};

// Pose of a transmitter moving with a constant twist, dt seconds after `p0`.
inline Pose Propagate(const Pose& p0, const Twist& tw, double dt) {
  Pose p;
  p.C = so3::Exp(tw.w * dt) * p0.C;
  p.T = p0.T + tw.v * dt;
  return p;
}

struct EulerAngles {
  double yaw = 0, pitch = 0, roll = 0;  // radians, wMPS eq. 12
};

inline EulerAngles ToEuler(const Mat3& C) {
  EulerAngles e;
  e.yaw = std::atan2(C(0, 1), C(1, 1));
  e.pitch = std::asin(std::clamp(C(2, 1), -1.0, 1.0));
  e.roll = std::atan2(-C(2, 0), C(2, 2));
  return e;
}

inline Mat3 FromEuler(const EulerAngles& e) {
  return (Eigen::AngleAxisd(-e.yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(e.pitch, Vec3::UnitX()) *
          Eigen::AngleAxisd(e.roll, Vec3::UnitY()))
      .toRotationMatrix();
}

// Angle of the rotation C_a^T C_b (radians, in [0, pi]).
inline double RotationDistance(const Mat3& a, const Mat3& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

// Wraps an angle to [0, 2pi).
inline double WrapTwoPi(double a) {
  double r = std::fmod(a, kTwoPi);
  if (r < 0) r += kTwoPi;
  if (r >= kTwoPi) r = 0.0;
  return r;
}

// Wraps an angle difference to (-pi, pi].
inline double WrapPi(double a) {
  // The common cases, exact: within one turn of the principal range.
  if (a > -kPi && a <= kPi) return a;
  if (a > kPi && a <= 3 * kPi) return a - kTwoPi;
  if (a <= -kPi && a > -3 * kPi) return a + kTwoPi;
  double r = std::fmod(a + kPi, kTwoPi);
  if (r <= 0) r += kTwoPi;
  return r - kPi;
}

}  // namespace lps
