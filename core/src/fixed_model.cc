#include <lps/fixed_model.h>
#include <lps/hit_model.h>
#include <lps/lighthouse.h>

#include <Eigen/LU>

#include <cmath>

namespace lps {

namespace {

// The plane of `pl` turned by the rotor angle theta about z: Rz(theta) n.
Vec3 Turned(const Plane& pl, double theta) {
  const double c = std::cos(theta), s = std::sin(theta);
  return Vec3(c * pl.n.x() - s * pl.n.y(), s * pl.n.x() + c * pl.n.y(), pl.n.z());
}

// Whether the turning plane of sweep m passes through q at all.
bool WmpsDefined(const FixedTransmitter& tx, const Vec3& q, int sweep) {
  const Plane& pl = tx.planes[sweep];
  const HitTerms<double> t = HitAngleTerms(pl.n.data(), pl.d, q.x(), q.y(), q.z());
  return std::isfinite(t.w) && std::fabs(t.w) < kReachEdge;
}

// Whether the Lighthouse angle formula holds at q (in front of the rotor,
// off its axis); lh2::InReach adds the field of view.
bool Lh2Defined(const Vec3& q) { return q.x() > 0 && std::hypot(q.x(), q.y()) > 1e-6; }

}  // namespace

bool FixedInReach(const FixedTransmitter& tx, const Vec3& q, int sweep) {
  if (sweep < 0 || sweep > 1) return false;
  switch (tx.model) {
    case FixedTransmitter::Model::kWmpsPlanes: {
      const double el = std::atan2(q.z(), std::hypot(q.x(), q.y()));
      return el >= tx.elevation_min && el <= tx.elevation_max && WmpsDefined(tx, q, sweep);
    }
    case FixedTransmitter::Model::kLighthouse2:
      break;
  }
  return lh2::InReach(q) && Lh2Defined(q);
}

bool FixedAngle(const FixedTransmitter& tx, const Vec3& q, int sweep, double* angle, Eigen::RowVector3d* grad) {
  if (sweep < 0 || sweep > 1) return false;
  const bool defined =
      tx.model == FixedTransmitter::Model::kWmpsPlanes ? WmpsDefined(tx, q, sweep) : Lh2Defined(q);
  if (!defined) return false;
  switch (tx.model) {
    case FixedTransmitter::Model::kWmpsPlanes: {
      Vec3 g;
      const double a = HitAngleAndGradient(tx.planes[sweep], q, &g);
      if (!std::isfinite(a)) return false;
      *angle = a;
      if (grad) *grad = g.transpose();
      return true;
    }
    case FixedTransmitter::Model::kLighthouse2:
      break;
  }
  const lh2::SweepCalibration none;
  const lh2::SweepCalibration& c = tx.use_factory_terms ? tx.lh2.sweep[sweep] : none;
  if (grad) {
    *angle = lh2::RawAngleAndGradient(q, sweep, c, tx.angle_model, grad);
  } else {
    *angle = lh2::RawAngle(q, sweep, c, tx.angle_model);
  }
  return std::isfinite(*angle);
}

bool FixedLine(const FixedTransmitter& tx, const double angle[2], Vec3* origin, Vec3* dir) {
  switch (tx.model) {
    case FixedTransmitter::Model::kWmpsPlanes: {
      // Each plane turned to its angle: n_m(theta_m) . q + d_m = 0. They meet
      // on the line u = n_0 x n_1 through the point of the two planes and
      // u . q = 0.
      const Vec3 n0 = Turned(tx.planes[0], angle[0]), n1 = Turned(tx.planes[1], angle[1]);
      const Vec3 u = n0.cross(n1);
      if (!(u.norm() > 1e-9)) return false;
      Mat3 M;
      M.row(0) = n0.transpose();
      M.row(1) = n1.transpose();
      M.row(2) = u.transpose();
      *origin = M.partialPivLu().solve(Vec3(-tx.planes[0].d, -tx.planes[1].d, 0.0));
      *dir = u.normalized();
      // Towards where the fan reaches (positive elevation or not, the
      // sign of u is arbitrary; the triangulation uses the line only).
      return origin->allFinite();
    }
    case FixedTransmitter::Model::kLighthouse2:
      break;
  }
  double ideal[2] = {angle[0], angle[1]};
  if (tx.use_factory_terms) lh2::CorrectAngles(tx.lh2, angle, ideal, 50, 1e-12);
  *origin = Vec3::Zero();
  *dir = lh2::DirectionFromIdeal(ideal[0], ideal[1]).normalized();
  return dir->allFinite();
}

}  // namespace lps
