// The exact measurement model of docs/model.md, shared by the simulator and
// every solver.
#pragma once

#include <lps/calibration.h>
#include <lps/hit_model.h>
#include <lps/types.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

namespace lps {

// Closed-form hit angle of plane `pl` on the body point P = (x, y, z):
// A = a x + b y, B = a y - b x, rho = hypot(A, B), psi = atan2(B, A),
// theta = psi - acos(-(c z + d) / rho), wrapped to [0, 2pi).
// Returns false when |c z + d| >= rho (out of the fan's reach).
// Templated so Ceres can differentiate it; for Jets the result is not wrapped
// (callers wrap the residual). The terms are those of lps/hit_model.h
// (HitAngleTerms); HitAngleExtended there is the same angle continued beyond
// the reach for iterative solvers.
template <typename T>
bool HitAngleT(const Plane& pl, const T& x, const T& y, const T& z, T* theta) {
  using std::acos;
  using std::atan2;
  const HitTerms<T> h = HitAngleTerms(pl.n.data(), pl.d, x, y, z);
  if (!(h.w > T(-1.0) && h.w < T(1.0))) {
    *theta = atan2(h.B, h.A);
    return false;
  }
  *theta = atan2(h.B, h.A) - acos(h.w);
  return true;
}

// Hit angle in [0, 2pi), or nullopt when out of reach. Fan side is built in.
std::optional<double> HitAngle(const Plane& pl, const Vec3& p_body);

// Elevation of a body point seen from the body origin, atan2(z, hypot(x, y)).
inline double Elevation(const Vec3& p_body) { return std::atan2(p_body.z(), std::hypot(p_body.x(), p_body.y())); }

// Both hit angles of a receiver at body point `p_body`, or nullopt when either
// plane cannot reach it or it lies outside the fan elevation limits.
std::optional<std::array<double, 2>> HitAngles(const TransmitterCalibration& cal, const Vec3& p_body);

// Rotated plane normal Rz(theta) n.
inline Vec3 RotatedNormal(const Plane& pl, double theta) {
  const double c = std::cos(theta), s = std::sin(theta);
  return Vec3(c * pl.n.x() - s * pl.n.y(), s * pl.n.x() + c * pl.n.y(), pl.n.z());
}

// Plane residual (Rz(theta) n) . P + d (metres): zero when the plane at
// rotor angle theta passes through P (wMPS eq. 24, F_mi).
inline double PlaneResidual(const Plane& pl, double theta, const Vec3& p_body) {
  return RotatedNormal(pl, theta).dot(p_body) + pl.d;
}

// The body-frame line on which a receiver lies, from its two hit angles
// (wMPS eq. 26, exact: the offsets d_m are kept). point is the line's point
// closest to the body origin; dir is unit and oriented so that points
// point + s dir with large s > 0 are on the lit side of both fans.
struct BodyLine {
  Vec3 point = Vec3::Zero();
  Vec3 dir = Vec3::UnitX();
};
// Returns false if the two rotated planes are (nearly) parallel or the fan
// sides disagree (no point far along the line is lit by both fans).
bool BodyLineFromAngles(const TransmitterCalibration& cal, double theta1, double theta2, BodyLine* line);

// The same line in the body frame of the strobe instant for a transmitter
// that moves during the revolution: yaw rate `spin_rate` about its own spin
// axis Z_b (rad/s) and velocity `v_body` (m/s, in the strobe body frame),
// hits at t_m = theta_m / omega after the strobe. A rotation about Z_b
// commutes with the rotor, so it shifts each angle to theta_m + spin_rate t_m;
// the translation shifts plane m's offset by -(Rz n_m) . v_body t_m. Exact for
// that motion; rotation about the other axes is ignored (ground robots).
bool BodyLineFromAnglesMoving(const TransmitterCalibration& cal, double theta1, double theta2, double omega,
                              double spin_rate, const Vec3& v_body, BodyLine* line);

// HitAngleGradient (the gradient of HitAngleT with respect to the body
// point): lps/hit_model.h.

// Jacobian (2 x 6) of a receiver's two hit angles at nav point `landmark`
// with respect to the pose perturbation (dx, dy, dz, rx, ry, rz) of docs/model.md
// ("Covariance"): T' = T + dp, C' = Exp([r]x) C.
Eigen::Matrix<double, 2, 6> HitAngleJacobian(const TransmitterCalibration& cal, const Pose& pose, const Vec3& landmark);

// A priori covariance (J^T J)^-1 sigma^2 over the given landmarks at `pose`
// (the Cramér–Rao bound when evaluated at the true pose). Returns false if
// J^T J is singular (fewer than 3 receivers or degenerate geometry).
bool PoseCovariance(const TransmitterCalibration& cal, const Pose& pose, const Vec3* landmarks, int n, double sigma,
                    Mat6* cov);

}  // namespace lps
