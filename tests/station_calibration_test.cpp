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

// The frame from a reference pose: every station starts off (the whole site
// moved and turned, as a client's guess in its own frame would be), no
// station is held, and the body standing still at a known pose for the
// first 3 s of the first recording is the reference. Both stations are
// found again in the true frame.
TEST(StationCalibration, AReferencePoseOfTheBodyFixesTheFrame) {
  const SiteConfig truth = TrueSite();
  std::vector<Lh2Input> recs = Recordings(truth);
  const Pose rest = Pose::FromQuaternion(Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Vec3::UnitZ())), Vec3(-0.2, -0.4, 0.1));
  Lh2SimOptions so;
  so.duration_s = 3;
  so.sigma_rad = 1e-4;
  so.gyro_sigma_rad_s = 0.002;
  so.acc_sigma = 0.05;
  so.seed = 21;
  recs.insert(recs.begin(), SimulateLh2(truth, truth.bodies[0], ConstantTwist(rest, Vec3::Zero(), Vec3::Zero()), so));
  SiteConfig site = truth;
  const Mat3 turn = so3::Exp(Vec3(0.01, -0.02, 0.3));
  for (auto& t : site.transmitters) {
    t.pose.C = turn * t.pose.C;
    t.pose.T = turn * t.pose.T + Vec3(0.4, -0.2, 0.05);
  }
  site.transmitters[1].pose.T += Vec3(0.02, 0.01, -0.015);
  StationCalibrationOptions o;
  o.num_threads = 1;
  o.use_reference_pose = true;
  o.reference_time_s = 0.5;
  o.reference_duration_s = 2.0;
  o.reference_pose = rest;
  const StationCalibrationSummary s = CalibrateStations(recs, site.bodies[0], o, &site);
  ASSERT_EQ(s.status, StationCalibrationSummary::Status::kOk) << s.message;
  for (size_t k = 0; k < 2; ++k) {
    const FixedTransmitter& got = site.transmitters[k];
    const double dp = (got.pose.T - truth.transmitters[k].pose.T).norm();
    const double dr = RotationDistance(got.pose.C, truth.transmitters[k].pose.C);
    std::printf("station %zu: %.3f mm and %.4f mrad off, sigma %.3f mm / %.4f mrad\n", k, 1e3 * dp, 1e3 * dr,
                1e3 * got.position_sigma_m, 1e3 * got.rotation_sigma_rad);
    EXPECT_FALSE(s.transmitters[k].held);
    ASSERT_GT(got.position_sigma_m, 0);
    EXPECT_LT(dp, 4 * std::sqrt(3.0) * got.position_sigma_m);
    EXPECT_LT(dr, 4 * std::sqrt(3.0) * got.rotation_sigma_rad);
    // A 30 mm deck fixes the frame's rotation to ~3 mrad in 2 s of standing
    // still (200 epochs): ~10 mm at the stations' 3 m.
    EXPECT_LT(got.rotation_sigma_rad, 0.005);
    EXPECT_LT(dp, 0.03);
  }
  // A reference window where the body is not seen by two: a status, the site kept.
  SiteConfig kept = truth;
  o.reference_time_s = 100;
  const StationCalibrationSummary bad = CalibrateStations(recs, kept.bodies[0], o, &kept);
  EXPECT_EQ(bad.status, StationCalibrationSummary::Status::kInsufficientData);
  EXPECT_NE(bad.message.find("reference window"), std::string::npos) << bad.message;
  EXPECT_EQ(kept.transmitters[1].pose.T, truth.transmitters[1].pose.T);
  // A reference rotation that is not one.
  o.reference_time_s = 0.5;
  o.reference_pose.C(0, 0) = 3;
  EXPECT_EQ(CalibrateStations(recs, kept.bodies[0], o, &kept).status, StationCalibrationSummary::Status::kInvalidInput);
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
