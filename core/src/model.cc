#include <lps/model.h>

#include <Eigen/Cholesky>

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

Eigen::RowVector3d HitAngleGradient(const Plane& pl, const Vec3& p) {
  const double a = pl.n.x(), b = pl.n.y(), c = pl.n.z();
  const double A = a * p.x() + b * p.y();
  const double B = a * p.y() - b * p.x();
  const double rho2 = A * A + B * B;
  const double rho = std::sqrt(rho2);
  const double k = p.z() * c + pl.d;
  const double w = -k / rho;
  const Eigen::RowVector3d dA(a, b, 0), dB(-b, a, 0);
  const Eigen::RowVector3d dpsi = (A * dB - B * dA) / rho2;
  const Eigen::RowVector3d drho = (A * dA + B * dB) / rho;
  const Eigen::RowVector3d dw = -Eigen::RowVector3d(0, 0, c) / rho + (k / rho2) * drho;
  const double s = std::sqrt(std::max(1e-300, 1.0 - w * w));
  return dpsi + dw / s;  // theta = psi - acos(w); d acos(w) = -dw / sqrt(1 - w^2)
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
  Mat6 info = Mat6::Zero();
  for (int i = 0; i < n; ++i) {
    const auto J = HitAngleJacobian(cal, pose, landmarks[i]);
    info.noalias() += J.transpose() * J;
  }
  Eigen::LDLT<Mat6> ldlt(info);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
  const Vec6 dia = ldlt.vectorD();  // fixed size: no heap allocation
  if (dia.minCoeff() <= 1e-12 * dia.maxCoeff()) return false;
  *cov = ldlt.solve(Mat6::Identity()) * (sigma * sigma);
  return true;
}

}  // namespace lps
