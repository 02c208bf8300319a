// The body tracker (lps/body_tracker.h) on simulated Lighthouse v2
// recordings (lps/lh2_sim.h): exact round trips, honest covariance on moving
// paths, weak geometry, outliers and bad input.
#include <lps/body_tracker.h>
#include <lps/lh2_sim.h>
#include <lps/site.h>
#include <lps/so3.h>

#include <gtest/gtest.h>

#include <random>

namespace lps {
namespace {

SiteConfig Site(double sigma_rad) {
  SiteConfig s = LoadSite(std::string(LPS_SOURCE_DIR) + "/config/crazyflie_lh2.yaml");
  for (auto& t : s.transmitters) t.sigma_rad = sigma_rad;
  // The simulator gives every hit its exact instant.
  s.tracker.hit_time_sigma_s = 0;
  return s;
}

struct Errors {
  int ok = 0, total = 0, outside = 0, wrong_ok = 0;
  double nees_sum = 0, max_pos = 0;
  double NeesMean() const { return ok ? nees_sum / ok : 0; }
};

Errors Score(const std::vector<BodyEstimate>& est, const BodyTrajectory& traj, double warmup_s) {
  Errors e;
  for (const auto& b : est) {
    if (b.t < warmup_s) continue;
    ++e.total;
    if (b.status != SolveStatus::OK) continue;
    ++e.ok;
    const BodyMotion m = traj(b.t);
    Vec6 d;
    d.head<3>() = b.pose.T - m.pose.T;
    d.tail<3>() = so3::Log(b.pose.C * m.pose.C.transpose());
    const double nees = d.dot(b.cov.ldlt().solve(d));
    e.nees_sum += nees;
    e.outside += nees > 22.458;  // chi^2_6 at 99.9 %
    e.max_pos = std::max(e.max_pos, d.head<3>().norm());
    e.wrong_ok += d.head<3>().norm() > 5 * b.position_sigma_m + 1e-9;
  }
  return e;
}

TEST(BodyTracker, HitInstantsAreWhenTheRotorReachesTheMovingSensor) {
  const SiteConfig site = Site(1e-4);
  const Body& body = site.bodies[0];
  const BodyTrajectory traj = CircleTrajectory(Vec3(0, 0, 1), 0.6, 3.0);
  Lh2SimOptions o;
  o.duration_s = 1;
  const Lh2Input in = SimulateLh2(site, body, traj, o);
  ASSERT_GT(in.revolutions.size(), 80u);
  int n = 0;
  for (const auto& r : in.revolutions)
    for (const auto& h : r.hits) {
      const BodyMotion m = traj(h.t);
      double a;
      ASSERT_TRUE(BodyTracker::PredictAngle(*site.FindTransmitter(r.transmitter), m.pose.ToNav(body.sensors[h.sensor]),
                                            h.sweep, &a));
      EXPECT_NEAR(WrapPi(a - h.angle), 0.0, 1e-12);
      ++n;
    }
  EXPECT_GT(n, 700);  // 2 stations x ~50 revolutions x 8 hits, less what is out of reach
}

TEST(BodyTracker, NoiseFreeConstantTwistIsExact) {
  const SiteConfig site = Site(1e-4);
  const Body& body = site.bodies[0];
  const Pose p0 = Pose::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3(0.2, 0.1, 1).normalized())),
                                       Vec3(-0.5, -0.3, 0.8));
  const BodyTrajectory traj = ConstantTwist(p0, Vec3(0.4, 0.3, 0.05), Vec3(0.05, -0.1, 0.8));
  Lh2SimOptions o;
  o.duration_s = 3;
  const Lh2Input in = SimulateLh2(site, body, traj, o);
  BodyTrackerStats st;
  const auto est = TrackBody(in, site, body, &st);
  EXPECT_EQ(st.starts, 1);
  EXPECT_EQ(st.lost, 0);
  EXPECT_EQ(st.hits_rejected, 0);
  double worst = 0, worst_rot = 0;
  for (const auto& b : est) {
    if (b.t < 1.5) continue;
    ASSERT_EQ(b.status, SolveStatus::OK) << b.message;
    const BodyMotion m = traj(b.t);
    worst = std::max(worst, (b.pose.T - m.pose.T).norm());
    worst_rot = std::max(worst_rot, RotationDistance(b.pose.C, m.pose.C));
  }
  EXPECT_LT(worst, 1e-6);
  EXPECT_LT(worst_rot, 1e-5);
}

class MovingNees : public ::testing::TestWithParam<unsigned> {};

TEST_P(MovingNees, CovarianceIsHonestOnACircle) {
  const double sigma = 1e-4;
  const SiteConfig site = Site(sigma);
  Body body = site.bodies[0];
  const BodyTrajectory traj = CircleTrajectory(Vec3(0, 0, 1), 0.6, 1.0);
  Lh2SimOptions o;
  o.duration_s = 20;
  o.sigma_rad = sigma;
  o.seed = GetParam();
  const Lh2Input in = SimulateLh2(site, body, traj, o);
  BodyTrackerStats st;
  const auto est = TrackBody(in, site, body, &st);
  const Errors e = Score(est, traj, 1.0);
  EXPECT_GT(e.ok, 0.99 * e.total);
  EXPECT_EQ(e.wrong_ok, 0);
  // The covariance is conservative on this path, never optimistic: the
  // accelerometer's left-out acceleration (acc_q) and the bias walk are set
  // for a real IMU, above what the simulated one leaves. NEES 3.7-3.9 over
  // seeds 1-3 (the target for a tuned filter is [4.5, 8]).
  EXPECT_GE(e.NeesMean(), 1.5);
  EXPECT_LE(e.NeesMean(), 8.0);
  EXPECT_LE(e.outside, 0.01 * e.ok);
  RecordProperty("nees", std::to_string(e.NeesMean()));
  std::printf("seed %u: %d of %d OK, NEES %.2f, %d outside the 99.9 %% gate, worst position error %.3f mm\n", GetParam(),
              e.ok, e.total, e.NeesMean(), e.outside, 1e3 * e.max_pos);
}

INSTANTIATE_TEST_SUITE_P(Seeds, MovingNees, ::testing::Values(1u, 2u, 3u));

TEST(BodyTracker, OneStationCannotStartAndAWeakTrackIsNotOk) {
  const double sigma = 1e-4;
  SiteConfig site = Site(sigma);
  const Body& body = site.bodies[0];
  const BodyTrajectory traj = CircleTrajectory(Vec3(0, 0, 1), 0.6, 1.0);
  Lh2SimOptions o;
  o.duration_s = 8;
  o.sigma_rad = sigma;
  Lh2Input in = SimulateLh2(site, body, traj, o);
  // Station 1 only: never a track.
  Lh2Input only1 = in;
  std::erase_if(only1.revolutions, [](const AngleRevolution& r) { return r.transmitter != 1; });
  for (const auto& b : TrackBody(only1, site, body)) EXPECT_EQ(b.status, SolveStatus::INSUFFICIENT_RECEIVERS);
  // Both for 2 s, then station 1 only: the range from one station to a 34 mm
  // deck is weak, and the poses say so.
  std::erase_if(in.revolutions, [](const AngleRevolution& r) { return r.t > 2.0 && r.transmitter != 1; });
  const auto est = TrackBody(in, site, body);
  const Errors e = Score(est, traj, 0.5);
  EXPECT_EQ(e.wrong_ok, 0);
  int weak = 0;
  for (const auto& b : est) weak += b.t > 4.0 && b.status == SolveStatus::DEGENERATE_GEOMETRY;
  EXPECT_GT(weak, 0);
}

TEST(BodyTracker, ReflectionsAreRejectedAndBadInputDoesNotDisturbTheTrack) {
  const double sigma = 1e-4;
  const SiteConfig site = Site(sigma);
  const Body& body = site.bodies[0];
  const BodyTrajectory traj = CircleTrajectory(Vec3(0, 0, 1), 0.6, 1.0);
  Lh2SimOptions o;
  o.duration_s = 6;
  o.sigma_rad = sigma;
  Lh2Input in = SimulateLh2(site, body, traj, o);
  std::mt19937 rng(7);
  int spoiled = 0;
  for (size_t i = 50; i < in.revolutions.size(); i += 10) {
    auto& h = in.revolutions[i].hits[rng() % in.revolutions[i].hits.size()];
    h.angle += 0.02;  // a reflection: 20 mrad off
    ++spoiled;
  }
  BodyTracker tracker(site, body);
  std::vector<BodyEstimate> est;
  int invalid = 0;
  for (size_t i = 0; i < in.revolutions.size(); ++i) {
    if (i % 37 == 20) {
      AngleRevolution bad = in.revolutions[i];
      bad.transmitter = 9;
      invalid += tracker.AddRevolution(bad).status == SolveStatus::INVALID_INPUT;
      bad = in.revolutions[i];
      bad.hits[0].sensor = 7;
      invalid += tracker.AddRevolution(bad).status == SolveStatus::INVALID_INPUT;
    }
    est.push_back(tracker.AddRevolution(in.revolutions[i]));
  }
  EXPECT_GT(invalid, 0);
  EXPECT_EQ(invalid % 2, 0);
  EXPECT_GE(tracker.stats().hits_rejected, spoiled * 9 / 10);
  EXPECT_EQ(tracker.stats().starts, 1);
  const Errors e = Score(est, traj, 1.0);
  EXPECT_EQ(e.wrong_ok, 0);
  EXPECT_GT(e.ok, 0.99 * e.total);
}

}  // namespace
}  // namespace lps
