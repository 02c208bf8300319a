// Non-central P3P (core/src/p3p.cc): exact ranges, and how often the true
// root is found over random triples (a statistic with a fixed seed).
#include <lps/p3p.h>

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <random>

namespace lps {
namespace {

struct Triple {
  p3p::Line lines[3];
  Vec3 landmarks[3];
  double truth[3];  // ranges along the lines
};

// Body points at `scale` metres, lines through points within `offset` of the
// origin (the transmitter's d_2 is 2.7 mm), landmarks under a random pose.
Triple RandomTriple(std::mt19937_64& rng, double scale, double offset) {
  std::uniform_real_distribution<double> U(-1, 1);
  Triple t;
  Vec3 P[3];
  for (int i = 0; i < 3; ++i) {
    P[i] = Vec3(U(rng), U(rng), 0.4 * U(rng)) * scale;
    if (P[i].norm() < 0.2) P[i] *= 0.2 / P[i].norm() + 1;
    Vec3 p = Vec3(U(rng), U(rng), U(rng)) * offset;
    const Vec3 f = (P[i] - p).normalized();
    p -= p.dot(f) * f;
    t.lines[i] = {p, f};
    t.truth[i] = f.dot(P[i] - p);
  }
  const Eigen::Matrix3d R =
      Eigen::Quaterniond(Eigen::Vector4d(U(rng), U(rng), U(rng), U(rng)).normalized()).toRotationMatrix();
  const Vec3 T(5 * U(rng), 5 * U(rng), U(rng));
  for (int i = 0; i < 3; ++i) t.landmarks[i] = R * P[i] + T;
  return t;
}

int FindTruth(const Triple& t, const p3p::Ranges* r, int n, double tol) {
  for (int k = 0; k < n; ++k)
    if (std::fabs(r[k].l[0] - t.truth[0]) + std::fabs(r[k].l[1] - t.truth[1]) + std::fabs(r[k].l[2] - t.truth[2]) <
        tol)
      return k;
  return -1;
}

TEST(P3p, RangesOfAWellConditionedTripleAreExact) {
  std::mt19937_64 rng(7);
  int checked = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Triple t = RandomTriple(rng, 4.0, 0.0027);
    double area2;
    if (p3p::TriangleMinSine(t.landmarks[0], t.landmarks[1], t.landmarks[2], &area2) < 0.3) continue;
    p3p::Ranges r[4];
    int unconverged = 0;
    const int n = p3p::SolveRanges(t.lines, t.landmarks, r, &unconverged);
    const int k = FindTruth(t, r, n, 1e-6);
    ASSERT_GE(k, 0) << "trial " << trial << ": true ranges not among " << n << " roots";
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(r[k].l[i], t.truth[i], 1e-10 * (1 + t.truth[i])) << trial;
    ++checked;
  }
  EXPECT_GT(checked, 50);
}

// Over random triples, including near-collinear ones and configurations
// near the double-root surface, the true root must not be lost by the
// seeding (central quartic, complex pairs kept as seeds) or by Newton's
// stopping rules. Measured with this seed: 88 of 1e5 missed at a3cb462, 95
// with the earlier step test alone, 161 with an early cut-off for wandering
// seeds (tried in 2826bb9, reverted). Most misses are near-degenerate triples
// the solvers' triple ranking would not pick.
TEST(P3p, TrueRootFoundInRandomNonCentralTriples) {
  std::mt19937_64 rng(20261214);
  const int trials = 100000;
  int missed = 0, roots = 0;
  for (int trial = 0; trial < trials; ++trial) {
    const double scale = trial % 3 == 0 ? 0.5 : (trial % 3 == 1 ? 3.0 : 8.0);
    const Triple t = RandomTriple(rng, scale, 0.003);
    p3p::Ranges r[4];
    int unconverged = 0;
    const int n = p3p::SolveRanges(t.lines, t.landmarks, r, &unconverged);
    roots += n;
    missed += FindTruth(t, r, n, 1e-6 * scale) < 0;
  }
  EXPECT_LE(missed, trials * 12 / 10000) << "missed " << missed << " of " << trials;
  EXPECT_GT(roots, trials);  // P3P has 1-4 roots; more than one on average
}

}  // namespace
}  // namespace lps
