#include <lps/model.h>

#include <algorithm>
#include <cmath>

namespace lps {

std::optional<double> HitAngle(const Plane& pl, const Vec3& p) {
  double th;
  if (!HitAngleT(pl, p.x(), p.y(), p.z(), &th)) return std::nullopt;
  return WrapTwoPi(th);
}

std::optional<std::array<double, 2>> HitAngles(const TransmitterCalibration& cal, const Vec3& p) {
  const double el = Elevation(p);
  if (!(el >= cal.elevation_min && el <= cal.elevation_max)) return std::nullopt;
  auto a = HitAngle(cal.planes[0], p);
  if (!a) return std::nullopt;
  auto b = HitAngle(cal.planes[1], p);
  if (!b) return std::nullopt;
  return std::array<double, 2>{*a, *b};
}

namespace {

bool LineFromPlanes(const Vec3& n1, double h1, const Vec3& n2, double h2, BodyLine* line) {
  Vec3 u = n1.cross(n2);
  const double uu = u.squaredNorm();
  if (!(uu > 1e-12)) return false;
  // Point on both planes n1.x = h1, n2.x = h2, closest to the origin.
  line->point = (h1 * n2.cross(u) + h2 * u.cross(n1)) / uu;
  u /= std::sqrt(uu);
  // Fan side: (Rz(theta_m) h_m) . P > 0 with h_m = e_z x n_m; for far points the
  // sign is that of the direction.
  const Vec3 f1 = Vec3::UnitZ().cross(n1);
  const Vec3 f2 = Vec3::UnitZ().cross(n2);
  const double s1 = f1.dot(u), s2 = f2.dot(u);
  if (s1 < 0) u = -u;
  if ((s1 < 0 ? -s2 : s2) <= 0) return false;
  line->dir = u;
  return true;
}

}  // namespace

bool BodyLineFromAngles(const TransmitterCalibration& cal, double theta1, double theta2, BodyLine* line) {
  return LineFromPlanes(RotatedNormal(cal.planes[0], theta1), -cal.planes[0].d, RotatedNormal(cal.planes[1], theta2),
                        -cal.planes[1].d, line);
}

bool BodyLineFromAnglesMoving(const TransmitterCalibration& cal, double theta1, double theta2, double omega,
                              double spin_rate, const Vec3& v_body, BodyLine* line) {
  const double t1 = theta1 / omega, t2 = theta2 / omega;
  const Vec3 n1 = RotatedNormal(cal.planes[0], theta1 + spin_rate * t1);
  const Vec3 n2 = RotatedNormal(cal.planes[1], theta2 + spin_rate * t2);
  return LineFromPlanes(n1, -cal.planes[0].d + n1.dot(v_body) * t1, n2, -cal.planes[1].d + n2.dot(v_body) * t2, line);
}

Eigen::Matrix<double, 2, 6> HitAngleJacobian(const TransmitterCalibration& cal, const Pose& pose, const Vec3& L) {
  // P_b = C^T Exp(-[r]x) (L - T - dp)  =>  dP_b/ddp = -C^T, dP_b/dr = C^T [L - T]x
  const Vec3 r = L - pose.T;
  const Vec3 pb = pose.C.transpose() * r;
  Mat3 rx;
  rx << 0, -r.z(), r.y(), r.z(), 0, -r.x(), -r.y(), r.x(), 0;
  Eigen::Matrix<double, 3, 6> dP;
  dP.leftCols<3>() = -pose.C.transpose();
  dP.rightCols<3>() = pose.C.transpose() * rx;
  Eigen::Matrix<double, 2, 6> J;
  J.row(0) = HitAngleGradient(cal.planes[0], pb) * dP;
  J.row(1) = HitAngleGradient(cal.planes[1], pb) * dP;
  return J;
}

bool PoseCovariance(const TransmitterCalibration& cal, const Pose& pose, const Vec3* landmarks, int n, double sigma,
                    Mat6* cov) {
  // Rows of HitAngleJacobian without forming dP: with h = C g^T (the hit
  // angle's gradient g w.r.t. the body point, in navigation axes) and
  // r = L - T, the row is [-h^T, (h x r)^T], because g C^T [r]x = (h x r)^T.
  // Only the lower triangle of info = sum j j^T is accumulated (21 of 36).
  double info[6][6] = {};
  const Mat3& C = pose.C;
  for (int i = 0; i < n; ++i) {
    const Vec3 r = landmarks[i] - pose.T;
    const Vec3 pb = C.transpose() * r;
    for (int m = 0; m < 2; ++m) {
      const Vec3 h = C * HitAngleGradient(cal.planes[m], pb).transpose();
      const Vec3 hr = h.cross(r);
      const double j[6] = {-h.x(), -h.y(), -h.z(), hr.x(), hr.y(), hr.z()};
      for (int a = 0; a < 6; ++a)
        for (int b = 0; b <= a; ++b) info[a][b] += j[a] * j[b];
    }
  }
  // info = L D L^T without pivoting (info is symmetric positive
  // semi-definite), then cov = L^-T D^-1 L^-1 sigma^2; fixed 6x6 loops (Eigen's
  // LDLT solve against the identity takes its blocked dynamic path here).
  // Singular, or conditioned worse than 1e12: no covariance.
  double L[6][6] = {}, D[6];
  double dmax = 0;
  for (int j = 0; j < 6; ++j) dmax = std::max(dmax, info[j][j]);
  if (!(dmax > 0) || !std::isfinite(dmax)) return false;
  for (int j = 0; j < 6; ++j) {
    double d = info[j][j];
    for (int k = 0; k < j; ++k) d -= L[j][k] * L[j][k] * D[k];
    if (!(d > 1e-12 * dmax)) return false;
    D[j] = d;
    L[j][j] = 1.0;
    for (int i = j + 1; i < 6; ++i) {
      double v = info[i][j];
      for (int k = 0; k < j; ++k) v -= L[i][k] * L[j][k] * D[k];
      L[i][j] = v / d;
    }
  }
  // Li = L^-1 (unit lower triangular), column by column.
  double Li[6][6] = {};
  for (int j = 0; j < 6; ++j) {
    Li[j][j] = 1.0;
    for (int i = j + 1; i < 6; ++i) {
      double v = 0;
      for (int k = j; k < i; ++k) v -= L[i][k] * Li[k][j];
      Li[i][j] = v;
    }
  }
  const double s2 = sigma * sigma;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j <= i; ++j) {
      double v = 0;  // (L^-T D^-1 L^-1)_ij = sum_k Li[k][i] Li[k][j] / D[k], k >= max(i, j) = i
      for (int k = i; k < 6; ++k) v += Li[k][i] * Li[k][j] / D[k];
      (*cov)(i, j) = (*cov)(j, i) = v * s2;
    }
  return true;
}

}  // namespace lps
