// The hit-angle model of lps/hit_model.h and the templated SO(3) of
// lps/so3.h, each checked once with double and once with ceres::Jet.
#include "test_util.h"

#include <lps/hit_model.h>
#include <lps/model.h>
#include <lps/so3.h>

#include <ceres/jet.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>
#include <string>
#include <type_traits>
#include <vector>

namespace lps {
namespace {

using test::RefCal;
using Jet3 = ceres::Jet<double, 3>;

template <class T>
constexpr bool kIsJet = !std::is_arithmetic_v<T>;

// A variable of value v: for a Jet, its derivative part is the k-th unit vector.
template <class T>
T Var(double v, int k) {
  if constexpr (kIsJet<T>) {
    return T(v, k);
  } else {
    (void)k;
    return v;
  }
}

// Body points around the transmitter, away from the spin axis; most within
// the fans' reach, some above or below it.
std::vector<Vec3> BodyPoints(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> xy(-8, 8), z(-8, 8);
  std::vector<Vec3> p;
  while (static_cast<int>(p.size()) < n) {
    const Vec3 q(xy(rng), xy(rng), z(rng));
    if (std::hypot(q.x(), q.y()) > 0.5) p.push_back(q);
  }
  return p;
}

double ReachTerm(const Plane& pl, const Vec3& p) { return HitAngleTerms(pl.n.data(), pl.d, p.x(), p.y(), p.z()).w; }

// The body point above (x, y) at which plane pl has the reach term w.
Vec3 PointAtReachTerm(const Plane& pl, double x, double y, double w) {
  const double rho = std::hypot(pl.n.x() * x + pl.n.y() * y, pl.n.x() * y - pl.n.y() * x);
  return Vec3(x, y, (-w * rho - pl.d) / pl.n.z());
}

// HitAngleExtended at p; for a Jet, differentiated with respect to p.
template <class T>
T Extended(const Plane& pl, const Vec3& p) {
  return HitAngleExtended(pl, Var<T>(p.x(), 0), Var<T>(p.y(), 1), Var<T>(p.z(), 2));
}

double RelativeError(const Vec3& a, const Vec3& b) { return (a - b).norm() / std::max(b.norm(), 1e-300); }

// Central differences of the double HitAngleExtended with respect to the point.
Vec3 NumericGradient(const Plane& pl, const Vec3& p, double h) {
  Vec3 g;
  for (int k = 0; k < 3; ++k) {
    Vec3 a = p, b = p;
    a[k] += h;
    b[k] -= h;
    g[k] = (HitAngleExtended(pl, a.x(), a.y(), a.z()) - HitAngleExtended(pl, b.x(), b.y(), b.z())) / (2 * h);
  }
  return g;
}

struct ScalarName {
  template <class T>
  static std::string GetName(int) {
    return kIsJet<T> ? "Jet" : "Double";
  }
};

template <class T>
class HitModel : public ::testing::Test {};
using Scalars = ::testing::Types<double, Jet3>;
TYPED_TEST_SUITE(HitModel, Scalars, ScalarName);

TYPED_TEST(HitModel, ExtendedAngleEqualsHitAngleWithinReach) {
  using T = TypeParam;
  int inside = 0, outside = 0;
  for (const Plane& pl : RefCal().planes) {
    for (const Vec3& p : BodyPoints(2000, 3)) {
      const double w = ReachTerm(pl, p);
      const std::optional<double> ref = HitAngle(pl, p);
      const double th = ScalarPart(Extended<T>(pl, p));
      ASSERT_TRUE(std::isfinite(th));
      if (std::abs(w) < kReachEdge) {
        ASSERT_TRUE(ref.has_value()) << "w " << w;
        EXPECT_LT(std::abs(WrapPi(th - *ref)), 1e-12) << "w " << w;
        ++inside;
      } else {
        if (std::abs(w) >= 1) {
          EXPECT_FALSE(ref.has_value());
        }
        ++outside;
      }
      // The plane as values of the point's type (as when it is estimated).
      const T n[3] = {T(pl.n.x()), T(pl.n.y()), T(pl.n.z())};
      const T th2 = HitAngleExtended(n, T(pl.d), Var<T>(p.x(), 0), Var<T>(p.y(), 1), Var<T>(p.z(), 2));
      EXPECT_NEAR(ScalarPart(th2), th, 1e-12);
    }
  }
  EXPECT_GT(inside, 1000);
  EXPECT_GT(outside, 100);
}

TYPED_TEST(HitModel, ContinuousAtTheReachEdge) {
  using T = TypeParam;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-6, 6);
  for (const Plane& pl : RefCal().planes) {
    for (int i = 0; i < 200; ++i) {
      const double x = u(rng), y = u(rng);
      if (std::hypot(x, y) < 0.5) continue;
      for (const double s : {1.0, -1.0}) {
        const Vec3 in = PointAtReachTerm(pl, x, y, s * (kReachEdge - 1e-13));
        const Vec3 out = PointAtReachTerm(pl, x, y, s * (kReachEdge + 1e-13));
        const double w_in = ReachTerm(pl, in), w_out = ReachTerm(pl, out);
        ASSERT_LT(std::abs(w_in), kReachEdge);
        ASSERT_GE(std::abs(w_out), kReachEdge);
        const T a = Extended<T>(pl, in), b = Extended<T>(pl, out);
        // Across the edge the angle moves by about the slope there times the step in w.
        EXPECT_LT(std::abs(ScalarPart(b) - ScalarPart(a)), 1.01 * kAcosSlopeAtReachEdge * std::abs(w_out - w_in) + 1e-14);
        if constexpr (kIsJet<T>) {
          EXPECT_LT(RelativeError(b.v, a.v), 1e-3);
        }
      }
    }
  }
}

TYPED_TEST(HitModel, DerivativesEqualTheAnalyticGradient) {
  using T = TypeParam;
  int beyond = 0;
  for (const Plane& pl : RefCal().planes) {
    for (const Vec3& p : BodyPoints(500, 7)) {
      const double w = ReachTerm(pl, p);
      // Within 0.02 of |w| = 1 the curvature of acos defeats finite differences
      // (and their steps would straddle the edge); ContinuousAtTheReachEdge covers it.
      if (std::abs(std::abs(w) - 1) < 0.02) continue;
      if (std::abs(w) >= kReachEdge) ++beyond;
      const Vec3 g = HitAngleExtendedGradient(pl, p).transpose();
      Vec3 g2;
      const double th = HitAngleAndGradient(pl, p, &g2);
      // The same angle to rounding (w from the reciprocal of rho there).
      EXPECT_NEAR(th, HitAngleExtended(pl, p.x(), p.y(), p.z()), 1e-12 * std::max(1.0, std::abs(th)));
      EXPECT_LT(RelativeError(g2, g), 1e-12);
      if (std::abs(w) < kReachEdge) {
        EXPECT_LT(RelativeError(g, HitAngleGradient(pl, p).transpose()), 1e-12);
      }
      if constexpr (kIsJet<T>) {
        const T jt = Extended<T>(pl, p);
        EXPECT_NEAR(jt.a, th, 1e-12 * std::max(1.0, std::abs(th)));
        EXPECT_LT(RelativeError(jt.v, g), 1e-9) << "w " << w;
      } else {
        EXPECT_LT(RelativeError(NumericGradient(pl, p, 1e-6), g), 1e-6) << "w " << w;
      }
    }
  }
  EXPECT_GT(beyond, 50);
}

// The plane estimated too (as in calibration): derivatives with respect to
// n and d against central differences.
TYPED_TEST(HitModel, EstimatedPlaneDerivatives) {
  using T = TypeParam;
  using J7 = ceres::Jet<double, 7>;
  for (const Plane& pl : RefCal().planes) {
    for (const Vec3& p : BodyPoints(200, 9)) {
      const double w = ReachTerm(pl, p);
      if (std::abs(std::abs(w) - 1) < 0.02) continue;  // as in DerivativesEqualTheAnalyticGradient
      double v[7] = {pl.n.x(), pl.n.y(), pl.n.z(), pl.d, p.x(), p.y(), p.z()};
      auto eval = [&](const double* a) { return HitAngleExtended(a, a[3], a[4], a[5], a[6]); };
      const double th = eval(v);
      EXPECT_EQ(th, HitAngleExtended(pl, p.x(), p.y(), p.z()));
      if constexpr (kIsJet<T>) {
        J7 j[7];
        for (int k = 0; k < 7; ++k) j[k] = J7(v[k], k);
        const J7 jt = HitAngleExtended(j, j[3], j[4], j[5], j[6]);
        EXPECT_NEAR(jt.a, th, 1e-12 * std::max(1.0, std::abs(th)));
        const double h = 1e-6;
        for (int k = 0; k < 7; ++k) {
          double a[7], b[7];
          std::copy(v, v + 7, a);
          std::copy(v, v + 7, b);
          a[k] += h;
          b[k] -= h;
          const double fd = (eval(a) - eval(b)) / (2 * h);
          // Far beyond reach the angle is large: allow the differences' rounding too.
          EXPECT_NEAR(jt.v[k], fd, 1e-6 * std::max(1.0, std::abs(fd)) + 1e-15 * std::abs(th) / h) << "k " << k << " w " << w;
        }
      }
    }
  }
}

TYPED_TEST(HitModel, WrapResidualWrapsTheValueAndKeepsTheDerivatives) {
  using T = TypeParam;
  for (const double a : {0.0, 1.0, -1.0, kPi, -kPi + 1e-12, 3.5, -3.5, 7.0, -7.0, 20.0, -100.0}) {
    T r = Var<T>(a, 0);
    if constexpr (kIsJet<T>) r.v << 1.5, -2.0, 0.25;
    const T wr = WrapResidual(r);
    const double wa = ScalarPart(wr);
    EXPECT_GT(wa, -kPi - 1e-15);
    EXPECT_LE(wa, kPi + 1e-15);
    EXPECT_NEAR(wa, WrapPi(a), 1e-13) << a;
    if (a > -kPi && a <= kPi) {
      EXPECT_EQ(wa, a);  // within the principal range: unchanged
    }
    if constexpr (kIsJet<T>) {
      EXPECT_EQ(wr.v, r.v);
    }
  }
}

// Rotation vectors from zero through the series' range to near pi.
std::vector<Vec3> RotationVectors() {
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Vec3> v = {Vec3::Zero(), Vec3(1e-9, 0, 0), Vec3(0, 0, 3.1)};
  for (const double scale : {1e-7, 5e-5, 1e-4, 1e-2, 0.5, 1.0, 1.8}) {
    for (int i = 0; i < 20; ++i) v.push_back(scale * Vec3(u(rng), u(rng), u(rng)));
  }
  return v;
}

TYPED_TEST(HitModel, TemplatedExpMatchesSo3AndDifferentiates) {
  using T = TypeParam;
  using V = Eigen::Matrix<T, 3, 1>;
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(-2, 2);
  for (const Vec3& phi : RotationVectors()) {
    const V phit(Var<T>(phi.x(), 0), Var<T>(phi.y(), 1), Var<T>(phi.z(), 2));
    const Eigen::Matrix<T, 3, 3> R = so3::Exp<T>(phit);
    const Mat3 ref = so3::Exp(phi);
    Mat3 Rv;
    for (int i = 0; i < 9; ++i) Rv(i) = ScalarPart(R(i));
    EXPECT_LT((Rv - ref).cwiseAbs().maxCoeff(), 1e-15) << phi.transpose();
    EXPECT_EQ(so3::Hat<double>(phi), so3::Hat(phi));
    // The rotation of a point without the matrix, and its inverse.
    const Vec3 y(u(rng), u(rng), u(rng));
    const V yt = y.cast<T>();
    const V r = so3::ExpRotate(phit, yt);
    const V ri = so3::ExpRotateInverse(phit, so3::RodriguesCoeffs<T>(phit), yt);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(ScalarPart(r[k]), (ref * y)[k], 1e-15 * y.norm());
      EXPECT_NEAR(ScalarPart(ri[k]), (ref.transpose() * y)[k], 1e-15 * y.norm());
    }
    // The coefficients also give the left Jacobian (so3::LeftJacobian forms
    // 1 - cos(t) directly, which loses digits for small t: hence 1e-11).
    const so3::RodriguesCoeffs<double> c(phi);
    const Mat3 K = so3::Hat(phi);
    EXPECT_LT((Mat3::Identity() + c.a2 * K + c.a3 * K * K - so3::LeftJacobian(phi)).cwiseAbs().maxCoeff(), 1e-11);
    if constexpr (kIsJet<T>) {
      // d Exp / d phi_k and d (Exp y) / d phi_k against central differences of so3::Exp.
      const double h = 1e-6;
      for (int k = 0; k < 3; ++k) {
        Vec3 a = phi, b = phi;
        a[k] += h;
        b[k] -= h;
        const Mat3 fd = (so3::Exp(a) - so3::Exp(b)) / (2 * h);
        for (int i = 0; i < 9; ++i) EXPECT_NEAR(R(i).v[k], fd(i), 1e-9) << "phi " << phi.transpose() << " k " << k;
        const Vec3 fdy = fd * y;
        for (int i = 0; i < 3; ++i) EXPECT_NEAR(r[i].v[k], fdy[i], 1e-9 * y.norm());
      }
    }
  }
}

// At phi = 0 the derivative of Exp is the generator: d Exp / d phi_k = [e_k]x.
TEST(HitModelSo3, ExpDerivativeAtIdentityIsTheGenerator) {
  using V = Eigen::Matrix<Jet3, 3, 1>;
  const V phi(Jet3(0.0, 0), Jet3(0.0, 1), Jet3(0.0, 2));
  const Eigen::Matrix<Jet3, 3, 3> R = so3::Exp<Jet3>(phi);
  for (int k = 0; k < 3; ++k) {
    const Mat3 G = so3::Hat(Vec3(Vec3::Unit(k)));
    for (int i = 0; i < 9; ++i) {
      EXPECT_TRUE(std::isfinite(R(i).v[k]));
      EXPECT_EQ(R(i).v[k], G(i));
    }
  }
  const Mat3 I = Mat3::Identity();
  for (int i = 0; i < 9; ++i) EXPECT_EQ(R(i).a, I(i));
}

}  // namespace
}  // namespace lps
