#include "bearing_svd_core.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>

namespace lps::bearing {

const char* ToString(Variant v) {
  switch (v) {
    case Variant::kInitial: return "initial";
    case Variant::kBounded: return "bounded";
    case Variant::kScaled: return "scaled";
    case Variant::kWeighted: return "weighted";
  }
  return "?";
}

bool ParseVariant(const std::string& s, Variant* v) {
  for (Variant c : {Variant::kInitial, Variant::kBounded, Variant::kScaled, Variant::kWeighted})
    if (s == ToString(c)) return *v = c, true;
  return false;
}

const char* ToString(CoreStatus s) {
  switch (s) {
    case CoreStatus::kOk: return "ok";
    case CoreStatus::kTooFew: return "too few bearings";
    case CoreStatus::kInvalid: return "invalid input";
    case CoreStatus::kDegenerate: return "degenerate geometry";
    case CoreStatus::kNotConverged: return "not converged";
  }
  return "?";
}

namespace {

using Mat4 = Eigen::Matrix4d;
using Vec4 = Eigen::Vector4d;
using Vec2 = Eigen::Vector2d;

constexpr double kPi = 3.14159265358979323846;

double Wrap(double a) {
  double r = std::fmod(a + kPi, 2 * kPi);
  if (r <= 0) r += 2 * kPi;
  return r - kPi;
}

// Rows and their derivatives with respect to beta, in local (possibly
// centred and scaled) landmark coordinates.
struct System {
  int n = 0;
  Vec4 row[kMaxBearings];
  Vec4 drow[kMaxBearings];  // dA_i / dbeta_i (bounded form)
  Vec2 p[kMaxBearings];     // local landmark coordinates
  double cb[kMaxBearings], sb[kMaxBearings];
};

Mat4 Normal(const System& s, const double* w) {
  Mat4 N = Mat4::Zero();
  for (int i = 0; i < s.n; ++i) {
    const double wi = w ? w[i] : 1.0;
    const Vec4 r = wi * s.row[i];
    N.selfadjointView<Eigen::Lower>().rankUpdate(r);
  }
  N = N.selfadjointView<Eigen::Lower>();
  return N;
}

// Smallest eigenvector of sum_i w_i^2 row_i row_i^T; sv ascending singular values.
Vec4 SmallestVector(const System& s, const double* w, double sv[4]) {
  const Mat4 N = Normal(s, w);
  Eigen::SelfAdjointEigenSolver<Mat4> es(N);
  for (int k = 0; k < 4; ++k) sv[k] = std::sqrt(std::max(0.0, es.eigenvalues()(k)));
  return es.eigenvectors().col(0);
}

// The same by inverse iteration from a nearby vector (the re-weighted solves
// of `weighted`, whose weights change little): converges by the ratio of the
// two smallest eigenvalues per step. Falls back to the full eigen-solve if it
// has not converged to 1e-13 in 30 steps. Only sv[0] is updated.
Vec4 SmallestVectorFrom(const System& s, const double* w, const Vec4& start, double sv[4]) {
  const Mat4 N = Normal(s, w);
  // A tiny shift keeps the Cholesky factor regular when N is exactly singular
  // (noise-free); it does not change the eigenvectors. (LDLT would treat the
  // near-zero pivot as zero and drop exactly the wanted direction.)
  const Eigen::LLT<Mat4> ldlt(N + (1e-13 * N.trace()) * Mat4::Identity());
  if (ldlt.info() == Eigen::Success) {
    Vec4 v = start.normalized();
    for (int it = 0; it < 30; ++it) {
      Vec4 x = ldlt.solve(v);
      const double nx = x.norm();
      if (!(nx > 0) || !std::isfinite(nx)) break;
      x /= nx;
      if (x.dot(v) < 0) x = -x;
      const double change = (x - v).norm();
      v = x;
      if (change < 1e-13) {
        sv[0] = std::sqrt(std::max(0.0, v.dot(N * v)));
        return v;
      }
    }
  }
  return SmallestVector(s, w, sv);
}

// The same from an SVD of the rows themselves (no squaring of the condition
// number; used in world coordinates, where A^T A would lose half the digits).
Vec4 SmallestVectorSvd(const System& s, double sv[4]) {
  Eigen::Matrix<double, Eigen::Dynamic, 4, Eigen::RowMajor, kMaxBearings, 4> A(s.n, 4);
  for (int i = 0; i < s.n; ++i) A.row(i) = s.row[i].transpose();
  Eigen::JacobiSVD<decltype(A), Eigen::ColPivHouseholderQRPreconditioner> svd(A, Eigen::ComputeFullV);
  const auto& S = svd.singularValues();  // descending, min(n, 4) of them
  const int m = static_cast<int>(S.size());  // 3 when n = 3 (exact null space)
  for (int k = 0; k < 4; ++k) sv[k] = 0.0;
  for (int k = 0; k < m; ++k) sv[3 - k] = S(k);
  return svd.matrixV().col(3);
}

// Scale (W1^2 + W2^2 = 1) and sign (cheirality). Returns false if W1 = W2 = 0.
bool Normalize(const System& s, Vec4* W, int* agree) {
  const double h = std::hypot((*W)(0), (*W)(1));
  if (!(h > 1e-300) || !std::isfinite(h)) return false;
  *W /= h;
  int pos = 0;
  for (int i = 0; i < s.n; ++i) {
    const double c = (*W)(0), sn = (*W)(1);
    const double mx = c * s.p[i].x() + sn * s.p[i].y() + (*W)(2);
    const double my = -sn * s.p[i].x() + c * s.p[i].y() + (*W)(3);
    pos += (mx * s.cb[i] + my * s.sb[i]) > 0;
  }
  if (2 * pos < s.n) {
    *W = -*W;
    pos = s.n - pos;
  }
  *agree = pos;
  return true;
}

void BuildBounded(System* s, const Vec2* L, const double* beta, int n, const Vec2& centre, double scale) {
  s->n = n;
  for (int i = 0; i < n; ++i) {
    const Vec2 p = (L[i] - centre) / scale;
    const double c = std::cos(beta[i]), sn = std::sin(beta[i]);
    s->p[i] = p;
    s->cb[i] = c;
    s->sb[i] = sn;
    s->row[i] = Vec4(p.x() * sn - p.y() * c, p.y() * sn + p.x() * c, sn, -c);
    s->drow[i] = Vec4(p.y() * sn + p.x() * c, p.y() * c - p.x() * sn, c, sn);
  }
}

PlanarPose ToPose(const Vec4& W, const Vec2& centre, double scale) {
  const double c = W(0), s = W(1);
  // T = -R P  =>  P = -R^T T, R^T = [[c, -s], [s, c]].
  const Vec2 pl(-(c * W(2) - s * W(3)), -(s * W(2) + c * W(3)));
  PlanarPose p;
  const Vec2 P = centre + scale * pl;
  p.x = P.x();
  p.y = P.y();
  p.theta = std::atan2(s, c);
  return p;
}

}  // namespace

double PredictBearing(const PlanarPose& p, const Eigen::Vector2d& L) {
  return Wrap(std::atan2(L.y() - p.y, L.x() - p.x) - p.theta);
}

bool PlanarCovariance(const PlanarPose& p, const Eigen::Vector2d* L, const double* sigma, int n,
                      Eigen::Matrix3d* cov) {
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) {
    const double dx = L[i].x() - p.x, dy = L[i].y() - p.y;
    const double r2 = dx * dx + dy * dy;
    if (!(r2 > 0)) return false;
    const double si = sigma ? sigma[i] : 1.0;
    const Eigen::Vector3d j(dy / r2 / si, -dx / r2 / si, -1.0 / si);
    info.noalias() += j * j.transpose();
  }
  Eigen::LDLT<Eigen::Matrix3d> ldlt(info);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-14 * ldlt.vectorD().maxCoeff())) return false;
  *cov = ldlt.solve(Eigen::Matrix3d::Identity());
  return cov->allFinite();
}

CoreStatus SolvePlanar(const Eigen::Vector2d* L, const double* beta, const double* sigma, int n,
                       const CoreOptions& opt, CoreResult* r) {
  r->svds = 0;
  r->cheirality_agree = 0;
  if (n < 3) return r->status = CoreStatus::kTooFew;
  if (n > kMaxBearings || !L || !beta) return r->status = CoreStatus::kInvalid;
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(beta[i]) || !L[i].allFinite() || (sigma && !(sigma[i] > 0 && std::isfinite(sigma[i]))))
      return r->status = CoreStatus::kInvalid;
  }

  // Centred and scaled landmarks (variant-independent degeneracy check, and
  // the scaled / weighted systems themselves).
  Vec2 centre = Vec2::Zero();
  for (int i = 0; i < n; ++i) centre += L[i];
  centre /= n;
  double sz = 0;
  for (int i = 0; i < n; ++i) sz = std::max(sz, (L[i] - centre).norm());
  if (!(sz > 0)) return r->status = CoreStatus::kDegenerate;

  System s;  // ~10 KB on the stack, no heap
  const bool world = opt.variant == Variant::kInitial || opt.variant == Variant::kBounded;
  Vec4 W = Vec4::Zero();
  r->cond_ratio = -1;  // not computed
  if (!world || opt.check_degeneracy) {
    BuildBounded(&s, L, beta, n, centre, sz);
    double sv[4];
    W = SmallestVector(s, nullptr, sv);
    r->svds = 1;
    r->cond_ratio = sv[3] > 0 ? sv[1] / sv[3] : 0;
    std::copy(sv, sv + 4, r->sv);
    if (opt.check_degeneracy && !(r->cond_ratio >= opt.degenerate_ratio)) return r->status = CoreStatus::kDegenerate;
  }

  Vec2 out_centre = centre;
  double out_scale = sz;
  if (world) {
    // Original world coordinates.
    System& o = s;
    out_centre = Vec2::Zero();
    out_scale = 1.0;
    BuildBounded(&o, L, beta, n, out_centre, out_scale);
    if (opt.variant == Variant::kInitial) {
      for (int i = 0; i < n; ++i) {
        // The bounded row divided by sin(beta) is the paper's initial row.
        if (!(std::fabs(o.sb[i]) > 0)) return r->status = CoreStatus::kDegenerate;
        o.row[i] /= o.sb[i];
      }
    }
    W = SmallestVectorSvd(o, r->sv);
    r->svds = 1;  // the variant's own solve (the degeneracy check above is not counted)
  }
  if (!Normalize(s, &W, &r->cheirality_agree)) return r->status = CoreStatus::kDegenerate;

  if (opt.variant == Variant::kWeighted) {
    double w[kMaxBearings], wn[kMaxBearings];
    auto weights = [&](const Vec4& Wk, double* out) {
      for (int i = 0; i < n; ++i) {
        const double d = (sigma ? sigma[i] : 1.0) * std::fabs(s.drow[i].dot(Wk));
        out[i] = 1.0 / std::max(d, 1e-12);
      }
    };
    weights(W, w);
    bool converged = false;
    while (r->svds < opt.max_svds) {
      W = SmallestVectorFrom(s, w, W, r->sv);
      ++r->svds;
      if (!Normalize(s, &W, &r->cheirality_agree)) return r->status = CoreStatus::kDegenerate;
      weights(W, wn);
      double change = 0;
      for (int i = 0; i < n; ++i) change = std::max(change, std::fabs(wn[i] / w[i] - 1.0));
      std::copy(wn, wn + n, w);
      if (change < opt.weight_tol) {
        converged = true;
        break;
      }
    }
    r->pose = ToPose(W, out_centre, out_scale);
    return r->status = converged ? CoreStatus::kOk : CoreStatus::kNotConverged;
  }
  r->pose = ToPose(W, out_centre, out_scale);
  return r->status = CoreStatus::kOk;
}

}  // namespace lps::bearing
