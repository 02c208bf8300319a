// lps_calibrate's bundle adjustment (lps/calibration_ba.h):
// a small simulated recording of the reference layout recovers the truth, the
// gauge and excitation checks, sigma honesty, outliers, the outputs, bad input.
#include "test_util.h"

#include <lps/calibration_ba.h>
#include <lps/so3.h>

#include <cmath>
#include <cstdio>

namespace lps {
namespace {

using calib::CalibrationOptions;
using calib::CalibrationResult;
using calib::CalibrationStatus;

const std::vector<int> kHeld = {1, 3, 6};  // not collinear; 2, 4, 5 estimated

struct CalRun {
  Config start;
  calib::CalibrationInput in;
  CalibrationResult res;
  std::string prepare_error;
};

CalRun Calibrate(const calib::SimRecordingOptions& so, const calib::Perturbation& pert, const CalibrationOptions& co,
              const std::vector<int>& held = kHeld,
              calib::RecordingOptions::Motion motion = calib::RecordingOptions::Motion::kStations,
              std::vector<TimedRevolution>* revs_out = nullptr) {
  CalRun r;
  const Config& truth = test::ReferenceConfig();
  auto revs = calib::SimulateRecording(truth.transmitters[0].calib, truth.landmarks, so);
  if (revs_out) *revs_out = revs;
  r.start = calib::PerturbedConfig(truth, held, pert);
  calib::RecordingOptions ro;
  ro.motion = motion;
  calib::RecordingSummary rs;
  if (!calib::PrepareRecording(revs, r.start, test::Plugins(), ro, "sim.csv", &r.in, &rs, &r.prepare_error)) return r;
  r.res = calib::Calibrate(r.in, co);
  return r;
}

// A moving recording prepared with the reference plugins.
bool PrepareMoving(const std::vector<TimedRevolution>& revs, const Config& start, const std::string& name,
                   calib::CalibrationInput* in, calib::RecordingSummary* rs, std::string* err) {
  calib::RecordingOptions ro;
  ro.motion = calib::RecordingOptions::Motion::kMoving;
  return calib::PrepareRecording(revs, start, test::Plugins(), ro, name, in, rs, err);
}

double NormalAngle(const Plane& a, const Plane& b) { return std::atan2(a.n.cross(b.n).norm(), a.n.dot(b.n)); }

// A drive of `revolutions` along DrivePath (pitch and roll +-tilt), seed
// for both the recording and the perturbation, planes estimated, moving.
CalRun CalibrateDrive(int revolutions, uint64_t seed, double tilt = calib::SimRecordingOptions::DriveShape().tilt) {
  calib::SimRecordingOptions so;
  so.path = calib::SimRecordingOptions::Path::kDrive;
  so.revolutions = revolutions;
  so.drive.tilt = tilt;
  so.seed = seed;
  calib::Perturbation pert;
  pert.seed = seed;
  CalibrationOptions co;
  co.estimate_planes = true;
  return Calibrate(so, pert, co, kHeld, calib::RecordingOptions::Motion::kMoving);
}

calib::SimRecordingOptions Stations(uint64_t seed, int stations = 16, int per_station = 25) {
  calib::SimRecordingOptions so;
  so.seed = seed;
  so.stations = stations;
  so.revolutions_per_station = per_station;
  return so;
}

TEST(Calibrate, RecoversLandmarksAndPlanesFromStations) {
  calib::Perturbation pert;
  CalibrationOptions co;
  co.estimate_planes = true;
  CalRun r = Calibrate(Stations(11, 50, 10), pert, co);
  ASSERT_TRUE(r.prepare_error.empty()) << r.prepare_error;
  EXPECT_EQ(r.in.blocks.size(), 50u);
  ASSERT_EQ(r.res.status, CalibrationStatus::kOk) << r.res.message;
  const Config& truth = test::ReferenceConfig();
  double ss = 0, ss_start = 0;
  int n = 0;
  for (const auto& e : r.res.landmarks) {
    const Vec3 t = truth.landmarks.Find(e.id)->p;
    if (e.role == calib::LandmarkEstimate::Role::kFixed) {
      EXPECT_EQ(e.estimate, t);
      continue;
    }
    ss += (e.estimate - t).squaredNorm();
    ss_start += (e.start - t).squaredNorm();
    ++n;
    // Within 5 sigma on every axis.
    for (int k = 0; k < 3; ++k) EXPECT_LT(std::fabs(e.estimate[k] - t[k]), 5 * std::sqrt(e.cov(k, k))) << e.id << " " << k;
  }
  ASSERT_EQ(n, 3);
  const double rms = std::sqrt(ss / n), rms_start = std::sqrt(ss_start / n);
  std::printf("stations 50 x 10 revolutions: landmark RMS error %.4f mm (start %.2f mm)\n", 1e3 * rms, 1e3 * rms_start);
  EXPECT_GT(rms_start, 0.005);
  EXPECT_LT(rms, 0.15e-3);  // 500 revolutions; bench/calibration/REPORT.md for the 3600
  for (int m = 0; m < 2; ++m) {
    const Plane& t = truth.transmitters[0].calib.planes[m];
    const auto& p = r.res.planes[m];
    const double dn = NormalAngle(t, p.estimate) / kArcsec;
    const double dd = 1e3 * std::fabs(t.d - p.estimate.d);
    std::printf("plane %d: normal error %.3f arcsec (start %.1f), d error %.4f mm (start %.3f); sigma %.3f arcsec, %.4f mm\n",
                m + 1, dn, NormalAngle(t, p.start) / kArcsec, dd, 1e3 * std::fabs(t.d - p.start.d),
                p.sigma_normal / kArcsec, 1e3 * p.sigma_d);
    // 500 revolutions at stations: sigma of the normals ~8 arcsec (the tilt
    // correlates with the free landmarks; 1.5 arcsec with all six fixed), d2 ~5 um.
    EXPECT_LT(dn, 5 * p.sigma_normal / kArcsec + 1e-3);
    EXPECT_LT(dn, 30.0);
    EXPECT_LT(dd, 0.02);
  }
  EXPECT_EQ(r.res.planes[0].estimate.d, truth.transmitters[0].calib.planes[0].d);  // the frame's definition
  EXPECT_NEAR(r.res.final_.rms_sigma, 1.0, 0.1);
  EXPECT_NEAR(r.res.chi2_per_dof, 1.0, 0.1);
  EXPECT_GT(r.res.initial.rms_sigma, 3.0);
  EXPECT_TRUE(r.res.outliers.empty());
  EXPECT_EQ(r.res.rank, r.res.calibration_dof);
}

// A drive (one pose per revolution, each hit at its own instant with the
// revolution's twist): 600 revolutions (20 s) of DrivePath.
TEST(Calibrate, RecoversLandmarksAndPlanesFromADrive) {
  CalRun r = CalibrateDrive(600, 12);
  ASSERT_TRUE(r.prepare_error.empty()) << r.prepare_error;
  ASSERT_EQ(r.res.status, CalibrationStatus::kOk) << r.res.message;
  // Starting poses (the chain with the 20 mm-off landmarks) further than 20 mm
  // from their neighbours are left out: 96 of 600 here.
  EXPECT_GT(r.in.blocks.size(), 450u);
  const Config& truth = test::ReferenceConfig();
  double ss = 0;
  for (const auto& e : r.res.landmarks) {
    if (e.role == calib::LandmarkEstimate::Role::kFixed) continue;
    const Vec3 t = truth.landmarks.Find(e.id)->p;
    ss += (e.estimate - t).squaredNorm();
    for (int k = 0; k < 3; ++k) EXPECT_LT(std::fabs(e.estimate[k] - t[k]), 5 * std::sqrt(e.cov(k, k))) << e.id << " " << k;
  }
  const double rms = std::sqrt(ss / 3);
  std::printf("drive 600 revolutions: landmark RMS error %.4f mm\n", 1e3 * rms);
  EXPECT_LT(rms, 0.15e-3);
  for (int m = 0; m < 2; ++m) {
    const Plane& t = truth.transmitters[0].calib.planes[m];
    const auto& p = r.res.planes[m];
    const double dn = NormalAngle(t, p.estimate) / kArcsec, dd = 1e3 * std::fabs(t.d - p.estimate.d);
    std::printf("drive plane %d: normal error %.3f arcsec, d error %.4f mm; sigma %.3f arcsec, %.4f mm\n", m + 1, dn, dd,
                p.sigma_normal / kArcsec, 1e3 * p.sigma_d);
    EXPECT_LT(dn, 5 * p.sigma_normal / kArcsec + 1e-3);
    EXPECT_LT(dd, 0.02);
  }
  // Each revolution's pose takes 6 of its 12 residuals: RMS ~ sqrt(1/2), chi2/dof ~ 1.
  EXPECT_NEAR(r.res.chi2_per_dof, 1.0, 0.15);
  EXPECT_NEAR(r.res.final_.rms_sigma, std::sqrt(0.5), 0.1);
}

// FitMotion on poses exactly cubic in time (position and rotation vector):
// degree 3 recovers the twist and accelerations at the centre; the quadratic
// takes a bias from the jerk (x += j/6 sum tau^4 / sum tau^2 on a symmetric
// window), which is what a turning drive does to it.
TEST(CalibrateMotion, CubicFitIsExactOnACubicPath) {
  const Vec3 v(0.3, -0.2, 0.1), a(0.5, 0.2, -0.4), j(2.0, -1.0, 1.5);
  const Vec3 w(0.2, 0.1, 0.6), al(0.3, -0.5, 0.2), z(1.0, 2.0, -1.5);
  const Mat3 C0 = so3::Exp(Vec3(0.1, -0.2, 0.3));
  const Vec3 T0(1, 2, 1);
  std::vector<Pose> poses;
  std::vector<double> ts;
  for (int i = 0; i < 21; ++i) {
    const double tau = (i - 10) / 30.0;
    Pose p;
    p.T = T0 + v * tau + a * (tau * tau / 2) + j * (tau * tau * tau / 6);
    p.C = so3::Exp(w * tau + al * (tau * tau / 2) + z * (tau * tau * tau / 6)) * C0;
    poses.push_back(p);
    ts.push_back(100.0 + tau);
  }
  const calib::BlockMotion m3 = calib::FitMotion(poses, ts, 10, 5, 1.0, 3);
  EXPECT_LT((m3.twist.v - v).norm(), 1e-9);
  EXPECT_LT((m3.accel - a).norm(), 1e-8);
  EXPECT_LT((m3.twist.w - w).norm(), 1e-9);
  EXPECT_LT((m3.ang_accel - al).norm(), 1e-8);
  const calib::BlockMotion m2 = calib::FitMotion(poses, ts, 10, 5, 1.0, 2);
  // 5 neighbours each side: sum k^4 / sum k^2 = 1958 / 110 revolutions^2.
  const double bias = 1958.0 / 110.0 / (30.0 * 30.0) / 6;
  EXPECT_NEAR((m2.twist.v - v).norm(), bias * j.norm(), 1e-6);
  EXPECT_NEAR((m2.twist.w - w).norm(), bias * z.norm(), 1e-6);
  // Too few neighbours for a cubic (5 < 6): the quadratic, not a failure.
  const calib::BlockMotion m_few = calib::FitMotion(poses, ts, 10, 2, 1.0, 3);
  EXPECT_TRUE(m_few.twist.v.allFinite());
  EXPECT_GT(m_few.twist.v.norm(), 0.0);
}

// The calibration drive of bench/calibration/REPORT.md (the same path with
// the transmitter tilted +-30 deg in pitch and roll): 3600 revolutions
// determine both plane normals to the 2 arcsec in the reference
// layout, which the +-6 deg of an AGV does not (sigma 3.4 arcsec there).
TEST(Calibrate, TiltedDriveDeterminesThePlanesWithinTwoArcsec) {
  CalRun r = CalibrateDrive(3600, 2, 30 * kDeg);
  ASSERT_TRUE(r.prepare_error.empty()) << r.prepare_error;
  ASSERT_EQ(r.res.status, CalibrationStatus::kOk) << r.res.message;
  const Config& truth = test::ReferenceConfig();
  double ss = 0;
  for (const auto& e : r.res.landmarks) {
    if (e.role == calib::LandmarkEstimate::Role::kFixed) continue;
    ss += (e.estimate - truth.landmarks.Find(e.id)->p).squaredNorm();
  }
  std::printf("tilted drive: landmark RMS error %.4f mm\n", 1e3 * std::sqrt(ss / 3));
  EXPECT_LT(std::sqrt(ss / 3), 0.1e-3);
  for (int m = 0; m < 2; ++m) {
    const Plane& t = truth.transmitters[0].calib.planes[m];
    const auto& p = r.res.planes[m];
    const double dn = NormalAngle(t, p.estimate) / kArcsec, dd = 1e3 * std::fabs(t.d - p.estimate.d);
    std::printf("tilted drive plane %d: normal error %.3f arcsec (sigma %.3f), d error %.4f mm\n", m + 1, dn,
                p.sigma_normal / kArcsec, dd);
    EXPECT_LT(dn, 2.0);
    EXPECT_LT(p.sigma_normal / kArcsec, 1.5);
    EXPECT_LT(dd, 0.05);
  }
  EXPECT_NEAR(r.res.chi2_per_dof, 1.0, 0.05);
  // Its motion refits settle within the default 4 (see MotionRefitsThatDoNotSettleAreNotConverged).
  EXPECT_EQ(r.res.refit_count, CalibrationOptions().twist_refits);
  EXPECT_LT(r.res.refit_to_go_sigma, CalibrationOptions().refit_tolerance_sigma);
}

// Converged is not enough: residuals that the configured noise does not
// explain refuse the result (kModelMismatch) with what to check, whether a
// few hits are off by far (outlier fraction) or all by a little (chi^2/dof).
TEST(Calibrate, ResidualsTheNoiseDoesNotExplainAreRefused) {
  calib::Perturbation pert;
  CalibrationOptions co;
  co.estimate_planes = true;
  // The hits 1.5 x noisier than the configured sigma: chi^2/dof ~2.2.
  calib::SimRecordingOptions so = Stations(11, 50, 10);
  so.sigma = 3 * kArcsec;
  CalRun r = Calibrate(so, pert, co);
  ASSERT_TRUE(r.prepare_error.empty()) << r.prepare_error;
  EXPECT_EQ(r.res.status, CalibrationStatus::kModelMismatch) << r.res.message;
  EXPECT_GT(r.res.chi2_per_dof, 1.5);
  std::printf("hits at 3 arcsec, configured 2: chi2/dof %.3f\n", r.res.chi2_per_dof);
  EXPECT_NE(r.res.message.find("max_chi2_per_dof"), std::string::npos) << r.res.message;
  EXPECT_NE(r.res.message.find("sigma is too small"), std::string::npos) << r.res.message;
  // The same at the configured sigma is accepted (the gate is not the noise).
  so.sigma = 2 * kArcsec;
  CalRun ok = Calibrate(so, pert, co);
  EXPECT_EQ(ok.res.status, CalibrationStatus::kOk) << ok.res.message;
  EXPECT_LT(ok.res.chi2_per_dof, 1.05);
  // 15 x: most hits beyond the 5-sigma outlier threshold after the first
  // pass. This used to abort in Ceres (a problem rebuilt without any hit,
  // then asked for the planes' manifold).
  // (A drive: stations cannot be told apart at that noise.)
  calib::SimRecordingOptions drive;
  drive.path = calib::SimRecordingOptions::Path::kDrive;
  drive.revolutions = 600;
  drive.seed = 11;
  drive.sigma = 30 * kArcsec;
  CalRun bad = Calibrate(drive, pert, co, kHeld, calib::RecordingOptions::Motion::kMoving);
  ASSERT_TRUE(bad.prepare_error.empty()) << bad.prepare_error;
  EXPECT_EQ(bad.res.status, CalibrationStatus::kModelMismatch) << bad.res.message;
  EXPECT_NE(bad.res.message.find("max_outlier_fraction"), std::string::npos) << bad.res.message;
}

// The motion refits are a fixed-point iteration; on a circle at constant
// tilt, turning one way, it converges slowly towards values several sigma
// off (the held motion and the planes trade off). The calibration says so
// rather than returning them; the tilted drive settles in 4 refits.
TEST(Calibrate, MotionRefitsThatDoNotSettleAreNotConverged) {
  calib::SimRecordingOptions so;
  so.path = calib::SimRecordingOptions::Path::kTrajectory;
  so.trajectory = CircleWeave{};
  so.revolutions = 600;  // 20 s
  so.seed = 4;
  calib::Perturbation pert;
  pert.seed = 4;
  CalibrationOptions co;
  co.estimate_planes = true;
  CalRun r = Calibrate(so, pert, co, kHeld, calib::RecordingOptions::Motion::kMoving);
  ASSERT_TRUE(r.prepare_error.empty()) << r.prepare_error;
  EXPECT_EQ(r.res.status, CalibrationStatus::kNotConverged) << r.res.message;
  EXPECT_EQ(r.res.refit_count, co.max_twist_refits);
  EXPECT_GT(r.res.refit_to_go_sigma, co.refit_tolerance_sigma);
  EXPECT_NE(r.res.message.find("have not settled"), std::string::npos) << r.res.message;
  std::printf("circle: %d refits, last %.3f sigma at rate %.2f, %.2f sigma to go\n", r.res.refit_count,
              r.res.refit_last_sigma, r.res.refit_rate, r.res.refit_to_go_sigma);
}

// The starting-pose screen compares each revolution with the median of its
// neighbours and itself: at 1 m/s (33 mm per revolution, more than the
// 20 mm screen) the neighbours' median alone was the next revolution's
// position and every revolution was screened out.
TEST(Calibrate, FastDriveKeepsItsStartingPoses) {
  calib::SimRecordingOptions so;
  so.path = calib::SimRecordingOptions::Path::kTrajectory;
  CircleWeave path;
  path.speed = 1.0;
  so.trajectory = path;
  so.revolutions = 150;
  so.seed = 5;
  const Config& truth = test::ReferenceConfig();
  const auto revs = calib::SimulateRecording(truth.transmitters[0].calib, truth.landmarks, so);
  calib::Perturbation pert;
  pert.seed = 5;
  const Config start = calib::PerturbedConfig(truth, kHeld, pert);
  calib::CalibrationInput in;
  calib::RecordingSummary rs;
  std::string err;
  ASSERT_TRUE(PrepareMoving(revs, start, "fast.csv", &in, &rs, &err)) << err;
  std::printf("1 m/s: %d of %d revolutions used, %d screened\n", rs.revolutions_used, rs.revolutions_read,
              rs.start_pose_outliers);
  // Left out: 2 at each end (one-sided neighbours, 3 revolutions' travel
  // off) and the odd wrong chain pose (seed 5: 3, 37-43 mm off). Before the
  // fix: all 150.
  EXPECT_GE(rs.revolutions_used, 135);
  EXPECT_LE(rs.start_pose_outliers, 10);
}

// Sigma honesty: the landmark NEES (3 dof each) averaged over seeds and the
// three estimated landmarks, planes estimated too.
TEST(Calibrate, LandmarkSigmaIsHonest) {
  double nees = 0;
  int n = 0;
  const Config& truth = test::ReferenceConfig();
  for (uint64_t seed = 1; seed <= 10; ++seed) {
    calib::Perturbation pert;
    pert.seed = seed;
    CalibrationOptions co;
    co.estimate_planes = true;
    CalRun r = Calibrate(Stations(100 + seed, 10, 15), pert, co);
    ASSERT_EQ(r.res.status, CalibrationStatus::kOk) << r.res.message << r.prepare_error;
    for (const auto& e : r.res.landmarks) {
      if (e.role == calib::LandmarkEstimate::Role::kFixed) continue;
      const Vec3 err = e.estimate - truth.landmarks.Find(e.id)->p;
      nees += err.dot(e.cov.ldlt().solve(err));
      ++n;
    }
  }
  ASSERT_EQ(n, 30);
  std::printf("landmark NEES over 10 seeds x 3 landmarks: %.3f (dimension 3)\n", nees / n);
  // chi2 with 90 dof over 30: mean 3, sd 0.45; the issue asks within 30 %.
  EXPECT_GT(nees / n, 3 * 0.7);
  EXPECT_LT(nees / n, 3 * 1.3);
}

TEST(Calibrate, GaugeNotFixedSaysWhatIsMissing) {
  calib::Perturbation pert;
  pert.planes = false;
  CalRun r = Calibrate(Stations(3, 6, 12), pert, CalibrationOptions{}, {1, 6});
  ASSERT_TRUE(r.prepare_error.empty()) << r.prepare_error;
  EXPECT_EQ(r.res.status, CalibrationStatus::kGaugeNotFixed);
  EXPECT_NE(r.res.message.find("2 landmark(s)"), std::string::npos) << r.res.message;
  EXPECT_NE(r.res.message.find("at least 3"), std::string::npos) << r.res.message;
  // 2 held and a known distance: the rotation about their line is still free.
  calib::CalibrationInput in = r.in;
  in.distances.push_back({1, 6, (in.landmarks.Find(1)->p - in.landmarks.Find(6)->p).norm(), 1e-4});
  const auto res2 = calib::Calibrate(in, CalibrationOptions{});
  EXPECT_EQ(res2.status, CalibrationStatus::kGaugeNotFixed);
  EXPECT_NE(res2.message.find("rotation about the line"), std::string::npos) << res2.message;
  // Held but collinear: 2, 3, 4 lie within 10 mm of one line.
  CalRun c = Calibrate(Stations(3, 6, 12), pert, CalibrationOptions{}, {2, 3, 4});
  EXPECT_EQ(c.res.status, CalibrationStatus::kGaugeNotFixed);
  EXPECT_NE(c.res.message.find("collinear"), std::string::npos) << c.res.message;
  // A prior with a stated sigma counts as held: 1, 6 fixed and 3 approximate
  // with 0.5 mm, its start (the prior's centre) within that of the truth.
  const Config& truth = test::ReferenceConfig();
  calib::CalibrationInput in3 = r.in;
  in3.survey[3].kind = LandmarkSurvey::Kind::kApproximate;
  in3.survey[3].has_sigma = true;
  in3.survey[3].sigma = Vec3::Constant(0.5e-3);
  LandmarkMap with_prior;
  for (Landmark l : in3.landmarks.all()) {
    if (l.id == 3) l.p = truth.landmarks.Find(3)->p + Vec3(0.3e-3, -0.2e-3, 0.1e-3);
    with_prior.Add(l);
  }
  in3.landmarks = with_prior;
  const auto res3 = calib::Calibrate(in3, CalibrationOptions{});
  EXPECT_EQ(res3.status, CalibrationStatus::kOk) << res3.message;
  // The same prior centred 20 mm off (the perturbed start) contradicts the
  // hits: the adjustment converges, but to residuals no noise explains.
  calib::CalibrationInput in4 = r.in;
  in4.survey[3] = in3.survey[3];
  ASSERT_GT((in4.landmarks.Find(3)->p - truth.landmarks.Find(3)->p).norm(), 5e-3);
  const auto res4 = calib::Calibrate(in4, CalibrationOptions{});
  EXPECT_EQ(res4.status, CalibrationStatus::kModelMismatch) << res4.message;
  EXPECT_NE(res4.message.find("max_chi2_per_dof"), std::string::npos) << res4.message;
}

TEST(Calibrate, OnePositionOnlyIsInsufficientExcitation) {
  calib::Perturbation pert;
  pert.planes = false;
  CalRun r = Calibrate(Stations(5, 1, 200), pert, CalibrationOptions{});
  ASSERT_TRUE(r.prepare_error.empty()) << r.prepare_error;
  EXPECT_EQ(r.res.status, CalibrationStatus::kInsufficientExcitation);
  EXPECT_NE(r.res.message.find("does not determine"), std::string::npos) << r.res.message;
  EXPECT_NE(r.res.message.find("translation: the transmitter stayed at one position"), std::string::npos) << r.res.message;
  // The landmarks' depths are what is missing.
  EXPECT_NE(r.res.message.find("landmark 2 along"), std::string::npos) << r.res.message;
  EXPECT_NE(r.res.message.find("rotation: the transmitter never turned"), std::string::npos) << r.res.message;
}

// Translation alone (stations at several positions, all with the same
// orientation) determines the landmarks and the planes for this layout: the
// rotor sweeps every azimuth, so 'no rotation' of the transmitter is no
// degeneracy here (measured; the check is the information matrix's rank).
TEST(Calibrate, NoRotationStillDeterminesThisLayout) {
  const Config& truth = test::ReferenceConfig();
  SimOptions so;
  so.seed = 9;
  Simulator sim(truth.transmitters[0].calib, truth.landmarks, so);
  std::mt19937_64 rng(4);
  std::vector<TimedRevolution> revs;
  const int64_t period = static_cast<int64_t>(std::llround(PeriodNs(truth.transmitters[0].calib.omega)));
  int64_t t0 = so.start_ns, sweep = 0;
  for (int s = 0; s < 8; ++s) {
    Pose p = RandomPose(rng, Volume{}, 0.0);
    p.C = Mat3::Identity();
    for (int k = 0; k < 12; ++k, ++sweep, t0 += period) {
      auto rv = sim.Revolution(sweep, t0, [&](double) { return p; });
      revs.push_back({rv.transmitter_id, rv.sweep, rv.hits, static_cast<int>(sweep) + 2});
    }
    t0 += 100 * period;
  }
  calib::Perturbation pert;
  const Config start = calib::PerturbedConfig(truth, kHeld, pert);
  calib::CalibrationInput in;
  calib::RecordingSummary rs;
  std::string err;
  calib::RecordingOptions ro;
  ro.min_station_revolutions = 5;
  ASSERT_TRUE(calib::PrepareRecording(revs, start, test::Plugins(), ro, "norot.csv", &in, &rs, &err)) << err;
  CalibrationOptions co;
  co.estimate_planes = true;
  const auto res = calib::Calibrate(in, co);
  ASSERT_EQ(res.status, CalibrationStatus::kOk) << res.message;
  std::printf("no rotation, planes estimated: smallest eigenvalue ratio %.2g\n", res.min_eigen_ratio);
  for (const auto& e : res.landmarks)
    for (int k = 0; k < 3 && e.role != calib::LandmarkEstimate::Role::kFixed; ++k)
      EXPECT_LT(std::fabs(e.estimate[k] - truth.landmarks.Find(e.id)->p[k]), 5 * std::sqrt(e.cov(k, k)));
}

TEST(Calibrate, OutlierHitsAreReportedAndDoNotMoveLandmarks) {
  calib::Perturbation pert;
  CalibrationOptions co;
  co.estimate_planes = true;
  std::vector<TimedRevolution> revs;
  CalRun clean = Calibrate(Stations(21, 12, 20), pert, co, kHeld, calib::RecordingOptions::Motion::kStations, &revs);
  ASSERT_EQ(clean.res.status, CalibrationStatus::kOk) << clean.res.message;
  // The same recording with gross errors on a few plane-2 times of receiver 4
  // (+2 us: 78 arcsec of rotor angle, 39 sigma) and all of revolution 45 (mid-station).
  const int64_t bad = 2000;
  int injected = 0;
  for (size_t i = 0; i < revs.size(); i += 13)
    for (auto& h : revs[i].hits)
      if (h.receiver_id == 4) {
        h.t2 += bad;
        ++injected;
      }
  for (auto& h : revs[45].hits) {
    h.t1 -= 3 * bad;
    h.t2 += 3 * bad;
  }
  calib::CalibrationInput in;
  calib::RecordingSummary rs;
  std::string err;
  ASSERT_TRUE(calib::PrepareRecording(revs, clean.start, test::Plugins(), {}, "outliers.csv", &in, &rs, &err)) << err;
  const auto res = calib::Calibrate(in, co);
  ASSERT_EQ(res.status, CalibrationStatus::kOk) << res.message;
  int rx4 = 0;
  for (const auto& o : res.outliers) rx4 += o.receiver_id == 4 && o.plane == 2;
  EXPECT_GE(rx4, injected - 1);  // revolution 45 has receiver 4 too
  EXPECT_GE(static_cast<int>(res.outliers.size()), injected + 10);
  ASSERT_EQ(res.rejected_revolutions.size(), 1u);
  EXPECT_EQ(res.rejected_revolutions[0], revs[45].sweep);
  for (const auto& e : res.landmarks) {
    if (e.role == calib::LandmarkEstimate::Role::kFixed) continue;
    const auto* c = clean.res.Find(e.id);
    for (int k = 0; k < 3; ++k)
      EXPECT_LT(std::fabs(e.estimate[k] - c->estimate[k]), std::sqrt(c->cov(k, k))) << "landmark " << e.id << " axis " << k;
  }
}

TEST(Calibrate, WritesAConfigurationThatLoads) {
  calib::Perturbation pert;
  CalibrationOptions co;
  co.estimate_planes = true;
  CalRun r = Calibrate(Stations(31, 10, 15), pert, co);
  ASSERT_EQ(r.res.status, CalibrationStatus::kOk) << r.res.message;
  std::ifstream f(std::string(LPS_SOURCE_DIR) + "/config/lps.yaml");
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string yaml = calib::UpdatedConfigYaml(ss.str(), 1, r.res);
  const Config c = ParseConfig(yaml, "<calibrated>");
  for (const auto& e : r.res.landmarks) {
    const Vec3 p = c.landmarks.Find(e.id)->p;
    EXPECT_LT((p - e.estimate).norm(), 1e-7);
    const auto& s = c.landmark_survey.at(e.id);
    if (e.role == calib::LandmarkEstimate::Role::kFixed) {
      EXPECT_EQ(s.kind, LandmarkSurvey::Kind::kFixed);
    } else {
      EXPECT_EQ(s.kind, LandmarkSurvey::Kind::kApproximate);
      ASSERT_TRUE(s.has_sigma);
      EXPECT_NEAR(s.sigma.x(), std::sqrt(e.cov(0, 0)), 1e-8);
    }
  }
  for (int m = 0; m < 2; ++m) {
    EXPECT_LT(NormalAngle(c.transmitters[0].calib.planes[m], r.res.planes[m].estimate), 0.01 * kArcsec);
    EXPECT_NEAR(c.transmitters[0].calib.planes[m].d, r.res.planes[m].estimate.d, 1e-9);
  }
  const std::string md = calib::MarkdownReport(r.in, r.res, "lps_calibrate test");
  EXPECT_NE(md.find("| 2 | free |"), std::string::npos) << md;
  EXPECT_NE(md.find("## Planes"), std::string::npos);
  const std::string js = calib::JsonReport(r.in, r.res, "lps_calibrate test");
  EXPECT_NE(js.find("\"status\": \"OK\""), std::string::npos);
  EXPECT_NE(js.find("\"sigma_mm\""), std::string::npos);
}

TEST(Calibrate, RecordingOfAnotherTransmitterIsAnError) {
  const Config& truth = test::ReferenceConfig();
  auto revs = calib::SimulateRecording(truth.transmitters[0].calib, truth.landmarks, Stations(2, 2, 12));
  revs[5].transmitter_id = 7;
  calib::CalibrationInput in;
  calib::RecordingSummary rs;
  std::string err;
  EXPECT_FALSE(calib::PrepareRecording(revs, truth, test::Plugins(), {}, "rec.csv", &in, &rs, &err));
  EXPECT_NE(err.find("rec.csv:" + std::to_string(revs[5].first_line) + ": transmitter_id: 7"), std::string::npos) << err;
  revs[5].transmitter_id = 1;
  revs[6].hits[0].receiver_id = 42;
  EXPECT_FALSE(calib::PrepareRecording(revs, truth, test::Plugins(), {}, "rec.csv", &in, &rs, &err));
  EXPECT_NE(err.find("receiver_id: 42 is not a landmark"), std::string::npos) << err;
}

TEST(Calibrate, NothingToEstimateAndBadOptions) {
  const Config& truth = test::ReferenceConfig();
  auto revs = calib::SimulateRecording(truth.transmitters[0].calib, truth.landmarks, Stations(2, 4, 12));
  calib::CalibrationInput in;
  calib::RecordingSummary rs;
  std::string err;
  ASSERT_TRUE(calib::PrepareRecording(revs, truth, test::Plugins(), {}, "rec.csv", &in, &rs, &err)) << err;
  const auto r = calib::Calibrate(in, CalibrationOptions{});
  EXPECT_EQ(r.status, CalibrationStatus::kInvalidInput);
  EXPECT_NE(r.message.find("nothing to estimate"), std::string::npos) << r.message;
  CalibrationOptions bad;
  bad.loss_scale = 0;
  EXPECT_EQ(calib::Calibrate(in, bad).status, CalibrationStatus::kInvalidInput);
}

// A receiver with no coordinates (survey: unknown) is
// located from a 2-minute drive (3600 revolutions, sigma 2"): triangulated
// from the starting poses (solved without it), then adjusted with the rest.
Config WithUnknown(const Config& truth, int id) {
  Config c = truth;
  LandmarkMap m;
  for (const auto& l : truth.landmarks.all())
    if (l.id != id) m.Add(l);
  c.landmarks = m;
  c.unsurveyed = {id};
  c.landmark_survey[id] = LandmarkSurvey();
  c.landmark_survey[id].kind = LandmarkSurvey::Kind::kUnknown;
  return c;
}

TEST(CalibrateNewReceiver, LocatedFromATwoMinuteDrive) {
  const Config& truth = test::ReferenceConfig();
  calib::SimRecordingOptions so;
  so.path = calib::SimRecordingOptions::Path::kDrive;
  so.revolutions = 3600;
  so.seed = 21;
  const auto revs = calib::SimulateRecording(truth.transmitters[0].calib, truth.landmarks, so);
  const Config start = WithUnknown(truth, 5);
  calib::CalibrationInput in;
  calib::RecordingSummary rs;
  std::string err;
  ASSERT_TRUE(PrepareMoving(revs, start, "drive.csv", &in, &rs, &err)) << err;
  ASSERT_EQ(in.located, std::vector<int>{5});
  const Vec3 t5 = truth.landmarks.Find(5)->p;
  const Vec3 tri = in.landmarks.Find(5)->p;
  std::printf("landmark 5 triangulated %.3f mm from the truth\n", 1e3 * (tri - t5).norm());
  EXPECT_LT((tri - t5).norm(), 5e-3);  // a starting value: the lines from single-revolution poses
  CalibrationOptions co;
  const CalibrationResult r = calib::Calibrate(in, co);
  ASSERT_EQ(r.status, CalibrationStatus::kOk) << r.message;
  const calib::LandmarkEstimate* e = r.Find(5);
  ASSERT_TRUE(e);
  EXPECT_EQ(e->role, calib::LandmarkEstimate::Role::kLocated);
  const Vec3 err5 = e->estimate - t5;
  std::printf("landmark 5 located: error %.4f mm (%.4f %.4f %.4f), sigma %.4f %.4f %.4f mm\n", 1e3 * err5.norm(),
              1e3 * err5.x(), 1e3 * err5.y(), 1e3 * err5.z(), 1e3 * std::sqrt(e->cov(0, 0)),
              1e3 * std::sqrt(e->cov(1, 1)), 1e3 * std::sqrt(e->cov(2, 2)));
  EXPECT_LT(err5.norm(), 0.2e-3);
  for (int k = 0; k < 3; ++k) {
    EXPECT_GT(e->cov(k, k), 0);
    EXPECT_LT(std::fabs(err5[k]), 5 * std::sqrt(e->cov(k, k))) << k;
  }
  // The updated configuration gives it coordinates and a sigma, and loads.
  std::ifstream f(std::string(LPS_SOURCE_DIR) + "/config/lps.yaml");
  std::stringstream ss;
  ss << f.rdbuf();
  std::string yaml = ss.str();
  const std::string line5 = "{id: 5, x: 4.719113, y: 5.831355, z: 2.150470}";
  ASSERT_NE(yaml.find(line5), std::string::npos);
  yaml.replace(yaml.find(line5), line5.size(), "{id: 5, survey: unknown}");
  const Config parsed = ParseConfig(yaml, "new.yaml");
  EXPECT_FALSE(parsed.landmarks.Find(5));
  EXPECT_EQ(parsed.unsurveyed, std::vector<int>{5});
  const Config out = ParseConfig(calib::UpdatedConfigYaml(yaml, 1, r), "<calibrated>");
  ASSERT_TRUE(out.landmarks.Find(5));
  EXPECT_LT((out.landmarks.Find(5)->p - e->estimate).norm(), 1e-7);
  EXPECT_TRUE(out.landmark_survey.at(5).has_sigma);
  EXPECT_NE(calib::MarkdownReport(in, r, "test").find("| 5 | located |"), std::string::npos);
}

TEST(CalibrateNewReceiver, ClearErrors) {
  const Config& truth = test::ReferenceConfig();
  // A receiver in the recording that the configuration does not have: an
  // error naming the line and what to add.
  calib::SimRecordingOptions so = Stations(3, 4, 10);
  const auto revs = calib::SimulateRecording(truth.transmitters[0].calib, truth.landmarks, so);
  Config missing = WithUnknown(truth, 5);
  missing.unsurveyed.clear();
  missing.landmark_survey.erase(5);
  calib::RecordingOptions ro;
  calib::CalibrationInput in;
  calib::RecordingSummary rs;
  std::string err;
  EXPECT_FALSE(calib::PrepareRecording(revs, missing, test::Plugins(), ro, "rec.csv", &in, &rs, &err));
  EXPECT_NE(err.find("rec.csv:"), std::string::npos) << err;
  EXPECT_NE(err.find("receiver_id: 5 is not a landmark"), std::string::npos) << err;
  EXPECT_NE(err.find("{id: 5, survey: unknown}"), std::string::npos) << err;
  // Seen from one station only: its lines of sight all meet at the
  // transmitter, the distance along them is not measured.
  const auto one = calib::SimulateRecording(truth.transmitters[0].calib, truth.landmarks, Stations(3, 1, 20));
  EXPECT_FALSE(calib::PrepareRecording(one, WithUnknown(truth, 5), test::Plugins(), ro, "one.csv", &in, &rs, &err));
  EXPECT_NE(err.find("landmark 5 (survey: unknown)"), std::string::npos) << err;
  EXPECT_NE(err.find("parallel"), std::string::npos) << err;
  // Coordinates with survey: unknown are a configuration error.
  std::ifstream f(std::string(LPS_SOURCE_DIR) + "/config/lps.yaml");
  std::stringstream ss;
  ss << f.rdbuf();
  std::string yaml = ss.str();
  const std::string line5 = "{id: 5, x: 4.719113, y: 5.831355, z: 2.150470}";
  yaml.replace(yaml.find(line5), line5.size(), "{id: 5, x: 4.7, survey: unknown}");
  try {
    ParseConfig(yaml, "bad.yaml");
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.yaml:70: landmarks[4].x: a landmark with survey: unknown has no coordinates"),
              std::string::npos)
        << e.what();
  }
}

TEST(CalibrateConfig, SurveyFieldsParseWithFileLineField) {
  const std::string head =
      "transmitters:\n  - id: 1\n    rev_per_s: 30\n    planes:\n      - {a: 0, b: -0.79452674, c: 0.60722917, d: 0}\n"
      "      - {a: -0.81989998, b: 0.00766409, c: 0.57245549, d: 0.0027458, sigma_normal_arcsec: 0.3, sigma_d_mm: 0.01}\n"
      "    chain: [closed_form_3pt]\nlandmarks:\n";
  const Config c = ParseConfig(head +
                                   "  - {id: 1, x: 1, y: 2, z: 3}\n"
                                   "  - {id: 2, x: 1, y: 2, z: 3, survey: approximate}\n"
                                   "  - {id: 3, x: 1, y: 2, z: 3, survey: approximate, sigma_mm: 2}\n"
                                   "  - {id: 4, x: 1, y: 2, z: 3, survey: approximate, sigma_mm: [1, 2, 3]}\n",
                               "t.yaml");
  EXPECT_EQ(c.landmark_survey.at(1).kind, LandmarkSurvey::Kind::kFixed);
  EXPECT_EQ(c.landmark_survey.at(2).kind, LandmarkSurvey::Kind::kApproximate);
  EXPECT_FALSE(c.landmark_survey.at(2).has_sigma);
  EXPECT_EQ(c.landmark_survey.at(3).sigma, Vec3::Constant(2e-3));
  EXPECT_EQ(c.landmark_survey.at(4).sigma, Vec3(1e-3, 2e-3, 3e-3));
  auto err = [&](const std::string& lm) {
    try {
      ParseConfig(head + lm, "t.yaml");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(err("  - {id: 1, x: 1, y: 2, z: 3, survey: roughly}\n"),
            "t.yaml:9: landmarks[0].survey: expected fixed, approximate or unknown, got 'roughly'");
  EXPECT_EQ(err("  - {id: 1, x: 1, y: 2, z: 3, sigma_mm: 1}\n"),
            "t.yaml:9: landmarks[0].sigma_mm: a sigma needs survey: approximate (a fixed landmark is exact, an unknown one has none)");
  EXPECT_EQ(err("  - {id: 1, x: 1, y: 2, z: 3, survey: approximate, sigma_mm: -1}\n"),
            "t.yaml:9: landmarks[0].sigma_mm: must be > 0");
  EXPECT_EQ(err("  - {id: 1, x: 1, y: 2, z: 3, survey: approximate, sigma_mm: [1, 2]}\n"),
            "t.yaml:9: landmarks[0].sigma_mm: expected one number or [sx, sy, sz] in millimetres");
}

}  // namespace
}  // namespace lps
