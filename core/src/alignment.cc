#include <lps/alignment.h>

#include <Eigen/LU>
#include <Eigen/SVD>

#include <cmath>

namespace lps {

Mat3 ProjectToSO3(const Mat3& M) {
  // Already a rotation to within 1e-6 (e.g. P3P triangles, which are
  // congruent to working accuracy): two Newton-Schulz steps of the polar
  // decomposition, M <- M (3 I - M^T M) / 2, give the same nearest rotation
  // (error ~1e-24) without an SVD.
  if ((M.transpose() * M - Mat3::Identity()).cwiseAbs().maxCoeff() < 1e-6 && M.determinant() > 0) {
    Mat3 R = M;
    for (int it = 0; it < 2; ++it) R = 0.5 * R * (3.0 * Mat3::Identity() - R.transpose() * R);
    return R;
  }
  Eigen::JacobiSVD<Mat3> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

bool AlignThreePoints(const Vec3 b[3], const Vec3 n[3], Pose* pose) {
  const Vec3 b12 = b[1] - b[0], b23 = b[2] - b[1], n12 = n[1] - n[0], n23 = n[2] - n[1];
  Mat3 B, N;
  B << b12, b23, b12.cross(b23);
  N << n12, n23, n12.cross(n23);
  const double det = B.determinant();
  if (!(std::fabs(det) > 1e-12)) return false;
  pose->C = ProjectToSO3(N * B.inverse());
  pose->T = (n[0] + n[1] + n[2] - pose->C * (b[0] + b[1] + b[2])) / 3.0;
  return true;
}

bool AlignPoints(const Vec3* b, const Vec3* n, int count, Pose* pose) {
  if (count < 3) return false;
  Vec3 cb = Vec3::Zero(), cn = Vec3::Zero();
  for (int i = 0; i < count; ++i) cb += b[i], cn += n[i];
  cb /= count;
  cn /= count;
  Mat3 H = Mat3::Zero();
  for (int i = 0; i < count; ++i) H += (n[i] - cn) * (b[i] - cb).transpose();
  Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto s = svd.singularValues();
  if (!(s(1) > 1e-12 * std::max(1.0, s(0)))) return false;
  Mat3 D = Mat3::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  pose->C = svd.matrixU() * D * svd.matrixV().transpose();
  pose->T = cn - pose->C * cb;
  return true;
}

}  // namespace lps
