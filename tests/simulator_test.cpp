// Simulator: determinism, noise statistics, occlusion, motion within a revolution.
#include "test_util.h"

#include <lps/model.h>
#include <lps/timing.h>

namespace lps {
namespace {

std::vector<double> Angles(const SimRevolution& r) {
  std::vector<double> v;
  for (const auto& h : r.hits) {
    double a, b;
    std::string e;
    EXPECT_TRUE(TimingToAngles(h, test::RefCal().omega, &a, &b, &e)) << e;
    v.push_back(a);
    v.push_back(b);
  }
  return v;
}

TEST(Simulator, DeterministicForASeed) {
  SimOptions so;
  so.seed = 42;
  so.dropout = 0.2;
  Simulator a(test::RefCal(), test::RefMap(), so), b(test::RefCal(), test::RefMap(), so);
  const auto ra = a.Run(CircleWeave{}, 50), rb = b.Run(CircleWeave{}, 50);
  ASSERT_EQ(ra.size(), rb.size());
  for (size_t i = 0; i < ra.size(); ++i) {
    ASSERT_EQ(ra[i].hits.size(), rb[i].hits.size());
    for (size_t j = 0; j < ra[i].hits.size(); ++j) {
      EXPECT_EQ(ra[i].hits[j].t1, rb[i].hits[j].t1);
      EXPECT_EQ(ra[i].hits[j].t2, rb[i].hits[j].t2);
    }
  }
  so.seed = 43;
  Simulator c(test::RefCal(), test::RefMap(), so);
  EXPECT_NE(c.Run(CircleWeave{}, 1)[0].hits[0].t1, ra[0].hits[0].t1);
}

TEST(Simulator, NoiseHasTheConfiguredSigma) {
  SimOptions so;
  so.sigma = 5 * kArcsec;
  so.freeze_pose = true;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  const Pose p = Pose::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3::UnitZ())), Vec3(2, 3, 1));
  const auto exact = test::ObservationsAt(p);
  double ss = 0, sum = 0;
  int n = 0;
  for (int k = 0; k < 2000; ++k) {
    const auto rev = sim.Revolution(k, 0, [&](double) { return p; });
    const auto a = Angles(rev);
    ASSERT_EQ(a.size(), 2 * exact.size());
    for (size_t i = 0; i < exact.size(); ++i)
      for (int m = 0; m < 2; ++m) {
        const double d = WrapPi(a[2 * i + m] - exact[i].theta[m]);
        ss += d * d;
        sum += d;
        ++n;
      }
  }
  const double sd = std::sqrt(ss / n);
  // n = 24000: the sample sd is within 2 % of sigma with overwhelming probability
  // (1 ns rounding adds 0.29 ns = 0.011" in quadrature, negligible).
  EXPECT_NEAR(sd / (5 * kArcsec), 1.0, 0.02);
  EXPECT_NEAR(sum / n, 0.0, 5 * kArcsec * 0.03);
}

TEST(Simulator, OcclusionDropsReceiversAtTheConfiguredRate) {
  SimOptions so;
  so.dropout = 0.25;
  so.freeze_pose = true;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  const Pose p = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1));
  int hits = 0, revs = 2000;
  for (int k = 0; k < revs; ++k) hits += static_cast<int>(sim.Revolution(k, 0, [&](double) { return p; }).hits.size());
  EXPECT_NEAR(1.0 - hits / (6.0 * revs), 0.25, 0.02);
}

TEST(Simulator, EachHitIsAtThePoseOfItsOwnInstant) {
  // On a trajectory, the hit of plane m must satisfy the plane equation at
  // the pose of time t_m = theta_m / omega, and the truth is the strobe pose.
  SimOptions so;
  so.sigma = 0;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  CircleWeave traj;
  const auto revs = sim.Run(traj, 30);
  double moved = 0;
  for (const auto& rev : revs) {
    const double t_rev = (rev.t0 - so.start_ns) * 1e-9;
    EXPECT_LT((rev.truth.T - traj(t_rev).T).norm(), 1e-9);
    for (const auto& h : rev.hits) {
      double th[2];
      std::string e;
      ASSERT_TRUE(TimingToAngles(h, test::RefCal().omega, &th[0], &th[1], &e));
      const Vec3 L = test::RefMap().Find(h.receiver_id)->p;
      for (int m = 0; m < 2; ++m) {
        const Pose at = traj(t_rev + th[m] / test::RefCal().omega);
        // 1 ns rounding: plane residual <= ~omega * 0.5 ns * range = 5e-7 m
        EXPECT_LT(std::fabs(PlaneResidual(test::RefCal().planes[m], th[m], at.ToBody(L))), 2e-6);
        moved = std::max(moved, std::fabs(PlaneResidual(test::RefCal().planes[m], th[m], rev.truth.ToBody(L))));
      }
    }
  }
  // ... and the frozen strobe pose does not (0.2 m/s and ~20 deg/s of yaw rate).
  EXPECT_GT(moved, 1e-3);
}

TEST(Simulator, RandomPosesStayInTheVolumeAndTiltLimits) {
  std::mt19937_64 rng(1);
  const Volume v;
  for (int k = 0; k < 1000; ++k) {
    const Pose p = RandomPose(rng, v, 10 * kDeg);
    for (int i = 0; i < 3; ++i) {
      EXPECT_GE(p.T[i], v.lo[i]);
      EXPECT_LE(p.T[i], v.hi[i]);
    }
    const auto e = ToEuler(p.C);
    EXPECT_LE(std::fabs(e.pitch), 10 * kDeg + 1e-12);
    EXPECT_LE(std::fabs(e.roll), 10 * kDeg + 1e-12);
  }
}

TEST(Simulator, OutliersAreOffByTheirMagnitudeAtTheConfiguredRate) {
  SimOptions so;
  so.sigma = 0;
  so.freeze_pose = true;
  so.outlier_probability = 0.3;
  so.outlier_magnitude = 60 * kArcsec;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  const Pose p = Pose::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3::UnitZ())), Vec3(2, 3, 1));
  const auto exact = test::ObservationsAt(p);
  int off = 0, n = 0, counted = 0, plus = 0;
  for (int k = 0; k < 1000; ++k) {
    const auto rev = sim.Revolution(k, 0, [&](double) { return p; });
    counted += rev.outliers;
    const auto a = Angles(rev);
    ASSERT_EQ(a.size(), 2 * exact.size());
    for (size_t i = 0; i < exact.size(); ++i)
      for (int m = 0; m < 2; ++m) {
        const double d = WrapPi(a[2 * i + m] - exact[i].theta[m]);
        ++n;
        if (std::fabs(d) < 0.05 * kArcsec) continue;  // exact to the ns rounding (0.02")
        EXPECT_NEAR(std::fabs(d), 60 * kArcsec, 0.05 * kArcsec);
        ++off;
        plus += d > 0;
      }
  }
  EXPECT_EQ(off, counted);
  EXPECT_NEAR(static_cast<double>(off) / n, 0.3, 0.02);  // n = 12000
  EXPECT_NEAR(static_cast<double>(plus) / off, 0.5, 0.04);
}

}  // namespace
}  // namespace lps
