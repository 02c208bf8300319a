#include <lps/lighthouse.h>

#include <ceres/jet.h>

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

double RawAngleAndGradient(const Vec3& q, int sweep, const SweepCalibration& c, Model model, Eigen::RowVector3d* grad) {
  using J = ceres::Jet<double, 3>;
  double t[kTerms];
  ToTerms(c, t);
  const J a = RawAngle(J(q.x(), 0), J(q.y(), 1), J(q.z(), 2), sweep, t, model);
  *grad = a.v.transpose();
  return a.a;
}

}  // namespace lps::lh2
