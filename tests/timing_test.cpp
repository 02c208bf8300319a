// Timing -> angle conversion: integer nanoseconds, the strobe wrap rule, measured omega.
#include "test_util.h"

#include <lps/model.h>
#include <lps/timing.h>

#include <limits>

namespace lps {
namespace {

constexpr double kOmega = 60 * kPi;  // 30 rev/s

TEST(Timing, NanosecondIntegersToAngles) {
  TimingHit h{3, 1700000000000000000LL, 1700000000000000000LL + 8333333, 1700000000000000000LL + 16666667};
  double a, b;
  std::string e;
  ASSERT_TRUE(TimingToAngles(h, kOmega, &a, &b, &e)) << e;
  EXPECT_NEAR(a, kPi / 2, 1e-7);  // a quarter revolution
  EXPECT_NEAR(b, kPi, 1e-7);
  // One nanosecond is 1.9e-7 rad at 30 rev/s: integer arithmetic keeps it.
  TimingHit h2 = h;
  h2.t1 += 1;
  double a2, b2;
  ASSERT_TRUE(TimingToAngles(h2, kOmega, &a2, &b2, &e));
  EXPECT_NEAR(a2 - a, kOmega * 1e-9, 1e-12);
}

TEST(Timing, RejectsTimesBeforeTheStrobeOrAfterAPeriod) {
  const int64_t t0 = 1700000000000000000LL;
  double a, b;
  std::string e;
  EXPECT_FALSE(TimingToAngles({4, t0, t0 - 1, t0 + 10}, kOmega, &a, &b, &e));
  EXPECT_NE(e.find("receiver 4"), std::string::npos) << e;
  EXPECT_NE(e.find("t1"), std::string::npos) << e;
  // 0 <= t - t0 < period (33333333.3 ns): 33333333 is inside, 33333334 is not.
  EXPECT_TRUE(TimingToAngles({4, t0, t0, t0 + 33333333}, kOmega, &a, &b, &e));
  EXPECT_NEAR(b, kTwoPi, 1e-7);
  EXPECT_LT(b, kTwoPi);
  EXPECT_FALSE(TimingToAngles({4, t0, t0, t0 + 33333334}, kOmega, &a, &b, &e));
  EXPECT_NE(e.find("t2"), std::string::npos) << e;
  EXPECT_EQ(a, 0.0);
}

TEST(Timing, MeasuredOmegaFromConsecutiveStrobes) {
  // A rotor 0.05 % fast: strobes every 33316675.0 ns.
  const double w_true = kOmega * 1.0005;
  OmegaEstimator est(kOmega, 1e-3);
  int64_t t0 = 1700000000000000000LL;
  EXPECT_DOUBLE_EQ(est.Update(t0), kOmega);  // first strobe: nominal
  EXPECT_FALSE(est.measured());
  double w = 0;
  for (int k = 1; k <= 60; ++k) w = est.Update(t0 + std::llround(k * kTwoPi / w_true * 1e9));
  EXPECT_TRUE(est.measured());
  EXPECT_NEAR(w / w_true - 1, 0, 1e-9);
  // A missed strobe (two periods) keeps the run going.
  w = est.Update(t0 + std::llround(62 * kTwoPi / w_true * 1e9));
  EXPECT_TRUE(est.measured());
  EXPECT_NEAR(w / w_true - 1, 0, 1e-9);
  // Beyond tolerance: nominal is used.
  OmegaEstimator fast(kOmega, 1e-4);
  fast.Update(t0);
  EXPECT_DOUBLE_EQ(fast.Update(t0 + std::llround(kTwoPi / w_true * 1e9)), kOmega);
  EXPECT_FALSE(fast.measured());
  // A gap of ten seconds restarts the run at nominal.
  EXPECT_DOUBLE_EQ(est.Update(t0 + 10000000000LL), kOmega);
}

TEST(Timing, SimulatorTimingsRoundTripToAngles) {
  SimOptions so;
  so.sigma = 0;
  Simulator sim(test::RefCal(), test::RefMap(), so);
  std::mt19937_64 rng(9);
  for (int k = 0; k < 100; ++k) {
    const Pose p = RandomPose(rng);
    const auto rev = sim.Revolution(k, 1700000000000000000LL + k * 33333333LL, [&](double) { return p; });
    for (const auto& h : rev.hits) {
      double a, b;
      std::string e;
      ASSERT_TRUE(TimingToAngles(h, test::RefCal().omega, &a, &b, &e)) << e;
      const auto exact = *HitAngles(test::RefCal(), p.ToBody(test::RefMap().Find(h.receiver_id)->p));
      EXPECT_LE(std::fabs(WrapPi(a - exact[0])), 0.5e-9 * test::RefCal().omega + 1e-12);
      EXPECT_LE(std::fabs(WrapPi(b - exact[1])), 0.5e-9 * test::RefCal().omega + 1e-12);
    }
  }
}

// Arbitrary int64 times (offline CSV has no validator before this)
// and rotor speeds that the solvers would divide by.
TEST(Timing, DifferencesThatOverflowInt64AreOutOfRangeNotWrapped) {
  constexpr int64_t kMax = std::numeric_limits<int64_t>::max(), kMin = std::numeric_limits<int64_t>::min();
  double a = -1, b = -1;
  std::string e;
  // t1 - t0 = (kMin + 10) - kMax: wraps to +11 in two's complement, a "valid" quarter-nanosecond angle.
  EXPECT_FALSE(TimingToAngles({5, kMax, kMin + 10, kMax}, kOmega, &a, &b, &e));
  EXPECT_NE(e.find("receiver 5"), std::string::npos) << e;
  EXPECT_NE(e.find("overflow"), std::string::npos) << e;
  EXPECT_FALSE(TimingToAngles({5, kMin, kMin, kMax}, kOmega, &a, &b, &e));
  EXPECT_NE(e.find("t2"), std::string::npos) << e;
  EXPECT_EQ(a, -1.0);  // untouched on failure
  // Extreme but representable: fine.
  EXPECT_TRUE(TimingToAngles({5, kMax - 10, kMax - 5, kMax}, kOmega, &a, &b, &e)) << e;
  // The estimator sees strobes that far apart as a new run, never a speed.
  OmegaEstimator est(kOmega, 0.01);
  EXPECT_EQ(est.Update(kMin + 1), kOmega);
  EXPECT_EQ(est.Update(kMax), kOmega);
  EXPECT_FALSE(est.measured());
}

TEST(Timing, RotorSpeedMustBeFiniteAndPositive) {
  const int64_t t0 = 1700000000000000000LL;
  for (double w : {0.0, -kOmega, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                   -0.0}) {
    double a = -1, b = -1;
    std::string e;
    EXPECT_FALSE(TimingToAngles({2, t0, t0 + 100, t0 + 200}, w, &a, &b, &e)) << w;
    EXPECT_NE(e.find("rotor speed"), std::string::npos) << e;
    EXPECT_EQ(a, -1.0);
  }
}

}  // namespace
}  // namespace lps
