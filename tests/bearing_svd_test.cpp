// bearing_svd: the planar algebra of the bearings paper (Shimshoni 2002) and
// the plugin through the LPS sensor model.
//  - noise-free: every variant exact for random layouts away from the
//    ambiguity circle;
//  - with noise (the paper's Table I setup, 2000 trials, fixed seeds): weighted
//    within 10% of the Ceres optimum, scaled >= 10x better than initial and
//    bounded, weighted <= scaled;
//  - plugin with the wMPS reference layout (height known) exact to 1e-6,
//    consistent with the simulator's yaw convention; statuses; Pipeline chain.
#include "test_util.h"

#include <lps/model.h>
#include <lps/pipeline.h>

#include "bearing_nonlinear.h"
#include "bearing_svd.h"
#include "bearing_svd_core.h"

#include <fstream>
#include <random>
#include <regex>
#include <sstream>

namespace lps {
namespace {

using bearing::CoreOptions;
using bearing::CoreResult;
using bearing::CoreStatus;
using bearing::PlanarPose;
using bearing::Variant;
using Eigen::Vector2d;

constexpr Variant kVariants[] = {Variant::kInitial, Variant::kBounded, Variant::kScaled, Variant::kWeighted};

Vector2d UniformInDisc(std::mt19937_64& rng, double R) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double r = R * std::sqrt(u(rng)), a = kTwoPi * u(rng);
  return Vector2d(r * std::cos(a), r * std::sin(a));
}

// Distance of p from the circle through a, b, c relative to its radius (inf if collinear).
double CircleDistance(const Vector2d& a, const Vector2d& b, const Vector2d& c, const Vector2d& p) {
  const double d = 2 * (a.x() * (b.y() - c.y()) + b.x() * (c.y() - a.y()) + c.x() * (a.y() - b.y()));
  if (std::fabs(d) < 1e-12) return 1e300;
  const double a2 = a.squaredNorm(), b2 = b.squaredNorm(), c2 = c.squaredNorm();
  const Vector2d o((a2 * (b.y() - c.y()) + b2 * (c.y() - a.y()) + c2 * (a.y() - b.y())) / d,
                   (a2 * (c.x() - b.x()) + b2 * (a.x() - c.x()) + c2 * (b.x() - a.x())) / d);
  const double r = (a - o).norm();
  return std::fabs((p - o).norm() - r) / r;
}

TEST(BearingCore, NoiseFreeEveryVariantExact) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double worst_p[4] = {0, 0, 0, 0}, worst_t[4] = {0, 0, 0, 0};
  int tested = 0;
  for (int k = 0; k < 2000 && tested < 500; ++k) {
    const int n = 3 + static_cast<int>(u(rng) * 8);  // 3..10
    const double R = std::pow(10.0, -1.0 + 3.0 * u(rng));  // 0.1 .. 100
    Vector2d L[10];
    for (int i = 0; i < n; ++i) L[i] = UniformInDisc(rng, R) + Vector2d(50 * u(rng), -30 * u(rng));
    Vector2d centre = Vector2d::Zero();
    for (int i = 0; i < n; ++i) centre += L[i] / n;
    PlanarPose truth;
    const Vector2d P = centre + UniformInDisc(rng, 1.2 * R);
    truth.x = P.x();
    truth.y = P.y();
    truth.theta = -kPi + kTwoPi * u(rng);
    // Away from the ambiguity circle (any triple of landmarks) and from the landmarks themselves.
    bool ok = true;
    for (int i = 0; i < n && ok; ++i) {
      ok &= (L[i] - P).norm() > 0.05 * R;
      if (n == 3 && i == 0) ok &= CircleDistance(L[0], L[1], L[2], P) > 0.05;
    }
    if (!ok) continue;
    double b[10];
    for (int i = 0; i < n; ++i) b[i] = bearing::PredictBearing(truth, L[i]);
    ++tested;
    for (int v = 0; v < 4; ++v) {
      CoreOptions o;
      o.variant = kVariants[v];
      CoreResult r;
      ASSERT_EQ(bearing::SolvePlanar(L, b, nullptr, n, o, &r), CoreStatus::kOk)
          << bearing::ToString(kVariants[v]) << " k=" << k << " n=" << n << " cond " << r.cond_ratio;
      EXPECT_EQ(r.cheirality_agree, n);
      worst_p[v] = std::max(worst_p[v], std::hypot(r.pose.x - truth.x, r.pose.y - truth.y) / R);
      worst_t[v] = std::max(worst_t[v], std::fabs(WrapPi(r.pose.theta - truth.theta)));
    }
  }
  EXPECT_GE(tested, 400);
  for (int v = 0; v < 4; ++v)
    std::printf("  %-8s worst relative position error %.3g, heading %.3g rad (%d layouts)\n",
                bearing::ToString(kVariants[v]), worst_p[v], worst_t[v], tested);
  for (int v = 0; v < 4; ++v) {
    EXPECT_LT(worst_p[v], 1e-9) << bearing::ToString(kVariants[v]);
    EXPECT_LT(worst_t[v], 1e-9) << bearing::ToString(kVariants[v]);
  }
}

// The paper's Table I setup: landmarks uniform in a disc of radius 100, robot
// at (4, 4), sigma = 5 deg.
struct Stats {
  double mx = 0, my = 0, vx = 0, vy = 0;
  double total() const { return vx + vy; }
};
Stats Accumulate(const std::vector<Vector2d>& p) {
  Stats s;
  for (const auto& q : p) s.mx += q.x(), s.my += q.y();
  s.mx /= p.size();
  s.my /= p.size();
  for (const auto& q : p) s.vx += (q.x() - s.mx) * (q.x() - s.mx), s.vy += (q.y() - s.my) * (q.y() - s.my);
  s.vx /= p.size() - 1;
  s.vy /= p.size() - 1;
  return s;
}

void NoisyComparison(int n_landmarks, uint64_t layout_seed) {
  std::mt19937_64 lrng(layout_seed);
  std::vector<Vector2d> L(n_landmarks);
  for (auto& l : L) l = UniformInDisc(lrng, 100.0);
  PlanarPose truth;
  truth.x = 4;
  truth.y = 4;
  truth.theta = 0.3;
  const double sigma = 5 * kDeg;
  std::vector<double> sig(n_landmarks, sigma);
  std::mt19937_64 rng(layout_seed * 7919 + 1);
  std::normal_distribution<double> noise(0.0, sigma);
  const int trials = 2000;
  std::vector<Vector2d> est[5];
  int svd_hist[12] = {0};
  for (int t = 0; t < trials; ++t) {
    std::vector<double> b(n_landmarks);
    for (int i = 0; i < n_landmarks; ++i) b[i] = bearing::PredictBearing(truth, L[i]) + noise(rng);
    for (int v = 0; v < 4; ++v) {
      CoreOptions o;
      o.variant = kVariants[v];
      CoreResult r;
      ASSERT_EQ(bearing::SolvePlanar(L.data(), b.data(), sig.data(), n_landmarks, o, &r), CoreStatus::kOk);
      est[v].emplace_back(r.pose.x, r.pose.y);
      if (kVariants[v] == Variant::kWeighted) svd_hist[std::min(r.svds, 11)]++;
    }
    const auto nl = bearing::SolveNonlinear(L.data(), b.data(), sig.data(), n_landmarks, truth);
    ASSERT_TRUE(nl.converged);
    est[4].emplace_back(nl.pose.x, nl.pose.y);
  }
  Stats s[5];
  for (int v = 0; v < 5; ++v) s[v] = Accumulate(est[v]);
  const char* names[5] = {"initial", "bounded", "scaled", "weighted", "nonlinear"};
  for (int v = 0; v < 5; ++v)
    std::printf("  %d landmarks %-9s mean (%.4f, %.4f) var (%.4g, %.4g)\n", n_landmarks, names[v], s[v].mx, s[v].my,
                s[v].vx, s[v].vy);
  std::printf("  weighted SVD counts:");
  for (int k = 0; k < 12; ++k)
    if (svd_hist[k]) std::printf(" %d:%d", k, svd_hist[k]);
  std::printf("\n");
  // weighted within 10% of the nonlinear optimum (each coordinate).
  EXPECT_NEAR(s[3].vx / s[4].vx, 1.0, 0.10);
  EXPECT_NEAR(s[3].vy / s[4].vy, 1.0, 0.10);
  // scaling: at least ten times below both unscaled variants; weighting no worse.
  EXPECT_LT(10 * s[2].total(), s[0].total());
  EXPECT_LT(10 * s[2].total(), s[1].total());
  EXPECT_LE(s[3].total(), s[2].total());
}

TEST(BearingCore, NoisyTableISetupFiveLandmarks) { NoisyComparison(5, 1); }
TEST(BearingCore, NoisyTableISetupTenLandmarks) { NoisyComparison(10, 2); }

TEST(BearingCore, Statuses) {
  CoreOptions o;
  CoreResult r;
  // Fewer than three bearings.
  const Vector2d L2[2] = {{1, 0}, {0, 1}};
  const double b2[2] = {0.1, 0.2};
  EXPECT_EQ(bearing::SolvePlanar(L2, b2, nullptr, 2, o, &r), CoreStatus::kTooFew);
  // NaN bearing, NaN landmark, bad sigma.
  Vector2d L[4] = {{10, 0}, {0, 10}, {-10, 0}, {0, -10}};
  double b[4] = {0.1, 1.2, 2.9, std::nan("")};
  EXPECT_EQ(bearing::SolvePlanar(L, b, nullptr, 4, o, &r), CoreStatus::kInvalid);
  b[3] = -1.5;
  L[2].x() = std::nan("");
  EXPECT_EQ(bearing::SolvePlanar(L, b, nullptr, 4, o, &r), CoreStatus::kInvalid);
  L[2].x() = -10;
  const double bad_sigma[4] = {1, 1, 0, 1};
  EXPECT_EQ(bearing::SolvePlanar(L, b, bad_sigma, 4, o, &r), CoreStatus::kInvalid);
  // The robot on the circle through the landmarks (4 cocircular landmarks and
  // the robot on the same circle): every variant reports it.
  for (Variant v : kVariants) {
    for (double robot_angle : {0.5, 2.0, 4.0}) {
      PlanarPose p;
      p.x = 10 * std::cos(robot_angle);
      p.y = 10 * std::sin(robot_angle);
      p.theta = 0.7;
      const Vector2d Lc[4] = {{10 * std::cos(1.0), 10 * std::sin(1.0)},
                              {10 * std::cos(2.5), 10 * std::sin(2.5)},
                              {10 * std::cos(3.5), 10 * std::sin(3.5)},
                              {10 * std::cos(5.5), 10 * std::sin(5.5)}};
      double bc[4];
      for (int i = 0; i < 4; ++i) bc[i] = bearing::PredictBearing(p, Lc[i]);
      o.variant = v;
      EXPECT_EQ(bearing::SolvePlanar(Lc, bc, nullptr, 4, o, &r), CoreStatus::kDegenerate)
          << bearing::ToString(v) << " cond " << r.cond_ratio;
      // The same robot off the circle (radius 6) is fine.
      p.x *= 0.6;
      p.y *= 0.6;
      for (int i = 0; i < 4; ++i) bc[i] = bearing::PredictBearing(p, Lc[i]);
      ASSERT_EQ(bearing::SolvePlanar(Lc, bc, nullptr, 4, o, &r), CoreStatus::kOk) << bearing::ToString(v);
      EXPECT_NEAR(r.pose.x, p.x, 1e-9);
      EXPECT_NEAR(r.pose.y, p.y, 1e-9);
    }
  }
}

// ---- Plugin through the sensor model ----

TransmitterCalibration CalWithHeight(double h) {
  TransmitterCalibration c = test::RefCal();
  c.height = h;
  return c;
}

TEST(BearingSvdPlugin, ReferenceLayoutNoiseFreeHeightKnown) {
  std::mt19937_64 rng(77);
  for (const char* variant : {"weighted", "scaled", "bounded", "initial"}) {
    SolverOptions so("bearing_svd");
    so.Set("variant", variant);
    auto solver = test::MakeSolver("bearing_svd", so);
    ASSERT_TRUE(solver);
    double worst_p = 0, worst_t = 0;
    int solved = 0;
    for (int k = 0; k < 300; ++k) {
      const Pose truth = RandomPose(rng, Volume(), 0.0);  // yaw-only: C = FromEuler(yaw) = Rz(-yaw)
      const TransmitterCalibration cal = CalWithHeight(truth.T.z());
      const auto obs = test::ObservationsAt(truth, cal);
      if (obs.size() < 3) continue;
      SolveResult r;
      ASSERT_EQ(solver->Solve(test::InputFor(obs, cal), &r), SolveStatus::OK) << variant << " " << k << ": " << r.message;
      ++solved;
      worst_p = std::max(worst_p, (r.pose.T - truth.T).norm());
      worst_t = std::max(worst_t, RotationDistance(r.pose.C, truth.C));
      EXPECT_NEAR(WrapPi(ToEuler(r.pose.C).yaw - ToEuler(truth.C).yaw), 0.0, 1e-6);
      EXPECT_LT(r.rms_residual_rad, 1e-8);
      EXPECT_TRUE(r.has_covariance);
      EXPECT_EQ(r.covariance(2, 2), 0.0);
      EXPECT_EQ(r.covariance(3, 3), 0.0);
      EXPECT_GT(r.covariance(5, 5), 0.0);
    }
    EXPECT_GE(solved, 250);
    std::printf("  %-8s worst position %.3g m, rotation %.3g rad over %d poses\n", variant, worst_p, worst_t, solved);
    EXPECT_LT(worst_p, 1e-6) << variant;
    EXPECT_LT(worst_t, 1e-6) << variant;
  }
}

TEST(BearingSvdPlugin, HeightFromOptionAndEstimated) {
  std::mt19937_64 rng(78);
  SolverOptions opt_h("bearing_svd");
  opt_h.Set("height_m", "1.3");
  auto with_option = test::MakeSolver("bearing_svd", opt_h);
  auto estimating = test::MakeSolver("bearing_svd");
  SolverOptions opt_dir("bearing_svd");
  opt_dir.Set("height_iterations", "0");
  auto direction_only = test::MakeSolver("bearing_svd", opt_dir);
  ASSERT_TRUE(with_option && estimating && direction_only);
  double worst_opt = 0, worst_est = 0, worst_h = 0, worst_dir = 0;
  for (int k = 0; k < 200; ++k) {
    Pose truth = RandomPose(rng, Volume(), 0.0);
    truth.T.z() = 1.3;
    const auto obs = test::ObservationsAt(truth);  // RefCal(): height unknown
    ASSERT_FALSE(test::RefCal().HasHeight());
    if (obs.size() < 3) continue;
    SolveResult r;
    ASSERT_EQ(with_option->Solve(test::InputFor(obs), &r), SolveStatus::OK) << r.message;
    worst_opt = std::max(worst_opt, (r.pose.T - truth.T).norm() + RotationDistance(r.pose.C, truth.C));
    ASSERT_EQ(estimating->Solve(test::InputFor(obs), &r), SolveStatus::OK) << r.message;
    worst_est = std::max(worst_est, (r.pose.T.head<2>() - truth.T.head<2>()).norm() + RotationDistance(r.pose.C, truth.C));
    worst_h = std::max(worst_h, std::fabs(r.pose.T.z() - 1.3));
    ASSERT_EQ(direction_only->Solve(test::InputFor(obs), &r), SolveStatus::OK) << r.message;
    worst_dir = std::max(worst_dir, (r.pose.T.head<2>() - truth.T.head<2>()).norm());
  }
  std::printf("  worst errors: height option %.3g, estimated %.3g (height %.3g m), direction-only %.3g m\n", worst_opt,
              worst_est, worst_h, worst_dir);
  EXPECT_LT(worst_opt, 1e-6);
  EXPECT_LT(worst_est, 1e-6);
  EXPECT_LT(worst_h, 1e-6);
  // Direction azimuths are an approximation of order d2 / range (d2 = 2.7 mm):
  // millimetres, not micrometres.
  EXPECT_GT(worst_dir, 1e-5);
  EXPECT_LT(worst_dir, 0.1);
}

TEST(BearingSvdPlugin, Statuses) {
  auto solver = test::MakeSolver("bearing_svd");
  ASSERT_TRUE(solver);
  const TransmitterCalibration cal = CalWithHeight(1.0);
  Pose truth;
  truth.C = FromEuler({0.4, 0, 0});
  truth.T = Vec3(2.0, 3.0, 1.0);
  auto obs = test::ObservationsAt(truth, cal);
  ASSERT_GE(obs.size(), 4u);
  SolveResult r;
  // < 3 bearings.
  std::vector<Observation> two(obs.begin(), obs.begin() + 2);
  EXPECT_EQ(solver->Solve(test::InputFor(two, cal), &r), SolveStatus::INSUFFICIENT_RECEIVERS);
  EXPECT_FALSE(r.message.empty());
  // NaN angle.
  auto bad = obs;
  bad[1].theta[0] = std::nan("");
  EXPECT_EQ(solver->Solve(test::InputFor(bad, cal), &r), SolveStatus::INVALID_INPUT);
  // The robot on the circle through the landmarks.
  LandmarkMap circle;
  const double angles[4] = {1.0, 2.5, 3.5, 5.5};
  for (int i = 0; i < 4; ++i)
    circle.Add({i + 1, Vec3(5 * std::cos(angles[i]), 5 * std::sin(angles[i]), 1.5 + 0.2 * i)});
  Pose on;
  on.C = FromEuler({1.0, 0, 0});
  on.T = Vec3(5 * std::cos(0.2), 5 * std::sin(0.2), 1.0);
  auto cobs = test::ObservationsAt(on, cal, circle);
  ASSERT_EQ(cobs.size(), 4u);
  EXPECT_EQ(solver->Solve(test::InputFor(cobs, cal, circle), &r), SolveStatus::DEGENERATE_GEOMETRY) << r.message;
  // ... with 2 arc-second noise as well (caught by conditioning or the predicted std).
  std::mt19937_64 rng(3);
  std::normal_distribution<double> nd(0.0, 2 * kArcsec);
  for (auto& o : cobs)
    for (double& t : o.theta) t = WrapTwoPi(t + nd(rng));
  EXPECT_EQ(solver->Solve(test::InputFor(cobs, cal, circle), &r), SolveStatus::DEGENERATE_GEOMETRY) << r.message;
  // Off the circle it solves.
  on.T.head<2>() *= 0.5;
  cobs = test::ObservationsAt(on, cal, circle);
  ASSERT_EQ(cobs.size(), 4u);
  ASSERT_EQ(solver->Solve(test::InputFor(cobs, cal, circle), &r), SolveStatus::OK) << r.message;
  EXPECT_LT((r.pose.T - on.T).norm(), 1e-6);
}

TEST(BearingSvdPlugin, OptionsValidated) {
  std::string e;
  SolverOptions unknown("bearing_svd");
  unknown.Set("varaint", "weighted");
  EXPECT_FALSE(test::Plugins().Create("bearing_svd", unknown, &e));
  EXPECT_NE(e.find("varaint"), std::string::npos) << e;
  SolverOptions bad("bearing_svd");
  bad.Set("variant", "fancy");
  EXPECT_FALSE(test::Plugins().Create("bearing_svd", bad, &e));
  SolverOptions bad_tol("bearing_svd");
  bad_tol.Set("weight_tol", "0");
  EXPECT_FALSE(test::Plugins().Create("bearing_svd", bad_tol, &e));
}

TEST(BearingSvdPlugin, NoisyCovarianceMatchesScatter) {
  // The planar covariance predicts the scatter of the weighted estimate.
  const TransmitterCalibration cal = CalWithHeight(1.2);
  auto solver = test::MakeSolver("bearing_svd");
  Pose truth;
  truth.C = FromEuler({0.6, 0, 0});
  truth.T = Vec3(2.0, 3.5, 1.2);
  const auto clean = test::ObservationsAt(truth, cal);
  ASSERT_EQ(clean.size(), 6u);
  std::mt19937_64 rng(9);
  std::normal_distribution<double> nd(0.0, cal.sigma);
  const int trials = 2000;
  double sx = 0, sy = 0, sth = 0;
  Mat6 cov = Mat6::Zero();
  for (int t = 0; t < trials; ++t) {
    auto obs = clean;
    for (auto& o : obs)
      for (double& th : o.theta) th = WrapTwoPi(th + nd(rng));
    SolveResult r;
    ASSERT_EQ(solver->Solve(test::InputFor(obs, cal), &r), SolveStatus::OK) << r.message;
    sx += std::pow(r.pose.T.x() - truth.T.x(), 2);
    sy += std::pow(r.pose.T.y() - truth.T.y(), 2);
    sth += std::pow(RotationDistance(r.pose.C, truth.C), 2);
    cov = r.covariance;
  }
  EXPECT_NEAR(sx / trials / cov(0, 0), 1.0, 0.15);
  EXPECT_NEAR(sy / trials / cov(1, 1), 1.0, 0.15);
  EXPECT_NEAR(sth / trials / cov(5, 5), 1.0, 0.15);
}

TEST(BearingSvdPlugin, ChainThroughPipeline) {
  // The reference configuration with height_m and chain [bearing_svd].
  std::ifstream f(std::string(LPS_SOURCE_DIR) + "/config/lps.yaml");
  std::stringstream ss;
  ss << f.rdbuf();
  std::string text = ss.str();
  // Replace the transmitter's chain line (whatever it is) by height + [bearing_svd].
  const std::regex chain_line(R"((\n[ \t]*)chain:[^\n]*)");
  ASSERT_TRUE(std::regex_search(text, chain_line));
  text = std::regex_replace(text, chain_line, "$1height_m: 1.1$1chain: [bearing_svd]", std::regex_constants::format_first_only);
  Config cfg = ParseConfig(text, "bearing_svd_test.yaml");
  cfg.tracking.estimator = TrackingOptions::Estimator::kChain;  // the chain itself, on independent poses
  ASSERT_EQ(cfg.transmitters.size(), 1u);
  EXPECT_DOUBLE_EQ(cfg.transmitters[0].calib.height, 1.1);
  std::string e;
  auto pipe = Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e);
  ASSERT_TRUE(pipe) << e;
  EXPECT_EQ(pipe->ChainString(), "bearing_svd");
  std::mt19937_64 rng(5);
  int solved = 0;
  for (int k = 0; k < 50; ++k) {
    Pose truth = RandomPose(rng, Volume(), 0.0);
    truth.T.z() = 1.1;
    const auto obs = test::ObservationsAt(truth, cfg.transmitters[0].calib, cfg.landmarks);
    if (obs.size() < 3) continue;
    SolveResult r;
    std::string stages;
    // Revolutions 1 s apart (tracking does not matter to this solver).
    ASSERT_EQ(pipe->Solve(obs.data(), static_cast<int>(obs.size()), cfg.transmitters[0].calib.omega, k, &r, &stages),
              SolveStatus::OK)
        << r.message;
    EXPECT_EQ(stages, "bearing_svd");
    EXPECT_LT((r.pose.T - truth.T).norm(), 1e-6);
    EXPECT_LT(RotationDistance(r.pose.C, truth.C), 1e-6);
    ++solved;
  }
  EXPECT_GE(solved, 40);
  // With the calibrated 2 arc-second noise the residual (azimuth misfit in
  // hit-angle units) stays near sigma: no HIGH_RESIDUAL flag.
  std::normal_distribution<double> nd(0.0, cfg.transmitters[0].calib.sigma);
  int ok = 0, tried = 0;
  for (int k = 0; k < 50; ++k) {
    Pose truth = RandomPose(rng, Volume(), 0.0);
    truth.T.z() = 1.1;
    auto obs = test::ObservationsAt(truth, cfg.transmitters[0].calib, cfg.landmarks);
    if (obs.size() < 4) continue;
    for (auto& o : obs)
      for (double& t : o.theta) t = WrapTwoPi(t + nd(rng));
    SolveResult r;
    ++tried;
    ok += pipe->Solve(obs.data(), static_cast<int>(obs.size()), cfg.transmitters[0].calib.omega, 200 + k, &r,
                      nullptr) == SolveStatus::OK;
    EXPECT_LT((r.pose.T - truth.T).norm(), 0.02);
  }
  EXPECT_GE(ok, tried - 1) << ok << " of " << tried;
  // A tilted transmitter breaks the planar assumption: the hit-angle residual flags it.
  Pose tilted = RandomPose(rng, Volume(), 0.0);
  tilted.T.z() = 1.1;
  tilted.C = tilted.C * FromEuler({0, 2 * kDeg, 0});
  const auto obs = test::ObservationsAt(tilted, cfg.transmitters[0].calib, cfg.landmarks);
  ASSERT_GE(obs.size(), 3u);
  SolveResult r;
  EXPECT_EQ(pipe->Solve(obs.data(), static_cast<int>(obs.size()), cfg.transmitters[0].calib.omega, 100, &r, nullptr),
            SolveStatus::HIGH_RESIDUAL);
}

}  // namespace
}  // namespace lps
