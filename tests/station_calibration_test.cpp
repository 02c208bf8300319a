// Calibration of fixed transmitters (lps/station_calibration.h) on simulated
// recordings: a station moved from where the site says is found again to
// within its own sigma, the held station stays, and what cannot be
// calibrated gets a status and a message.
#include <lps/lh2_sim.h>
#include <lps/site.h>
#include <lps/so3.h>
#include <lps/station_calibration.h>

#include <gtest/gtest.h>

#include <cmath>
#include <string>

namespace lps {
namespace {

SiteConfig TrueSite() {
  SiteConfig s = LoadSite(std::string(LPS_SOURCE_DIR) + "/config/crazyflie_lh2.yaml");
  for (auto& t : s.transmitters) t.sigma_rad = 1e-4;
  // The simulator's hits are at their exact instants, its stations exactly
  // where the site says.
  s.tracker.hit_time_sigma_s = 0;
  s.tracker.hit_time_jitter_s = 0;
  s.tracker.position_floor_m = 0;
  return s;
}

// Two recordings of the deck carried on circles at two heights, with its IMU.
std::vector<Lh2Input> Recordings(const SiteConfig& truth) {
  const Body& body = truth.bodies[0];
  std::vector<Lh2Input> out;
  unsigned seed = 11;
  for (const Vec3& c : {Vec3(-0.3, -0.6, 0.6), Vec3(0.2, -0.2, 1.3)}) {
    Lh2SimOptions o;
    o.duration_s = 12;
    o.sigma_rad = 1e-4;
    o.gyro_sigma_rad_s = 0.002;
    o.acc_sigma = 0.05;
    o.seed = seed++;
    out.push_back(SimulateLh2(truth, body, CircleTrajectory(c, 0.5, 0.8), o));
  }
  return out;
}

TEST(StationCalibration, AMovedStationIsFoundAgainWithinItsSigma) {
  const SiteConfig truth = TrueSite();
  const std::vector<Lh2Input> recs = Recordings(truth);
  // The site as configured: station 1 is 40 mm and 15 mrad off.
  SiteConfig site = truth;
  FixedTransmitter& t1 = site.transmitters[1];
  t1.pose.T += Vec3(0.03, -0.02, 0.017);
  t1.pose.C = so3::Exp(Vec3(0.009, -0.01, 0.006)) * t1.pose.C;
  StationCalibrationOptions o;
  o.num_threads = 1;
  const StationCalibrationSummary s = CalibrateStations(recs, site.bodies[0], o, &site);
  ASSERT_EQ(s.status, StationCalibrationSummary::Status::kOk) << s.message;
  EXPECT_GT(s.epochs, 200);
  EXPECT_LT(s.final_rms_rad, 1.3e-4);
  EXPECT_GT(s.initial_rms_rad, 5 * s.final_rms_rad);
  // The reference station is held: exactly where it was.
  EXPECT_EQ(site.transmitters[0].pose.T, truth.transmitters[0].pose.T);
  EXPECT_LT(RotationDistance(site.transmitters[0].pose.C, truth.transmitters[0].pose.C), 1e-12);
  // Station 1 found again, within 4 of its own sigmas (and the sigmas small).
  const FixedTransmitter& got = site.transmitters[1];
  const double dp = (got.pose.T - truth.transmitters[1].pose.T).norm();
  const double dr = RotationDistance(got.pose.C, truth.transmitters[1].pose.C);
  std::printf("station 1: %.3f mm and %.4f mrad off, sigma %.3f mm / %.4f mrad; rms %.1f -> %.1f urad, %d epochs\n",
              1e3 * dp, 1e3 * dr, 1e3 * got.position_sigma_m, 1e3 * got.rotation_sigma_rad, 1e6 * s.initial_rms_rad,
              1e6 * s.final_rms_rad, s.epochs);
  ASSERT_GT(got.position_sigma_m, 0);
  ASSERT_GT(got.rotation_sigma_rad, 0);
  EXPECT_LT(got.position_sigma_m, 2e-3);
  EXPECT_LT(dp, 4 * std::sqrt(3.0) * got.position_sigma_m);
  EXPECT_LT(dr, 4 * std::sqrt(3.0) * got.rotation_sigma_rad);
  // Each station's sigma_rad is its residual RMS: near the simulated noise.
  for (const auto& t : site.transmitters) EXPECT_NEAR(t.sigma_rad, 1e-4, 3e-5) << "transmitter " << t.id;
}

TEST(StationCalibration, WhatCannotBeCalibratedGetsAStatusAndTheSiteIsKept) {
  const SiteConfig truth = TrueSite();
  std::vector<Lh2Input> recs = Recordings(truth);
  // One transmitter.
  SiteConfig one = truth;
  one.transmitters.resize(1);
  StationCalibrationOptions o;
  StationCalibrationSummary s = CalibrateStations(recs, one.bodies[0], o, &one);
  EXPECT_NE(s.status, StationCalibrationSummary::Status::kOk);
  EXPECT_NE(s.message.find("at least 2 transmitters"), std::string::npos) << s.message;
  // A reference that is not in the site.
  SiteConfig site = truth;
  o.reference_transmitter = 7;
  s = CalibrateStations(recs, site.bodies[0], o, &site);
  EXPECT_NE(s.status, StationCalibrationSummary::Status::kOk);
  EXPECT_NE(s.message.find("reference transmitter 7"), std::string::npos) << s.message;
  o.reference_transmitter = -1;
  // Only one station ever seen: no epoch of two.
  for (auto& r : recs) std::erase_if(r.revolutions, [](const AngleRevolution& v) { return v.transmitter != 0; });
  const Pose before = site.transmitters[1].pose;
  s = CalibrateStations(recs, site.bodies[0], o, &site);
  EXPECT_EQ(s.status, StationCalibrationSummary::Status::kInsufficientData) << s.message;
  EXPECT_FALSE(s.message.empty());
  EXPECT_EQ(site.transmitters[1].pose.T, before.T);
  // A wMPS transmitter: not what this calibration models.
  SiteConfig wmps = truth;
  wmps.transmitters[1].model = FixedTransmitter::Model::kWmpsPlanes;
  s = CalibrateStations(Recordings(truth), wmps.bodies[0], o, &wmps);
  EXPECT_NE(s.status, StationCalibrationSummary::Status::kOk);
  EXPECT_NE(s.message.find("Lighthouse v2 stations only"), std::string::npos) << s.message;
}

}  // namespace
}  // namespace lps
