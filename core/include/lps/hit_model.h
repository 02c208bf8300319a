// The hit-angle measurement model of docs/model.md in one place, templated on
// the scalar type so that the same expressions serve the double code paths,
// ceres::Jet automatic derivatives and the analytic gradients:
//
//  - ScalarPart / WrapResidual: the value part of a double or a Jet, and the
//    hit-angle residual wrapped to (-pi, pi] without touching derivatives;
//  - HitAngleTerms: A, B and w of a plane and a body point, shared by
//    lps::HitAngleT (lps/model.h) and HitAngleExtended;
//  - HitAngleExtended: the hit angle continued linearly beyond the fan's
//    reach, for a fixed plane (double) or an estimated one (Jet);
//  - HitAngleGradient, HitAngleExtendedGradient, HitAngleAndGradient: the
//    analytic gradients with respect to the body point (double).
//
// Header-only and free of Ceres: a Jet type is only named by the code that
// instantiates these templates with it.
#pragma once

#include <lps/calibration.h>
#include <lps/types.h>

#include <algorithm>
#include <cmath>
#include <type_traits>

namespace lps {

// The value of x: x itself for an arithmetic type, its value part x.a for a
// ceres::Jet (whose derivative part x.v is dropped).
template <class T>
double ScalarPart(const T& x) {
  if constexpr (std::is_arithmetic_v<T>) {
    return x;
  } else {
    return x.a;
  }
}

// A hit-angle residual r plus the multiple 2 pi k that brings its value part
// into (-pi, pi] (lps::WrapPi); the added constant carries no derivative, so a
// Jet's derivative part is returned unchanged. Computed as r + (WrapPi(a) - a)
// with a the value part; for a plain double, WrapPi(r) is the exact form.
template <class T>
T WrapResidual(const T& r) {
  const double a = ScalarPart(r);
  const double w = WrapPi(a);
  return r + T(w - a);
}

// The fan's reach. The closed form below has w = cos(psi - theta) in [-1, 1]
// for a point the plane can sweep through; |w| >= 1 is out of reach. The
// extended angle follows acos(w) exactly for |w| < kReachEdge and its tangent
// line at +-kReachEdge beyond: acos(+-kReachEdge) and the slope
// -1 / sqrt(1 - kReachEdge^2) (about -2.2e4 per unit w) of acos there.
inline constexpr double kReachEdge = 1.0 - 1e-9;
inline const double kAcosAtReachEdge[2] = {std::acos(kReachEdge), std::acos(-kReachEdge)};  // at +edge, -edge
inline const double kAcosSlopeAtReachEdge = 1.0 / std::sqrt(1.0 - kReachEdge * kReachEdge);  // -d acos / dw there

// The terms of the hit angle of a plane n . P + d = 0 (n unit) on the body
// point P = (x, y, z); the plane turns with the rotor about Z_b,
// (Rz(theta) n) . P + d = A cos(theta) + B sin(theta) + n_z z + d, with
//   A = n_x x + n_y y,  B = n_x y - n_y x,  rho = sqrt(A^2 + B^2) = |n_xy| |P_xy|,
//   w = -(n_z z + d) / rho,
// so that the rotor angle theta at which the plane passes through P solves
// cos(psi - theta) = w with psi = atan2(B, A).
template <class T>
struct HitTerms {
  T A, B, w;
};
// n (3 values) and d are of type S: double for a fixed plane, or the same
// Jet as the point when the plane is estimated too.
template <class T, class S>
HitTerms<T> HitAngleTerms(const S* n, const S& d, const T& x, const T& y, const T& z) {
  using std::sqrt;
  const T A = n[0] * x + n[1] * y;
  const T B = n[0] * y - n[1] * x;
  const T rho = sqrt(A * A + B * B);
  const T w = -(n[2] * z + d) / rho;
  return {A, B, w};
}

// The hit angle (unwrapped) of the plane (n, d) on the body point (x, y, z),
//   theta = atan2(B, A) - acos(w)              for |w| < kReachEdge,
// (terms of HitAngleTerms; the fan side is built in: the other root
// psi + acos(w) is where the unlit half of the plane passes through P,
// docs/model.md),
// continued beyond by acos's tangent line at the edge,
//   theta = atan2(B, A) - (acos(s e) - (w - s e) / sqrt(1 - e^2)),
//   e = kReachEdge, s = sign(w).
// The continuation keeps the value and the derivative finite and continuous
// in value at the edge, with a slope that points back into reach: a starting
// point or a trial step of an iterative solver near or past the edge of
// reach still evaluates and is pulled back, where acos is undefined beyond
// |w| = 1 and its slope infinite at it. Past the edge the value is not a hit
// angle; callers check that their solution is within reach.
// S (the plane's type) is double or T; T is double or a ceres::Jet.
template <class T, class S>
T HitAngleExtended(const S* n, const S& d, const T& x, const T& y, const T& z) {
  using std::acos;
  using std::atan2;
  const HitTerms<T> h = HitAngleTerms(n, d, x, y, z);
  if (h.w > T(-kReachEdge) && h.w < T(kReachEdge)) return atan2(h.B, h.A) - acos(h.w);
  const bool above = ScalarPart(h.w) > 0.0;
  return atan2(h.B, h.A) - (T(kAcosAtReachEdge[above ? 0 : 1]) - (h.w - T(above ? kReachEdge : -kReachEdge)) *
                                                                       T(kAcosSlopeAtReachEdge));
}

// The same for a fixed plane.
template <class T>
T HitAngleExtended(const Plane& pl, const T& x, const T& y, const T& z) {
  return HitAngleExtended(pl.n.data(), pl.d, x, y, z);
}

// Gradient of the (unwrapped) hit angle with respect to the body point.
// With theta = psi - acos(w) (HitAngleT), psi the azimuth of p_body minus that
// of n, w = -k / rho, k = n_z z + d, rho = |n_xy| |p_xy|:
//   d psi      = (-y, x, 0) / |p_xy|^2            (the same for both planes)
//   -d acos(w) = [(0, 0, -n_z) + k (x, y, 0) / |p_xy|^2] / sqrt(rho^2 - k^2)
// using rho sqrt(1 - w^2) = sqrt(rho^2 - k^2): one square root and two
// divisions. Out of reach (|w| >= 1) the root is clamped at 1e-150 rho, as
// sqrt(max(1e-300, 1 - w^2)) would. On the spin axis (p_xy = 0) it is not finite.
inline Eigen::RowVector3d HitAngleGradient(const Plane& pl, const Vec3& p_body) {
  const double x = p_body.x(), y = p_body.y();
  const double q2 = x * x + y * y;
  const double k = pl.n.z() * p_body.z() + pl.d;
  const double rho2 = (pl.n.x() * pl.n.x() + pl.n.y() * pl.n.y()) * q2;
  const double f = 1.0 / std::sqrt(std::max(1e-300 * rho2, rho2 - k * k));
  const double iq = 1.0 / q2;
  const double kfq = k * f * iq;
  return Eigen::RowVector3d(-y * iq + kfq * x, x * iq + kfq * y, -pl.n.z() * f);
}

// Gradient of HitAngleExtended with respect to the body point: that of
// HitAngleGradient within reach; beyond the edge d psi + kAcosSlopeAtReachEdge dw with
//   d psi = (A dB - B dA) / rho^2,  d rho = (A dA + B dB) / rho,
//   dw = -(0, 0, n_z) / rho + (k / rho^2) d rho,  dA = (n_x, n_y, 0), dB = (-n_y, n_x, 0).
inline Eigen::RowVector3d HitAngleExtendedGradient(const Plane& pl, const Vec3& p) {
  const double a = pl.n.x(), b = pl.n.y();
  const double A = a * p.x() + b * p.y();
  const double B = a * p.y() - b * p.x();
  const double rho = std::hypot(A, B);
  const double w = -(pl.n.z() * p.z() + pl.d) / rho;
  if (w > -kReachEdge && w < kReachEdge) return HitAngleGradient(pl, p);
  const double rho2 = rho * rho;
  const double k = pl.n.z() * p.z() + pl.d;
  const Eigen::RowVector3d dA(a, b, 0), dB(-b, a, 0);
  const Eigen::RowVector3d dpsi = (A * dB - B * dA) / rho2;
  const Eigen::RowVector3d drho = (A * dA + B * dB) / rho;
  const Eigen::RowVector3d dw = -Eigen::RowVector3d(0, 0, pl.n.z()) / rho + (k / rho2) * drho;
  return dpsi + dw * kAcosSlopeAtReachEdge;
}

// HitAngleExtended (double) and its gradient with respect to the body point
// in one pass, sharing the intermediate terms (the formulas of
// HitAngleExtendedGradient, with d acos(w) = -dw / sqrt(1 - w^2) within reach).
// Equal to HitAngleExtended and HitAngleExtendedGradient to rounding: w is
// formed here as -k times 1 / rho, which the derivatives reuse.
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
  if (w > -kReachEdge && w < kReachEdge) {
    *grad = dpsi + dw / std::sqrt(std::max(1e-300, 1.0 - w * w));
    return psi - std::acos(w);
  }
  const double s = w > 0.0 ? 1.0 : -1.0;
  *grad = dpsi + dw * kAcosSlopeAtReachEdge;
  return psi - (kAcosAtReachEdge[s > 0 ? 0 : 1] - (w - s * kReachEdge) * kAcosSlopeAtReachEdge);
}

}  // namespace lps
