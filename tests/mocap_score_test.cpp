// Scoring estimated trajectories against motion capture (bench/lighthouse):
// the clock, frame and lever-arm alignment, the interpolation rule, NEES,
// jitter, refusals, the plot, and the .npy reader.
//
// The synthetic recording: 120 s of motion capture at 300 Hz of a deck that
// hovers at four points and flies circles between them (three runs of 3.75
// to 6.25 turns at up to ~1 m/s, rotating: yaw follows the path, roll and
// pitch wobble with it), seen in another frame (known R, t)
// through a known lever arm, on a clock 1.01 times the log clock's rate and
// 12345.678 ms ahead of it; poses at ~100 Hz on the log clock from 2 s before
// the markers switch on to 3 s after they switch off, with noise drawn from a
// time-varying anisotropic covariance reported with each pose; 3 % of the
// poses not OK (and far off); single-frame mocap glitches and a 2 s stretch
// with the markers unseen (NaN rows). Fixed seeds throughout.
#include "mocap_score.h"
#include "npy.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

namespace lps::bench {
namespace {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
constexpr double kPi = std::numbers::pi;

constexpr double kOffsetMs = 12345.678;  // t_mocap_ms = kOffsetMs + kScale * t_log_ms
constexpr double kScale = 1.01;
constexpr double kMocapT0 = 42650.0;     // mocap time of the first frame with markers seen, ms
constexpr double kFrameMs = 1000.0 / 300;
constexpr int kFrames = 36001;           // 120 s
constexpr double kGap0 = 60, kGap1 = 62; // markers unseen (s since the first frame)
constexpr double kMocapSigma = 0.0002;   // per axis, m (the ScoreOptions default)
constexpr int kSingleGlitches = 8;

Mat3 TrueR() { return Eigen::AngleAxisd(0.7, Vec3(0.2, -0.5, 0.84).normalized()).toRotationMatrix(); }
Vec3 TrueT() { return Vec3(1.2, -0.4, 2.1); }
Vec3 TrueLever() { return Vec3(0.01, -0.02, 0.03); }

struct Truth {
  Vec3 x;  // deck centre, LPS frame
  Mat3 C;  // body -> LPS
};

// The deck's motion at tau (s since the first mocap frame): hovering on
// [.., 5], [35, 40], [75, 80], [115, ..], flying circles in between. Each
// run's progress u goes smoothly (zero speed at both ends) through a number
// of turns that is not whole, so the four hover points differ; height and
// the roll/pitch wobble vanish at both ends of a run, and yaw follows the
// path, so that position and orientation are continuous and still while
// hovering.
Truth Motion(double tau) {
  struct Run {
    double t0, t1, radius, turns, height;
  };
  static const Run runs[] = {{5, 35, 0.5, 4.5, 0.2}, {40, 75, 0.3, 6.25, -0.15}, {80, 115, 0.8, 3.75, 0.25}};
  Vec3 x(0.5, 0.2, 1.0);  // hover point before the run
  double phase = 0;       // angle of x on the run's circle, and the yaw there
  Truth tr;
  for (const auto& r : runs) {
    const Vec3 c = x - r.radius * Vec3(std::cos(phase), std::sin(phase), 0);
    const double U = 2 * kPi * r.turns;
    const double f = std::clamp((tau - r.t0) / (r.t1 - r.t0), 0.0, 1.0);
    const double u = U * (f - std::sin(2 * kPi * f) / (2 * kPi));
    const double w = std::sin(kPi * f);
    auto at = [&](double uu, double ww) -> Vec3 {
      return c + Vec3(r.radius * std::cos(phase + uu), r.radius * std::sin(phase + uu),
                      r.height * ww * ww + 0.1 * std::sin(3 * uu) * ww);
    };
    if (tau < r.t0) break;
    if (tau <= r.t1) {
      tr.x = at(u, w);
      const double yaw = phase + u, pitch = 0.25 * std::sin(2 * u + 1) * w, roll = 0.35 * std::sin(3 * u) * w;
      tr.C = (Eigen::AngleAxisd(yaw, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitY()) *
              Eigen::AngleAxisd(roll, Vec3::UnitX()))
                 .toRotationMatrix();
      return tr;
    }
    x = at(U, 0);
    phase += U;
  }
  tr.x = x;
  tr.C = Eigen::AngleAxisd(phase, Vec3::UnitZ()).toRotationMatrix();
  return tr;
}
bool Paused(double tau) {
  return tau < 5 || (tau > 35 && tau < 40) || (tau > 75 && tau < 80) || tau > 115;
}

struct DataOptions {
  Vec3 lever = TrueLever();
  bool burst = false;  // a marker swap: 5 consecutive frames 3.6 cm off
};

struct Data {
  std::vector<EstimatedPose> est;
  std::vector<MocapSample> mocap;
  int64_t on_us = 0, off_us = 0;
  std::vector<double> tau;   // per pose: true time, s since the first mocap frame
  std::vector<Vec3> noise;   // per pose: injected position noise (LPS frame)
  std::vector<Vec3> mocap_noise;  // per frame: injected mocap noise (mocap frame)
  double gap_last_before_ms = 0, gap_first_after_ms = 0;  // mocap frames bounding the NaN stretch
};

double LogMsToTau(double t_log_ms) { return (kOffsetMs + kScale * t_log_ms - kMocapT0) / 1000.0; }

Data MakeData(const DataOptions& d) {
  Data out;
  std::mt19937_64 rng(20240611);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u01(0, 1);
  const Mat3 R = TrueR();
  const Vec3 t = TrueT();

  // Motion capture.
  std::vector<int> glitch_at;
  for (int k = 0; k < kSingleGlitches; ++k) glitch_at.push_back(1500 + k * 4300 + static_cast<int>(u01(rng) * 100));
  const int burst_at = 27000;
  out.mocap.resize(kFrames);
  for (int k = 0; k < kFrames; ++k) {
    const double tau = k * kFrameMs / 1000.0;
    const Truth tr = Motion(tau);
    MocapSample& s = out.mocap[k];
    s.t_ms = kMocapT0 + k * kFrameMs;
    out.mocap_noise.push_back(kMocapSigma * Vec3(g(rng), g(rng), g(rng)));
    s.p = R * (tr.x + tr.C * d.lever) + t + out.mocap_noise.back();
    if (tau >= kGap0 && tau < kGap1) s.p.setConstant(std::numeric_limits<double>::quiet_NaN());
    if (tau < kGap0) out.gap_last_before_ms = s.t_ms;
    if (tau >= kGap1 && out.gap_first_after_ms == 0) out.gap_first_after_ms = s.t_ms;
  }
  for (int k : glitch_at) {
    const Vec3 dir = Vec3(g(rng), g(rng), g(rng)).normalized();
    out.mocap[k].p += (0.05 + 0.45 * u01(rng)) * dir;  // 5 to 50 cm
  }
  if (d.burst)
    for (int k = burst_at; k < burst_at + 5; ++k) out.mocap[k].p += Vec3(0.03, 0, -0.02);

  // LED events: the log times of the first and last frames, as logged (a
  // few ms late and early).
  const double last_ms = kMocapT0 + (kFrames - 1) * kFrameMs;
  out.on_us = static_cast<int64_t>(std::llround((kMocapT0 - kOffsetMs) / kScale * 1000)) + 2500;
  out.off_us = static_cast<int64_t>(std::llround((last_ms - kOffsetMs) / kScale * 1000)) - 1800;

  // Poses: every 10 ms of log time (+-0.3 ms), from 2 s before marker-on.
  const int64_t t_start_us = out.on_us - 2000000;
  for (int i = 0; i < 12600; ++i) {
    EstimatedPose e;
    e.t_us = t_start_us + 10000LL * i + static_cast<int64_t>(std::llround((u01(rng) - 0.5) * 600));
    const double tau = LogMsToTau(static_cast<double>(e.t_us) / 1000.0);
    const Truth tr = Motion(tau);
    const Vec3 sig = 1e-3 * Vec3(0.5, 0.75, 1.5).cwiseProduct(Vec3(1 + 0.5 * std::sin(tau / 7),
                                                                  1 + 0.5 * std::sin(tau / 7 + 1),
                                                                  1 + 0.5 * std::sin(tau / 7 + 2)));
    const Mat3 Q = Eigen::AngleAxisd(tau / 20, Vec3(1, 1, 1).normalized()).toRotationMatrix();
    const Vec3 n = Q * sig.cwiseProduct(Vec3(g(rng), g(rng), g(rng)));
    e.cov_p = Q * sig.cwiseAbs2().asDiagonal() * Q.transpose();
    e.C = tr.C;
    e.p = tr.x + n;
    e.ok = u01(rng) > 0.03;
    if (!e.ok) e.p += Vec3(0.5, -0.3, 0.2);  // what a failed solve might report
    out.est.push_back(e);
    out.tau.push_back(tau);
    out.noise.push_back(n);
  }
  return out;
}

const Data& Main() {
  static const Data d = MakeData({});
  return d;
}
const Data& WithBurst() {
  static const Data d = [] {
    DataOptions o;
    o.burst = true;
    return MakeData(o);
  }();
  return d;
}

double AngleBetween(const Mat3& A, const Mat3& B) { return Eigen::AngleAxisd(A.transpose() * B).angle(); }

// What the error of pose i is made of, in the mocap frame: the mocap noise
// interpolated at the pose's true time minus the pose's noise, R n_i.
Vec3 InjectedError(const Data& d, int i, double* w = nullptr) {
  const double f = d.tau[i] * 1000 / kFrameMs;
  const int k = std::clamp(static_cast<int>(std::floor(f)), 0, kFrames - 2);
  const double wk = f - k;
  if (w) *w = wk;
  return (1 - wk) * d.mocap_noise[k] + wk * d.mocap_noise[k + 1] - TrueR() * d.noise[i];
}

// Mean |injected error| and its RMS over the given poses, mm.
void InjectedStats(const Data& d, const std::vector<int>& idx, double* mean, double* rms) {
  double s = 0, s2 = 0;
  for (int i : idx) {
    const Vec3 e = InjectedError(d, i);
    s += e.norm(), s2 += e.squaredNorm();
  }
  *mean = 1e3 * s / static_cast<double>(idx.size());
  *rms = 1e3 * std::sqrt(s2 / static_cast<double>(idx.size()));
}

// The expected NEES over the given poses when their covariance is reported
// `factor` times too large: the mean of tr(S^-1 (R P R^T + V)) with S =
// factor R P R^T + V, V the interpolated mocap variance (3 when factor = 1).
double ExpectedNees(const Data& d, const std::vector<int>& idx, double factor) {
  double sum = 0;
  for (int i : idx) {
    double w;
    InjectedError(d, i, &w);
    const Mat3 P = TrueR() * d.est[i].cov_p * TrueR().transpose();
    const Mat3 V = kMocapSigma * kMocapSigma * (w * w + (1 - w) * (1 - w)) * Mat3::Identity();
    sum += (factor * P + V).ldlt().solve(P + V).trace();
  }
  return sum / static_cast<double>(idx.size());
}

TEST(MocapScore, RecoversClockFrameAndLever) {
  const Data& d = Main();
  const ScoreResult r = ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, ScoreOptions{});
  ASSERT_TRUE(r.ok) << r.message;
  std::printf("%s\n", r.message.c_str());
  EXPECT_NEAR(r.offset_ms, kOffsetMs, 0.2);
  EXPECT_NEAR(r.scale, kScale, 1e-5);
  EXPECT_LT((r.lever - TrueLever()).norm(), 1e-3) << r.lever.transpose();
  EXPECT_LT(AngleBetween(r.R, TrueR()), 2e-4);
  EXPECT_LT((r.t - TrueT()).norm(), 1e-3) << r.t.transpose();
  EXPECT_FALSE(r.lever_at_bound);
  // Every single-frame glitch is found (and nothing else: the frames next to
  // a glitch, pulled by it, stay).
  EXPECT_EQ(r.n_mocap_glitches, kSingleGlitches);
  // The errors are the injected ones (the pose's noise and the interpolated
  // mocap noise, ~1.6 mm together) over the same poses, up to the fit's own
  // error: ~0.05 ms of clock at ~1 m/s and ~0.05 mm of lever and
  // translation, a systematic ~0.1 mm per pose that adds in quadrature
  // (under 0.5 %), and the poses next to the 8 dropped glitch frames, which
  // interpolate over two frame periods. 1 % bounds that.
  double mean, rms;
  InjectedStats(d, r.pose_index, &mean, &rms);
  std::printf("injected error over the scored poses: mean %.3f mm, RMS %.3f mm\n", mean, rms);
  EXPECT_NEAR(r.mean_mm, mean, 0.01 * mean);
  EXPECT_NEAR(r.rms_mm, rms, 0.01 * rms);
  EXPECT_GT(r.p95_mm, r.mean_mm);
  EXPECT_GE(r.max_mm, r.p95_mm);
  // Not-OK poses are never scored.
  for (int i : r.pose_index) ASSERT_TRUE(d.est[i].ok) << i;
  ASSERT_EQ(r.t_s.size(), static_cast<size_t>(r.n_scored));
  ASSERT_EQ(r.err_mm.size(), r.t_s.size());
  ASSERT_EQ(r.sigma3_mm.size(), r.t_s.size());
  EXPECT_EQ(r.t_s.front(), 0.0);
  for (size_t k = 1; k < r.t_s.size(); ++k) ASSERT_GT(r.t_s[k], r.t_s[k - 1]);
}

TEST(MocapScore, PosesInTheGapAreNotScored) {
  const Data& d = Main();
  ScoreOptions o;
  const ScoreResult r = ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, o);
  ASSERT_TRUE(r.ok) << r.message;
  auto mocap_ms = [&](int i) { return kMocapT0 + 1000 * d.tau[i]; };
  // Poses in the NaN stretch (between the frames that bound it, 0.5 ms clear
  // of them so that the fitted clock's error cannot matter) are not scored,
  // nor those outside the recording.
  const double last_ms = kMocapT0 + (kFrames - 1) * kFrameMs;
  int in_gap = 0;
  for (int i = 0; i < static_cast<int>(d.est.size()); ++i)
    in_gap += d.est[i].ok && mocap_ms(i) > d.gap_last_before_ms + 0.5 && mocap_ms(i) < d.gap_first_after_ms - 0.5;
  EXPECT_GT(in_gap, 180);  // ~2 s of 100 Hz, 97 % OK
  for (int i : r.pose_index) {
    const double t = mocap_ms(i);
    ASSERT_FALSE(t > d.gap_last_before_ms + 0.5 && t < d.gap_first_after_ms - 0.5) << "pose " << i << " in the gap";
    ASSERT_FALSE(t < kMocapT0 - 0.5 || t > last_ms + 0.5) << "pose " << i << " outside the recording";
  }
  // All the others are (up to the few within 0.5 ms of an edge).
  int expected = 0;
  for (int i = 0; i < static_cast<int>(d.est.size()); ++i) {
    const double t = mocap_ms(i);
    expected += d.est[i].ok && t >= kMocapT0 && t <= last_ms && !(t > d.gap_last_before_ms && t < d.gap_first_after_ms);
  }
  EXPECT_NEAR(static_cast<double>(r.n_scored), expected, 3);
  // With a rule that allows interpolating over 3 s, the same poses are scored
  // across the stretch: the rule is what left them out.
  o.max_interp_gap_ms = 3000;
  const ScoreResult wide = ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, o);
  ASSERT_TRUE(wide.ok) << wide.message;
  EXPECT_NEAR(static_cast<double>(wide.n_scored - r.n_scored), in_gap, 3);
}

TEST(MocapScore, NeesMatchesTheInjectedCovariance) {
  const Data& d = Main();
  const ScoreResult r = ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, ScoreOptions{});
  ASSERT_TRUE(r.ok) << r.message;
  // ~11300 poses: the mean of chi2_3 values has a standard error of
  // sqrt(6 / n) = 0.023, so 0.1 is over 4 standard errors.
  std::printf("NEES mean %.3f, %.4f above 16.266 (honest covariance)\n", r.nees_mean, r.nees_outside_999);
  EXPECT_NEAR(r.nees_mean, 3.0, 0.1);
  EXPECT_LT(r.nees_outside_999, 0.003);  // 0.001 expected, +-0.0003
  for (size_t k = 0; k < r.sigma3_mm.size(); ++k) ASSERT_GT(r.sigma3_mm[k], 0.0);

  // Reported sigmas 4 times too large (covariance x 16): NEES ~ 3 / 16,
  // a little more because the mocap term is not inflated (it matters where
  // the pose's smallest sigma, 0.25 mm, meets mocap's 0.16 mm).
  std::vector<EstimatedPose> inflated = d.est;
  for (auto& e : inflated) e.cov_p *= 16;
  const ScoreResult w = ScoreTrajectory(inflated, d.mocap, d.on_us, d.off_us, ScoreOptions{});
  ASSERT_TRUE(w.ok) << w.message;
  const double expected = ExpectedNees(d, w.pose_index, 16);
  std::printf("NEES mean %.4f (expected %.4f), %.4f above 16.266 (sigma x 4)\n", w.nees_mean, expected,
              w.nees_outside_999);
  EXPECT_GT(expected, 3.0 / 16);
  EXPECT_LT(expected, 3.0 / 16 * 1.1);
  // Standard error ~0.023 / 16 x (1 + the mocap share): 0.006 is 4 of them.
  EXPECT_NEAR(w.nees_mean, expected, 0.006);
  EXPECT_EQ(w.nees_outside_999, 0.0);
  EXPECT_NEAR(ExpectedNees(d, r.pose_index, 1), 3.0, 1e-9);
  // The alignment does not depend on the covariance.
  EXPECT_EQ(w.offset_ms, r.offset_ms);
  EXPECT_EQ(w.mean_mm, r.mean_mm);
}

TEST(MocapScore, GlitchesDoNotDragTheFit) {
  // No glitch rule: the single-frame glitches (5-50 cm) and a 5-frame marker
  // swap stay in the data; the robust fit (outliers and the poses
  // interpolated from the frames next to them left out, Huber loss) keeps
  // the alignment where it was.
  const Data& d = WithBurst();
  ScoreOptions o;
  o.mocap_glitch_m = 0;
  const ScoreResult r = ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, o);
  ASSERT_TRUE(r.ok) << r.message;
  std::printf("%s; fitted %lld\n", r.message.c_str(), static_cast<long long>(r.n_fit));
  EXPECT_EQ(r.n_mocap_glitches, 0);
  EXPECT_NEAR(r.offset_ms, kOffsetMs, 0.2);
  EXPECT_NEAR(r.scale, kScale, 1e-5);
  EXPECT_LT((r.lever - TrueLever()).norm(), 1e-3) << r.lever.transpose();
  EXPECT_LT(AngleBetween(r.R, TrueR()), 2e-4);
  EXPECT_LT((r.t - TrueT()).norm(), 1e-3);
  // The glitches are in the statistics (they are mocap's, but nothing here
  // tells them apart), not in the fit.
  EXPECT_GT(r.max_mm, 20.0);
  EXPECT_LT(r.n_fit, r.n_scored);
  // With the glitch rule the single-frame ones go; the swap's inner frames
  // are not single-frame glitches and stay.
  const ScoreResult f = ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, ScoreOptions{});
  ASSERT_TRUE(f.ok) << f.message;
  EXPECT_GE(f.n_mocap_glitches, kSingleGlitches);
  EXPECT_NEAR(f.offset_ms, kOffsetMs, 0.2);
}

TEST(MocapScore, JitterOverThePauses) {
  const Data& d = Main();
  const ScoreResult r = ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, ScoreOptions{});
  ASSERT_TRUE(r.ok) << r.message;
  // Four pauses of 5 s each (the first and last bounded by the recording),
  // each window a little longer where the runs start and end slowly.
  EXPECT_EQ(r.n_static_windows, 4);
  EXPECT_GT(r.static_s, 19.0);
  EXPECT_LT(r.static_s, 32.0);
  // Expected: RMS of consecutive differences of the injected noise over the
  // pauses' inner parts (the windows' edges move slowly: 0.1 mm per 10 ms at
  // most, against ~3 mm differences). ~1900 pairs: 1.6 % sampling error, and
  // the noise level drifts slowly with time over the windows' extra seconds.
  double s2 = 0;
  int n = 0;
  int prev = -1;
  for (int i = 0; i < static_cast<int>(d.est.size()); ++i) {
    if (!d.est[i].ok) continue;
    if (prev >= 0 && Paused(d.tau[prev]) && Paused(d.tau[i]) && d.tau[prev] > 0.2 && d.tau[i] < 119.8 &&
        std::fabs(d.tau[i] - d.tau[prev]) < 0.1) {
      s2 += (d.noise[i] - d.noise[prev]).squaredNorm();
      ++n;
    }
    prev = i;
  }
  const double expected = 1e3 * std::sqrt(s2 / n);
  std::printf("jitter %.3f mm (injected %.3f mm over %d pairs), mocap %.3f mm over %.1f s in %d windows\n",
              r.jitter_mm, expected, n, r.mocap_jitter_mm, r.static_s, r.n_static_windows);
  EXPECT_NEAR(r.jitter_mm, expected, 0.06 * expected);
  // Mocap: white noise of 0.2 mm per axis, consecutive differences sqrt(2 * 3) * 0.2 mm.
  EXPECT_NEAR(r.mocap_jitter_mm, std::sqrt(6.0) * kMocapSigma * 1e3, 0.03);
}

TEST(MocapScore, ScorePositionsHasNoLeverAndNoNees) {
  // Positions of the marker centroid itself (lever zero): the alignment is
  // recovered without orientation.
  DataOptions opt;
  opt.lever = Vec3::Zero();
  const Data d = MakeData(opt);
  std::vector<EstimatedPose> est = d.est;
  for (auto& e : est) e.C = Mat3::Constant(std::numeric_limits<double>::quiet_NaN());  // ignored
  const ScoreResult r = ScorePositions(est, d.mocap, d.on_us, d.off_us, ScoreOptions{});
  ASSERT_TRUE(r.ok) << r.message;
  std::printf("%s\n", r.message.c_str());
  EXPECT_NEAR(r.offset_ms, kOffsetMs, 0.2);
  EXPECT_NEAR(r.scale, kScale, 1e-5);
  EXPECT_LT(AngleBetween(r.R, TrueR()), 2e-4);
  EXPECT_LT((r.t - TrueT()).norm(), 1e-3);
  EXPECT_EQ(r.lever, Vec3::Zero());
  EXPECT_EQ(r.nees_mean, -1);
  EXPECT_EQ(r.nees_outside_999, -1);
  double mean, rms;
  InjectedStats(d, r.pose_index, &mean, &rms);
  EXPECT_NEAR(r.mean_mm, mean, 0.01 * mean);
  EXPECT_NEAR(r.rms_mm, rms, 0.01 * rms);
  // The deck's positions seen through the 3.7 cm lever arm, scored without
  // it: the lever shows as error.
  const ScoreResult lever = ScorePositions(Main().est, Main().mocap, Main().on_us, Main().off_us, ScoreOptions{});
  ASSERT_TRUE(lever.ok) << lever.message;
  EXPECT_GT(lever.mean_mm, 3 * r.mean_mm);
}

TEST(MocapScore, RefusesBadInput) {
  const Data& d = Main();
  const ScoreOptions o;
  auto refused = [](const ScoreResult& r, const std::string& words) {
    EXPECT_FALSE(r.ok);
    EXPECT_NE(r.message.find(words), std::string::npos) << r.message;
  };
  refused(ScoreTrajectory({}, d.mocap, d.on_us, d.off_us, o), "no estimated poses");
  refused(ScoreTrajectory(d.est, {}, d.on_us, d.off_us, o), "no motion capture samples");
  std::vector<MocapSample> nan = d.mocap;
  for (auto& s : nan) s.p.setConstant(std::numeric_limits<double>::quiet_NaN());
  refused(ScoreTrajectory(d.est, nan, d.on_us, d.off_us, o), "no frames with markers seen");
  refused(ScorePositions(d.est, nan, d.on_us, d.off_us, o), "no frames with markers seen");
  std::vector<EstimatedPose> failed = d.est;
  for (auto& e : failed) e.ok = false;
  refused(ScoreTrajectory(failed, d.mocap, d.on_us, d.off_us, o), "no OK estimated poses");
  // LED events: reversed, before the log, and from another recording (a span
  // that does not match motion capture's).
  refused(ScoreTrajectory(d.est, d.mocap, d.off_us, d.on_us, o), "is not after marker on");
  refused(ScoreTrajectory(d.est, d.mocap, 1000, 2000, o), "not in this log's range");
  refused(ScoreTrajectory(d.est, d.mocap, d.on_us, d.on_us + 60000000, o), "do not belong");
  ScoreOptions bad;
  bad.max_interp_gap_ms = 0;
  refused(ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, bad), "invalid ScoreOptions: max_interp_gap_ms");
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  bad = o;
  bad.refits = 0;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_FALSE(why.empty());
  // Too few poses overlap the motion capture to align.
  std::vector<EstimatedPose> few(d.est.begin() + 300, d.est.begin() + 305);
  refused(ScoreTrajectory(few, d.mocap, d.on_us, d.off_us, o), "no clock offset");
}

// A directory beside the test executable (in the build tree).
std::filesystem::path OutDir() {
  std::error_code ec;
  auto dir = std::filesystem::read_symlink("/proc/self/exe", ec).parent_path() / "mocap_score_test_out";
  std::filesystem::create_directories(dir, ec);
  return dir;
}

TEST(MocapScore, PlotErrorWritesAPng) {
  const Data& d = Main();
  const ScoreResult r = ScoreTrajectory(d.est, d.mocap, d.on_us, d.off_us, ScoreOptions{});
  ASSERT_TRUE(r.ok) << r.message;
  const std::string png = (OutDir() / "error.png").string();
  std::filesystem::remove(png);
  std::string err;
  if (!PlotAvailable()) {
    EXPECT_FALSE(PlotError(r, "synthetic", png, &err));
    EXPECT_NE(err.find("without Cairo"), std::string::npos) << err;
    GTEST_SKIP() << "built without Cairo";
  }
  ASSERT_TRUE(PlotError(r, "synthetic recording: error against motion capture", png, &err)) << err;
  std::ifstream in(png, std::ios::binary);
  char sig[8] = {};
  in.read(sig, 8);
  EXPECT_EQ(std::memcmp(sig, "\x89PNG\r\n\x1a\n", 8), 0);
  EXPECT_GT(std::filesystem::file_size(png), 10000u);
  // Nothing to plot, and an unwritable path.
  EXPECT_FALSE(PlotError(ScoreResult{}, "x", png, &err));
  EXPECT_FALSE(err.empty());
  EXPECT_FALSE(PlotError(r, "x", (OutDir() / "no_such_dir" / "e.png").string(), &err));
  EXPECT_NE(err.find("cannot write"), std::string::npos) << err;
}

// --- .npy ---

// Writes an .npy file per the format: magic, version, header length, the
// header dict padded with spaces to a multiple of 64 bytes and ending in a
// newline, then `data` as is.
void WriteNpy(const std::string& path, int major, const std::string& dict, const std::string& data,
              const std::string& magic = "\x93NUMPY") {
  const size_t len_bytes = major == 1 ? 2 : 4;
  std::string header = dict;
  while ((magic.size() + 2 + len_bytes + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string out = magic;
  out += static_cast<char>(major);
  out += static_cast<char>(0);
  for (size_t i = 0; i < len_bytes; ++i) out += static_cast<char>((header.size() >> (8 * i)) & 0xff);
  out += header + data;
  std::ofstream(path, std::ios::binary).write(out.data(), static_cast<std::streamsize>(out.size()));
}
template <typename T>
std::string Bytes(const std::vector<T>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));  // little-endian host
}
std::string Dict(const std::string& descr, bool fortran, const std::string& shape) {
  return "{'descr': '" + descr + "', 'fortran_order': " + (fortran ? "True" : "False") + ", 'shape': " + shape + ", }";
}

TEST(Npy, ReadsFloat64AndFloat32InEveryVersion) {
  const std::vector<double> v{1.5, -2.25, 3e-7, 4e9, 0, std::numeric_limits<double>::quiet_NaN()};
  const std::vector<float> f{1.5f, -2.25f, 0.1f, 7.0f, 0, -1e-3f};
  const std::string p = (OutDir() / "a.npy").string();
  for (int major : {1, 2, 3}) {
    WriteNpy(p, major, Dict("<f8", false, "(2, 3)"), Bytes(v));
    std::vector<double> data;
    int rows = -1, cols = -1;
    std::string err;
    ASSERT_TRUE(ReadNpy2d(p, &data, &rows, &cols, &err)) << err;
    EXPECT_EQ(rows, 2);
    EXPECT_EQ(cols, 3);
    ASSERT_EQ(data.size(), 6u);
    for (int i = 0; i < 5; ++i) EXPECT_EQ(data[i], v[i]);
    EXPECT_TRUE(std::isnan(data[5]));

    WriteNpy(p, major, Dict("<f4", false, "(3, 2)"), Bytes(f));
    ASSERT_TRUE(ReadNpy2d(p, &data, &rows, &cols, &err)) << err;
    EXPECT_EQ(rows, 3);
    EXPECT_EQ(cols, 2);
    ASSERT_EQ(data.size(), 6u);
    for (int i = 0; i < 6; ++i) EXPECT_EQ(data[i], static_cast<double>(f[i]));
  }
  // An empty array and double-quoted keys read too.
  WriteNpy(p, 1, "{\"descr\": \"<f8\", \"fortran_order\": False, \"shape\": (0, 4)}", "");
  std::vector<double> data{1};
  int rows = -1, cols = -1;
  std::string err;
  ASSERT_TRUE(ReadNpy2d(p, &data, &rows, &cols, &err)) << err;
  EXPECT_EQ(rows, 0);
  EXPECT_EQ(cols, 4);
  EXPECT_TRUE(data.empty());
}

TEST(Npy, ReportsWhatIsWrong) {
  const std::vector<double> v(6, 1.0);
  const std::string p = (OutDir() / "bad.npy").string();
  auto fails = [&](const std::string& words) {
    std::vector<double> data{1, 2};
    int rows = 7, cols = 7;
    std::string err;
    EXPECT_FALSE(ReadNpy2d(p, &data, &rows, &cols, &err));
    EXPECT_NE(err.find(p), std::string::npos) << err;  // names the file
    EXPECT_NE(err.find(words), std::string::npos) << err;
    EXPECT_TRUE(data.empty());
    EXPECT_EQ(rows, 0);
    EXPECT_EQ(cols, 0);
  };
  std::filesystem::remove(p);
  fails("cannot open");
  WriteNpy(p, 1, Dict("<f8", false, "(2, 3)"), Bytes(v), "\x93NUMPZ");
  fails("bad magic");
  std::ofstream(p, std::ios::binary) << "x";
  fails("bad magic");
  WriteNpy(p, 4, Dict("<f8", false, "(2, 3)"), Bytes(v));
  fails("unsupported .npy format version 4.0");
  WriteNpy(p, 1, Dict("<i8", false, "(2, 3)"), Bytes(v));
  fails("unsupported dtype '<i8'");
  WriteNpy(p, 1, Dict(">f8", false, "(2, 3)"), Bytes(v));
  fails("unsupported dtype '>f8'");
  WriteNpy(p, 1, Dict("<f8", true, "(2, 3)"), Bytes(v));
  fails("Fortran-ordered");
  WriteNpy(p, 1, Dict("<f8", false, "(6,)"), Bytes(v));
  fails("shape (6,) is not 2-D");
  WriteNpy(p, 1, Dict("<f8", false, "(1, 2, 3)"), Bytes(v));
  fails("shape (1, 2, 3) is not 2-D");
  WriteNpy(p, 1, Dict("<f8", false, "(2, 3)"), Bytes(v).substr(0, 40));
  fails("truncated data: shape (2, 3) of float64 is 48 bytes, the file has 40");
  WriteNpy(p, 2, Dict("<f8", false, "(2, 2)"), Bytes(v));
  fails("data longer than the header says");
  WriteNpy(p, 1, "{'fortran_order': False, 'shape': (2, 3), }", Bytes(v));
  fails("no 'descr'");
  // A header length beyond the end of the file.
  std::string s = std::string("\x93NUMPY") + '\x01' + '\x00' + '\xff' + '\x7f' + "{'descr'";
  std::ofstream(p, std::ios::binary).write(s.data(), static_cast<std::streamsize>(s.size()));
  fails("truncated header");
}

TEST(Npy, MocapFromArrayDropsMissingRows) {
  // Columns: frame, time (s), x, y, z (mm).
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::vector<double> a{0, 0.0, 1, 2, 3,  //
                              1, 0.5, nan, nan, nan,  //
                              2, 1.0, 4, 5, 6};
  std::vector<MocapSample> m;
  std::string err;
  ASSERT_TRUE(MocapFromArray(a, 3, 5, 1, 2, 1000, 1e-3, &m, &err)) << err;
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[1].t_ms, 1000.0);
  EXPECT_EQ(m[1].p, Vec3(0.004, 0.005, 0.006));
  EXPECT_FALSE(MocapFromArray(a, 3, 5, 1, 3, 1000, 1e-3, &m, &err));
  EXPECT_NE(err.find("position columns 3..5"), std::string::npos) << err;
  EXPECT_FALSE(MocapFromArray(a, 3, 4, 1, 1, 1000, 1e-3, &m, &err));
  std::vector<MocapSample> raw{{0, Vec3(1, 2, 3)}, {1, Vec3(nan, 0, 0)}, {nan, Vec3(0, 0, 0)}};
  EXPECT_EQ(DropMissing(raw).size(), 1u);
}

}  // namespace
}  // namespace lps::bench
