// Forward model: hit angles, body lines, Jacobian, conventions, golden vectors.
#include "test_util.h"

#include <lps/model.h>
#include <lps/so3.h>
#include <lps/timing.h>

#include <Eigen/Eigenvalues>

#include <random>

namespace lps {
namespace {

using test::RefCal;
using test::RefMap;

// lps/so3.h: the one SO(3) convention (left perturbation about N).
TEST(So3, ExpLogRoundTripHatAndLeftJacobian) {
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 200; ++i) {
    const Vec3 phi = Vec3(u(rng), u(rng), u(rng)) * (i < 100 ? 3.0 : 1e-7);  // up to ~3 rad, and tiny
    if (phi.norm() >= kPi) continue;
    const Mat3 R = so3::Exp(phi);
    EXPECT_LT((R.transpose() * R - Mat3::Identity()).norm(), 1e-14);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
    EXPECT_LT((so3::Log(R) - phi).norm(), 1e-12 * std::max(1.0, phi.norm()));
    const Vec3 b(u(rng), u(rng), u(rng));
    EXPECT_LT((so3::Hat(phi) * b - phi.cross(b)).norm(), 1e-15);
    // Exp(phi + d) = Exp(J_l d) Exp(phi) to first order: the residual is O(|d|^2).
    const Vec3 d = Vec3(u(rng), u(rng), u(rng)) * 1e-6;
    const Mat3 lhs = so3::Exp(phi + d), rhs = so3::Exp(so3::LeftJacobian(phi) * d) * R;
    EXPECT_LT((lhs - rhs).norm(), 1e-11);
  }
  EXPECT_EQ(so3::Exp(Vec3::Zero()), Mat3::Identity());
  EXPECT_EQ(so3::Log(Mat3::Identity()), Vec3::Zero());
}

TEST(Model, HitAnglesSatisfyRotatedPlaneAndFanSide) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-8, 8);
  int hits = 0, misses = 0;
  for (int k = 0; k < 5000; ++k) {
    const Vec3 p(u(rng), u(rng), u(rng) * 0.4);
    for (const Plane& pl : RefCal().planes) {
      auto th = HitAngle(pl, p);
      const double k_ = pl.n.z() * p.z() + pl.d;
      const double rho = std::hypot(pl.n.x() * p.x() + pl.n.y() * p.y(), pl.n.x() * p.y() - pl.n.y() * p.x());
      if (!th) {
        EXPECT_GE(std::fabs(k_), rho);
        ++misses;
        continue;
      }
      ++hits;
      ASSERT_GE(*th, 0.0);
      ASSERT_LT(*th, kTwoPi);
      EXPECT_NEAR(PlaneResidual(pl, *th, p), 0.0, 1e-12 * (1 + p.norm()));
      const Vec3 h = Vec3::UnitZ().cross(pl.n);
      const Vec3 hr(std::cos(*th) * h.x() - std::sin(*th) * h.y(), std::sin(*th) * h.x() + std::cos(*th) * h.y(), 0);
      EXPECT_GT(hr.dot(p), 0.0);
    }
  }
  EXPECT_GT(hits, 5000);
  EXPECT_GT(misses, 10);
}

TEST(Model, OutOfReachGivesNoHit) {
  // Straight above the rotor: no tilted plane reaches it.
  EXPECT_FALSE(HitAngle(RefCal().planes[0], Vec3(0.001, 0, 5)).has_value());
  EXPECT_FALSE(HitAngles(RefCal(), Vec3(0.01, 0.01, 5)).has_value());
  // Elevation limits.
  TransmitterCalibration cal = RefCal();
  cal.elevation_max = 10 * kDeg;
  EXPECT_TRUE(HitAngles(RefCal(), Vec3(5, 0, 1.5)).has_value());
  EXPECT_FALSE(HitAngles(cal, Vec3(5, 0, 1.5)).has_value());
}

TEST(Model, WrapAroundAtTheStrobe) {
  // A point just "behind" the initial plane position has an angle just below 2 pi.
  const Plane& pl = RefCal().planes[0];
  // Find the point that plane 1 hits at theta = 0: on the X_b axis (plane 1 contains X_b).
  auto th_pos = HitAngle(pl, Eigen::AngleAxisd(1e-4, Vec3::UnitZ()) * Vec3(5, 0, 0));
  auto th_neg = HitAngle(pl, Eigen::AngleAxisd(-1e-4, Vec3::UnitZ()) * Vec3(5, 0, 0));
  ASSERT_TRUE(th_pos && th_neg);
  EXPECT_NEAR(*th_pos, 1e-4, 1e-9);
  EXPECT_NEAR(*th_neg, kTwoPi - 1e-4, 1e-9);
  EXPECT_NEAR(WrapPi(*th_neg - *th_pos), -2e-4, 1e-9);
}

TEST(Model, WrapConventions) {
  EXPECT_DOUBLE_EQ(WrapPi(kPi), kPi);
  EXPECT_NEAR(WrapPi(-kPi), kPi, 1e-15);
  EXPECT_NEAR(WrapPi(3 * kPi / 2), -kPi / 2, 1e-15);
  EXPECT_NEAR(WrapTwoPi(-0.5), kTwoPi - 0.5, 1e-15);
  EXPECT_EQ(WrapTwoPi(kTwoPi), 0.0);
}

TEST(Model, EulerAnglesMatchThePaper) {
  EulerAngles e{0.7, 0.1, -0.05};
  const Mat3 C = FromEuler(e);
  const auto f = ToEuler(C);
  EXPECT_NEAR(f.yaw, e.yaw, 1e-14);
  EXPECT_NEAR(f.pitch, e.pitch, 1e-14);
  EXPECT_NEAR(f.roll, e.roll, 1e-14);
  EXPECT_NEAR(C(0, 1) / C(1, 1), std::tan(e.yaw), 1e-12);
  EXPECT_NEAR(C(2, 1), std::sin(e.pitch), 1e-14);
}

TEST(Model, BodyLineContainsTheReceiver) {
  std::mt19937_64 rng(3);
  for (int k = 0; k < 500; ++k) {
    const Pose pose = RandomPose(rng);
    for (const auto& lm : RefMap().all()) {
      const Vec3 pb = pose.ToBody(lm.p);
      auto a = HitAngles(RefCal(), pb);
      if (!a) continue;
      BodyLine bl;
      ASSERT_TRUE(BodyLineFromAngles(RefCal(), (*a)[0], (*a)[1], &bl));
      const Vec3 d = pb - bl.point;
      EXPECT_NEAR(d.cross(bl.dir).norm(), 0.0, 1e-10);
      EXPECT_GT(d.dot(bl.dir), 0.0);
      EXPECT_NEAR(bl.point.dot(bl.dir), 0.0, 1e-12);  // closest point to the origin
    }
  }
}

TEST(Model, JacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(11);
  for (int k = 0; k < 50; ++k) {
    const Pose pose = RandomPose(rng);
    const Vec3 L = RefMap().all()[k % 6].p;
    const auto J = HitAngleJacobian(RefCal(), pose, L);
    const double h = 1e-7;
    for (int j = 0; j < 6; ++j) {
      Vec6 d = Vec6::Zero();
      d[j] = h;
      auto perturb = [&](double s) {
        Pose p = pose;
        p.T += s * d.head<3>();
        const Vec3 r = s * d.tail<3>();
        if (r.norm() > 0) p.C = Eigen::AngleAxisd(r.norm(), r.normalized()).toRotationMatrix() * p.C;
        return *HitAngles(RefCal(), p.ToBody(L));
      };
      const auto ap = perturb(1), am = perturb(-1);
      for (int m = 0; m < 2; ++m) EXPECT_NEAR(J(m, j), WrapPi(ap[m] - am[m]) / (2 * h), 1e-5);
    }
  }
}

TEST(GoldenVectors, HitAnglesMatchIndependentImplementation) {
  test::Csv csv;
  ASSERT_NO_FATAL_FAILURE(test::ReadCsv(test::VectorsDir() + "/hit_angles.csv", &csv));
  ASSERT_EQ(csv.rows.size(), 300u);
  double worst = 0;
  for (size_t r = 0; r < csv.rows.size(); ++r) {
    const Pose pose = Pose::FromQuaternion(
        Eigen::Quaterniond(csv.d(r, "qw"), csv.d(r, "qx"), csv.d(r, "qy"), csv.d(r, "qz")),
        Vec3(csv.d(r, "x"), csv.d(r, "y"), csv.d(r, "z")));
    const auto* lm = RefMap().Find(static_cast<int>(csv.i(r, "receiver_id")));
    ASSERT_NE(lm, nullptr);
    auto a = HitAngles(RefCal(), pose.ToBody(lm->p));
    ASSERT_TRUE(a) << "row " << r;
    worst = std::max({worst, std::fabs(WrapPi((*a)[0] - csv.d(r, "theta1_rad"))),
                      std::fabs(WrapPi((*a)[1] - csv.d(r, "theta2_rad")))});
    const auto e = ToEuler(pose.C);
    EXPECT_NEAR(e.yaw / kDeg, csv.d(r, "yaw_deg"), 1e-8);
    EXPECT_NEAR(e.pitch / kDeg, csv.d(r, "pitch_deg"), 1e-8);
    EXPECT_NEAR(e.roll / kDeg, csv.d(r, "roll_deg"), 1e-8);
  }
  EXPECT_LT(worst, 1e-11) << "worst hit-angle difference " << worst << " rad";
}

TEST(Covariance, IsSymmetricPositiveAndScalesWithSigmaSquared) {
  const Pose pose = Pose::FromQuaternion(Eigen::Quaterniond::Identity(), Vec3(2, 3, 1));
  std::vector<Vec3> L;
  for (const auto& l : RefMap().all()) L.push_back(l.p);
  Mat6 c1, c2;
  ASSERT_TRUE(PoseCovariance(RefCal(), pose, L.data(), 6, 1e-5, &c1));
  ASSERT_TRUE(PoseCovariance(RefCal(), pose, L.data(), 6, 2e-5, &c2));
  EXPECT_NEAR((c1 - c1.transpose()).norm(), 0, 1e-18);
  EXPECT_GT(Eigen::SelfAdjointEigenSolver<Mat6>(c1).eigenvalues().minCoeff(), 0);
  EXPECT_NEAR((c2 - 4 * c1).norm() / c2.norm(), 0, 1e-9);
  // Two receivers cannot determine six degrees of freedom.
  EXPECT_FALSE(PoseCovariance(RefCal(), pose, L.data(), 2, 1e-5, &c1));
}

}  // namespace
}  // namespace lps

namespace lps {
namespace {

TEST(Model, MovingBodyLineContainsTheStrobeInstantPoint) {
  // Pure spin-axis rotation plus translation: BodyLineFromAnglesMoving is exact.
  std::mt19937_64 rng(21);
  int checked = 0;
  for (int k = 0; k < 200; ++k) {
    const Pose p0 = RandomPose(rng, Volume{}, 0.0);
    Twist tw;
    tw.v = Vec3(0.2, -0.1, 0.02);
    tw.w = p0.C * Vec3(0, 0, 0.35);  // 20 deg/s about the spin axis
    SimOptions so;
    so.sigma = 0;
    Simulator sim(test::RefCal(), test::RefMap(), so);
    const auto rev = sim.Revolution(0, 0, [&](double t) { return Propagate(p0, tw, t); });
    for (const auto& h : rev.hits) {
      double th[2];
      std::string e;
      ASSERT_TRUE(TimingToAngles(h, test::RefCal().omega, &th[0], &th[1], &e));
      BodyLine bl;
      ASSERT_TRUE(BodyLineFromAnglesMoving(test::RefCal(), th[0], th[1], test::RefCal().omega,
                                           (p0.C.transpose() * tw.w).z(), p0.C.transpose() * tw.v, &bl));
      const Vec3 pb = p0.ToBody(test::RefMap().Find(h.receiver_id)->p);
      // The 1 ns timing rounding (<= 9.4e-8 rad) moves a line by up to ~1.5e-5 m
      // at these ranges; ignoring the motion would cost millimetres.
      EXPECT_LT((pb - bl.point).cross(bl.dir).norm(), 3e-5);
      BodyLine frozen;
      ASSERT_TRUE(BodyLineFromAngles(test::RefCal(), th[0], th[1], &frozen));
      EXPECT_GT((pb - frozen.point).cross(frozen.dir).norm(), 1e-3);
      ++checked;
    }
  }
  EXPECT_GT(checked, 800);
}

TEST(Covariance, EqualsInverseOfStackedHitAngleJacobians) {
  // PoseCovariance forms J^T J row by row and inverts it by its own LDL^T;
  // here the same from HitAngleJacobian blocks and Eigen's inverse, over the
  // receivers visible from random poses.
  std::mt19937_64 rng(7);
  int checked = 0;
  for (int k = 0; k < 40; ++k) {
    const Pose pose = RandomPose(rng, Volume{}, 10 * kDeg);
    std::vector<Vec3> L;
    for (const auto& l : RefMap().all())
      if (HitAngles(RefCal(), pose.ToBody(l.p))) L.push_back(l.p);
    if (L.size() < 4) continue;
    Mat6 info = Mat6::Zero();
    for (const Vec3& l : L) {
      const Eigen::Matrix<double, 2, 6> J = HitAngleJacobian(RefCal(), pose, l);
      info += J.transpose() * J;
    }
    const Mat6 expect = info.inverse() * (2e-5 * 2e-5);
    Mat6 c;
    ASSERT_TRUE(PoseCovariance(RefCal(), pose, L.data(), static_cast<int>(L.size()), 2e-5, &c)) << "pose " << k;
    EXPECT_LT((c - expect).norm() / expect.norm(), 1e-9) << "pose " << k;
    ++checked;
  }
  EXPECT_GT(checked, 30);
}

TEST(WrapPi, FastPathsAgreeWithFmod) {
  auto ref = [](double a) {
    double r = std::fmod(a + kPi, kTwoPi);
    if (r <= 0) r += kTwoPi;
    return r - kPi;
  };
  for (double a = -20.0; a <= 20.0; a += 0.001237) {
    const double w = WrapPi(a);
    EXPECT_GT(w, -kPi);
    EXPECT_LE(w, kPi);
    EXPECT_NEAR(w, ref(a), 1e-12) << a;
  }
  EXPECT_EQ(WrapPi(kPi), kPi);
  EXPECT_NEAR(WrapPi(-kPi), kPi, 1e-15);
  EXPECT_EQ(WrapPi(0.25), 0.25);
}

}  // namespace
}  // namespace lps
