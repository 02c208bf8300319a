#include <lps/lighthouse.h>

#include <algorithm>
#include <cmath>

namespace lps::lh2 {

bool InReach(const Vec3& q, double half_fov) {
  if (!(q.x() > 0)) return false;
  const double r = std::hypot(q.x(), q.y());
  if (std::atan2(std::abs(q.y()), q.x()) > half_fov) return false;
  if (std::atan2(std::abs(q.z()), r) > half_fov) return false;
  for (int m = 0; m < kSweeps; ++m)
    if (!(std::abs(q.z() * std::tan(NominalTilt(m)) / r) < 1 - 1e-9)) return false;
  return true;
}

Vec3 DirectionFromIdeal(double a0, double a1) {
  const double tan30 = std::tan(kPi / 6);
  return Vec3(1.0, std::tan(0.5 * (a0 + a1)), std::sin(a1 - a0) / (tan30 * (std::cos(a0) + std::cos(a1))));
}

void IdealToRaw(const StationCalibration& cal, const double ideal[2], double raw[2]) {
  const Vec3 q = DirectionFromIdeal(ideal[0], ideal[1]);
  for (int m = 0; m < kSweeps; ++m) raw[m] = RawAngle(q, m, cal.sweep[m]);
}

int CorrectAngles(const StationCalibration& cal, const double raw[2], double ideal[2], int max_iterations,
                  double tolerance) {
  ideal[0] = raw[0];
  ideal[1] = raw[1];
  int i = 0;
  while (i < max_iterations) {
    double d[2];
    IdealToRaw(cal, ideal, d);
    const double d0 = raw[0] - d[0], d1 = raw[1] - d[1];
    ideal[0] += d0;
    ideal[1] += d1;
    ++i;
    if (std::abs(d0) < tolerance && std::abs(d1) < tolerance) break;
  }
  return i;
}

}  // namespace lps::lh2

namespace lps::lh2 {

Eigen::RowVector3d RawAngleGradient(const Vec3& q, int sweep, const SweepCalibration& c) {
  const double x = q.x(), y = q.y(), z = q.z();
  const double r2 = x * x + y * y, r = std::sqrt(r2);
  const double k = std::tan(NominalTilt(sweep) - c.tilt);
  const double u = z * k / r;
  const Eigen::RowVector3d dphi(-y / r2, x / r2, 0.0);
  const Eigen::RowVector3d du = k * Eigen::RowVector3d(-z * x / (r2 * r), -z * y / (r2 * r), 1.0 / r);
  const double ax = std::atan2(y, x);
  const double f = 1.0 / std::sqrt(std::max(1e-12, 1.0 - u * u));
  return dphi * (1.0 - c.gibmag * std::sin(ax + c.gibphase)) + du * f;
}

}  // namespace lps::lh2
